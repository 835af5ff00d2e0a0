#include "batch/runner.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <ctime>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "core/fs.h"
#include "core/subprocess.h"

namespace photorig::batch {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr const char* kDoneFile = "done.json";
constexpr const char* kFailedFile = "failed.json";
constexpr const char* kLogFile = "log.txt";

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

std::string UtcNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string HostName() {
  char buf[256] = {};
  return gethostname(buf, sizeof buf - 1) == 0 ? std::string(buf) : std::string("?");
}

bool HasOption(const std::vector<std::string>& args, const std::string& flag) {
  return std::find(args.begin(), args.end(), flag) != args.end();
}

// The last `n` lines of a text file (for an error message).
std::string Tail(const fs::path& path, int n) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    lines.push_back(line);
    if (int(lines.size()) > n) lines.erase(lines.begin());
  }
  std::string out;
  for (const auto& l : lines) out += (out.empty() ? "" : "\n") + l;
  return out;
}

void AppendLine(const fs::path& path, const std::string& line) {
  std::ofstream out(path, std::ios::app);
  out << line << "\n";
}

// What the entry's reports say: the fit's model and metrics.
json Figures(const fs::path& folder) {
  json f = json::object();
  std::error_code ec;
  const fs::path report = folder / "material.report.json";
  if (fs::exists(report, ec)) {
    try {
      const json r = json::parse(core::ReadFile(report));
      if (r.contains("model")) f["model"] = r["model"];
      if (r.contains("metrics") && r["metrics"].contains("fit")) f["fit"] = r["metrics"]["fit"];
      if (r.contains("metrics") && r["metrics"].contains("held_out") &&
          r["metrics"]["held_out"].value("samples", 0) > 0)
        f["held_out"] = r["metrics"]["held_out"];
      if (r.contains("stack_bytes")) f["stack_bytes"] = r["stack_bytes"];
    } catch (const std::exception&) {
      f["report_error"] = "unreadable material.report.json";
    }
  }
  return f;
}

// Replaces `final` by `work` (a rename; the old folder, if any, is moved aside first and
// removed after, so a crash leaves one of the two complete).
void Publish(const fs::path& work, const fs::path& final) {
  std::error_code ec;
  fs::path old;
  if (fs::exists(final, ec)) {
    old = final.parent_path() / ("." + final.filename().string() + ".old-" + std::to_string(getpid()));
    fs::remove_all(old, ec);
    fs::rename(final, old);
  }
  fs::rename(work, final);
  core::SyncPath(final.parent_path());
  if (!old.empty()) fs::remove_all(old, ec);
}

fs::path PartialFolder(const Manifest& m, const Entry& e) { return m.output / ("." + e.name + ".partial"); }

}  // namespace

std::string_view StatusName(EntryResult::Status status) {
  switch (status) {
    case EntryResult::Status::kDone:
      return "done";
    case EntryResult::Status::kSkipped:
      return "skipped";
    case EntryResult::Status::kFailed:
      return "failed";
  }
  return "?";
}

bool RunOptions::IsValid(std::string* why) const {
  if (photorig.empty()) return *why = "no photorig executable", false;
  if (jobs < 1 || jobs > 1024) return *why = "jobs must be in [1, 1024]", false;
  if (memory_budget_mib < 0) return *why = "memory budget must be >= 0 MiB", false;
  if (threads_per_job < 0) return *why = "threads per job must be >= 0", false;
  return true;
}

int BatchSummary::Count(EntryResult::Status status) const {
  return int(std::count_if(entries.begin(), entries.end(), [&](const EntryResult& e) { return e.status == status; }));
}

std::string BatchSummary::BriefReport() const {
  std::ostringstream s;
  s << entries.size() << " entries: " << Count(EntryResult::Status::kDone) << " done, "
    << Count(EntryResult::Status::kSkipped) << " skipped (done before), " << Count(EntryResult::Status::kFailed)
    << " failed, in " << seconds << " s (" << jobs << " jobs, memory budget " << memory_budget_mib << " MiB)";
  for (const auto& e : entries)
    if (e.status == EntryResult::Status::kFailed)
      s << "\n  " << e.name << ": " << e.error.substr(0, e.error.find('\n'));
  return s.str();
}

std::vector<std::vector<std::string>> EntryCommands(const Entry& entry, const fs::path& folder,
                                                    const RunOptions& options) {
  const std::string exe = options.photorig.string();
  std::vector<std::vector<std::string>> commands;
  for (Step step : entry.steps) {
    const std::vector<std::string>& args = entry.args.at(step);
    std::vector<std::string> c = {exe, std::string(StepName(step))};
    switch (step) {
      case Step::kCalibrate:
        c.insert(c.end(), {entry.input.string(), "-o", (folder / "calibration.json").string(), "--report",
                           (folder / "calibration-report").string()});
        break;
      case Step::kFit:
        c.insert(c.end(), {entry.input.string(), "-o", (folder / "material.exr").string()});
        if (entry.Has(Step::kCalibrate)) c.insert(c.end(), {"--calibration", (folder / "calibration.json").string()});
        break;
      case Step::kExport:
        c.insert(c.end(), {(folder / "material.exr").string(), "-o", (folder / "export").string()});
        // By default the web format, every model re-projected where web has no type of its own.
        if (!HasOption(args, "--format")) c.insert(c.end(), {"--format", "web", "--reproject"});
        break;
    }
    // The steps that run threads of their own (fit, export) get the entry's share of the cores,
    // so that N entries at once use the cores N single runs would (calibrate is one thread).
    if (step != Step::kCalibrate && !HasOption(args, "--threads")) {
      const int cores = std::max(1u, std::thread::hardware_concurrency());
      const int threads = options.threads_per_job > 0 ? options.threads_per_job : std::max(1, cores / options.jobs);
      c.insert(c.end(), {"--threads", std::to_string(threads)});
    }
    c.insert(c.end(), args.begin(), args.end());
    commands.push_back(std::move(c));
  }
  return commands;
}

bool IsDone(const Manifest& manifest, const Entry& entry) {
  const fs::path done = manifest.EntryFolder(entry) / kDoneFile;
  std::error_code ec;
  if (!fs::exists(done, ec)) return false;
  try {
    const json d = json::parse(core::ReadFile(done));
    return d.value("format", "") == kDoneFormat && d.value("key", "") == entry.key;
  } catch (const std::exception&) {
    return false;
  }
}

EntryResult RunEntry(const Manifest& manifest, const Entry& entry, const RunOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  EntryResult result;
  result.index = entry.index;
  result.name = entry.name;
  result.folder = manifest.EntryFolder(entry);
  std::error_code ec;
  fs::create_directories(manifest.output, ec);
  if (ec) core::ThrowErrno("create " + manifest.output.string(), ec.value());
  // A partial folder is what a killed run of this entry left: start it again from nothing.
  const fs::path work = PartialFolder(manifest, entry);
  fs::remove_all(work, ec);
  fs::create_directories(work, ec);
  if (ec) core::ThrowErrno("create " + work.string(), ec.value());
  const fs::path log = work / kLogFile;

  // Commands run in the partial folder with relative outputs, so the reports they write name
  // files that are still right after the rename.
  json steps = json::array();
  int failed_step = -1;
  int exit_code = 0;
  const auto commands = EntryCommands(entry, ".", options);
  for (std::size_t i = 0; i < commands.size(); ++i) {
    const auto ts = std::chrono::steady_clock::now();
    AppendLine(log, "$ " + core::ShellJoin(commands[i]));
    core::ChildUsage usage;
    try {
      usage = core::WaitWithUsage(core::Spawn(commands[i], {.log = log, .cwd = work, .env = {}}));
    } catch (const core::SystemError& e) {
      AppendLine(log, std::string("cannot start: ") + e.what());
      usage.exit_code = 127;
    }
    exit_code = usage.exit_code;
    steps.push_back({{"step", StepName(entry.steps[i])},
                     {"command", core::ShellJoin(commands[i])},
                     {"exit_code", exit_code},
                     {"seconds", Seconds(ts)},
                     {"cpu_s", usage.cpu_s},
                     {"max_rss_mib", usage.max_rss_mib}});
    if (exit_code != 0) {
      failed_step = int(i);
      break;
    }
  }
  result.seconds = Seconds(t0);
  result.figures = Figures(work);
  // What the entry cost, for sizing a cluster: CPU, peak memory, bytes written.
  double cpu_s = 0;
  int64_t rss = 0;
  for (const auto& s : steps) {
    cpu_s += s["cpu_s"].get<double>();
    rss = std::max(rss, s["max_rss_mib"].get<int64_t>());
  }
  int64_t bytes = 0;
  for (const auto& f : fs::recursive_directory_iterator(work, ec))
    if (f.is_regular_file(ec)) bytes += int64_t(f.file_size(ec));
  result.figures["cpu_s"] = cpu_s;
  result.figures["max_rss_mib"] = rss;
  result.figures["output_bytes"] = bytes;
  json record = {{"name", entry.name}, {"key", entry.key},          {"input", entry.input.string()},
                 {"steps", steps},     {"figures", result.figures}, {"seconds", result.seconds},
                 {"host", HostName()}, {"finished", UtcNow()}};
  if (failed_step < 0) {
    result.status = EntryResult::Status::kDone;
    record["format"] = kDoneFormat;
    core::WriteFileAtomic(work / kDoneFile, record.dump(2) + "\n");
  } else {
    result.status = EntryResult::Status::kFailed;
    result.error = "step " + std::string(StepName(entry.steps[failed_step])) + " failed (exit code " +
                   std::to_string(exit_code) + "); last lines of " + (result.folder / kLogFile).string() + ":\n" +
                   Tail(log, 6);
    record["format"] = "photorig.batch-failed/1";
    record["error"] = result.error;
    core::WriteFileAtomic(work / kFailedFile, record.dump(2) + "\n");
  }
  Publish(work, result.folder);
  return result;
}

EntryResult ReadEntryResult(const Manifest& manifest, const Entry& entry) {
  EntryResult r;
  r.index = entry.index;
  r.name = entry.name;
  r.folder = manifest.EntryFolder(entry);
  std::error_code ec;
  for (const char* file : {kDoneFile, kFailedFile}) {
    const fs::path p = r.folder / file;
    if (!fs::exists(p, ec)) continue;
    try {
      const json d = json::parse(core::ReadFile(p));
      if (d.value("key", "") != entry.key) continue;  // an earlier version of the entry
      r.status = file == std::string(kDoneFile) ? EntryResult::Status::kDone : EntryResult::Status::kFailed;
      r.error = d.value("error", "");
      r.seconds = d.value("seconds", 0.0);
      r.figures = d.value("figures", json::object());
      return r;
    } catch (const std::exception&) {
    }
  }
  r.status = EntryResult::Status::kFailed;
  r.error = "not run";
  return r;
}

int64_t DefaultMemoryBudgetMib() {
  std::ifstream in("/proc/meminfo");
  for (std::string key; in >> key;) {
    int64_t kib = 0;
    in >> kib;
    if (key == "MemAvailable:") return std::max<int64_t>(64, kib / 1024 * 8 / 10);
    in.ignore(1 << 10, '\n');
  }
  return 1024;
}

BatchSummary RunLocal(const Manifest& manifest, const std::vector<int64_t>& memory_mib, const RunOptions& options) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  PHOTORIG_CHECK_EQ(memory_mib.size(), manifest.entries.size());
  const auto t0 = std::chrono::steady_clock::now();
  auto log = options.log ? options.log : [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); };
  BatchSummary summary;
  summary.jobs = options.jobs;
  summary.memory_budget_mib = options.memory_budget_mib > 0 ? options.memory_budget_mib : DefaultMemoryBudgetMib();
  const int n = int(manifest.entries.size());
  summary.entries.resize(n);

  std::mutex mutex;
  std::condition_variable changed;
  int running = 0;
  int64_t memory_in_use = 0;
  int finished = 0;
  std::vector<std::thread> workers;
  for (int i = 0; i < n; ++i) {
    const Entry& entry = manifest.entries[i];
    if (!options.force && IsDone(manifest, entry)) {
      summary.entries[i] = ReadEntryResult(manifest, entry);
      summary.entries[i].status = EntryResult::Status::kSkipped;
      std::lock_guard lock(mutex);
      ++finished;
      log("batch: [" + std::to_string(finished) + "/" + std::to_string(n) + "] " + entry.name +
          ": done before, skipped");
      continue;
    }
    const int64_t need = std::max<int64_t>(0, memory_mib[i]);
    std::unique_lock lock(mutex);
    // Entries start in manifest order; one above the whole budget runs alone.
    changed.wait(lock, [&] {
      return running < options.jobs && (running == 0 || memory_in_use + need <= summary.memory_budget_mib);
    });
    ++running;
    memory_in_use += need;
    log("batch: " + entry.name + ": started (estimate " + std::to_string(need) + " MiB, " + std::to_string(running) +
        " running)");
    workers.emplace_back([&, i, need] {
      EntryResult r;
      try {
        r = RunEntry(manifest, manifest.entries[i], options);
      } catch (const std::exception& e) {
        r.index = i;
        r.name = manifest.entries[i].name;
        r.folder = manifest.EntryFolder(manifest.entries[i]);
        r.status = EntryResult::Status::kFailed;
        r.error = e.what();
      }
      std::lock_guard inner(mutex);
      summary.entries[i] = std::move(r);
      --running;
      memory_in_use -= need;
      ++finished;
      const EntryResult& e = summary.entries[i];
      std::ostringstream line;
      line << "batch: [" << finished << "/" << n << "] " << e.name << ": " << StatusName(e.status) << " in "
           << e.seconds << " s";
      if (e.status == EntryResult::Status::kFailed) line << ": " << e.error.substr(0, e.error.find('\n'));
      log(line.str());
      changed.notify_all();
    });
  }
  for (auto& w : workers) w.join();
  summary.seconds = Seconds(t0);
  WriteBatchReport(manifest, summary);
  return summary;
}

json BatchReportJson(const Manifest& manifest, const BatchSummary& summary) {
  json entries = json::array();
  for (const auto& e : summary.entries) {
    entries.push_back({{"name", e.name},
                       {"index", e.index},
                       {"status", StatusName(e.status)},
                       {"error", e.error},
                       {"seconds", e.seconds},
                       {"folder", e.name},
                       {"figures", e.figures.is_null() ? json::object() : e.figures}});
  }
  return {{"format", kReportFormat},
          {"manifest", manifest.path.string()},
          {"jobs", summary.jobs},
          {"memory_budget_mib", summary.memory_budget_mib},
          {"seconds", summary.seconds},
          {"done", summary.Count(EntryResult::Status::kDone)},
          {"skipped", summary.Count(EntryResult::Status::kSkipped)},
          {"failed", summary.Count(EntryResult::Status::kFailed)},
          {"entries", entries}};
}

void WriteBatchReport(const Manifest& manifest, const BatchSummary& summary) {
  core::WriteFileAtomic(manifest.output / "batch-report.json", BatchReportJson(manifest, summary).dump(2) + "\n");
}

}  // namespace photorig::batch
