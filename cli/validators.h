#pragma once
// The checks every numeric option passes (CLI11 validators) and the check every output path
// passes, so that a bad value is refused at the edge with the option's name and the expected
// form (exit 2), never turned into a default, an abort or a useless result.
//
//   sub->add_option("--lambda", o->lambda, "...")->check(InRange(0, 1));
//   sub->add_option("--exposure", o->exposure, "...")->check(Positive(1e6));
//
// CLI11 reports a failure as "--lambda: <message>". NaN and Inf are refused by all of them
// (CLI11's own Range lets NaN through: every comparison with NaN is false).

#include <CLI/CLI.hpp>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <initializer_list>
#include <limits>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/fs.h"

namespace photorig::cli {

namespace internal {

inline std::string FormatBound(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// The value as a finite number within [lo, hi] (open at lo when lo_open); "" when it is.
inline std::string CheckNumber(const std::string& text, double lo, double hi, bool lo_open) {
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size()) return "expected a number, got '" + text + "'";
  if (!std::isfinite(v) || errno == ERANGE) return "expected a finite number, got '" + text + "'";
  const bool low = lo_open ? !(v > lo) : !(v >= lo);
  if (low || !(v <= hi)) {
    std::string range;
    if (hi == std::numeric_limits<double>::max())
      range = lo_open ? "> " + FormatBound(lo) : ">= " + FormatBound(lo);
    else
      range = std::string(lo_open ? "in (" : "in [") + FormatBound(lo) + ", " + FormatBound(hi) + "]";
    return "expected a number " + range + ", got '" + text + "'";
  }
  return "";
}

inline CLI::Validator NumberValidator(double lo, double hi, bool lo_open, const std::string& description) {
  return CLI::Validator([lo, hi, lo_open](std::string& text) { return CheckNumber(text, lo, hi, lo_open); },
                        description);
}

}  // namespace internal

inline constexpr double kNoLimit = std::numeric_limits<double>::max();

// Any finite number (|v| <= hi).
inline CLI::Validator Finite(double hi = kNoLimit) { return internal::NumberValidator(-hi, hi, false, "FINITE"); }
// A finite number > 0 and <= hi.
inline CLI::Validator Positive(double hi = kNoLimit) {
  return internal::NumberValidator(0, hi, true, hi == kNoLimit ? "> 0" : "in (0, " + internal::FormatBound(hi) + "]");
}
// A finite number >= 0 and <= hi.
inline CLI::Validator NonNegative(double hi = kNoLimit) {
  return internal::NumberValidator(0, hi, false, hi == kNoLimit ? ">= 0" : "in [0, " + internal::FormatBound(hi) + "]");
}
// A finite number in [lo, hi].
inline CLI::Validator InRange(double lo, double hi) {
  return internal::NumberValidator(lo, hi, false,
                                   "in [" + internal::FormatBound(lo) + ", " + internal::FormatBound(hi) + "]");
}

// Worker threads: 0 (all cores) .. 1024.
inline CLI::Validator Threads() { return InRange(0, 1024); }

// An output folder (created by the command when absent): refused when something that is not
// a folder is there.
inline void CheckOutputFolder(const std::filesystem::path& path, const std::string& option) {
  std::error_code ec;
  const auto st = std::filesystem::symlink_status(path, ec);
  if (!ec && std::filesystem::exists(st) && !std::filesystem::is_directory(st))
    throw core::InputError({path.string(), 0, 0, option}, "output folder exists and is not a folder");
}

// Checks each output file (core::CheckOutputPath: absent or regular, in an existing folder,
// none of `inputs`) before a command does any work. Pairs of (option, path); empty paths skipped.
// Two outputs that name one file are refused too.
inline void CheckOutputs(const std::vector<std::pair<std::string, std::filesystem::path>>& outputs,
                         const std::vector<std::filesystem::path>& inputs = {}) {
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const auto& [option, path] = outputs[i];
    if (path.empty()) continue;
    core::CheckOutputPath(path, option, inputs);
    for (std::size_t j = 0; j < i; ++j)
      if (!outputs[j].second.empty() &&
          std::filesystem::weakly_canonical(outputs[j].second) == std::filesystem::weakly_canonical(path))
        throw core::InputError({path.string(), 0, 0, option}, "the same file as " + outputs[j].first);
  }
}

// The value of an option that names one of `choices` (e.g. --select-rule tolerance|one-se); a
// name not among them is refused naming the option and the names ("'x': expected a or b").
template <typename E>
E ParseChoice(const std::string& option, const std::string& value,
              std::initializer_list<std::pair<const char*, E>> choices) {
  std::string names;
  std::size_t i = 0;
  for (const auto& [name, e] : choices) {
    if (value == name) return e;
    names += (i == 0 ? "" : (i + 1 == choices.size() ? " or " : ", ")) + std::string(name);
    ++i;
  }
  throw core::InputError({"", 0, 0, option}, "'" + value + "': expected " + names);
}

}  // namespace photorig::cli
