#pragma once
// Minimal leveled logging to stderr: PHOTORIG_LOG(kInfo) << "text";
// The threshold comes from SetLogLevel() or the PHOTORIG_LOG_LEVEL environment
// variable (debug|info|warning|error). Lines are written whole, so threads do not interleave.
// A line reads "2026-12-17 09:15:10.123 photorigd warning: text" (local time, the program's
// name, the level); when stderr is the journal (JOURNAL_STREAM names it) it is "<4>text", the
// journal's own priority prefix, and the journal adds time and program (SyslogIdentifier in
// the unit). Each line of a multi-line message gets the prefix.

#include <sstream>

namespace photorig::core {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3, kQuiet = 4 };

void SetLogLevel(LogLevel level);
LogLevel GetLogLevel();

class LogMessage {
 public:
  explicit LogMessage(LogLevel level) : level_(level) {}
  ~LogMessage();
  LogMessage(const LogMessage&) = delete;
  LogMessage& operator=(const LogMessage&) = delete;
  std::ostream& stream() { return stream_; }

 private:
  LogLevel level_;
  std::ostringstream stream_;
};

}  // namespace photorig::core

#define PHOTORIG_LOG(level)                                                  \
  if (::photorig::core::LogLevel::level < ::photorig::core::GetLogLevel()) { \
  } else                                                                     \
    ::photorig::core::LogMessage(::photorig::core::LogLevel::level).stream()
