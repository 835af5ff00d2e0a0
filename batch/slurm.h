#pragma once
// A batch on Slurm: one job array, one task per entry that is not done, each task running
// `photorig batch run-entry MANIFEST --index $SLURM_ARRAY_TASK_ID` (the same RunEntry as a local
// run, so outputs, done records and reruns are the same). The submission is recorded in
// OUTPUT/slurm/jobs.json; `photorig batch status` reads the tasks' states from Slurm (sacct
// where accounting runs, squeue otherwise) and the entries' own records.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "batch/manifest.h"
#include "batch/runner.h"

namespace photorig::batch {

struct SlurmOptions {
  std::filesystem::path photorig;        // the executable the tasks run (on a shared filesystem)
  std::string partition;                 // --partition; empty = the cluster's default
  std::string time;                      // --time (Slurm's forms: MM, HH:MM:SS, D-HH); empty = default
  std::vector<std::string> sbatch_args;  // passed to sbatch as they are, after ours
  int cpus_per_task = 2;
  int64_t memory_mib = 0;         // --mem per task: the largest entry estimate with a margin; >= 64
  int max_parallel = 0;           // the array's %N throttle; 0 = none
  std::string sbatch = "sbatch";  // client programs (names in PATH or paths)
  std::string squeue = "squeue";
  std::string sacct = "sacct";

  bool IsValid(std::string* why) const;
};

// The job script of an array over `indices` (entry indices, ascending).
std::string SlurmScript(const Manifest& manifest, const std::vector<int>& indices, const SlurmOptions& options);

struct SlurmSubmission {
  std::string job_id;
  std::vector<int> indices;
  std::filesystem::path script;
};

// Writes OUTPUT/slurm/batch-JOB.sbatch, submits it with sbatch, records it in
// OUTPUT/slurm/jobs.json. SystemError when sbatch fails (its message included).
SlurmSubmission SubmitSlurm(const Manifest& manifest, const std::vector<int>& indices, const SlurmOptions& options);

struct TaskState {
  int index = 0;
  std::string name;
  std::string job;    // JOBID_INDEX, or empty when never submitted
  std::string state;  // Slurm's (PENDING, RUNNING, COMPLETED, FAILED, CANCELLED, TIMEOUT, ...)
                      // or the entry's record when Slurm no longer knows the task (done, failed, not run)
  std::string detail;
};

// Every entry's state: the newest submission that included it, as Slurm reports it, and the
// entry's own record.
std::vector<TaskState> SlurmStatus(const Manifest& manifest, const SlurmOptions& options);

// A tiled fit (fit/tiles.h, `photorig fit --tiles N --slurm`) as three jobs: the global terms;
// a job array of one task per tile, started when the first succeeded (afterok); the merge,
// started when every tile succeeded. `stage_argv(stage)` is the photorig command line of a
// stage ("globals", "tile", "merge"); a tile task appends `--tile $SLURM_ARRAY_TASK_ID`. The
// scripts, the tasks' logs and jobs.json go to `dir` (which outlives the tile folder).
struct TiledFitSubmission {
  std::string globals_job, tiles_job, merge_job;
  std::filesystem::path slurm_dir;
};
TiledFitSubmission SubmitTiledFit(const std::filesystem::path& dir, int tiles,
                                  const std::function<std::vector<std::string>(const std::string& stage)>& stage_argv,
                                  const SlurmOptions& options);

}  // namespace photorig::batch
