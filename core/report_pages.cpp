#include "core/report_pages.h"

#include <cmath>

namespace photorig::core {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

// The standard error over folds of a candidate's CV error, under the names a report may use.
double Spread(const json& c) {
  for (const json* o : {&c, c.contains("cv") ? &c["cv"] : nullptr}) {
    if (o == nullptr || !o->is_object()) continue;
    for (const char* key : {"se", "std_error", "standard_error", "stderr", "cv_se", "spread"})
      if (o->contains(key) && (*o)[key].is_number()) return (*o)[key].get<double>();
  }
  return std::nan("");
}

fs::path RelativeTo(const fs::path& p, const fs::path& base) {
  std::error_code ec;
  const fs::path r = fs::relative(p, base, ec);
  return ec || r.empty() ? p : r;
}

}  // namespace

HtmlTable FitSelectionTable(const json& s) {
  const std::string chosen = JsonText(s, "chosen"), chosen_lobe = JsonText(s, "chosen_lobe_fit");
  const bool rmse = JsonText(s, "metric", "rmse_srgb8") != "rel_mse";
  const json candidates = s.value("candidates", json::array());
  bool any_spread = false;
  for (const auto& c : candidates) any_spread = any_spread || std::isfinite(Spread(c));
  HtmlTable t;
  const bool codes = JsonText(s, "metric", "rmse_srgb8") == "rmse_code8";  // 8-bit sets read as linear codes
  // The column the rule compares: cv_error, the selection's aggregate of the fold errors
  // (fit::SelectOptions::aggregate); reports without it pool over the folds.
  const bool geometric = JsonText(s, "aggregate", "pooled") == "geometric";
  t.header = {
      "model", "lobe fit",
      std::string(rmse ? (codes ? "CV RMSE (8-bit file codes" : "CV RMSE (8-bit sRGB") : "CV relative MSE (") +
          (geometric ? (rmse ? ", " : "") + std::string("geometric mean over folds)") : (rmse ? ")" : "pooled)"))};
  if (any_spread) t.header.push_back("± standard error over folds");
  t.header.push_back(rmse ? "CV relative MSE" : "CV RMSE (8-bit sRGB)");
  for (const char* h : {"bytes / pixel", "folds scored", "seconds", "status"}) t.header.push_back(h);
  for (int c = 2; c + 1 < static_cast<int>(t.header.size()); ++c) t.numeric_columns.push_back(c);
  const int folds = s.value("folds", 0);
  for (const auto& c : candidates) {
    const json cv = c.value("cv", json::object());
    const std::string model = JsonText(c, "model", "?"), lobe = JsonText(c, "lobe_fit", "given");
    const bool is_chosen = model == chosen && (chosen_lobe.empty() || lobe == chosen_lobe);
    HtmlTable::RowKind kind = is_chosen ? HtmlTable::RowKind::kChosen : HtmlTable::RowKind::kNormal;
    std::string status = is_chosen ? "chosen" : "";
    if (!c.value("eligible", true)) {
      status = "not scored: too few lights for its terms";
      kind = HtmlTable::RowKind::kDropped;
    } else if (c.value("rejected", false) && model == "blend") {
      status = JsonText(c, "dropped_reason", "not clearly below the best single model");
      kind = HtmlTable::RowKind::kDropped;
    } else if (c.value("rejected", false)) {
      status = "dropped after " + std::to_string(c.value("folds_scored", 0)) + " of " + std::to_string(folds) +
               " folds: far behind the best";
      kind = HtmlTable::RowKind::kDropped;
    } else if (!is_chosen) {
      status = c.value("acceptable", false) ? "within the tolerance; a simpler or smaller one was chosen"
                                            : "above the threshold";
    }
    // A blend is named with its parts and weights.
    std::vector<Html> cells = {Html(model == "blend" ? JsonText(c, "name", model) : model),
                               Html(lobe == "given" ? "—" : lobe)};
    const bool scored = c.value("eligible", true) && c.value("folds_scored", 1) > 0;
    const double primary = c.contains("cv_error") && c["cv_error"].is_number()
                               ? c["cv_error"].get<double>()
                               : JsonNumber(cv, rmse ? (codes ? "rmse_code8" : "rmse_srgb8") : "rel_mse");
    cells.push_back(!scored ? std::string("—") : rmse ? FormatNumber(primary, 4) : FormatPercent(primary, 3));
    if (any_spread) {
      const double se = Spread(c);
      cells.push_back(!scored || !std::isfinite(se) ? std::string("—")
                                                    : "± " + (rmse ? FormatNumber(se, 2) : FormatPercent(se, 3)));
    }
    cells.push_back(!scored ? std::string("—")
                    : rmse  ? FormatPercent(JsonNumber(cv, "rel_mse"), 3)
                            : FormatNumber(JsonNumber(cv, "rmse_srgb8"), 4));
    cells.push_back(JsonText(c, "bytes_per_pixel", "—"));
    cells.push_back(JsonText(c, "folds_scored", "—"));
    cells.push_back(FormatNumber(JsonNumber(c, "seconds"), 3));
    cells.push_back(Html(status));
    t.AddRow(std::move(cells), kind);
  }
  t.caption = Html("Cross-validated over " + std::to_string(folds) + " folds of the fitted lights on " +
                   JsonText(s, "pixels", "?") + " pixels; acceptance threshold " +
                   FormatNumber(JsonNumber(s, "threshold"), 4) + " (best " + FormatNumber(JsonNumber(s, "best_cv"), 4) +
                   ", noise floor " + FormatNumber(JsonNumber(s, "noise_floor"), 3) +
                   "). The chosen row is green, dropped rows grey. Lobe fit: paper (image means) or pooled (sampled "
                   "pixels); — for models without one global Blinn-Phong lobe.");
  return t;
}

void WriteDemoPage(const fs::path& path, const DemoPageData& d) {
  const fs::path base = fs::absolute(path).parent_path();
  auto rel = [&](const fs::path& p) { return RelativeTo(fs::absolute(p), base); };
  HtmlPage page("photorig demo");
  page.Paragraph(
      Html("The whole pipeline on the simulated rig ") + Html::Code(d.rig) +
      Html(" (seed " + std::to_string(d.seed) + "), in " + FormatNumber(d.seconds, 3) + " s. Ground truth: ") +
      Html::Link(rel(d.truth_dir), rel(d.truth_dir).generic_string()) + Html("."));

  page.Heading("Model");
  const json& r = d.fit_report;
  if (r.is_object() && !r.empty()) {
    Html line = Html("Chosen model: ") + Html::Bold(JsonText(r, "model", "?"));
    if (r.contains("selection")) {
      const std::string lobe = JsonText(r["selection"], "chosen_lobe_fit");
      if (!lobe.empty() && lobe != "given") line += Html(" with the " + lobe + " lobe fit");
      if (r["selection"].contains("why")) line += Html(" — " + JsonText(r["selection"], "why"));
    }
    page.Paragraph(line);
    if (r.contains("selection") && r["selection"].contains("candidates")) page.Table(FitSelectionTable(r["selection"]));
    if (r.contains("metrics")) {
      const json& m = r["metrics"];
      const bool held = r.contains("lights") && r["lights"].contains("held_out") && !r["lights"]["held_out"].empty();
      Html metrics =
          Html("Fitted lights: RMSE " + FormatNumber(JsonNumber(m.value("fit", json::object()), "rmse_srgb8"), 3) +
               " (8-bit sRGB), relative MSE " +
               FormatPercent(JsonNumber(m.value("fit", json::object()), "rel_mse"), 3) + ". ");
      if (held)
        metrics += Html(
            "Held-out lights: RMSE " + FormatNumber(JsonNumber(m.value("held_out", json::object()), "rmse_srgb8"), 3) +
            ", relative MSE " + FormatPercent(JsonNumber(m.value("held_out", json::object()), "rel_mse"), 3) +
            ", PSNR " + FormatNumber(JsonNumber(m.value("held_out", json::object()), "psnr_db"), 3) + " dB.");
      else
        metrics += Html("No held-out lights.");
      page.Paragraph(metrics);
    }
  } else {
    page.Note("No fit report was written.", HtmlPage::NoteKind::kWarning);
  }
  page.Paragraph(Html("The fit's page: ") +
                 Html::Link(rel(d.fit_report_html), "captured and relit images, error maps, lights and normals") +
                 Html("; its data: ") + Html::Link(rel(d.fit_report_json), rel(d.fit_report_json).filename().string()) +
                 Html("."));

  page.Heading("Calibration");
  if (d.calibration.is_object() && !d.calibration.empty())
    page.Paragraph(Html("Light model: ") + Html::Bold(JsonText(d.calibration, "light_model", "?")) +
                   Html(" — " + JsonText(d.calibration, "light_model_reason")));
  std::vector<HtmlFigure> plots;
  for (const char* plot : {"dome.svg", "reprojection.svg", "residuals.svg"})
    if (fs::exists(d.calibration_report_dir / plot))
      plots.push_back({Html::Image(rel(d.calibration_report_dir / plot), plot, 360), Html()});
  if (!plots.empty()) page.Figures(plots);
  if (fs::exists(d.calibration_report_dir / "report.html"))
    page.Paragraph(Html::Link(rel(d.calibration_report_dir / "report.html"), "The calibration report"));

  if (!d.previews.empty()) {
    page.Heading("Relit previews");
    std::vector<HtmlFigure> figs;
    for (const auto& [caption, p] : d.previews)
      figs.push_back({Html::Image(rel(p), caption, 320), Html("the fit: " + caption)});
    page.Figures(figs);
    if (!d.truth_previews.empty()) {
      figs.clear();
      for (const auto& [caption, p] : d.truth_previews)
        figs.push_back({Html::Image(rel(p), caption, 320), Html("the ground truth: " + caption)});
      page.Figures(figs);
    }
  }
  if (!d.fit_eval.empty() && !d.truth_eval.empty()) {
    page.Heading("Against the ground truth");
    page.Paragraph(Html("The simulator's own material (") +
                   Html::Link(rel(d.truth_material), rel(d.truth_material).generic_string()) +
                   Html(", the model phong+srf+albedo in the capture set's units) scored like the fit by ") +
                   Html::Code("photorig eval " + rel(d.truth_material).generic_string() + " " +
                              rel(d.calibration_report_dir.parent_path()).generic_string()) +
                   Html(" over every light. The truth is not error-free on these frames: they hold sensor noise, "
                        "the relief's self-shadowing and the LEDs' inverse-square falloff across the sample, which "
                        "the fit's model of the rig leaves out. A fit near the truth's score has found what the "
                        "frames can tell."));
    HtmlTable t;
    t.header = {"material", "lights", "RMSE (8-bit sRGB)", "relative MSE", "PSNR (dB)"};
    t.numeric_columns = {1, 2, 3, 4};
    for (const auto& [name, e] :
         {std::pair<std::string, const json*>{"the fit (" + JsonText(d.fit_eval, "model") + ")", &d.fit_eval},
          {"the ground truth (" + JsonText(d.truth_eval, "model") + ")", &d.truth_eval}}) {
      const json all = e->value("overall", json::object());
      t.AddRow({Html(name), std::to_string(e->value("per_light", json::array()).size()),
                FormatNumber(JsonNumber(all, "rmse_srgb8"), 3), FormatPercent(JsonNumber(all, "rel_mse"), 3),
                FormatNumber(JsonNumber(all, "psnr_db"), 3)});
    }
    page.Table(t);
  }

  page.Heading("Steps");
  HtmlTable t;
  t.header = {"step", "seconds"};
  t.numeric_columns = {1};
  for (const auto& [title, s] : d.steps) t.AddRow({Html(title), FormatNumber(s, 3)});
  page.Table(t);
  if (!d.commands.empty()) {
    std::vector<Html> cmds;
    for (const auto& c : d.commands) cmds.push_back(Html::Code(c));
    page.Subheading("Commands run (each can be repeated by hand)");
    page.List(cmds);
  }
  page.Write(path);
}

}  // namespace photorig::core
