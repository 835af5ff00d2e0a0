// photorig bench trade DATASET: speed against accuracy. Runs a grid of models × quality
// presets (× lambda) on one decoded dataset and writes a CSV and an SVG plot of fit time
// against held-out relative MSE.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <iomanip>
#include <iostream>
#include <map>
#include <numeric>
#include <sstream>

#include "cli/commands.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/material_model.h"
#include "fit/fit.h"

namespace photorig::cli {
namespace {

// "auto" and the catalogue's models (core/material_model.h), in catalogue order; without the
// extended models (ward+srf, multi-phong+srf: their joint fits are slow) unless `extended`.
std::vector<std::string> AutoAndModels(bool extended) {
  std::vector<std::string> out = {"auto"};
  for (core::MaterialModel m : core::AllModels())
    if (extended || !core::IsExtendedModel(m)) out.push_back(core::ModelName(m));
  return out;
}

struct TradeOptions {
  std::string dataset;
  std::string output = "trade";
  std::vector<std::string> models = AutoAndModels(/*extended=*/true);
  std::vector<std::string> qualities = {"fast", "balanced", "best"};
  // Lobe fits swept for the models with one Blinn-Phong lobe: auto (the default: paper on flat
  // normals, pooled on curved), paper (image means), pooled (sampled pixels). The other models and
  // auto run once, with the default.
  std::vector<std::string> lobe_fits = {"auto"};
  std::string normals = "auto";
  int holdout = 8;
  int threads = 0;
};

struct Row {
  std::string model, quality;
  double seconds, fit_rel_mse, held_rel_mse, held_psnr;
  double held_rmse8 = 0, cpu_seconds = 0;
  int bytes_per_pixel = 0;
  std::string chosen;  // auto: the model it chose
  bool pareto = false;
};

double CpuSeconds() { return double(std::clock()) / CLOCKS_PER_SEC; }

// Pareto front over (fit CPU time, bytes per pixel, held-out RMSE8; CPU time, not wall: the
// figures are taken on shared machines): a row is on it when no other
// row is at least as good in all three and better in one.
void MarkPareto(std::vector<Row>* rows) {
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

std::string Svg(const std::vector<Row>& rows, const std::string& title) {
  const double w = 720, h = 480, ml = 70, mr = 160, mt = 40, mb = 60;
  double tmin = 1e300, tmax = 0, emin = 1e300, emax = 0;
  for (const auto& r : rows) {
    tmin = std::min(tmin, r.cpu_seconds), tmax = std::max(tmax, r.cpu_seconds);
    emin = std::min(emin, r.held_rmse8), emax = std::max(emax, r.held_rmse8);
  }
  tmin = std::max(tmin, 1e-4), emin = std::max(emin, 1e-3);
  const double lt0 = std::floor(std::log10(tmin)), lt1 = std::max(lt0 + 1, std::ceil(std::log10(tmax)));
  const double le0 = std::floor(std::log10(emin)), le1 = std::max(le0 + 1, std::ceil(std::log10(emax)));
  auto px = [&](double t) { return ml + (std::log10(std::max(t, 1e-4)) - lt0) / (lt1 - lt0) * (w - ml - mr); };
  auto py = [&](double e) { return h - mb - (std::log10(std::max(e, 1e-6)) - le0) / (le1 - le0) * (h - mt - mb); };
  const char* colors[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf"};
  std::vector<std::string> models;
  for (const auto& r : rows)
    if (std::find(models.begin(), models.end(), r.model) == models.end()) models.push_back(r.model);
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\"" << h
    << "\" font-family=\"sans-serif\" font-size=\"12\">\n"
    << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"" << ml << "\" y=\"24\" font-size=\"15\">"
    << title << "</text>\n"
    << "<rect x=\"" << ml << "\" y=\"" << mt << "\" width=\"" << (w - ml - mr) << "\" height=\"" << (h - mt - mb)
    << "\" fill=\"none\" stroke=\"black\"/>\n";
  for (double d = lt0; d <= lt1; d += 1)
    s << "<text x=\"" << px(std::pow(10, d)) << "\" y=\"" << (h - mb + 16) << "\" text-anchor=\"middle\">"
      << std::pow(10, d) << " s</text>\n";
  for (double d = le0; d <= le1; d += 1)
    s << "<text x=\"" << (ml - 6) << "\" y=\"" << py(std::pow(10, d)) + 4 << "\" text-anchor=\"end\">"
      << std::pow(10, d) << "</text>\n";
  s << "<text x=\"" << (ml + (w - ml - mr) / 2) << "\" y=\"" << (h - 16)
    << "\" text-anchor=\"middle\">fit CPU time (s, log)</text>\n"
    << "<text x=\"16\" y=\"" << (mt + (h - mt - mb) / 2) << "\" transform=\"rotate(-90 16 " << (mt + (h - mt - mb) / 2)
    << ")\" text-anchor=\"middle\">held-out RMSE, 8-bit sRGB codes (log)</text>\n";
  for (std::size_t m = 0; m < models.size(); ++m) {
    const char* c = colors[m % 7];
    s << "<text x=\"" << (w - mr + 14) << "\" y=\"" << (mt + 16 + 18 * m) << "\" fill=\"" << c << "\">● " << models[m]
      << "</text>\n";
    for (const auto& r : rows) {
      if (r.model != models[m]) continue;
      s << "<circle cx=\"" << px(r.cpu_seconds) << "\" cy=\"" << py(r.held_rmse8) << "\" r=\"" << (r.pareto ? 6 : 4)
        << "\" fill=\"" << c << "\"" << (r.pareto ? " stroke=\"black\"" : "") << "><title>" << r.model << " "
        << r.quality << ": " << r.cpu_seconds << " CPU-s, " << r.bytes_per_pixel << " B/px, RMSE8 " << r.held_rmse8
        << ", rel MSE " << 100 * r.held_rel_mse << "%</title></circle>\n"
        << "<text x=\"" << px(r.cpu_seconds) + 7 << "\" y=\"" << py(r.held_rmse8) - 5 << "\" font-size=\"9\" fill=\""
        << c << "\">" << r.quality << "</text>\n";
    }
  }
  s << "</svg>\n";
  return s.str();
}

void RunTrade(const TradeOptions& o) {
  const core::Dataset dataset = core::OpenDataset(o.dataset);
  core::LoadStackOptions load;
  load.threads = o.threads;
  load.progress = false;
  const auto t0 = std::chrono::steady_clock::now();
  const core::ImageStack stack = core::LoadStack(dataset, load);
  const std::vector<uint8_t> mask = core::LoadMask(dataset);
  const double decode = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::vector<Row> rows;
  std::ostringstream csv;
  csv << "model,quality,fit_seconds,decode_seconds,fit_rel_mse,held_out_rel_mse,held_out_psnr_db,held_out_rmse8,"
         "cpu_seconds,bytes_per_pixel,chosen,pareto\n";
  for (const auto& lf : o.lobe_fits)
    if (lf != "auto" && lf != "paper" && lf != "pooled")
      throw core::InputError({"", 0, 0, "--lobe-fits"}, "'" + lf + "': expected auto, paper or pooled");
  for (const auto& m : o.models) {
    const auto kind = fit::ParseModelName(m);
    if (!kind && m != "auto") throw core::InputError({"", 0, 0, "--models"}, "unknown model '" + m + "'");
    for (const auto& lf : o.lobe_fits)
      for (const auto& q0 : o.qualities) {
        // Explicit lobe fits only for the models fitted with one global Blinn-Phong lobe.
        const bool one_lobe = kind && fit::UsesLobe(*kind) && !fit::IsExtendedModel(*kind);
        if (lf != o.lobe_fits.front() && !one_lobe) continue;
        fit::FitOptions options;
        std::string why;
        if (!fit::ApplyQuality(q0, &options, &why)) throw core::InputError({"", 0, 0, "--qualities"}, why);
        if (one_lobe && lf == "paper") options.lobe.mode = fit::LobeFitOptions::Mode::kPaper;
        if (one_lobe && lf == "pooled") options.lobe.mode = fit::LobeFitOptions::Mode::kPooled;
        const std::string q = q0 + (one_lobe && lf != "auto" ? " " + lf : "");
        if (kind) options.model = *kind;
        options.auto_model = m == "auto";  // model selection (docs/model-selection.md)
        options.holdout = o.holdout;
        options.threads = o.threads;
        if (o.normals == "flat") options.normals.mode = fit::NormalsOptions::Mode::kFlat;
        if (o.normals == "ps") options.normals.mode = fit::NormalsOptions::Mode::kPs;
        const double cpu0 = CpuSeconds();
        const fit::FitResult r = fit::FitLoaded(dataset, stack, mask, options);
        Row row{
            m, q, r.summary.seconds, r.summary.fit.RelMse(), r.summary.held_out.RelMse(), r.summary.held_out.Psnr()};
        row.held_rmse8 = r.summary.held_out.Rmse8();
        row.cpu_seconds = CpuSeconds() - cpu0;
        row.bytes_per_pixel = r.summary.report.value("bytes_per_pixel", 0);
        row.chosen = r.summary.model;
        rows.push_back(row);
        std::cout << m << " " << q << ": " << row.seconds << " s, held-out rel MSE " << 100 * row.held_rel_mse << "%"
                  << (options.auto_model ? " (chose " + r.summary.model + ")" : std::string()) << "\n";
      }
  }
  MarkPareto(&rows);
  std::ostringstream md;
  md << "| model | quality | fit s (wall) | CPU s | B/px | held-out RMSE8 | held-out rel MSE | Pareto |\n"
     << "|---|---|---|---|---|---|---|---|\n";
  std::vector<const Row*> sorted;
  for (const auto& r : rows) sorted.push_back(&r);
  std::stable_sort(sorted.begin(), sorted.end(),
                   [](const Row* a, const Row* b) { return a->held_rmse8 < b->held_rmse8; });
  md.setf(std::ios::fixed);
  for (const Row* r : sorted)
    md << "| " << r->model << (r->model == "auto" ? " (" + r->chosen + ")" : std::string()) << " | " << r->quality
       << " | " << std::setprecision(2) << r->seconds << " | " << r->cpu_seconds << " | " << r->bytes_per_pixel << " | "
       << std::setprecision(3) << r->held_rmse8 << " | " << 100 * r->held_rel_mse << "% | " << (r->pareto ? "yes" : "")
       << " |\n";
  for (const auto& row : rows)
    csv << row.model << "," << row.quality << "," << row.seconds << "," << decode << "," << row.fit_rel_mse << ","
        << row.held_rel_mse << "," << row.held_psnr << "," << row.held_rmse8 << "," << row.cpu_seconds << ","
        << row.bytes_per_pixel << "," << row.chosen << "," << (row.pareto ? 1 : 0) << "\n";
  core::WriteFileAtomic(o.output + ".md", md.str());
  core::WriteFileAtomic(o.output + ".csv", csv.str());
  core::WriteFileAtomic(o.output + ".svg", Svg(rows, "photorig bench trade: " + dataset.root.filename().string() +
                                                         " (holdout " + std::to_string(o.holdout) + ")"));
  std::cout << md.str() << "wrote " << o.output << ".csv, .md and .svg (decode " << decode << " s, once)\n";
}

// photorig bench loo DATASET: leave-one-out over lights (relight-cli's protocol) for every model
// and for --model auto. For each predicted light k (every `every`-th light): normals, model
// selection (auto) and the fit see only the other lights; k is scored on every masked pixel.
struct LooOptions {
  std::string dataset;
  std::string output = "loo";
  std::vector<std::string> models = AutoAndModels(/*extended=*/false);
  std::string quality = "balanced";
  int every = 1;
  int cv_pixels = 20000;
  int threads = 0;
};

void RunLoo(const LooOptions& o) {
  const core::Dataset dataset = core::OpenDataset(o.dataset);
  core::LoadStackOptions load;
  load.threads = o.threads;
  const core::ImageStack stack = core::LoadStack(dataset, load);
  const std::vector<uint8_t> mask = core::LoadMask(dataset);
  fit::FitOptions base;
  std::string why;
  if (!fit::ApplyQuality(o.quality, &base, &why)) throw core::InputError({"", 0, 0, "--quality"}, why);
  base.threads = o.threads;
  const fit::FitInputs prepared = fit::PrepareInputs(dataset, stack, mask);
  struct Acc {
    fit::ErrorStats stats;
    double seconds = 0;
    std::map<std::string, int> chosen;
  };
  std::map<std::string, Acc> acc;
  std::ostringstream csv;
  csv << "light,model,chosen,rel_mse,rmse_srgb8,seconds\n";
  for (int k = 0; k < dataset.size(); k += std::max(1, o.every)) {
    std::vector<int> others;
    for (int j = 0; j < dataset.size(); ++j)
      if (j != k) others.push_back(j);
    fit::FitInputs in = prepared;
    fit::NormalsOptions nopt = base.normals;
    nopt.threads = o.threads;
    fit::EstimateNormals(nopt, others, &in);
    for (const auto& m : o.models) {
      const auto t0 = std::chrono::steady_clock::now();
      fit::FitOptions options = base;
      if (m == "auto") {
        fit::SelectOptions sel;
        sel.threads = o.threads;
        sel.max_pixels = o.cv_pixels;
        sel.bits_per_sample = dataset.info.bits_per_sample;
        sel.srgb = dataset.read.decode != core::ReadOptions::Decode::kLinear;
        const fit::SelectSummary ss = fit::SelectModel(in, others, sel, base.lobe, base.linear);
        options.model = ss.chosen;
        if (ss.chosen_lobe_fit == "paper") options.lobe.mode = fit::LobeFitOptions::Mode::kPaper;
        if (ss.chosen_lobe_fit == "pooled") options.lobe.mode = fit::LobeFitOptions::Mode::kPooled;
      } else {
        const auto kind = fit::ParseModelName(m);
        if (!kind) throw core::InputError({"", 0, 0, "--models"}, "unknown model '" + m + "'");
        options.model = *kind;
      }
      const fit::ModelFit mf = fit::FitModel(in, others, options);
      const fit::Reconstructor recon(mf.material);
      const fit::ErrorStats e = fit::ScoreLights(recon, in, {k}, o.threads, 1)[0];
      const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      Acc& a = acc[m];
      a.stats.Add(e);
      a.seconds += sec;
      ++a.chosen[fit::ModelName(options.model)];
      csv << k << "," << m << "," << fit::ModelName(options.model) << "," << e.RelMse() << "," << e.Rmse8() << ","
          << sec << "\n";
    }
    std::cout << "light " << k << " done\n" << std::flush;
  }
  std::ostringstream md;
  md << "| model | LOO rel MSE | LOO RMSE (sRGB8) | bytes/px | s per light | chosen |\n|---|---|---|---|---|---|\n";
  for (const auto& m : o.models) {
    const Acc& a = acc[m];
    std::string chosen;
    for (const auto& [name, n] : a.chosen) chosen += (chosen.empty() ? "" : ", ") + name + " ×" + std::to_string(n);
    const auto kind = fit::ParseModelName(m);
    const int lights =
        std::accumulate(a.chosen.begin(), a.chosen.end(), 0, [](int s, const auto& e) { return s + e.second; });
    md << "| " << m << " | " << 100 * a.stats.RelMse() << "% | " << a.stats.Rmse8() << " | "
       << (kind ? std::to_string(fit::BytesPerPixel(*kind)) : std::string("-")) << " | "
       << a.seconds / std::max(1, lights) << " | " << (m == "auto" ? chosen : std::string()) << " |\n";
  }
  core::WriteFileAtomic(o.output + ".csv", csv.str());
  core::WriteFileAtomic(o.output + ".md", md.str());
  std::cout << md.str() << "wrote " << o.output << ".csv and " << o.output << ".md\n";
}

}  // namespace

void RegisterBench(CLI::App& app) {
  CLI::App* bench = app.add_subcommand("bench", "benchmarks of the fit");
  bench->require_subcommand(1);
  auto o = std::make_shared<TradeOptions>();
  CLI::App* trade =
      bench->add_subcommand("trade", "grid of models x quality presets: CSV + SVG plot of time vs held-out error");
  trade->add_option("dataset", o->dataset, "capture set, .lp folder or DiLiGenT folder")->required();
  trade->add_option("-o,--output", o->output, "output prefix (writes PREFIX.csv and PREFIX.svg)")
      ->capture_default_str();
  trade->add_option("--models", o->models, "models to run")->delimiter(',');
  trade->add_option("--qualities", o->qualities, "quality presets to run")->delimiter(',');
  trade->add_option("--lobe-fits", o->lobe_fits, "lobe fits swept for the one-lobe models: auto, paper, pooled")
      ->delimiter(',');
  trade->add_option("--normals", o->normals, "auto, flat or ps")->capture_default_str();
  trade->add_option("--holdout", o->holdout, "held-out light spacing (>= 2)")->capture_default_str();
  trade->add_option("--threads", o->threads, "worker threads (0 = all cores)");
  trade->callback([o] { RunTrade(*o); });

  auto l = std::make_shared<LooOptions>();
  CLI::App* loo = bench->add_subcommand(
      "loo", "leave-one-light-out error of every model and of --model auto (docs/model-selection.md)");
  loo->add_option("dataset", l->dataset, "capture set, .lp folder or DiLiGenT folder")->required();
  loo->add_option("-o,--output", l->output, "output prefix (writes PREFIX.csv and PREFIX.md)")->capture_default_str();
  loo->add_option("--models", l->models, "models to run (auto = model selection on the other lights)")->delimiter(',');
  loo->add_option("--quality", l->quality, "quality preset")->capture_default_str();
  loo->add_option("--every", l->every, "predict every N-th light only")->capture_default_str();
  loo->add_option("--cv-pixels", l->cv_pixels, "auto: pixels used by the cross-validation")->capture_default_str();
  loo->add_option("--threads", l->threads, "worker threads (0 = all cores)");
  loo->callback([l] { RunLoo(*l); });
}

}  // namespace photorig::cli
