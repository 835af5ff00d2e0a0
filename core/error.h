#pragma once
// Three kinds of error, three mechanisms (docs/architecture.md, "Errors"):
//  - bugs: PHOTORIG_CHECK*(...) aborts with the values involved;
//  - bad user input (files, configs, options): InputError, which names the file,
//    line, column or key and says what was expected; the CLI prints it and exits 2;
//  - OS and device failures: SystemError from ThrowErrno(), which maps errno once.

#include <cerrno>
#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

namespace photorig::core {

// Where in a user's input something went wrong. Any field may be empty/zero.
struct InputLocation {
  std::string file;  // path as the user gave it
  int line = 0;      // 1-based; 0 = unknown
  int column = 0;    // 1-based; 0 = unknown
  std::string key;   // config key, JSON pointer or option name

  // "file:line:column (key)" with the absent parts left out.
  std::string ToString() const;
};

// Bad user input. what() reads "<location>: <message>".
class InputError : public std::runtime_error {
 public:
  InputError(InputLocation location, const std::string& message);
  const InputLocation& location() const { return location_; }
  const std::string& message() const { return message_; }

 private:
  InputLocation location_;
  std::string message_;
};

// An OS or device call failed. code() is the errno value.
class SystemError : public std::runtime_error {
 public:
  SystemError(int code, const std::string& what);
  int code() const { return code_; }

 private:
  int code_;
};

// Throws SystemError("<what>: <strerror(errnum)>") — the one errno helper.
[[noreturn]] void ThrowErrno(std::string_view what, int errnum = errno);

// Shorthand for InputError{{path.string()}, message}.
[[noreturn]] void ThrowInput(const std::filesystem::path& file, int line, const std::string& message);

namespace internal {
[[noreturn]] void CheckFailed(const char* file, int line, const char* expr, const std::string& values);

template <typename A, typename B>
std::string FormatValues(const A& a, const B& b) {
  std::ostringstream s;
  s << "(" << a << " vs " << b << ")";
  return s.str();
}
}  // namespace internal

}  // namespace photorig::core

#define PHOTORIG_CHECK(cond)                                                             \
  do {                                                                                   \
    if (!(cond)) ::photorig::core::internal::CheckFailed(__FILE__, __LINE__, #cond, ""); \
  } while (0)

#define PHOTORIG_CHECK_OP_(a, b, op)                                                                               \
  do {                                                                                                             \
    const auto& photorig_a_ = (a);                                                                                 \
    const auto& photorig_b_ = (b);                                                                                 \
    if (!(photorig_a_ op photorig_b_))                                                                             \
      ::photorig::core::internal::CheckFailed(__FILE__, __LINE__, #a " " #op " " #b,                               \
                                              ::photorig::core::internal::FormatValues(photorig_a_, photorig_b_)); \
  } while (0)

#define PHOTORIG_CHECK_EQ(a, b) PHOTORIG_CHECK_OP_(a, b, ==)
#define PHOTORIG_CHECK_NE(a, b) PHOTORIG_CHECK_OP_(a, b, !=)
#define PHOTORIG_CHECK_LT(a, b) PHOTORIG_CHECK_OP_(a, b, <)
#define PHOTORIG_CHECK_LE(a, b) PHOTORIG_CHECK_OP_(a, b, <=)
#define PHOTORIG_CHECK_GT(a, b) PHOTORIG_CHECK_OP_(a, b, >)
#define PHOTORIG_CHECK_GE(a, b) PHOTORIG_CHECK_OP_(a, b, >=)
