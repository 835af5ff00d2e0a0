#pragma once
// Child processes: the one posix_spawn idiom of the suite (the demo, the batch runner and the
// Slurm client commands run programs through it).

#include <sys/types.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace photorig::core {

struct SpawnOptions {
  // stdout and stderr appended to this file; empty = inherited.
  std::filesystem::path log;
  // Working directory of the child; empty = ours.
  std::filesystem::path cwd;
  // Extra environment entries ("NAME=value"), added to (and overriding) ours.
  std::vector<std::string> env;
};

// Starts argv[0] (a path, or a name looked up in PATH) with `argv`. SystemError when it cannot
// be started.
pid_t Spawn(const std::vector<std::string>& argv, const SpawnOptions& options = {});

// Waits for `pid`; its exit code, or 128 + the signal that ended it.
int Wait(pid_t pid);

// What a finished child used (with its own waited-for children), from wait4().
struct ChildUsage {
  int exit_code = 0;        // as Wait()
  double cpu_s = 0;         // user + system
  int64_t max_rss_mib = 0;  // the largest resident set of the child or one of its children
};
ChildUsage WaitWithUsage(pid_t pid);

// Runs argv to completion; exit code as Wait(). SystemError when it cannot be started.
int Run(const std::vector<std::string>& argv, const SpawnOptions& options = {});

// Runs argv and returns its standard output (stderr inherited, or discarded); `exit_code`
// receives the exit code. SystemError when it cannot be started.
std::string RunCapture(const std::vector<std::string>& argv, int* exit_code, bool discard_stderr = false);

// The running program's own path (/proc/self/exe).
std::filesystem::path SelfExecutable();

// argv as a shell would need it typed (single-quoted where needed), for logs and scripts.
std::string ShellQuote(const std::string& arg);
std::string ShellJoin(const std::vector<std::string>& argv);

}  // namespace photorig::core
