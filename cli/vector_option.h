#pragma once
// Direction options (--light, --view) in one form for every subcommand: "X,Y,Z", three
// numbers separated by commas, finite and not all zero (normalised by the caller).

#include <CLI/CLI.hpp>
#include <array>
#include <cmath>
#include <sstream>
#include <string>

#include "core/error.h"

namespace photorig::cli {

inline CLI::Option* AddDirectionOption(CLI::App* sub, const std::string& name, std::string* value,
                                       const std::string& description) {
  return sub->add_option(name, *value, description + " (X,Y,Z in the sample frame, e.g. 0,0,1)")->type_name("X,Y,Z");
}

inline std::array<float, 3> ParseDirection(const std::string& text, const std::string& option) {
  const auto fail = [&](const std::string& what) {
    return core::InputError(core::InputLocation{"", 0, 0, option}, what + ", got '" + text + "'");
  };
  std::array<float, 3> v{};
  std::stringstream s(text);
  std::string part;
  int i = 0;
  while (std::getline(s, part, ',')) {
    if (i >= 3) throw fail("expected X,Y,Z (three numbers)");
    try {
      std::size_t used = 0;
      v[i] = std::stof(part, &used);
      if (used != part.size()) throw std::invalid_argument(part);
    } catch (const std::exception&) {
      throw fail("expected X,Y,Z (three numbers)");
    }
    ++i;
  }
  if (i != 3) throw fail("expected X,Y,Z (three numbers)");
  if (!(std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2])) ||
      v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < 1e-12f)
    throw fail("expected a finite non-zero vector");
  return v;
}

}  // namespace photorig::cli
