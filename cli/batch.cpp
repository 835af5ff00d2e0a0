// photorig batch: run the steps of a manifest's entries here (-j N) or on Slurm (--slurm).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <thread>

#include "batch/manifest.h"
#include "batch/runner.h"
#include "batch/slurm.h"
#include "cli/commands.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/subprocess.h"
#include "fit/stream_fit.h"

namespace photorig::cli {
namespace {

namespace fs = std::filesystem;

struct BatchArgs {
  std::string manifest;
  int jobs = 1;
  int64_t memory_mib = 0;
  bool force = false;
  bool check = false;
  bool slurm = false;
  std::string partition, time;
  std::vector<std::string> sbatch_args;
  int cpus_per_task = 2;
  int max_parallel = 0;
  bool json = false;
  int index = -1;
  int threads = 0;
};

// Options of the steps' commands, checked against the commands themselves, so a manifest
// naming an option that `photorig fit` does not have fails before anything runs.
batch::OptionCheck CheckerFor(CLI::App* root) {
  return [root](batch::Step step, const std::string& option) -> std::string {
    const std::string command(batch::StepName(step));
    CLI::App* sub = nullptr;
    try {
      sub = root->get_subcommand(command);
    } catch (const CLI::OptionNotFound&) {
      return "this photorig has no '" + command + "' command";
    }
    const std::string flag = (option.size() == 1 ? "-" : "--") + option;
    if (sub->get_option_no_throw(flag) == nullptr)
      return "'" + option + "' is not an option of 'photorig " + command + "' (see photorig " + command + " --help)";
    return "";
  };
}

// The fit's own memory estimate for the entry (fit::DecideStreaming with the default options),
// MiB, plus the process itself. 1024 when the input cannot be opened yet (a capture set that
// its calibrate step has still to calibrate opens with the rig's nominal lights).
int64_t EstimateMib(const batch::Entry& entry) {
  constexpr int64_t kProcessMib = 64;
  try {
    core::OpenDatasetOptions open;
    open.check_images = true;
    const core::Dataset d = core::OpenDataset(entry.input, open);
    const fit::StreamDecision s = fit::DecideStreaming(d, fit::FitOptions{}, fit::StreamFitOptions{});
    return kProcessMib + (s.stream ? s.streaming_bytes : s.in_memory_bytes) / (1 << 20);
  } catch (const std::exception&) {
    return 1024;
  }
}

batch::RunOptions RunOptionsFrom(const BatchArgs& a) {
  batch::RunOptions r;
  r.photorig = core::SelfExecutable();
  r.jobs = a.jobs;
  r.memory_budget_mib = a.memory_mib;
  r.threads_per_job = a.threads;
  r.force = a.force;
  std::string why;
  if (!r.IsValid(&why)) throw core::InputError({"", 0, 0, "-j/--memory"}, why);
  return r;
}

batch::SlurmOptions SlurmOptionsFrom(const BatchArgs& a, int64_t memory_mib) {
  batch::SlurmOptions s;
  s.photorig = core::SelfExecutable();
  s.partition = a.partition;
  s.time = a.time;
  s.sbatch_args = a.sbatch_args;
  s.cpus_per_task = a.cpus_per_task;
  s.max_parallel = a.max_parallel;
  s.memory_mib = std::max<int64_t>(64, memory_mib);
  return s;
}

int RunBatch(CLI::App* root, const BatchArgs& a) {
  const batch::Manifest m = batch::ReadManifest(a.manifest, CheckerFor(root));
  std::vector<int64_t> memory;
  for (const auto& e : m.entries) memory.push_back(EstimateMib(e));
  std::printf("batch: %zu entries from %s -> %s\n", m.entries.size(), a.manifest.c_str(), m.output.c_str());
  if (a.check) {
    for (std::size_t i = 0; i < m.entries.size(); ++i) {
      const auto& e = m.entries[i];
      std::printf("  [%d] %s: %s, estimate %lld MiB%s\n", e.index, e.name.c_str(), e.input.c_str(),
                  static_cast<long long>(memory[i]), batch::IsDone(m, e) ? ", done" : "");
      for (const auto& c : batch::EntryCommands(e, m.EntryFolder(e), RunOptionsFrom(a)))
        std::printf("      $ %s\n", core::ShellJoin(c).c_str());
    }
    return kExitOk;
  }
  if (a.slurm) {
    std::vector<int> todo;
    int64_t largest = 0;
    for (std::size_t i = 0; i < m.entries.size(); ++i) {
      if (!a.force && batch::IsDone(m, m.entries[i])) continue;
      todo.push_back(int(i));
      largest = std::max(largest, memory[i]);
    }
    if (todo.empty()) {
      std::printf("batch: every entry is done; nothing submitted (--force runs them again)\n");
      return kExitOk;
    }
    // 25 % margin over the estimate: Slurm kills a task above --mem.
    const auto sub = batch::SubmitSlurm(m, todo, SlurmOptionsFrom(a, largest + largest / 4));
    std::printf("batch: submitted job array %s (%zu tasks, %s); `photorig batch status %s` follows it\n",
                sub.job_id.c_str(), sub.indices.size(), sub.script.c_str(), a.manifest.c_str());
    return kExitOk;
  }
  const batch::BatchSummary s = batch::RunLocal(m, memory, RunOptionsFrom(a));
  std::printf("%s\nreport: %s\n", s.BriefReport().c_str(), (m.output / "batch-report.json").c_str());
  return s.Count(batch::EntryResult::Status::kFailed) == 0 ? kExitOk : kExitFailure;
}

int RunStatus(CLI::App* root, const BatchArgs& a) {
  const batch::Manifest m = batch::ReadManifest(a.manifest, CheckerFor(root));
  const auto states = batch::SlurmStatus(m, SlurmOptionsFrom(a, 64));
  int unfinished = 0;
  nlohmann::json out = nlohmann::json::array();
  for (const auto& t : states) {
    if (t.state != "done" && t.state != "COMPLETED") ++unfinished;
    out.push_back({{"index", t.index}, {"name", t.name}, {"job", t.job}, {"state", t.state}, {"detail", t.detail}});
  }
  if (a.json) {
    std::cout << out.dump(2) << "\n";
  } else {
    for (const auto& t : states)
      std::printf("%-4d %-24s %-14s %-12s %s\n", t.index, t.name.c_str(), t.job.empty() ? "-" : t.job.c_str(),
                  t.state.c_str(), t.detail.c_str());
    std::printf("%zu entries, %d not done\n", states.size(), unfinished);
  }
  return kExitOk;
}

int RunOneEntry(CLI::App* root, const BatchArgs& a) {
  const batch::Manifest m = batch::ReadManifest(a.manifest, CheckerFor(root));
  if (a.index < 0 || a.index >= int(m.entries.size()))
    throw core::InputError(
        {"", 0, 0, "--index"},
        "expected an entry index in [0, " + std::to_string(m.entries.size() - 1) + "], got " + std::to_string(a.index));
  const batch::Entry& e = m.entries[a.index];
  if (!a.force && batch::IsDone(m, e)) {
    std::printf("batch: %s is done; skipped\n", e.name.c_str());
    return kExitOk;
  }
  const batch::EntryResult r = batch::RunEntry(m, e, RunOptionsFrom(a));
  std::printf("batch: %s: %s in %.1f s%s%s\n", e.name.c_str(), std::string(batch::StatusName(r.status)).c_str(),
              r.seconds, r.error.empty() ? "" : "\n", r.error.c_str());
  return r.status == batch::EntryResult::Status::kFailed ? kExitFailure : kExitOk;
}

}  // namespace

void RegisterBatch(CLI::App& app) {
  auto a = std::make_shared<BatchArgs>();
  CLI::App* root = &app;
  CLI::App* sub = app.add_subcommand(
      "batch", "run the steps (calibrate, fit, export) of a manifest's entries, here (-j N) or on Slurm (--slurm)");
  sub->add_option("manifest", a->manifest, "batch manifest (YAML or JSON; docs/formats.md)");
  sub->add_option("-j,--jobs", a->jobs, "entries run at once (local runs)")->check(CLI::Range(1, 1024));
  sub->add_option("--memory", a->memory_mib,
                  "memory budget of the entries running at once, MiB (0 = 80 % of available)")
      ->check(CLI::Range(int64_t(0), int64_t(1) << 40));
  sub->add_option("--threads", a->threads, "threads per fit (0 = cores / jobs)")->check(CLI::Range(0, 4096));
  sub->add_flag("--force", a->force, "run entries that are done again");
  sub->add_flag("--check", a->check, "check the manifest and print each entry's commands; run nothing");
  sub->add_flag("--slurm", a->slurm, "submit a Slurm job array (one task per entry not done) instead of running here");
  sub->add_option("--partition", a->partition, "Slurm partition");
  sub->add_option("--time", a->time, "Slurm time limit per task (MM, HH:MM:SS, D-HH:MM)");
  sub->add_option("--sbatch-arg", a->sbatch_args, "extra sbatch option, passed as it is (repeatable)")
      ->allow_extra_args(false);
  sub->add_option("--cpus-per-task", a->cpus_per_task, "Slurm CPUs per task")->check(CLI::Range(1, 4096));
  sub->add_option("--max-parallel", a->max_parallel, "Slurm: at most this many tasks at once (0 = no limit)")
      ->check(CLI::Range(0, 100000));

  CLI::App* status = sub->add_subcommand("status", "each entry's state: Slurm's for submitted tasks, else its record");
  status->add_option("manifest", a->manifest, "batch manifest")->required();
  status->add_flag("--json", a->json, "print JSON");

  CLI::App* one = sub->add_subcommand("run-entry", "run one entry's steps (what each Slurm task runs)");
  one->add_option("manifest", a->manifest, "batch manifest")->required();
  one->add_option("--index", a->index, "entry index (0-based)")->required();
  one->add_option("--threads", a->threads, "threads per fit (0 = all cores)")->check(CLI::Range(0, 4096));
  one->add_flag("--force", a->force, "run it even when done");

  // A nonzero code leaves through CLI::RuntimeError, which main() returns as it is.
  auto exit_with = [](int rc) {
    if (rc != kExitOk) throw CLI::RuntimeError(rc);
  };
  status->callback([root, a, exit_with] { exit_with(RunStatus(root, *a)); });
  one->callback([root, a, exit_with] {
    a->jobs = 1;
    exit_with(RunOneEntry(root, *a));
  });
  sub->callback([root, sub, a, exit_with] {
    if (!sub->get_subcommands().empty()) return;
    if (a->manifest.empty()) throw CLI::RequiredError("manifest");
    exit_with(RunBatch(root, *a));
  });
}

}  // namespace photorig::cli
