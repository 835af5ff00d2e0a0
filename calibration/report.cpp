#include "calibration/report.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "calibration/format.h"
#include "core/html_report.h"
#include "core/svg_plot.h"

namespace photorig::calibration {
namespace {

double ElevationDeg(const Eigen::Vector3d& d) {
  return std::asin(std::clamp(d.normalized().z(), -1.0, 1.0)) * 180 / M_PI;
}

// View names without the folder they share ("frames/board_003.png" → "board_003.png"), so
// that bar labels differ where the views differ.
std::vector<std::string> WithoutCommonFolder(const std::vector<std::string>& names) {
  if (names.size() < 2) return names;
  std::size_t common = names[0].size();
  for (const auto& n : names) {
    std::size_t i = 0;
    while (i < common && i < n.size() && n[i] == names[0][i]) ++i;
    common = i;
  }
  const std::size_t slash = names[0].rfind('/', common == 0 ? 0 : common - 1);
  if (slash == std::string::npos || common == 0) return names;
  std::vector<std::string> out;
  for (const auto& n : names) out.push_back(n.substr(slash + 1));
  return out;
}

// Bar labels for views: the file names without folder and extension ("board_view03") where
// they tell the views apart (views from two captures share no folder), else
// WithoutCommonFolder's. The bars' tooltips keep the whole names.
std::vector<std::string> ViewLabels(const std::vector<std::string>& names) {
  std::vector<std::string> stems;
  for (const auto& n : names) stems.push_back(std::filesystem::path(n).stem().string());
  std::vector<std::string> sorted = stems;
  std::sort(sorted.begin(), sorted.end());
  const bool unique = std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end();
  const bool empty = std::any_of(stems.begin(), stems.end(), [](const std::string& s) { return s.empty(); });
  return unique && !empty ? stems : WithoutCommonFolder(names);
}

}  // namespace

ReportFiles WriteReport(const std::filesystem::path& dir, const ReportData& d) {
  std::filesystem::create_directories(dir);
  ReportFiles f;
  f.html = dir / "report.html";
  core::HtmlPage page(d.title);
  std::vector<core::Html> lines(d.summary_lines.begin(), d.summary_lines.end());
  page.List(lines);
  if (!d.notes.empty()) page.List(std::vector<core::Html>(d.notes.begin(), d.notes.end()));
  if (d.show_flags) {
    page.Heading("Flags (" + std::to_string(d.flags.size()) + ")");
    if (d.flags.empty()) {
      page.Paragraph("Every light found on every sphere.");
    } else {
      core::HtmlTable t;
      t.header = {"frame", "sphere", "flag", "detail"};
      for (const auto& fl : d.flags)
        t.AddRow({fl.file, fl.sphere, fl.kind, fl.detail}, core::HtmlTable::RowKind::kFlagged);
      t.caption = "Highlights flagged by frame name; nothing is interpolated unless --fill-missing was given.";
      page.Table(t);
    }
  }
  if (!d.spheres.empty()) {
    page.Heading("Spheres");
    std::vector<core::HtmlFigure> figures;
    for (const auto& im : d.spheres)
      figures.push_back({core::Html::Image(im.file, im.title), core::Html::Bold(im.title) + ": " + im.caption});
    page.Figures(figures);
  }

  if (!d.view_rms_px.empty()) {
    core::Plot plot;
    plot.title = "RMS reprojection error per view";
    plot.y.label = "RMS error (px)";
    plot.flag_meaning = "rejected view";
    plot.categories = ViewLabels(d.view_names);
    plot.categories.resize(d.view_rms_px.size());
    core::PlotSeries bars;
    bars.style = core::PlotSeries::Style::kBars;
    bars.name = "kept view";
    for (std::size_t i = 0; i < d.view_rms_px.size(); ++i) {
      bars.y.push_back(d.view_rms_px[i]);
      bars.flagged.push_back(i < d.view_kept.size() && !d.view_kept[i]);
      bars.tips.push_back((i < d.view_names.size() ? d.view_names[i] : std::string()) + ": " +
                          FormatFixed(d.view_rms_px[i], 3) + " px");
    }
    plot.series.push_back(bars);
    const core::SvgDocument svg = core::RenderPlot(plot);
    f.reprojection_svg = dir / "reprojection.svg";
    core::WriteSvg(f.reprojection_svg, svg);
    page.Heading("Reprojection error per view");
    page.Figures({{core::Html::Svg(svg),
                   "Board corners reprojected through the calibrated camera; views in red were "
                   "rejected as outliers."}});
  }
  if (!d.leds.empty()) {
    core::DomePlot dome;
    dome.title = "LEDs over the sample, seen from above";
    dome.groups = {"confident", "low confidence (< 0.5)"};
    core::Plot res;
    res.title = "Residual per light";
    res.y.label = "RMS angle around the model (deg)";
    res.flag_meaning = "low confidence";
    core::PlotSeries bars;
    bars.style = core::PlotSeries::Style::kBars;
    bars.name = "light";
    for (const auto& l : d.leds) {
      core::DomePoint pt;
      pt.direction = {l.direction.x(), l.direction.y(), l.direction.z()};
      pt.label = std::to_string(l.id);
      pt.group = l.confidence >= 0.5 ? 0 : 1;
      pt.tip = "LED " + std::to_string(l.id) + ": elevation " + FormatFixed(ElevationDeg(l.direction), 1) +
               "°, residual " + FormatFixed(l.residual_deg, 3) + "°, " + l.source;
      dome.points.push_back(pt);
      res.categories.push_back("LED " + std::to_string(l.id));
      bars.y.push_back(l.residual_deg);
      bars.flagged.push_back(l.confidence < 0.5);
    }
    res.series.push_back(bars);
    const core::SvgDocument dome_svg = core::RenderDome(dome), res_svg = core::RenderPlot(res);
    f.dome_svg = dir / "dome.svg";
    f.residuals_svg = dir / "residuals.svg";
    core::WriteSvg(f.dome_svg, dome_svg);
    core::WriteSvg(f.residuals_svg, res_svg);
    page.Heading("Lights");
    page.Figures({{core::Html::Svg(dome_svg),
                   "Azimuth around the circle (+x right, +y up), elevation 90° at the centre "
                   "and 0° on the rim; labels are LED ids."},
                  {core::Html::Svg(res_svg), "How far each LED's measurements lie from the chosen light model."}});
    core::HtmlTable t;
    t.header = {"LED", "x", "y", "z", "elevation (°)", "residual (°)", "confidence", "source"};
    t.numeric_columns = {0, 1, 2, 3, 4, 5, 6};
    for (const auto& l : d.leds)
      t.AddRow({std::to_string(l.id), FormatFixed(l.direction.x(), 4), FormatFixed(l.direction.y(), 4),
                FormatFixed(l.direction.z(), 4), FormatFixed(ElevationDeg(l.direction), 1),
                FormatFixed(l.residual_deg, 3), FormatFixed(l.confidence, 2), l.source},
               l.confidence < 0.5 ? core::HtmlTable::RowKind::kFlagged : core::HtmlTable::RowKind::kNormal);
    t.caption = "Directions in the sample frame (unit vectors); rows in red have a confidence below 0.5.";
    page.Table(t);
  }
  if (!d.mask.empty()) {
    page.Heading("Sample mask");
    std::vector<core::HtmlFigure> figures;
    for (const auto& im : d.mask) figures.push_back({core::Html::Image(im.file, im.title), im.caption});
    page.Figures(figures);
  }
  page.Write(f.html);
  return f;
}

}  // namespace photorig::calibration
