// photorig bench trade|loo DATASET: benchmarks of the fit (fit/bench.h, docs/benchmarks.md).
// This file parses the options and writes what fit/bench returns.
#include "fit/bench.h"

#include <algorithm>
#include <iostream>
#include <optional>

#include "cli/commands.h"
#include "cli/decode_option.h"
#include "cli/mask_option.h"
#include "cli/validators.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/fs.h"

namespace photorig::cli {
namespace {

struct TradeCliOptions {
  std::string dataset;
  std::string output = "trade";
  std::string normals = "auto";
  fit::TradeOptions trade;
  MaskOverride mask_override;
  std::string decode = "auto";
};

fit::NormalsOptions::Mode ParseNormals(const std::string& s) {
  if (s == "auto") return fit::NormalsOptions::Mode::kAuto;
  if (s == "flat") return fit::NormalsOptions::Mode::kFlat;
  if (s == "ps") return fit::NormalsOptions::Mode::kPs;
  throw core::InputError({"", 0, 0, "--normals"}, "'" + s + "': expected auto, flat or ps");
}

void RunTrade(TradeCliOptions o) {
  o.trade.normals = ParseNormals(o.normals);
  core::OpenDatasetOptions open;
  open.decode = ParseDecode(o.decode);
  core::Dataset dataset = core::OpenDataset(o.dataset, open);
  ApplyMaskOverride(o.mask_override, &dataset);
  CheckOutputs({{"-o (.md)", o.output + ".md"}, {"-o (.csv)", o.output + ".csv"}, {"-o (.svg)", o.output + ".svg"}},
               core::DatasetFiles(dataset));
  const fit::TradeSummary s = fit::RunTrade(dataset, o.trade, [](const fit::TradeRow& r) {
    std::cout << r.model << " " << r.quality << ": " << r.seconds << " s, held-out rel MSE " << 100 * r.held_rel_mse
              << "%" << (r.model == "auto" ? " (chose " + r.chosen + ")" : std::string()) << "\n"
              << std::flush;
  });
  core::WriteFileAtomic(o.output + ".md", s.Markdown());
  core::WriteFileAtomic(o.output + ".csv", s.Csv());
  core::WriteSvg(o.output + ".svg", s.Chart());
  std::cout << s.Markdown() << "wrote " << o.output << ".csv, .md and .svg (decode " << s.decode_seconds
            << " s, once)\n";
}

struct LooCliOptions {
  std::string dataset;
  std::string output = "loo";
  fit::LooOptions loo;
  MaskOverride mask_override;
  std::string decode = "auto";
  std::string cv_correction = "none";
};

void RunLoo(LooCliOptions o) {
  o.loo.cv_correction = ParseChoice<fit::SelectOptions::CvCorrection>(
      "--cv-correction", o.cv_correction,
      {{"none", fit::SelectOptions::CvCorrection::kNone}, {"burman", fit::SelectOptions::CvCorrection::kBurman}});
  core::OpenDatasetOptions open;
  open.decode = ParseDecode(o.decode);
  core::Dataset dataset = core::OpenDataset(o.dataset, open);
  ApplyMaskOverride(o.mask_override, &dataset);
  CheckOutputs({{"-o (.csv)", o.output + ".csv"},
                {"-o (.md)", o.output + ".md"},
                {"-o (.selections.json)", o.output + ".selections.json"}},
               core::DatasetFiles(dataset));
  // As photorig fit --decode auto: an untagged 8-bit set's auto rows choose their decoding.
  std::optional<core::Dataset> linear;
  fit::FitOptions auto_fit;
  auto_fit.auto_model = true;
  if (fit::DecodeIsAChoice(dataset, auto_fit) &&
      std::find(o.loo.models.begin(), o.loo.models.end(), "auto") != o.loo.models.end()) {
    core::OpenDatasetOptions lin = open;
    lin.decode = core::ReadOptions::Decode::kLinear;
    linear = core::OpenDataset(o.dataset, lin);
    ApplyMaskOverride(o.mask_override, &*linear);
    std::cout << "auto rows: the decoding (sRGB or linear codes) is chosen for every predicted light, as photorig "
                 "fit --decode auto does; compare the rows in file codes\n";
  }
  const fit::LooSummary s = fit::RunLoo(
      dataset, o.loo, [](int k) { std::cout << "light " << k << " done\n"
                                            << std::flush; },
      linear ? &*linear : nullptr);
  core::WriteFileAtomic(o.output + ".csv", s.csv);
  core::WriteFileAtomic(o.output + ".md", s.Markdown());
  core::WriteFileAtomic(o.output + ".selections.json", s.selections.dump(1) + "\n");
  std::cout << s.Markdown() << "wrote " << o.output << ".csv, " << o.output << ".md and " << o.output
            << ".selections.json\n";
}

}  // namespace

void RegisterBench(CLI::App& app) {
  CLI::App* bench = app.add_subcommand("bench", "benchmarks of the fit");
  bench->require_subcommand(1);
  auto o = std::make_shared<TradeCliOptions>();
  CLI::App* trade =
      bench->add_subcommand("trade", "grid of models x quality presets: CSV + SVG plot of time vs held-out error");
  trade->add_option("dataset", o->dataset, "capture set, .lp folder or DiLiGenT folder")->required();
  trade->add_option("-o,--output", o->output, "output prefix (writes PREFIX.csv, PREFIX.md and PREFIX.svg)")
      ->capture_default_str();
  trade->add_option("--models", o->trade.models, "models to run")->delimiter(',');
  trade->add_option("--qualities", o->trade.qualities, "quality presets to run")->delimiter(',');
  trade->add_option("--lobe-fits", o->trade.lobe_fits, "lobe fits swept for the one-lobe models: auto, paper, pooled")
      ->delimiter(',');
  trade->add_option("--normals", o->normals, "auto, flat or ps")->capture_default_str();
  AddMaskOptions(trade, &o->mask_override);
  AddDecodeOption(trade, &o->decode);
  trade->add_option("--holdout", o->trade.holdout, "held-out light spacing (>= 2)")
      ->capture_default_str()
      ->check(InRange(2, 1e6));
  trade->add_option("--threads", o->trade.threads, "worker threads (0 = all cores)")->check(Threads());
  trade->callback([o] { RunTrade(*o); });

  auto l = std::make_shared<LooCliOptions>();
  CLI::App* loo = bench->add_subcommand(
      "loo", "leave-one-light-out error of every model and of --model auto (docs/model-selection.md)");
  loo->add_option("dataset", l->dataset, "capture set, .lp folder or DiLiGenT folder")->required();
  loo->add_option("-o,--output", l->output, "output prefix (writes PREFIX.csv and PREFIX.md)")->capture_default_str();
  loo->add_option("--models", l->loo.models, "models to run (auto = model selection on the other lights)")
      ->delimiter(',');
  loo->add_option("--quality", l->loo.quality, "quality preset")->capture_default_str();
  AddMaskOptions(loo, &l->mask_override);
  AddDecodeOption(loo, &l->decode,
                  "sRGB; the auto rows of an untagged 8-bit set that is not JPEG choose sRGB or linear codes "
                  "for every predicted light, as fit does");
  loo->add_option("--every", l->loo.every, "predict every N-th light only")
      ->capture_default_str()
      ->check(InRange(1, 1e6));
  loo->add_option("--cv-pixels", l->loo.cv_pixels, "auto: pixels used by the cross-validation")
      ->capture_default_str()
      ->check(InRange(100, 1e9));
  loo->add_option("--select-tolerance", l->loo.tolerance, "auto: relative tolerance on the CV error (0.01 = 1%)")
      ->capture_default_str()
      ->check(InRange(0, 1));
  loo->add_option("--cv-correction", l->cv_correction,
                  "auto: bias correction of the fold errors, none or burman (as photorig fit --cv-correction)")
      ->capture_default_str();
  loo->add_option("--cv-correction-stride", l->loo.correction_stride,
                  "--cv-correction burman: score its all-light terms on every N-th CV pixel")
      ->capture_default_str()
      ->check(InRange(1, 1e6));
  loo->add_option("--threads", l->loo.threads, "worker threads (0 = all cores)")->check(Threads());
  loo->callback([l] { RunLoo(*l); });
}

}  // namespace photorig::cli
