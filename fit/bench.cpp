#include "fit/bench.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <iomanip>
#include <map>
#include <optional>
#include <sstream>

#include "core/error.h"
#include "core/material_model.h"

namespace photorig::fit {

std::vector<std::string> AutoAndModels(bool extended) {
  std::vector<std::string> out = {"auto"};
  for (core::MaterialModel m : core::AllModels())
    if (extended || !core::IsExtendedModel(m)) out.push_back(core::ModelName(m));
  return out;
}
namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
double CpuSeconds() { return double(std::clock()) / CLOCKS_PER_SEC; }

bool KnownModel(const std::string& m) { return m == "auto" || ParseModelName(m).has_value(); }

// A leave-one-out row: MODEL, or MODEL:paper / MODEL:pooled for a lobe model with that lobe fit.
struct LooRow {
  std::string model;
  std::optional<LobeFitOptions::Mode> lobe;
};
std::optional<LooRow> ParseLooRow(const std::string& text) {
  const std::size_t colon = text.find(':');
  LooRow row{text.substr(0, colon), std::nullopt};
  if (!KnownModel(row.model)) return std::nullopt;
  if (colon == std::string::npos) return row;
  const std::string lobe = text.substr(colon + 1);
  const auto kind = ParseModelName(row.model);
  if (!kind || !UsesLobe(*kind) || (lobe != "paper" && lobe != "pooled")) return std::nullopt;
  row.lobe = lobe == "paper" ? LobeFitOptions::Mode::kPaper : LobeFitOptions::Mode::kPooled;
  return row;
}

}  // namespace

bool TradeOptions::IsValid(std::string* why) const {
  for (const auto& m : models)
    if (!KnownModel(m)) return *why = "--models: unknown model '" + m + "'", false;
  for (const auto& lf : lobe_fits)
    if (lf != "auto" && lf != "paper" && lf != "pooled")
      return *why = "--lobe-fits: '" + lf + "': expected auto, paper or pooled", false;
  if (lobe_fits.empty() || qualities.empty() || models.empty())
    return *why = "--models, --qualities and --lobe-fits need at least one entry each", false;
  if (holdout < 2) return *why = "--holdout " + std::to_string(holdout) + ": expected >= 2", false;
  if (threads < 0) return *why = "--threads must be >= 0", false;
  return true;
}

void MarkPareto(std::vector<TradeRow>* rows) {
  for (auto& a : *rows) {
    a.pareto = true;
    for (const auto& b : *rows) {
      if (&a == &b) continue;
      const bool no_worse =
          b.cpu_seconds <= a.cpu_seconds && b.bytes_per_pixel <= a.bytes_per_pixel && b.held_rmse8 <= a.held_rmse8;
      const bool better =
          b.cpu_seconds < a.cpu_seconds || b.bytes_per_pixel < a.bytes_per_pixel || b.held_rmse8 < a.held_rmse8;
      if (no_worse && better) {
        a.pareto = false;
        break;
      }
    }
  }
}

TradeSummary RunTrade(const core::Dataset& dataset, const TradeOptions& o,
                      const std::function<void(const TradeRow&)>& on_row) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "bench trade"}, why);
  core::LoadStackOptions load;
  load.threads = o.threads;
  const auto t0 = Clock::now();
  const core::ImageStack stack = core::LoadStack(dataset, load);
  const std::vector<uint8_t> mask = core::LoadMask(dataset);
  TradeSummary out;
  out.decode_seconds = Since(t0);
  out.title =
      "photorig bench trade: " + dataset.root.filename().string() + " (holdout " + std::to_string(o.holdout) + ")";
  for (const auto& m : o.models) {
    const auto kind = ParseModelName(m);
    for (const auto& lf : o.lobe_fits)
      for (const auto& q0 : o.qualities) {
        // Explicit lobe fits only for the models fitted with one global Blinn-Phong lobe.
        const bool one_lobe = kind && UsesLobe(*kind) && !IsExtendedModel(*kind);
        if (lf != o.lobe_fits.front() && !one_lobe) continue;
        FitOptions options;
        if (!ApplyQuality(q0, &options, &why)) throw core::InputError({"", 0, 0, "--qualities"}, why);
        if (one_lobe && lf == "paper") options.lobe.mode = LobeFitOptions::Mode::kPaper;
        if (one_lobe && lf == "pooled") options.lobe.mode = LobeFitOptions::Mode::kPooled;
        if (kind) options.model = *kind;
        options.auto_model = m == "auto";  // model selection (docs/model-selection.md)
        options.holdout = o.holdout;
        options.threads = o.threads;
        options.normals.mode = o.normals;
        const double cpu0 = CpuSeconds();
        const FitResult r = FitLoaded(dataset, stack, mask, options);
        TradeRow row;
        row.model = m;
        row.quality = q0 + (one_lobe && lf != "auto" ? " " + lf : "");
        row.seconds = r.summary.seconds;
        row.fit_rel_mse = r.summary.fit.RelMse();
        row.held_rel_mse = r.summary.held_out.RelMse();
        row.held_psnr = r.summary.held_out.Psnr();
        row.held_rmse8 = r.summary.held_out.Rmse8();
        row.held_rmse_code = r.summary.held_out.RmseCode();
        row.cpu_seconds = CpuSeconds() - cpu0;
        row.bytes_per_pixel = r.summary.bytes_per_pixel;
        row.chosen = r.summary.model;
        out.rows.push_back(row);
        if (on_row) on_row(row);
      }
  }
  MarkPareto(&out.rows);
  return out;
}

std::string TradeSummary::Markdown() const {
  std::ostringstream md;
  md << "| model | quality | fit s (wall) | CPU s | B/px | held-out RMSE8 | held-out rel MSE | Pareto |\n"
     << "|---|---|---|---|---|---|---|---|\n";
  std::vector<const TradeRow*> sorted;
  for (const auto& r : rows) sorted.push_back(&r);
  std::stable_sort(sorted.begin(), sorted.end(),
                   [](const TradeRow* a, const TradeRow* b) { return a->held_rmse8 < b->held_rmse8; });
  md.setf(std::ios::fixed);
  for (const TradeRow* r : sorted)
    md << "| " << r->model << (r->model == "auto" ? " (" + r->chosen + ")" : std::string()) << " | " << r->quality
       << " | " << std::setprecision(2) << r->seconds << " | " << r->cpu_seconds << " | " << r->bytes_per_pixel << " | "
       << std::setprecision(3) << r->held_rmse8 << " | " << 100 * r->held_rel_mse << "% | " << (r->pareto ? "yes" : "")
       << " |\n";
  return md.str();
}

std::string TradeSummary::Csv() const {
  std::ostringstream csv;
  csv << "model,quality,fit_seconds,decode_seconds,fit_rel_mse,held_out_rel_mse,held_out_psnr_db,held_out_rmse8,"
         "cpu_seconds,bytes_per_pixel,chosen,pareto,held_out_rmse_code8\n";
  for (const auto& row : rows)
    csv << row.model << "," << row.quality << "," << row.seconds << "," << decode_seconds << "," << row.fit_rel_mse
        << "," << row.held_rel_mse << "," << row.held_psnr << "," << row.held_rmse8 << "," << row.cpu_seconds << ","
        << row.bytes_per_pixel << "," << row.chosen << "," << (row.pareto ? 1 : 0) << "," << row.held_rmse_code << "\n";
  return csv.str();
}

core::SvgDocument TradeSummary::Chart() const {
  core::Plot p;
  p.title = title;
  p.width = 760;
  p.plot_height = 360;
  p.x.label = "fit CPU time (s, log)";
  p.x.log = true;
  p.y.label = "held-out RMSE, 8-bit sRGB codes (log)";
  p.y.log = true;
  p.flag_meaning = "on the Pareto front (CPU time, bytes/pixel, error)";
  std::vector<std::string> models;
  for (const auto& r : rows)
    if (std::find(models.begin(), models.end(), r.model) == models.end()) models.push_back(r.model);
  for (const auto& m : models) {
    core::PlotSeries s;
    s.name = m;
    for (const auto& r : rows) {
      if (r.model != m) continue;
      s.x.push_back(r.cpu_seconds);
      s.y.push_back(r.held_rmse8);
      s.flagged.push_back(r.pareto);
      std::ostringstream tip;
      tip << r.model << (r.model == "auto" ? " (" + r.chosen + ")" : "") << " " << r.quality << ": " << r.cpu_seconds
          << " CPU-s, " << r.bytes_per_pixel << " B/px, RMSE8 " << r.held_rmse8 << ", rel MSE " << 100 * r.held_rel_mse
          << "%";
      s.tips.push_back(tip.str());
    }
    p.series.push_back(s);
  }
  return core::RenderPlot(p);
}

bool LooOptions::IsValid(std::string* why) const {
  for (const auto& m : models)
    if (!ParseLooRow(m))
      return *why =
                 "--models: '" + m + "': expected auto, a model name, or MODEL:paper / MODEL:pooled for a lobe model",
             false;
  if (every < 1) return *why = "--every " + std::to_string(every) + ": expected >= 1", false;
  if (cv_pixels < 1) return *why = "--cv-pixels " + std::to_string(cv_pixels) + ": expected >= 1", false;
  if (threads < 0) return *why = "--threads must be >= 0", false;
  if (correction_stride < 1)
    return *why = "--cv-correction-stride " + std::to_string(correction_stride) + ": expected >= 1", false;
  return true;
}

LooSummary RunLoo(const core::Dataset& dataset, const LooOptions& o, const std::function<void(int)>& on_light,
                  const core::Dataset* linear_codes) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "bench loo"}, why);
  core::LoadStackOptions load;
  load.threads = o.threads;
  const core::ImageStack stack = core::LoadStack(dataset, load);
  const std::vector<uint8_t> mask = core::LoadMask(dataset);
  FitOptions base;
  if (!ApplyQuality(o.quality, &base, &why)) throw core::InputError({"", 0, 0, "--quality"}, why);
  base.threads = o.threads;
  const FitInputs prepared = PrepareInputs(dataset, stack, mask);
  // The decode as a choice (photorig fit's --decode auto on an untagged 8-bit set): the auto
  // rows are selected on both decodings and fitted on the one CompareSelections keeps.
  const bool any_auto = std::find(o.models.begin(), o.models.end(), "auto") != o.models.end();
  std::optional<core::ImageStack> linear_stack;
  std::optional<FitInputs> linear_prepared;
  if (linear_codes && any_auto) {
    linear_stack.emplace(core::LoadStack(*linear_codes, load));
    linear_prepared.emplace(PrepareInputs(*linear_codes, *linear_stack, mask));
  }
  LooSummary out;
  std::map<std::string, std::map<std::string, int>> chosen;
  for (const auto& m : o.models) out.models.push_back({m, {}, 0, 0, {}});
  std::ostringstream csv;
  csv << "light,model,chosen,rel_mse,rmse_srgb8,seconds,rmse_code8\n";
  for (int k = 0; k < dataset.size(); k += o.every) {
    std::vector<int> others;
    for (int j = 0; j < dataset.size(); ++j)
      if (j != k) others.push_back(j);
    FitInputs in = prepared;
    NormalsOptions nopt = base.normals;
    nopt.threads = o.threads;
    EstimateNormals(nopt, others, &in);
    std::optional<FitInputs> linear_in;
    if (linear_prepared) {
      linear_in.emplace(*linear_prepared);
      EstimateNormals(nopt, others, &*linear_in);
    }
    for (auto& res : out.models) {
      const auto t0 = Clock::now();
      FitOptions options = base;
      const FitInputs* fitted = &in;
      if (res.model == "auto") {
        SelectOptions sel = base.select;
        sel.max_pixels = o.cv_pixels;
        sel.tolerance = o.tolerance;
        sel.cv_correction = o.cv_correction;
        sel.correction_stride = o.correction_stride;
        SelectSummary ss =
            SelectModel(in, others, SelectOptionsFor(sel, in, dataset, o.threads), base.lobe, base.linear);
        nlohmann::json entry = {{"light", k}, {"selection", ss.ToJson()}};
        if (linear_in) {
          SelectSummary lin = SelectModel(
              *linear_in, others, SelectOptionsFor(sel, *linear_in, *linear_codes, o.threads), base.lobe, base.linear);
          nlohmann::json lin_table = lin.ToJson();
          const DecodeComparison d = CompareSelections(entry["selection"], lin_table, sel.tolerance);
          entry["decode"] = d.linear ? "linear" : "srgb";
          entry["decode_why"] = d.why;
          if (d.linear) {
            entry["selection"] = std::move(lin_table);
            ss = std::move(lin);
            fitted = &*linear_in;
          }
        }
        out.selections.push_back(std::move(entry));
        options.model = ss.chosen;
        if (ss.chosen_lobe_fit == "paper") options.lobe.mode = LobeFitOptions::Mode::kPaper;
        if (ss.chosen_lobe_fit == "pooled") options.lobe.mode = LobeFitOptions::Mode::kPooled;
      } else {
        const LooRow row = *ParseLooRow(res.model);
        options.model = *ParseModelName(row.model);
        if (row.lobe) options.lobe.mode = *row.lobe;
      }
      const ModelFit mf = FitModel(*fitted, others, options);
      const Reconstructor recon(mf.material);
      const ErrorStats e = ScoreLights(recon, *fitted, {k}, o.threads, 1)[0];
      const double sec = Since(t0);
      res.stats.Add(e);
      res.seconds += sec;
      ++res.lights;
      ++chosen[res.model][ModelName(options.model)];
      csv << k << "," << res.model << "," << ModelName(options.model) << "," << e.RelMse() << "," << e.Rmse8() << ","
          << sec << "," << e.RmseCode() << "\n";
    }
    if (on_light) on_light(k);
  }
  for (auto& res : out.models)
    for (const auto& [name, n] : chosen[res.model]) res.chosen.push_back({name, n});
  out.csv = csv.str();
  return out;
}

std::string LooSummary::Markdown() const {
  std::ostringstream md;
  md << "| model | LOO rel MSE | LOO RMSE (sRGB8) | LOO RMSE (file codes) | bytes/px | s per light | chosen |\n"
     << "|---|---|---|---|---|---|---|\n";
  for (const auto& r : models) {
    std::string ch;
    for (const auto& [name, n] : r.chosen) ch += (ch.empty() ? "" : ", ") + name + " ×" + std::to_string(n);
    const auto kind = ParseModelName(ParseLooRow(r.model)->model);
    md << "| " << r.model << " | " << 100 * r.stats.RelMse() << "% | " << r.stats.Rmse8() << " | " << r.stats.RmseCode()
       << " | " << (kind && !core::IsBlend(*kind) ? std::to_string(BytesPerPixel(*kind)) : std::string("-")) << " | "
       << r.seconds / std::max(1, r.lights) << " | " << (r.model == "auto" ? ch : std::string()) << " |\n";
  }
  return md.str();
}

}  // namespace photorig::fit
