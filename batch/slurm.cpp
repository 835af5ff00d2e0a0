#include "batch/slurm.h"

#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/subprocess.h"

namespace photorig::batch {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// "0,2,5-7": Slurm's array index list.
std::string ArrayList(const std::vector<int>& indices) {
  std::string out;
  for (std::size_t i = 0; i < indices.size();) {
    std::size_t j = i;
    while (j + 1 < indices.size() && indices[j + 1] == indices[j] + 1) ++j;
    out += (out.empty() ? "" : ",") + std::to_string(indices[i]);
    if (j > i) out += "-" + std::to_string(indices[j]);
    i = j + 1;
  }
  return out;
}

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string cur;
  std::istringstream in(s);
  while (std::getline(in, cur, sep)) out.push_back(cur);
  return out;
}

json ReadJobs(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return json::array();
  try {
    json j = json::parse(core::ReadFile(path));
    return j.contains("jobs") ? j["jobs"] : json::array();
  } catch (const std::exception&) {
    core::ThrowInput(path, 0, "not a photorig batch job record (JSON with a 'jobs' list)");
  }
}

// JOBID_INDEX → state, from sacct (where accounting runs) and then squeue (every state the
// controller still remembers, MinJobAge).
std::map<std::string, std::string> SlurmStates(const std::vector<std::string>& job_ids, const SlurmOptions& o) {
  std::map<std::string, std::string> states;
  if (job_ids.empty()) return states;
  std::string jobs;
  for (const auto& j : job_ids) jobs += (jobs.empty() ? "" : ",") + j;
  int rc = 0;
  std::string out;
  try {
    out = core::RunCapture({o.sacct, "-n", "-P", "-X", "-j", jobs, "--format=JobID,State"}, &rc, true);
  } catch (const core::SystemError&) {
    rc = 127;
  }
  if (rc == 0) {
    for (const auto& line : Split(out, '\n')) {
      const auto f = Split(line, '|');
      if (f.size() >= 2) states[f[0]] = f[1].substr(0, f[1].find(' '));  // "CANCELLED by 0"
    }
  }
  try {
    out = core::RunCapture({o.squeue, "-h", "-r", "-t", "all", "-j", jobs, "-o", "%i|%T"}, &rc, true);
  } catch (const core::SystemError&) {
    rc = 127;
  }
  if (rc == 0) {
    for (const auto& line : Split(out, '\n')) {
      const auto f = Split(line, '|');
      if (f.size() >= 2) states[f[0]] = f[1];
    }
  }
  return states;
}

// Submits `script` with `extra` sbatch options before the user's; returns the job id.
std::string Sbatch(const fs::path& script, const std::vector<std::string>& extra, const SlurmOptions& o) {
  std::vector<std::string> argv = {o.sbatch, "--parsable"};
  argv.insert(argv.end(), extra.begin(), extra.end());
  argv.insert(argv.end(), o.sbatch_args.begin(), o.sbatch_args.end());
  argv.push_back(script.string());
  int rc = 0;
  const std::string out = core::RunCapture(argv, &rc);
  if (rc != 0) core::ThrowErrno("sbatch failed (exit code " + std::to_string(rc) + "): " + core::ShellJoin(argv), EIO);
  std::string id = out.substr(0, out.find_first_of(";\n"));  // --parsable: "JOBID[;CLUSTER]"
  if (id.empty()) core::ThrowErrno("sbatch printed no job id: " + core::ShellJoin(argv), EIO);
  return id;
}

// The #SBATCH lines every photorig job has.
std::string CommonHeader(const std::string& name, const fs::path& log, const SlurmOptions& o) {
  std::ostringstream s;
  s << "#SBATCH --job-name=" << name << "\n"
    << "#SBATCH --cpus-per-task=" << o.cpus_per_task << "\n"
    << "#SBATCH --mem=" << o.memory_mib << "M\n"
    << "#SBATCH --output=" << log.string() << "\n";
  if (!o.partition.empty()) s << "#SBATCH --partition=" << o.partition << "\n";
  if (!o.time.empty()) s << "#SBATCH --time=" << o.time << "\n";
  return s.str();
}

}  // namespace

bool SlurmOptions::IsValid(std::string* why) const {
  if (photorig.empty()) return *why = "no photorig executable", false;
  if (cpus_per_task < 1 || cpus_per_task > 4096) return *why = "--cpus-per-task must be in [1, 4096]", false;
  if (memory_mib < 64) return *why = "memory per task must be >= 64 MiB", false;
  if (max_parallel < 0) return *why = "--max-parallel must be >= 0", false;
  for (const std::string& s : {partition, time})
    if (s.find_first_of("\n\r") != std::string::npos) return *why = "partition and time must be one line", false;
  return true;
}

std::string SlurmScript(const Manifest& manifest, const std::vector<int>& indices, const SlurmOptions& o) {
  const fs::path logs = manifest.output / "slurm";
  std::ostringstream s;
  s << "#!/bin/bash\n"
    << "# photorig batch: one task per entry of " << manifest.path.filename().string() << "\n"
    << CommonHeader("photorig-batch", logs / "task-%A_%a.out", o) << "#SBATCH --array=" << ArrayList(indices)
    << (o.max_parallel > 0 ? "%" + std::to_string(o.max_parallel) : "") << "\n";
  s << "exec " << core::ShellJoin({o.photorig.string(), "batch", "run-entry", manifest.path.string(), "--index"})
    << " \"$SLURM_ARRAY_TASK_ID\" --threads \"${SLURM_CPUS_PER_TASK:-1}\"\n";
  return s.str();
}

SlurmSubmission SubmitSlurm(const Manifest& manifest, const std::vector<int>& indices, const SlurmOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"--slurm"}, why);
  PHOTORIG_CHECK(!indices.empty());
  const fs::path dir = manifest.output / "slurm";
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) core::ThrowErrno("create " + dir.string(), ec.value());
  const fs::path script = dir / "batch.sbatch";
  core::WriteFileAtomic(script, SlurmScript(manifest, indices, o));
  SlurmSubmission sub;
  sub.job_id = Sbatch(script, {}, o);
  sub.indices = indices;
  sub.script = dir / ("batch-" + sub.job_id + ".sbatch");
  fs::rename(script, sub.script, ec);
  if (ec) sub.script = script;
  json jobs = ReadJobs(dir / "jobs.json");
  jobs.push_back({{"job_id", sub.job_id}, {"indices", indices}, {"script", sub.script.filename().string()}});
  core::WriteFileAtomic(dir / "jobs.json", json{{"format", "photorig.batch-jobs/1"}, {"jobs", jobs}}.dump(2) + "\n");
  return sub;
}

std::vector<TaskState> SlurmStatus(const Manifest& manifest, const SlurmOptions& o) {
  const json jobs = ReadJobs(manifest.output / "slurm" / "jobs.json");
  std::map<int, std::string> newest;  // entry index → JOBID_INDEX of its newest submission
  std::vector<std::string> ids;
  for (const auto& j : jobs) {
    const std::string id = j.value("job_id", "");
    ids.push_back(id);
    for (int i : j.value("indices", std::vector<int>{})) newest[i] = id + "_" + std::to_string(i);
  }
  const auto states = SlurmStates(ids, o);
  std::vector<TaskState> out;
  for (const Entry& e : manifest.entries) {
    TaskState t;
    t.index = e.index;
    t.name = e.name;
    if (const auto it = newest.find(e.index); it != newest.end()) t.job = it->second;
    const EntryResult r = ReadEntryResult(manifest, e);
    if (const auto s = states.find(t.job); !t.job.empty() && s != states.end()) {
      t.state = s->second;
    } else {
      t.state = r.error == "not run" ? "not run" : std::string(StatusName(r.status));
    }
    if (r.status == EntryResult::Status::kDone)
      t.detail = "done record";
    else if (r.error != "not run")
      t.detail = r.error.substr(0, r.error.find('\n'));
    out.push_back(std::move(t));
  }
  return out;
}

TiledFitSubmission SubmitTiledFit(const fs::path& dir, int tiles,
                                  const std::function<std::vector<std::string>(const std::string&)>& stage_argv,
                                  const SlurmOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"--slurm"}, why);
  PHOTORIG_CHECK_GE(tiles, 1);
  TiledFitSubmission sub;
  sub.slurm_dir = dir;
  std::error_code ec;
  fs::create_directories(sub.slurm_dir, ec);
  if (ec) core::ThrowErrno("create " + sub.slurm_dir.string(), ec.value());
  const std::string cwd = fs::current_path().string();
  auto script = [&](const std::string& stage, const std::string& head, const std::string& tail) {
    const fs::path path = sub.slurm_dir / (stage + ".sbatch");
    const std::string log = stage == "tile" ? "tile-%a.out" : stage + ".out";
    std::ostringstream s;
    s << "#!/bin/bash\n# photorig fit --tiles " << tiles << ": the " << stage << " stage\n"
      << CommonHeader("photorig-fit-" + stage, sub.slurm_dir / log, o) << head << "#SBATCH --chdir=" << cwd << "\n"
      << "exec " << core::ShellJoin(stage_argv(stage)) << tail << " --threads \"${SLURM_CPUS_PER_TASK:-1}\"\n";
    core::WriteFileAtomic(path, s.str());
    return path;
  };
  sub.globals_job = Sbatch(script("globals", "", ""), {}, o);
  sub.tiles_job = Sbatch(script("tile",
                                "#SBATCH --array=0-" + std::to_string(tiles - 1) +
                                    (o.max_parallel > 0 ? "%" + std::to_string(o.max_parallel) : "") + "\n",
                                " --tile \"$SLURM_ARRAY_TASK_ID\""),
                         {"--dependency=afterok:" + sub.globals_job}, o);
  sub.merge_job = Sbatch(script("merge", "", ""), {"--dependency=afterok:" + sub.tiles_job}, o);
  core::WriteFileAtomic(sub.slurm_dir / "jobs.json", json{{"format", "photorig.fit-tiles-jobs/1"},
                                                          {"tiles", tiles},
                                                          {"globals", sub.globals_job},
                                                          {"tiles_array", sub.tiles_job},
                                                          {"merge", sub.merge_job}}
                                                             .dump(2) +
                                                         "\n");
  return sub;
}

}  // namespace photorig::batch
