// The fit's HTML page (fit.h, WriteHtmlReport), on the shared report writer: what a person
// looks at after a fit. Everything is read from the report JSON (docs/formats.md "Fit report")
// defensively: a key a writer does not (yet) emit leaves its line out.
#include "core/html_report.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "core/image_io.h"
#include "core/report_pages.h"
#include "core/svg_plot.h"
#include "fit/fit.h"

namespace photorig::fit {
namespace {

using core::Html;
using core::HtmlTable;
using nlohmann::json;
namespace fs = std::filesystem;

double Srgb8(float v) { return 255.0 * core::LinearToSrgb(std::clamp(v, 0.0f, 1.0f)); }

// The crop of the inputs to the mask's bounding box, point-sampled to at most `max_width`.
struct Crop {
  int x0 = 0, y0 = 0, w = 0, h = 0, step = 1;
  int out_w() const { return (w + step - 1) / step; }
  int out_h() const { return (h + step - 1) / step; }
};

Crop MaskCrop(const FitInputs& in, int max_width) {
  int x0 = in.width, x1 = 0, y0 = in.height, y1 = 0;
  for (int y = in.row_begin; y < in.row_end; ++y)
    for (int x = 0; x < in.width; ++x)
      if (in.mask[std::size_t(y) * in.width + x])
        x0 = std::min(x0, x), x1 = std::max(x1, x + 1), y0 = std::min(y0, y), y1 = std::max(y1, y + 1);
  Crop c;
  if (x1 <= x0 || y1 <= y0) x0 = 0, x1 = in.width, y0 = in.row_begin, y1 = std::max(in.row_begin + 1, in.row_end);
  c.x0 = x0, c.y0 = y0, c.w = x1 - x0, c.h = y1 - y0;
  c.step = std::max(1, (c.w + max_width - 1) / max_width);
  return c;
}

// Directions of the dataset's lights at the centre of the mask (sample frame).
std::array<double, 3> LightDirection(const FitInputs& in, int k, int64_t centre) {
  float l[3];
  in.LightAt(k, centre, l);
  return {l[0], l[1], l[2]};
}

double ElevationDeg(const std::array<double, 3>& d) {
  const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  return n > 0 ? std::asin(std::clamp(d[2] / n, -1.0, 1.0)) * 180 / M_PI : 90;
}

// The RMSE the fit is judged in (the report's metrics.rmse_metric: rmse_code8 for an 8-bit set
// read as linear codes; rmse_srgb8 otherwise and in reports written before it), and its label.
std::string RmseMetric(const json& report) {
  const std::string m = core::JsonText(report.value("metrics", json::object()), "rmse_metric", "rmse_srgb8");
  return m == "rmse_code8" ? m : "rmse_srgb8";
}
std::string RmseLabel(const std::string& metric) {
  return metric == "rmse_code8" ? "RMSE (8-bit file codes)" : "RMSE (8-bit sRGB codes)";
}

void MetricsSection(core::HtmlPage& page, const json& report) {
  page.Heading("Error");
  const json& m = report.value("metrics", json::object());
  const json& lights = report.value("lights", json::object());
  const std::size_t held = lights.contains("held_out") && lights["held_out"].is_array() ? lights["held_out"].size() : 0;
  const std::size_t fitted = lights.contains("fit") && lights["fit"].is_array() ? lights["fit"].size() : 0;
  const std::string rmse = RmseMetric(report);
  HtmlTable t;
  t.header = {"lights", "count", RmseLabel(rmse), "relative MSE", "PSNR (dB)"};
  t.numeric_columns = {1, 2, 3, 4};
  auto row = [&](const Html& name, std::size_t count, const json& s) {
    t.AddRow({name, std::to_string(count), core::FormatNumber(core::JsonNumber(s, rmse.c_str()), 4),
              core::FormatPercent(core::JsonNumber(s, "rel_mse"), 3),
              core::FormatNumber(core::JsonNumber(s, "psnr_db"), 4)});
  };
  if (m.contains("fit")) row("fitted (seen by the fit)", fitted, m["fit"]);
  if (held > 0 && m.contains("held_out")) row("held out (not seen by the fit)", held, m["held_out"]);
  if (m.contains("loo") && m["loo"].contains("overall"))
    row("held out, leave-one-out (each predicted from all the others)", held, m["loo"]["overall"]);
  page.Table(t);
  if (held == 0)
    page.Note(Html("No held-out lights: the figures above are on the lights the fit saw. Fit with ") +
              Html::Code("--holdout K") + Html(" to score lights it did not see."));
}

void SelectionSection(core::HtmlPage& page, const json& report) {
  if (!report.contains("selection") || !report["selection"].is_object()) return;
  const json& s = report["selection"];
  page.Heading("Model selection");
  const std::string chosen = core::JsonText(s, "chosen", core::JsonText(report, "model")),
                    chosen_lobe = core::JsonText(s, "chosen_lobe_fit");
  page.Paragraph(
      Html("Chosen: ") + Html::Bold(chosen) +
      (chosen_lobe.empty() || chosen_lobe == "given" ? Html() : Html(" with the " + chosen_lobe + " lobe fit")) +
      Html(" — " + core::JsonText(s, "why")));
  page.Table(core::FitSelectionTable(s));
  if (s.contains("note")) page.Paragraph(Html::Span("muted", core::JsonText(s, "note")));
}

void LightsSection(core::HtmlPage& page, const json& report, const FitInputs& in) {
  const json& per = report.value("metrics", json::object()).value("per_light", json::array());
  const json& lights = report.value("lights", json::object());
  if (in.mask.empty() || in.width <= 0) return;
  int64_t centre = -1;
  {
    const Crop c = MaskCrop(in, 1 << 30);
    int64_t best = -1, best_d = INT64_MAX;
    for (int y = c.y0; y < c.y0 + c.h; ++y)
      for (int x = c.x0; x < c.x0 + c.w; ++x) {
        const int64_t p = int64_t(y) * in.width + x;
        const int64_t dx = x - (c.x0 + c.w / 2), dy = y - (c.y0 + c.h / 2);
        if (in.mask[p] && dx * dx + dy * dy < best_d) best_d = dx * dx + dy * dy, best = p;
      }
    centre = best;
  }
  if (centre < 0) return;
  core::DomePlot dome;
  dome.title = "Lights over the sample, seen from above";
  dome.groups = {"fitted", "held out"};
  core::Plot plot;
  plot.title = "Error per light against its elevation";
  plot.x.label = "light elevation (deg)";
  const std::string rmse = RmseMetric(report);
  plot.y.label = RmseLabel(rmse);
  core::PlotSeries fitted, held;
  fitted.name = "fitted";
  held.name = "held out";
  fitted.color = "#1f77b4";
  held.color = "#ff7f0e";
  auto add_light = [&](int k, int group) {
    if (k < 0 || k >= in.count()) return;
    core::DomePoint p;
    p.direction = LightDirection(in, k, centre);
    p.label = std::to_string(k);
    p.group = group;
    p.tip = "light " + std::to_string(k) + ", elevation " + core::FormatNumber(ElevationDeg(p.direction), 3) + "°";
    dome.points.push_back(p);
  };
  for (const char* set : {"fit", "held_out"})
    if (lights.contains(set))
      for (const auto& k : lights[set]) add_light(k.get<int>(), std::string(set) == "fit" ? 0 : 1);
  for (const auto& e : per) {
    const int k = e.value("light", -1);
    if (k < 0 || k >= in.count() || !e.contains(rmse)) continue;
    const double el = ElevationDeg(LightDirection(in, k, centre));
    core::PlotSeries& s = e.value("set", std::string("fit")) == "held_out" ? held : fitted;
    s.x.push_back(el);
    s.y.push_back(e[rmse].get<double>());
    s.tips.push_back("light " + std::to_string(k) + ": " + core::FormatNumber(s.y.back(), 3) + " at " +
                     core::FormatNumber(el, 3) + "°");
  }
  if (!fitted.x.empty()) plot.series.push_back(fitted);
  if (!held.x.empty()) plot.series.push_back(held);
  plot.x.min = 0;
  plot.x.max = 90;
  page.Heading("Lights");
  std::vector<core::HtmlFigure> figs = {
      {Html::Svg(core::RenderDome(dome)),
       "Azimuth around the circle (+x right, +y up), elevation 90° at the centre, 0° on the rim; labels are light "
       "indices (direction at the centre of the sample)."}};
  if (!plot.series.empty())
    figs.push_back({Html::Svg(core::RenderPlot(plot)),
                    "Each light's error on its scored pixels; held-out lights measure prediction, fitted lights "
                    "the fit."});
  page.Figures(figs);
}

struct Images {
  const FitInputs& in;
  const Reconstructor& recon;
  Crop crop;
  fs::path dir;  // where the PNGs go
  fs::path rel;  // the same, relative to the page
  float exposure = 1;

  // A PNG of the crop, `pixel(x, y, rgb)` filling each masked pixel (others light grey).
  template <typename F>
  Html Write(const std::string& name, const std::string& alt, F pixel, bool linear) const {
    core::Image img(crop.out_w(), crop.out_h(), 3, 0.0f);
    for (int oy = 0; oy < img.height(); ++oy)
      for (int ox = 0; ox < img.width(); ++ox) {
        const int x = crop.x0 + ox * crop.step, y = crop.y0 + oy * crop.step;
        const float grey = linear ? 0.6f : 0.8f;  // the same light grey either way
        float rgb[3] = {grey, grey, grey};
        if (in.mask[std::size_t(y) * in.width + x]) pixel(x, y, rgb);
        for (int c = 0; c < 3; ++c) img.at(ox, oy, c) = std::isfinite(rgb[c]) ? std::clamp(rgb[c], 0.0f, 1.0f) : 0.0f;
      }
    core::WriteOptions wo;
    wo.bits = 8;
    wo.encode = linear ? core::WriteOptions::Encode::kSrgb : core::WriteOptions::Encode::kLinear;
    core::WriteImage(dir / name, img.view(), wo);
    const int shown = std::clamp(img.width(), 160, 300);
    return Html::Image(rel / name, alt, shown, crop.step == 1);
  }

  void Predict(int x, int y, const float* l, float* rgb) const {
    float v[3];
    in.ViewAt(int64_t(y) * in.width + x, v);
    recon.RenderPixel(x, y, l, v, rgb);
  }
};

void MaterialSection(core::HtmlPage& page, const Images& im, const core::Material& material) {
  page.Heading("Material");
  std::vector<core::HtmlFigure> figs;
  const int nx = material.FindChannel("normal.x"), ny = material.FindChannel("normal.y"),
            nz = material.FindChannel("normal.z");
  if (nx >= 0 && ny >= 0 && nz >= 0 && material.width() == im.in.width) {
    figs.push_back({im.Write(
                        "normals.png", "normal map",
                        [&](int x, int y, float* rgb) {
                          rgb[0] = 0.5f + 0.5f * material.at(x, y, nx), rgb[1] = 0.5f + 0.5f * material.at(x, y, ny),
                          rgb[2] = 0.5f + 0.5f * material.at(x, y, nz);
                        },
                        false),
                    "Normal map (x, y, z → red, green, blue; flat = lilac)"});
  }
  struct NewLight {
    const char* caption;
    float l[3];
  };
  const NewLight lights[] = {{"relit from the right, 30° elevation", {0.866f, 0, 0.5f}},
                             {"relit from the top, 60°", {0, 0.5f, 0.866f}},
                             {"grazing light from the left, 10°", {-0.985f, 0, 0.174f}}};
  int i = 0;
  for (const auto& nl : lights) {
    figs.push_back({im.Write(
                        "relit_" + std::to_string(i++) + ".png", nl.caption,
                        [&](int x, int y, float* rgb) {
                          im.Predict(x, y, nl.l, rgb);
                          for (int c = 0; c < 3; ++c) rgb[c] *= im.exposure;
                        },
                        true),
                    Html(std::string(nl.caption) + " (a light not in the set)")});
  }
  page.Figures(figs);
}

void ComparisonSection(core::HtmlPage& page, const Images& im, const std::vector<int>& lights, const json& report) {
  if (lights.empty()) return;
  const json& lset = report.value("lights", json::object());
  auto is_held = [&](int k) {
    if (!lset.contains("held_out")) return false;
    for (const auto& h : lset["held_out"])
      if (h.get<int>() == k) return true;
    return false;
  };
  // The error scale: the 99th percentile of the shown lights' errors, rounded up.
  std::vector<float> errors;
  for (int k : lights)
    for (int y = im.crop.y0; y < im.crop.y0 + im.crop.h; y += im.crop.step)
      for (int x = im.crop.x0; x < im.crop.x0 + im.crop.w; x += im.crop.step) {
        const int64_t p = int64_t(y) * im.in.width + x;
        if (!im.in.mask[p]) continue;
        float l[3], rgb[3];
        im.in.LightAt(k, p, l);
        im.Predict(x, y, l, rgb);
        double e = 0;
        for (int c = 0; c < 3; ++c) e += std::fabs(Srgb8(im.in.Stored(k, p, c) * im.in.gain[k][c]) - Srgb8(rgb[c]));
        errors.push_back(static_cast<float>(e / 3));
      }
  double scale = 1;
  if (!errors.empty()) {
    const std::size_t at = std::min(errors.size() - 1, errors.size() * 99 / 100);
    std::nth_element(errors.begin(), errors.begin() + at, errors.end());
    scale = core::NiceCeil(std::max(1.0f, errors[at]));
  }
  page.Heading("Captured and relit, light by light");
  page.Paragraph(
      "Each row: the captured photo, the material relit under the same light, and the error map "
      "(mean |captured − relit| over R, G, B in 8-bit sRGB codes). Photos and renderings share one exposure "
      "(×" +
      core::FormatNumber(im.exposure, 3) + "); the colour scale was chosen from the data (the 99th " +
      "percentile of the errors shown, rounded up).");
  page.Figures({{Html::Svg(core::RenderColorBar("error (8-bit sRGB codes)", scale)), Html()}});
  HtmlTable t;
  t.header = {"light", "captured", "relit", "error"};
  for (int k : lights) {
    const std::string base = "light" + std::to_string(k);
    auto measured = [&](int x, int y, float* rgb) {
      const int64_t p = int64_t(y) * im.in.width + x;
      for (int c = 0; c < 3; ++c) rgb[c] = im.in.Stored(k, p, c) * im.in.gain[k][c] * im.exposure;
    };
    auto relit = [&](int x, int y, float* rgb) {
      float l[3];
      im.in.LightAt(k, int64_t(y) * im.in.width + x, l);
      im.Predict(x, y, l, rgb);
      for (int c = 0; c < 3; ++c) rgb[c] *= im.exposure;
    };
    auto error = [&](int x, int y, float* rgb) {
      const int64_t p = int64_t(y) * im.in.width + x;
      float l[3], q[3];
      im.in.LightAt(k, p, l);
      im.Predict(x, y, l, q);
      double e = 0;
      for (int c = 0; c < 3; ++c) e += std::fabs(Srgb8(im.in.Stored(k, p, c) * im.in.gain[k][c]) - Srgb8(q[c]));
      const auto col = core::ColorMap(e / 3 / scale);
      for (int c = 0; c < 3; ++c) rgb[c] = col[c] / 255.0f;
    };
    t.AddRow({Html(std::to_string(k)) + Html::Span("tag", is_held(k) ? "held out" : "fitted"),
              im.Write(base + "_measured.png", "captured, light " + std::to_string(k), measured, true),
              im.Write(base + "_reconstructed.png", "relit, light " + std::to_string(k), relit, true),
              im.Write(base + "_error.png", "error, light " + std::to_string(k), error, false)});
  }
  page.Table(t);
}

void DetailsSection(core::HtmlPage& page, const json& report, const fs::path& html) {
  page.Heading("Details");
  std::vector<std::pair<Html, Html>> facts;
  const json& d = report.value("dataset", json::object());
  facts.push_back({"dataset", Html::Code(core::JsonText(d, "path", "?")) +
                                  Html(" (" + core::JsonText(d, "format") + ", " + core::JsonText(d, "lights") +
                                       " lights, " + core::JsonText(d, "width") + "×" + core::JsonText(d, "height") +
                                       ", " + core::JsonText(d, "transfer") + ")")});
  facts.push_back({"material", Html::Code(core::JsonText(report, "material", "?"))});
  facts.push_back(
      {"model", Html(core::JsonText(report, "model", "?") + " (quality " + core::JsonText(report, "quality", "?") +
                     ", " + core::JsonText(report, "bytes_per_pixel", "?") + " bytes per pixel)")});
  if (report.contains("normals"))
    facts.push_back({"normals", Html(core::JsonText(report["normals"], "used") + " — " +
                                     core::JsonText(report["normals"], "reason"))});
  if (report.contains("lobe")) facts.push_back({"lobe", Html(core::JsonText(report["lobe"], "note"))});
  if (report.contains("geometry"))
    facts.push_back({"light geometry", Html(core::JsonText(report["geometry"], "light_model_note"))});
  if (report.contains("streaming")) facts.push_back({"streaming", Html(core::JsonText(report["streaming"], "reason"))});
  page.Facts(facts);
  if (report.contains("timings_s") && report["timings_s"].is_object()) {
    HtmlTable t;
    t.header = {"stage", "seconds"};
    t.numeric_columns = {1};
    for (const auto& [k, v] : report["timings_s"].items())
      if (v.is_number()) t.AddRow({Html(k), core::FormatNumber(v.get<double>(), 3)});
    page.Subheading("Timings");
    page.Table(t);
  }
  fs::path json_path = html;
  json_path.replace_extension(".json");
  if (fs::exists(json_path))
    page.Paragraph(Html("Every figure of this page, and more, is in ") +
                   Html::Link(json_path.filename(), json_path.filename().string()) + Html("."));
}

}  // namespace

void WriteHtmlReport(const std::filesystem::path& html, const nlohmann::json& report, const core::Material& material,
                     const FitInputs& inputs, const std::vector<int>& lights) {
  const Reconstructor recon(material);
  const fs::path rel = html.stem().string() + "_files";
  const fs::path dir = html.parent_path() / rel;
  fs::create_directories(dir);
  const std::string dataset = report.value("dataset", json::object()).value("path", std::string("?"));
  core::HtmlPage page("photorig fit: " + report.value("model", std::string("?")) + " on " + dataset);
  if (report.contains("warnings") && report["warnings"].is_array())
    for (const auto& w : report["warnings"])
      if (w.is_string()) page.Note(w.get<std::string>(), core::HtmlPage::NoteKind::kWarning);
  MetricsSection(page, report);
  SelectionSection(page, report);
  LightsSection(page, report, inputs);
  Images im{inputs, recon, MaskCrop(inputs, 480), dir, rel};
  // One exposure for photos and renderings: the 99th percentile of the shown photos at 0.9.
  std::vector<float> v;
  for (int k : lights)
    for (int y = im.crop.y0; y < im.crop.y0 + im.crop.h; y += im.crop.step)
      for (int x = im.crop.x0; x < im.crop.x0 + im.crop.w; x += im.crop.step) {
        const int64_t p = int64_t(y) * inputs.width + x;
        if (inputs.mask[p])
          for (int c = 0; c < 3; ++c) v.push_back(inputs.Stored(k, p, c) * inputs.gain[k][c]);
      }
  if (!v.empty()) {
    const std::size_t at = std::min(v.size() - 1, v.size() * 99 / 100);
    std::nth_element(v.begin(), v.begin() + at, v.end());
    if (v[at] > 1e-6f && std::isfinite(v[at])) im.exposure = std::clamp(0.9f / v[at], 0.05f, 20.0f);
  }
  if (material.width() == inputs.width && material.height() == inputs.height && !inputs.mask.empty()) {
    MaterialSection(page, im, material);
    ComparisonSection(page, im, lights, report);
  }
  DetailsSection(page, report, html);
  page.Write(html);
}

}  // namespace photorig::fit
