// photorig eval MATERIAL DATASET: scores a saved material on any set with the same geometry.
#include <iostream>

#include "cli/commands.h"
#include "cli/decode_option.h"
#include "cli/mask_option.h"
#include "cli/validators.h"
#include "core/dataset.h"
#include "core/fs.h"
#include "core/material.h"
#include "fit/export/export.h"
#include "fit/export/frame.h"
#include "fit/fit.h"

namespace photorig::cli {
namespace {

struct EvalCliOptions {
  std::string material;
  std::string dataset;
  std::string report;
  int threads = 0;
  std::string decode = "auto";
  bool json = false;
  std::vector<int> offset;  // the material covers a crop of the images at (x, y)
  MaskOverride mask_override;
};

void RunEval(const EvalCliOptions& o) {
  if (!o.report.empty()) {
    core::OpenDatasetOptions open;
    open.check_images = false;
    std::vector<std::filesystem::path> inputs = core::DatasetFiles(core::OpenDataset(o.dataset, open));
    inputs.push_back(o.material);
    CheckOutputs({{"--report", o.report}}, inputs);
  }
  core::Material material = fit::exporter::OpenAnyMaterial(o.material);
  if (!o.offset.empty()) {
    if (o.offset.size() != 2) throw core::InputError({"", 0, 0, "--offset"}, "expected two integers X,Y");
    const core::ImageInfo info = core::OpenDataset(o.dataset).info;
    material = fit::exporter::PlaceInFrame(material, info.width, info.height, o.offset[0], o.offset[1]);
  }
  fit::EvalOptions options;
  options.threads = o.threads;
  options.decode = ParseDecode(o.decode);
  if (!o.mask_override.mask.empty()) options.mask = o.mask_override.mask;
  options.roi = ParseRoi(o.mask_override.roi);
  const nlohmann::json j = fit::EvaluateMaterial(material, o.dataset, options);
  if (!o.report.empty()) core::WriteFileAtomic(o.report, j.dump(2) + "\n");
  if (o.json) {
    std::cout << j.dump(2) << "\n";
    return;
  }
  const auto& all = j["overall"];
  std::cout << "eval " << material.model << " on " << o.dataset << ": rel MSE " << 100.0 * all["rel_mse"].get<double>()
            << "%, PSNR " << all["psnr_db"].get<double>() << " dB, RMSE " << all["rmse_srgb8"].get<double>()
            << " sRGB8 over " << j["per_light"].size() << " lights\n";
}

}  // namespace

void RegisterEval(CLI::App& app) {
  auto o = std::make_shared<EvalCliOptions>();
  CLI::App* sub = app.add_subcommand("eval", "score a saved material on a multi-light set with the same geometry");
  sub->add_option("material", o->material, "material (.exr, a web export folder or relight output, .ptm, .rti)")
      ->required();
  sub->add_option("dataset", o->dataset, "capture set, .lp folder or DiLiGenT folder")->required();
  sub->add_option("--report", o->report, "write the metrics as JSON here");
  sub->add_option("--threads", o->threads, "worker threads (0 = all cores)")->check(Threads());
  AddDecodeOption(sub, &o->decode);
  AddMaskOptions(sub, &o->mask_override);
  sub->add_flag("--json", o->json, "print the metrics as JSON");
  sub->add_option("--offset", o->offset, "the material covers a crop of the images at X,Y (e.g. a relight output)")
      ->delimiter(',')
      ->expected(2);
  sub->callback([o] { RunEval(*o); });
}

}  // namespace photorig::cli
