// photorig info DATASET [--json]: what a multi-light set holds, and how usable its pixels are.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "cli/decode_option.h"
#include "cli/validators.h"
#include "core/dataset.h"

namespace photorig::cli {
namespace {

struct InfoOptions {
  std::string dataset;
  bool json = false;
  bool pixels = true;  // decode images for the saturated/black fractions
  int threads = 0;
  std::string decode = "auto";
};

// A sample is saturated at or above this normalised value (8-bit code 255, 16-bit ≥ 65208)
// and black at or below kBlack (8-bit sRGB codes 0..3).
constexpr float kSaturated = 0.995f;
constexpr float kBlack = 0.001f;

nlohmann::json Describe(const InfoOptions& o) {
  core::OpenDatasetOptions open;
  open.decode = ParseDecode(o.decode);
  const core::Dataset d = core::OpenDataset(o.dataset, open);
  nlohmann::json j;
  j["dataset"] = o.dataset;
  j["format"] = core::ToString(d.format);
  j["descriptor"] = d.descriptor.filename().string();
  j["images"] = d.size();
  j["width"] = d.info.width;
  j["height"] = d.info.height;
  j["channels"] = d.info.channels;
  j["bit_depth"] = d.info.bits_per_sample;
  j["sample_type"] = d.info.is_float ? "float" : "integer";
  j["file_format"] = d.info.format;
  j["transfer"] = core::ToString(d.info.transfer);
  j["lights"] = d.lights.size();
  j["light_model"] = core::ToString(d.lights.model);
  double emin = 90, emax = -90;
  float imin = std::numeric_limits<float>::max(), imax = 0;
  for (int k = 0; k < d.lights.size(); ++k) {
    emin = std::min(emin, d.lights.ElevationDegrees(k));
    emax = std::max(emax, d.lights.ElevationDegrees(k));
    imin = std::min(imin, d.lights.lights[k].intensity.minCoeff());
    imax = std::max(imax, d.lights.lights[k].intensity.maxCoeff());
  }
  j["elevation_deg"] = {{"min", emin}, {"max", emax}};
  j["intensity"] = {{"min", imin}, {"max", imax}, {"from_data", d.has_intensities}};
  j["mask"] = d.mask ? d.mask->filename().string() : "";
  const std::vector<uint8_t> mask = core::LoadMask(d);
  std::size_t in_mask = 0;
  for (uint8_t m : mask) in_mask += m;
  j["mask_coverage"] = double(in_mask) / double(mask.size());
  j["calibrated_camera"] = d.camera.has_value();
  if (o.pixels) {
    core::LoadStackOptions load;
    load.threads = o.threads;
    load.progress = !o.json;
    load.channels = 3;
    load.apply_flat_field = false;  // the files' own saturated and black samples
    const core::ImageStack stack = core::LoadStack(d, load);
    std::size_t saturated = 0, black = 0, total = 0;
    for (int k = 0; k < stack.count(); ++k) {
      for (int y = 0; y < stack.height(); ++y) {
        for (int x = 0; x < stack.width(); ++x) {
          if (!mask[std::size_t(y) * stack.width() + x]) continue;
          for (int c = 0; c < 3; ++c) {
            const float v = stack.Value(k, x, y, c);
            saturated += v >= kSaturated;
            black += v <= kBlack;
            ++total;
          }
        }
      }
    }
    j["saturated_fraction"] = total ? double(saturated) / double(total) : 0.0;
    j["black_fraction"] = total ? double(black) / double(total) : 0.0;
  }
  return j;
}

void PrintText(const nlohmann::json& j) {
  std::printf("data set      %s\n", j["dataset"].get<std::string>().c_str());
  std::printf("format        %s (%s)\n", j["format"].get<std::string>().c_str(),
              j["descriptor"].get<std::string>().c_str());
  std::printf("images        %d of %dx%d, %d channel(s), %d-bit %s %s\n", j["images"].get<int>(), j["width"].get<int>(),
              j["height"].get<int>(), j["channels"].get<int>(), j["bit_depth"].get<int>(),
              j["sample_type"].get<std::string>().c_str(), j["file_format"].get<std::string>().c_str());
  std::printf("transfer      %s\n", j["transfer"].get<std::string>().c_str());
  std::printf("lights        %d %s, elevation %.1f..%.1f deg\n", j["lights"].get<int>(),
              j["light_model"].get<std::string>().c_str(), j["elevation_deg"]["min"].get<double>(),
              j["elevation_deg"]["max"].get<double>());
  std::printf("intensity     %.4g..%.4g%s\n", j["intensity"]["min"].get<double>(), j["intensity"]["max"].get<double>(),
              j["intensity"]["from_data"].get<bool>() ? "" : " (none given: 1)");
  std::printf("mask          %s, coverage %.1f%%\n",
              j["mask"].get<std::string>().empty() ? "(none)" : j["mask"].get<std::string>().c_str(),
              100.0 * j["mask_coverage"].get<double>());
  if (j.contains("saturated_fraction")) {
    std::printf("saturated     %.3f%% of masked samples\n", 100.0 * j["saturated_fraction"].get<double>());
    std::printf("black         %.3f%% of masked samples\n", 100.0 * j["black_fraction"].get<double>());
  }
}

}  // namespace

void RegisterInfo(CLI::App& app) {
  auto opts = std::make_shared<InfoOptions>();
  CLI::App* sub = app.add_subcommand("info", "describe a multi-light data set (capture set, .lp folder, DiLiGenT)");
  sub->add_option("dataset", opts->dataset, "data set folder, capture.json or .lp file")->required();
  sub->add_flag("--json", opts->json, "print JSON instead of text");
  sub->add_flag_callback(
      "--no-pixels", [opts] { opts->pixels = false; }, "skip decoding the images (no saturated/black fractions)");
  sub->add_option("--threads", opts->threads, "decoding threads (0 = all cores)")->check(Threads());
  AddDecodeOption(sub, &opts->decode);
  sub->callback([opts] {
    const nlohmann::json j = Describe(*opts);
    if (opts->json) {
      std::cout << j.dump(2) << "\n";
    } else {
      PrintText(j);
    }
  });
}

}  // namespace photorig::cli
