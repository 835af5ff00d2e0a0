#pragma once
// Running a batch: each entry's steps (calibrate, fit, export) run as `photorig` child processes
// into a private folder beside the entry's final one (OUTPUT/.NAME.partial), which is renamed
// into place (OUTPUT/NAME) when the entry ends, with a `done.json` record on success. A re-run
// skips entries whose done record matches the entry's key; a killed run leaves only a partial
// folder, which the next run of that entry removes. One failing entry never stops the others.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "batch/manifest.h"

namespace photorig::batch {

inline constexpr std::string_view kDoneFormat = "photorig.batch-done/1";
inline constexpr std::string_view kReportFormat = "photorig.batch-report/1";

struct RunOptions {
  std::filesystem::path photorig;  // the executable that runs the steps
  // Entries run at once, at most (>= 1).
  int jobs = 1;
  // Memory budget (MiB) for the entries running at once, from each entry's estimate; an entry
  // above the budget runs alone. 0 = 80 % of the machine's available memory.
  int64_t memory_budget_mib = 0;
  // Threads each fit uses (`fit --threads`) unless the manifest sets them; 0 = cores / jobs.
  int threads_per_job = 0;
  // Re-run entries that have a done record.
  bool force = false;
  // One line per entry event; empty = stderr.
  std::function<void(const std::string&)> log;

  bool IsValid(std::string* why) const;
};

struct EntryResult {
  int index = 0;
  std::string name;
  enum class Status { kDone, kSkipped, kFailed } status = Status::kFailed;
  std::string error;       // kFailed: the step, its exit code and the last lines of its log
  double seconds = 0;      // wall time of this run (0 when skipped)
  nlohmann::json figures;  // from the entry's reports: model, metrics, per-step seconds
  std::filesystem::path folder;
};
std::string_view StatusName(EntryResult::Status status);  // "done", "skipped", "failed"

struct BatchSummary {
  std::vector<EntryResult> entries;  // in manifest order
  double seconds = 0;
  int64_t memory_budget_mib = 0;
  int jobs = 0;

  int Count(EntryResult::Status status) const;
  std::string BriefReport() const;
};

// The commands `entry`'s steps run, in order, writing into `folder`.
std::vector<std::vector<std::string>> EntryCommands(const Entry& entry, const std::filesystem::path& folder,
                                                    const RunOptions& options);

// Whether the entry's done record exists and matches its key.
bool IsDone(const Manifest& manifest, const Entry& entry);

// Runs one entry, all its steps (what a Slurm array task runs).
EntryResult RunEntry(const Manifest& manifest, const Entry& entry, const RunOptions& options);

// Runs every entry of `manifest` on this machine, `options.jobs` at a time within the memory
// budget. `memory_mib[i]` is entry i's estimate. Writes OUTPUT/batch-report.json.
BatchSummary RunLocal(const Manifest& manifest, const std::vector<int64_t>& memory_mib, const RunOptions& options);

// The result of an entry as its folder records it (done.json or failed.json), for status.
EntryResult ReadEntryResult(const Manifest& manifest, const Entry& entry);

// OUTPUT/batch-report.json (atomically), from `summary`.
nlohmann::json BatchReportJson(const Manifest& manifest, const BatchSummary& summary);
void WriteBatchReport(const Manifest& manifest, const BatchSummary& summary);

// 80 % of MemAvailable (/proc/meminfo), MiB; 1024 when it cannot be read.
int64_t DefaultMemoryBudgetMib();

}  // namespace photorig::batch
