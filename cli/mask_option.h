#pragma once
// The --mask FILE and --roi X,Y,W,H options shared by fit, eval and bench: they override the
// data set's own mask (e.g. the sample mask `photorig calibrate spheres` wrote) and limit it to
// a rectangle.

#include <CLI/CLI.hpp>
#include <array>
#include <cstdio>
#include <optional>
#include <string>

#include "core/dataset.h"
#include "core/error.h"

namespace photorig::cli {

struct MaskOverride {
  std::string mask;  // image file, non-zero = use; empty = the data set's
  std::string roi;   // "X,Y,W,H" pixels; empty = whole frame
};

inline void AddMaskOptions(CLI::App* sub, MaskOverride* m) {
  sub->add_option("--mask", m->mask, "mask image (white = fit), instead of the data set's own")
      ->check(CLI::ExistingFile);
  sub->add_option("--roi", m->roi, "only the rectangle X,Y,W,H (pixels) of the mask");
}

inline std::optional<std::array<int, 4>> ParseRoi(const std::string& text) {
  if (text.empty()) return std::nullopt;
  std::array<int, 4> r{};
  char tail = 0;
  if (std::sscanf(text.c_str(), "%d,%d,%d,%d%c", &r[0], &r[1], &r[2], &r[3], &tail) != 4 || r[0] < 0 || r[1] < 0 ||
      r[2] <= 0 || r[3] <= 0)
    throw core::InputError({"", 0, 0, "--roi"}, "'" + text + "': expected X,Y,W,H in pixels (W, H > 0)");
  return r;
}

// Applies the options to an opened data set (the mask's size is checked by core::LoadMask).
inline void ApplyMaskOverride(const MaskOverride& m, core::Dataset* d) {
  if (!m.mask.empty()) d->mask = m.mask;
  d->roi = ParseRoi(m.roi);
}

}  // namespace photorig::cli
