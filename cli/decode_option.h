#pragma once
// The --decode option shared by the subcommands that read images: how 8-bit files are decoded.

#include <CLI/CLI.hpp>
#include <string>

#include "core/image_io.h"

namespace photorig::cli {

// Adds "--decode auto|srgb|linear" (auto: 8-bit files are sRGB, deeper ones linear, unless
// `auto_means` says what else auto does for this command).
inline void AddDecodeOption(CLI::App* sub, std::string* value, const std::string& auto_means = "sRGB") {
  sub->add_option("--decode", *value,
                  "8-bit transfer: auto (" + auto_means +
                      "), srgb or linear (for 8-bit sets stored linear, e.g. many photometric-stereo sets)")
      ->check(CLI::IsMember({"auto", "srgb", "linear"}))
      ->capture_default_str();
}

inline core::ReadOptions::Decode ParseDecode(const std::string& value) {
  if (value == "linear") return core::ReadOptions::Decode::kLinear;
  if (value == "srgb") return core::ReadOptions::Decode::kSrgb;
  return core::ReadOptions::Decode::kAuto;
}

}  // namespace photorig::cli
