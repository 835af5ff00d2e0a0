#include "core/log.h"

#include <errno.h>  // program_invocation_short_name
#include <sys/time.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>

namespace photorig::core {
namespace {

LogLevel LevelFromEnvironment() {
  const char* env = std::getenv("PHOTORIG_LOG_LEVEL");
  if (env == nullptr) return LogLevel::kInfo;
  if (std::strcmp(env, "debug") == 0) return LogLevel::kDebug;
  if (std::strcmp(env, "warning") == 0) return LogLevel::kWarning;
  if (std::strcmp(env, "error") == 0) return LogLevel::kError;
  if (std::strcmp(env, "quiet") == 0) return LogLevel::kQuiet;
  return LogLevel::kInfo;
}

std::atomic<LogLevel>& Threshold() {
  static std::atomic<LogLevel> level{LevelFromEnvironment()};
  return level;
}

const char* Prefix(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug:
      return "debug";
    case LogLevel::kInfo:
      return "info";
    case LogLevel::kWarning:
      return "warning";
    case LogLevel::kError:
      return "error";
    case LogLevel::kQuiet:
      break;
  }
  return "";
}

// syslog priorities (sd-daemon(3) "<N>" prefixes, which journald turns into levels).
int Priority(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug:
      return 7;
    case LogLevel::kInfo:
      return 6;
    case LogLevel::kWarning:
      return 4;
    default:
      return 3;
  }
}

// Under systemd stderr is the journal (JOURNAL_STREAM is set): it stamps time and program
// itself and reads the level from the prefix.
bool ToJournal() {
  static const bool journal = std::getenv("JOURNAL_STREAM") != nullptr;
  return journal;
}

}  // namespace

void SetLogLevel(LogLevel level) { Threshold().store(level); }
LogLevel GetLogLevel() { return Threshold().load(); }

LogMessage::~LogMessage() {
  std::string line;
  if (ToJournal()) {
    line = "<" + std::to_string(Priority(level_)) + ">" + stream_.str() + "\n";
  } else {
    // "2026-12-17 09:15:10.123 photorigd warning: text": local time, program, level.
    timeval tv{};
    gettimeofday(&tv, nullptr);
    tm t{};
    localtime_r(&tv.tv_sec, &t);
    char stamp[40];
    const std::size_t n = std::strftime(stamp, sizeof stamp, "%Y-%m-%d %H:%M:%S", &t);
    std::snprintf(stamp + n, sizeof stamp - n, ".%03d", static_cast<int>(tv.tv_usec / 1000));
    line =
        std::string(stamp) + " " + program_invocation_short_name + " " + Prefix(level_) + ": " + stream_.str() + "\n";
  }
  std::fwrite(line.data(), 1, line.size(), stderr);
}

}  // namespace photorig::core
