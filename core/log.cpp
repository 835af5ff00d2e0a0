#include "core/log.h"

#include <errno.h>  // program_invocation_short_name
#include <sys/stat.h>
#include <sys/time.h>
#include <unistd.h>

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

// Under systemd stderr is the journal: it stamps time and program itself and reads the level
// from the prefix. JOURNAL_STREAM ("DEVICE:INODE") names the journal's stream; a child that
// inherits the variable with stderr sent elsewhere (a file, a pipe) writes plain lines
// (systemd.exec(5), "$JOURNAL_STREAM").
bool ToJournal() {
  static const bool journal = [] {
    const char* env = std::getenv("JOURNAL_STREAM");
    if (env == nullptr) return false;
    unsigned long long device = 0, inode = 0;
    if (std::sscanf(env, "%llu:%llu", &device, &inode) != 2) return false;
    struct stat st {};
    if (fstat(STDERR_FILENO, &st) != 0) return false;
    return static_cast<unsigned long long>(st.st_dev) == device && static_cast<unsigned long long>(st.st_ino) == inode;
  }();
  return journal;
}

}  // namespace

void SetLogLevel(LogLevel level) { Threshold().store(level); }
LogLevel GetLogLevel() { return Threshold().load(); }

LogMessage::~LogMessage() {
  // Every line of a multi-line message carries the prefix (the journal makes each line an
  // entry of its own, with the priority its own prefix gives).
  std::string prefix;
  if (ToJournal()) {
    prefix = "<" + std::to_string(Priority(level_)) + ">";
  } else {
    // "2026-12-17 09:15:10.123 photorigd warning: text": local time, program, level.
    timeval tv{};
    gettimeofday(&tv, nullptr);
    tm t{};
    localtime_r(&tv.tv_sec, &t);
    char stamp[40];
    const std::size_t n = std::strftime(stamp, sizeof stamp, "%Y-%m-%d %H:%M:%S", &t);
    std::snprintf(stamp + n, sizeof stamp - n, ".%03d", static_cast<int>(tv.tv_usec / 1000));
    prefix = std::string(stamp) + " " + program_invocation_short_name + " " + Prefix(level_) + ": ";
  }
  const std::string text = stream_.str();
  std::string out;
  std::size_t start = 0;
  do {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    out += prefix + text.substr(start, end - start) + "\n";
    start = end + 1;
  } while (start < text.size());
  std::fwrite(out.data(), 1, out.size(), stderr);
}

}  // namespace photorig::core
