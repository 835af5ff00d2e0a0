#pragma once
// One small vector plot writer for every report: line, point and bar plots on linear or log
// axes, the lights on a dome (azimuth around, elevation inward) and a colour bar. Tick values
// are round (1, 2 or 5 × 10^k), labels are measured (an estimate of the font's advance) and
// laid out so that none is cut or overlaps another: long category labels turn 45° and the
// margin grows to hold them, dome labels take the first free place around their marker, and
// the elevation rings are labelled along the widest gap between the lights.
//
// Every text is XML-escaped. Each document records the boxes of the texts it drew, so tests
// check the layout (no overlap, inside the canvas) without a browser.

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace photorig::core {

struct SvgTextBox {
  std::string text;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;           // axis-aligned bounds, canvas pixels, y down
  std::array<std::array<double, 2>, 4> corners{};  // the (possibly rotated) text's rectangle
};

struct SvgDocument {
  std::string svg;  // a complete <svg> element
  double width = 0, height = 0;
  std::vector<SvgTextBox> texts;  // every label drawn
  // Bounds {x0, y0, x1, y1} of the markers that labels keep clear of (the dome's lights).
  std::vector<std::array<double, 4>> markers;
};

// Writes the document as a standalone .svg file (atomically).
void WriteSvg(const std::filesystem::path& path, const SvgDocument& doc);

// Round tick values covering [lo, hi]: a step of 1, 2 or 5 × 10^k giving at most
// `max_ticks` ticks; the first tick <= lo and the last >= hi.
std::vector<double> NiceTicks(double lo, double hi, int max_ticks = 6);
// The smallest of 1, 2, 2.5, 5 × 10^k at or above v (v > 0): a round top for a data-chosen scale.
double NiceCeil(double v);
// A tick label with as many decimals as the step between ticks needs ("0.25" not "0.250000").
std::string FormatTick(double value, double step);

struct PlotAxis {
  std::string label;               // with the unit, e.g. "elevation (deg)"
  bool log = false;                // base 10; values <= 0 are left out
  std::optional<double> min, max;  // else from the data (rounded out to ticks)
};

struct PlotSeries {
  enum class Style { kPoints, kLine, kBars };
  std::string name;  // legend entry ("" = none)
  Style style = Style::kPoints;
  std::vector<double> x, y;       // kBars: y only, one bar per category
  std::vector<std::string> tips;  // per point, a tooltip (optional)
  std::vector<bool> flagged;      // per point: drawn in the flag colour (optional)
  std::string color;              // "" = the palette's next colour
};

struct Plot {
  std::string title;
  PlotAxis x, y;
  std::vector<std::string> categories;  // bar plots: one label per bar
  std::vector<PlotSeries> series;
  std::string flag_meaning;  // legend text for flagged points/bars ("" = no entry)
  int width = 640;           // canvas width (px); the height grows with rotated labels
  int plot_height = 240;     // height of the data area (px)
};

SvgDocument RenderPlot(const Plot& plot);

struct DomePoint {
  std::array<double, 3> direction{0, 0, 1};  // sample frame: x right, y up, z toward the camera
  std::string label;                         // drawn beside the marker
  int group = 0;                             // index into DomePlot::groups (colour, legend)
  std::string tip;                           // tooltip
};

struct DomePlot {
  std::string title;
  std::vector<std::string> groups;  // legend names, one colour each
  std::vector<DomePoint> points;
  int radius = 170;  // px of the horizon circle
};

// The lights seen from above: azimuth around the circle (+x right, +y up), elevation 90° at
// the centre and 0° on the rim; lights below the horizon are drawn on the rim, hollow.
SvgDocument RenderDome(const DomePlot& dome);

// The colour map of every error map and its bar (viridis, t in [0, 1], clamped).
std::array<uint8_t, 3> ColorMap(double t);

// A horizontal colour bar from 0 to `max_value` with round ticks.
SvgDocument RenderColorBar(const std::string& label, double max_value, int width = 320);

}  // namespace photorig::core
