#include "core/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "core/fs.h"
#include "core/html_report.h"

namespace photorig::core {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr const char* kInk = "#222";
constexpr const char* kGrid = "#e2e2e2";
constexpr const char* kFlag = "#d62728";
// Colours for series and dome groups; red is kept for flagged points.
constexpr const char* kPalette[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd",
                                    "#8c564b", "#17becf", "#e377c2", "#7f7f7f"};
constexpr double kFont = 12;       // tick labels, legend
constexpr double kTitleFont = 14;  // titles
constexpr int kMaxLabelChars = 36;

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", v);
  return buf;
}

// Advance of a text in a sans-serif face (DejaVu Sans, the widest of the usual ones), in ems:
// measured per character class, rounded up so that estimates are never short.
double TextWidth(const std::string& s, double size) {
  double em = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if ((c & 0xC0) == 0x80) continue;  // UTF-8 continuation byte
    if (c >= 0x80)
      em += 0.65;
    else if (std::string_view(" .,:;'|!ijlIft()[]").find(char(c)) != std::string_view::npos)
      em += 0.36;
    else if (std::string_view("mwMW@%").find(char(c)) != std::string_view::npos)
      em += 0.98;
    else if (c >= 'A' && c <= 'Z')
      em += 0.74;
    else
      em += 0.64;
  }
  return em * size;
}

// Shortens a label to kMaxLabelChars code points, keeping both ends ("capture/fr…000.png").
std::string Shorten(const std::string& s) {
  std::vector<std::size_t> starts;
  for (std::size_t i = 0; i < s.size(); ++i)
    if ((static_cast<unsigned char>(s[i]) & 0xC0) != 0x80) starts.push_back(i);
  if (starts.size() <= std::size_t(kMaxLabelChars)) return s;
  const std::size_t head = kMaxLabelChars / 2 - 1, tail = kMaxLabelChars - head - 1;
  return s.substr(0, starts[head]) + "…" + s.substr(starts[starts.size() - tail]);
}

// An SVG under construction, recording the box of every text.
class Canvas {
 public:
  enum class Anchor { kStart, kMiddle, kEnd };

  // Draws `s` with its baseline at (x, y), rotated by `angle_deg` (clockwise, SVG) about it.
  SvgTextBox Text(double x, double y, const std::string& s, double size = kFont, Anchor anchor = Anchor::kStart,
                  double angle_deg = 0, const std::string& extra = "") {
    const SvgTextBox b = Measure(x, y, s, size, anchor, angle_deg);
    out_ << "<text x=\"" << Num(x) << "\" y=\"" << Num(y) << "\" font-size=\"" << Num(size) << "\"";
    if (anchor == Anchor::kMiddle) out_ << " text-anchor=\"middle\"";
    if (anchor == Anchor::kEnd) out_ << " text-anchor=\"end\"";
    if (angle_deg != 0) out_ << " transform=\"rotate(" << Num(angle_deg) << " " << Num(x) << " " << Num(y) << ")\"";
    out_ << extra << ">" << EscapeHtml(s) << "</text>\n";
    texts_.push_back(b);
    return b;
  }

  static SvgTextBox Measure(double x, double y, const std::string& s, double size, Anchor anchor, double angle_deg) {
    const double w = TextWidth(s, size);
    const double a = anchor == Anchor::kStart ? 0 : anchor == Anchor::kMiddle ? -w / 2 : -w;
    const double up = 0.8 * size, down = 0.25 * size;
    const double c = std::cos(angle_deg * kPi / 180), sn = std::sin(angle_deg * kPi / 180);
    SvgTextBox b;
    b.text = s;
    const double local[4][2] = {{a, -up}, {a + w, -up}, {a + w, down}, {a, down}};
    b.x0 = b.y0 = std::numeric_limits<double>::max();
    b.x1 = b.y1 = std::numeric_limits<double>::lowest();
    for (int i = 0; i < 4; ++i) {
      const double px = x + local[i][0] * c - local[i][1] * sn, py = y + local[i][0] * sn + local[i][1] * c;
      b.corners[i] = {px, py};
      b.x0 = std::min(b.x0, px), b.x1 = std::max(b.x1, px), b.y0 = std::min(b.y0, py), b.y1 = std::max(b.y1, py);
    }
    return b;
  }

  std::ostringstream& raw() { return out_; }

  std::vector<std::array<double, 4>>& markers() { return markers_; }

  SvgDocument Finish(double width, double height) {
    SvgDocument d;
    d.markers = std::move(markers_);
    d.width = width;
    d.height = height;
    d.texts = std::move(texts_);
    d.svg = "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + Num(width) + "\" height=\"" + Num(height) +
            "\" viewBox=\"0 0 " + Num(width) + " " + Num(height) +
            "\" font-family=\"DejaVu Sans, Verdana, sans-serif\" fill=\"" + kInk +
            "\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n" + out_.str() + "</svg>\n";
    return d;
  }

 private:
  std::ostringstream out_;
  std::vector<SvgTextBox> texts_;
  std::vector<std::array<double, 4>> markers_;
};

// Splits a title into lines no wider than `width`.
std::vector<std::string> Wrap(const std::string& s, double size, double width) {
  std::vector<std::string> lines;
  std::string line;
  std::istringstream words(s);
  for (std::string w; words >> w;) {
    const std::string cand = line.empty() ? w : line + " " + w;
    if (!line.empty() && TextWidth(cand, size) > width) {
      lines.push_back(line);
      line = w;
    } else {
      line = cand;
    }
  }
  if (!line.empty()) lines.push_back(line);
  return lines;
}

struct Scale {
  bool log = false;
  double lo = 0, hi = 1;  // data units (log: values, not exponents)
  double p0 = 0, p1 = 1;  // pixels of lo and hi
  std::vector<double> ticks;
  double step = 1;
  double operator()(double v) const {
    if (log) {
      const double l0 = std::log10(lo), l1 = std::log10(hi);
      return p0 + (std::log10(std::max(v, lo * 1e-3)) - l0) / (l1 - l0) * (p1 - p0);
    }
    return p0 + (v - lo) / (hi - lo) * (p1 - p0);
  }
  std::string Label(double v) const {
    if (!log) return FormatTick(v, step);
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", v);
    return buf;
  }
};

Scale MakeScale(const PlotAxis& axis, std::vector<double> values, bool include_zero) {
  Scale s;
  s.log = axis.log;
  std::vector<double> v;
  for (double x : values)
    if (std::isfinite(x) && (!axis.log || x > 0)) v.push_back(x);
  double lo = v.empty() ? (axis.log ? 1 : 0) : *std::min_element(v.begin(), v.end());
  double hi = v.empty() ? (axis.log ? 10 : 1) : *std::max_element(v.begin(), v.end());
  if (!axis.log && include_zero) lo = std::min(lo, 0.0), hi = std::max(hi, 0.0);
  if (axis.min) lo = *axis.min;
  if (axis.max) hi = *axis.max;
  if (axis.log) {
    double d0 = std::floor(std::log10(lo)), d1 = std::ceil(std::log10(hi));
    if (d1 <= d0) d1 = d0 + 1;
    s.lo = std::pow(10, d0), s.hi = std::pow(10, d1);
    for (double d = d0; d <= d1 + 1e-9; ++d) {
      s.ticks.push_back(std::pow(10, d));
      if (d1 - d0 <= 2 && d < d1) s.ticks.push_back(2 * std::pow(10, d)), s.ticks.push_back(5 * std::pow(10, d));
    }
    std::sort(s.ticks.begin(), s.ticks.end());
    return s;
  }
  if (hi - lo < 1e-12 * std::max(1.0, std::fabs(hi))) {
    const double pad = lo == 0 ? 1 : std::fabs(lo) * 0.1;
    lo -= pad, hi += pad;
  }
  s.ticks = NiceTicks(lo, hi, 6);
  s.step = s.ticks.size() > 1 ? s.ticks[1] - s.ticks[0] : 1;
  // Explicit bounds are kept; data bounds are rounded out to the ticks.
  s.lo = axis.min ? lo : s.ticks.front();
  s.hi = axis.max ? hi : s.ticks.back();
  std::vector<double> inside;
  for (double t : s.ticks)
    if (t >= s.lo - 1e-9 * s.step && t <= s.hi + 1e-9 * s.step) inside.push_back(t);
  s.ticks = inside;
  return s;
}

struct LegendEntry {
  std::string name, color;
  bool bar = false;
};

// Legend rows under the title; returns the height used.
double LegendHeight(const std::vector<LegendEntry>& entries, double x0, double width) {
  if (entries.empty()) return 0;
  double x = x0, rows = 1;
  for (const auto& e : entries) {
    const double w = 16 + TextWidth(e.name, kFont) + 18;
    if (x + w > x0 + width && x > x0) ++rows, x = x0;
    x += w;
  }
  return rows * 18;
}

void DrawLegend(Canvas& c, const std::vector<LegendEntry>& entries, double x0, double y0, double width) {
  double x = x0, y = y0 + 12;
  for (const auto& e : entries) {
    const double w = 16 + TextWidth(e.name, kFont) + 18;
    if (x + w > x0 + width && x > x0) y += 18, x = x0;
    if (e.bar)
      c.raw() << "<rect x=\"" << Num(x) << "\" y=\"" << Num(y - 9) << "\" width=\"11\" height=\"10\" fill=\"" << e.color
              << "\"/>\n";
    else
      c.raw() << "<circle cx=\"" << Num(x + 5) << "\" cy=\"" << Num(y - 4) << "\" r=\"4.5\" fill=\"" << e.color
              << "\"/>\n";
    c.Text(x + 16, y, e.name);
    x += w;
  }
}

double TitleBlock(Canvas& c, const std::string& title, double x, double width) {
  double y = 8;
  for (const auto& line : Wrap(title, kTitleFont, width)) {
    y += kTitleFont * 1.3;
    c.Text(x, y, line, kTitleFont, Canvas::Anchor::kStart, 0, " font-weight=\"bold\"");
  }
  return y + 6;
}

bool Overlaps(const SvgTextBox& a, double x0, double y0, double x1, double y1) {
  return a.x0 < x1 && x0 < a.x1 && a.y0 < y1 && y0 < a.y1;
}

// The plot's horizontal grid lines with their y tick labels, for points and lines the vertical
// ones with their x tick labels (thinned so that neighbours do not touch), and the frame.
void DrawGridAndTicks(Canvas& c, const Scale& xs, const Scale& ys, bool bars, double left, double plot_w,
                      double plot_top, double plot_bottom) {
  for (double t : ys.ticks) {
    const double y = ys(t);
    c.raw() << "<line x1=\"" << Num(left) << "\" y1=\"" << Num(y) << "\" x2=\"" << Num(left + plot_w) << "\" y2=\""
            << Num(y) << "\" stroke=\"" << kGrid << "\"/>\n";
    c.Text(left - 6, y + 4, ys.Label(t), kFont, Canvas::Anchor::kEnd);
  }
  if (!bars) {
    // Labels of neighbouring x ticks must not touch: thin them out when they would.
    double xw = 0;
    for (double t : xs.ticks) xw = std::max(xw, TextWidth(xs.Label(t), kFont));
    const double spacing = xs.ticks.size() > 1 ? (xs(xs.ticks[1]) - xs(xs.ticks[0])) : plot_w;
    const int xevery = std::max(1, static_cast<int>(std::ceil((xw + 6) / std::max(1.0, std::fabs(spacing)))));
    for (std::size_t i = 0; i < xs.ticks.size(); ++i) {
      const double x = xs(xs.ticks[i]);
      c.raw() << "<line x1=\"" << Num(x) << "\" y1=\"" << Num(plot_top) << "\" x2=\"" << Num(x) << "\" y2=\""
              << Num(plot_bottom) << "\" stroke=\"" << kGrid << "\"/>\n";
      if (i % xevery == 0) c.Text(x, plot_bottom + 8 + kFont, xs.Label(xs.ticks[i]), kFont, Canvas::Anchor::kMiddle);
    }
  }
  c.raw() << "<rect x=\"" << Num(left) << "\" y=\"" << Num(plot_top) << "\" width=\"" << Num(plot_w) << "\" height=\""
          << Num(plot_bottom - plot_top) << "\" fill=\"none\" stroke=\"#999\"/>\n";
}

// Every series: bars side by side in their category slots, lines as polylines with points, points
// as circles (flagged samples in the flag colour, tips as titles).
void DrawSeries(Canvas& c, const Plot& p, const Scale& xs, const Scale& ys, double left, double slot, int n) {
  const int bar_series = static_cast<int>(std::count_if(
      p.series.begin(), p.series.end(), [](const PlotSeries& s) { return s.style == PlotSeries::Style::kBars; }));
  int bar_index = 0;
  for (std::size_t si = 0; si < p.series.size(); ++si) {
    const auto& s = p.series[si];
    const std::string color = s.color.empty() ? kPalette[si % 8] : s.color;
    auto tip = [&](std::size_t i) {
      return i < s.tips.size() && !s.tips[i].empty() ? "<title>" + EscapeHtml(s.tips[i]) + "</title>" : std::string();
    };
    auto flagged = [&](std::size_t i) { return i < s.flagged.size() && s.flagged[i]; };
    if (s.style == PlotSeries::Style::kBars) {
      const double bw = slot * 0.72 / std::max(1, bar_series);
      for (std::size_t i = 0; i < s.y.size() && int(i) < std::max(n, 1); ++i) {
        if (!std::isfinite(s.y[i])) continue;
        const double x = left + slot * i + slot * 0.14 + bw * bar_index;
        const double y0 = ys(std::max(ys.lo, 0.0)), y1 = ys(s.y[i]);
        c.raw() << "<rect x=\"" << Num(x) << "\" y=\"" << Num(std::min(y0, y1)) << "\" width=\"" << Num(bw)
                << "\" height=\"" << Num(std::fabs(y0 - y1)) << "\" fill=\"" << (flagged(i) ? kFlag : color) << "\">"
                << tip(i) << "</rect>\n";
      }
      ++bar_index;
      continue;
    }
    if (s.style == PlotSeries::Style::kLine) {
      c.raw() << "<polyline fill=\"none\" stroke=\"" << color << "\" stroke-width=\"1.8\" points=\"";
      for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i)
        if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) c.raw() << Num(xs(s.x[i])) << "," << Num(ys(s.y[i])) << " ";
      c.raw() << "\"/>\n";
    }
    for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      c.raw() << "<circle cx=\"" << Num(xs(s.x[i])) << "\" cy=\"" << Num(ys(s.y[i])) << "\" r=\""
              << (s.style == PlotSeries::Style::kLine ? "3" : "4.5") << "\" fill=\"" << (flagged(i) ? kFlag : color)
              << "\" fill-opacity=\"0.85\">" << tip(i) << "</circle>\n";
    }
  }
}

}  // namespace

void WriteSvg(const std::filesystem::path& path, const SvgDocument& doc) {
  WriteFileAtomic(path, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n" + doc.svg);
}

std::vector<double> NiceTicks(double lo, double hi, int max_ticks) {
  if (!(hi > lo)) return {lo};
  max_ticks = std::max(2, max_ticks);
  const double raw = (hi - lo) / (max_ticks - 1);
  const double mag = std::pow(10, std::floor(std::log10(raw)));
  double step = 100 * mag;
  for (double m : {1.0, 2.0, 5.0, 10.0, 20.0, 50.0}) {
    const double s = m * mag;
    if (std::ceil(hi / s - 1e-9) - std::floor(lo / s + 1e-9) + 1 <= max_ticks) {
      step = s;
      break;
    }
  }
  std::vector<double> t;
  const double first = std::floor(lo / step + 1e-9), last = std::ceil(hi / step - 1e-9);
  for (double k = first; k <= last + 1e-9; ++k) t.push_back(std::fabs(k) < 1e-12 ? 0.0 : k * step);
  return t;
}

double NiceCeil(double v) {
  if (!(v > 0) || !std::isfinite(v)) return 1;
  const double mag = std::pow(10, std::floor(std::log10(v)));
  for (double m : {1.0, 2.0, 2.5, 5.0, 10.0})
    if (m * mag >= v * (1 - 1e-12)) return m * mag;
  return 10 * mag;
}

std::string FormatTick(double value, double step) {
  int decimals = 0;
  if (step > 0 && std::isfinite(step)) {
    decimals = std::max(0, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
    // 0.25-type steps need one more digit than their magnitude.
    const double scaled = step * std::pow(10, decimals);
    if (std::fabs(scaled - std::round(scaled)) > 1e-6) ++decimals;
  }
  if (std::fabs(value) < 1e-9 * std::max(step, 1e-300)) return "0";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f", std::min(decimals, 12), value);
  return buf;
}

SvgDocument RenderPlot(const Plot& p) {
  Canvas c;
  const double width = std::max(p.width, 240);
  std::vector<double> xs, ys;
  for (const auto& s : p.series) {
    xs.insert(xs.end(), s.x.begin(), s.x.end());
    ys.insert(ys.end(), s.y.begin(), s.y.end());
  }
  bool any_flag = false;
  for (const auto& s : p.series)
    for (bool f : s.flagged) any_flag = any_flag || f;
  const Scale yscale0 = MakeScale(p.y, ys, true);
  double tick_w = 0;
  for (double t : yscale0.ticks) tick_w = std::max(tick_w, TextWidth(yscale0.Label(t), kFont));
  double left = 12 + 18 + tick_w + 8;
  const double right = 18;
  // Category labels: horizontal when they fit their slot, else at 45° with every k-th shown;
  // the left margin grows to hold the first rotated labels.
  const bool bars = !p.categories.empty();
  const int n = static_cast<int>(p.categories.size());
  std::vector<std::string> labels;
  std::vector<double> label_ws;
  double label_w = 0;
  for (const auto& l : p.categories) {
    labels.push_back(Shorten(l));
    label_ws.push_back(TextWidth(labels.back(), kFont));
    label_w = std::max(label_w, label_ws.back());
  }
  bool rotate = false;
  double slot = 0;
  for (int pass = 0; pass < 2 && bars; ++pass) {
    slot = (width - left - right) / std::max(1, n);
    rotate = label_w > slot - 6;
    if (!rotate) break;
    for (int i = 0; i < n; ++i) left = std::max(left, label_ws[i] * std::sqrt(0.5) + kFont - slot * (i + 0.5) + 4);
  }
  if (bars) slot = (width - left - right) / std::max(1, n);
  const double plot_w = width - left - right;

  // Title and legend.
  double top = TitleBlock(c, p.title, 12, width - 24);
  std::vector<LegendEntry> legend;
  for (std::size_t i = 0; i < p.series.size(); ++i) {
    const auto& s = p.series[i];
    if (!s.name.empty())
      legend.push_back({s.name, s.color.empty() ? kPalette[i % 8] : s.color, s.style == PlotSeries::Style::kBars});
  }
  if (any_flag && !p.flag_meaning.empty()) legend.push_back({p.flag_meaning, kFlag, bars});
  if (!legend.empty()) {
    DrawLegend(c, legend, left, top, plot_w);
    top += LegendHeight(legend, left, plot_w) + 4;
  }
  top += 6;

  int every = 1;
  if (rotate) every = std::max(1, static_cast<int>(std::ceil(1.2 * kFont / (slot * std::sqrt(0.5)))));
  const double xlabels_h = bars ? (rotate ? label_w * std::sqrt(0.5) + kFont : kFont + 4) : kFont + 4;
  const double plot_top = top, plot_bottom = top + p.plot_height;
  const double height = plot_bottom + 8 + xlabels_h + 8 + (p.x.label.empty() ? 0 : kFont * 1.6) + 6;

  Scale ys_ = yscale0;
  ys_.p0 = plot_bottom, ys_.p1 = plot_top;
  Scale xs_;
  if (!bars) {
    xs_ = MakeScale(p.x, xs, false);
    xs_.p0 = left, xs_.p1 = left + plot_w;
  }

  DrawGridAndTicks(c, xs_, ys_, bars, left, plot_w, plot_top, plot_bottom);
  DrawSeries(c, p, xs_, ys_, left, slot, n);

  // Category labels.
  if (bars) {
    for (int i = 0; i < n; ++i) {
      if (i % every != 0) continue;
      const double x = left + slot * (i + 0.5);
      if (rotate) {
        c.Text(x + 3, plot_bottom + 10, labels[i], kFont, Canvas::Anchor::kEnd, -45);
      } else {
        c.Text(x, plot_bottom + 8 + kFont, labels[i], kFont, Canvas::Anchor::kMiddle);
      }
    }
  }
  // Axis labels.
  if (!p.x.label.empty()) c.Text(left + plot_w / 2, height - 10, p.x.label, kFont, Canvas::Anchor::kMiddle);
  if (!p.y.label.empty()) {
    const double cy = (plot_top + plot_bottom) / 2;
    std::string yl = p.y.label;
    // A y label longer than the plot is wrapped into the title's space rather than cut.
    if (TextWidth(yl, kFont) > plot_bottom - plot_top) yl = Shorten(yl);
    // Beside the tick labels, however far the margin grew for rotated category labels.
    c.Text(left - 6 - tick_w - 10, cy, yl, kFont, Canvas::Anchor::kMiddle, -90);
  }
  return c.Finish(width, height);
}

SvgDocument RenderDome(const DomePlot& d) {
  Canvas c;
  const double r = std::max(60, d.radius);
  const double margin = 56;
  const double width = 2 * (r + margin);
  double top = TitleBlock(c, d.title, 12, width - 24);
  std::vector<LegendEntry> legend;
  for (std::size_t g = 0; g < d.groups.size(); ++g) {
    const bool used = std::any_of(d.points.begin(), d.points.end(),
                                  [&](const DomePoint& pt) { return pt.group == static_cast<int>(g); });
    if (used) legend.push_back({d.groups[g], kPalette[g % 8], false});
  }
  bool below = false;
  for (const auto& pt : d.points) below = below || pt.direction[2] < 0;
  if (below) legend.push_back({"hollow: below the horizon", "#bbb", false});
  if (!legend.empty()) {
    DrawLegend(c, legend, 12, top, width - 24);
    top += LegendHeight(legend, 12, width - 24) + 4;
  }
  const double cx = width / 2, cy = top + margin * 0.6 + r;
  const double height = cy + r + margin * 0.6;

  struct Marker {
    double x, y;
    const DomePoint* p;
  };
  std::vector<Marker> markers;
  std::vector<double> azimuths;
  for (const auto& pt : d.points) {
    const double n = std::sqrt(pt.direction[0] * pt.direction[0] + pt.direction[1] * pt.direction[1] +
                               pt.direction[2] * pt.direction[2]);
    const double z = n > 0 ? std::clamp(pt.direction[2] / n, -1.0, 1.0) : 1.0;
    const double el = std::asin(z) * 180 / kPi;
    const double az = std::atan2(pt.direction[1], pt.direction[0]);
    const double rr = r * (90 - std::max(0.0, el)) / 90;
    markers.push_back({cx + rr * std::cos(az), cy - rr * std::sin(az), &pt});
    azimuths.push_back(az);
  }

  // Rings and axes.
  for (int el : {0, 30, 60})
    c.raw() << "<circle cx=\"" << Num(cx) << "\" cy=\"" << Num(cy) << "\" r=\"" << Num(r * (90 - el) / 90)
            << "\" fill=\"none\" stroke=\"" << (el == 0 ? "#999" : kGrid) << "\"/>\n";
  c.raw() << "<line x1=\"" << Num(cx - r) << "\" y1=\"" << Num(cy) << "\" x2=\"" << Num(cx + r) << "\" y2=\"" << Num(cy)
          << "\" stroke=\"" << kGrid << "\"/>\n<line x1=\"" << Num(cx) << "\" y1=\"" << Num(cy - r) << "\" x2=\""
          << Num(cx) << "\" y2=\"" << Num(cy + r) << "\" stroke=\"" << kGrid << "\"/>\n";
  std::vector<SvgTextBox> placed;
  placed.push_back(c.Text(cx + r + 6, cy + 4, "+x"));
  placed.push_back(c.Text(cx, cy - r - 6, "+y", kFont, Canvas::Anchor::kMiddle));

  // Ring labels along the direction farthest from every light.
  const char* ring_text[] = {"0°", "30°", "60°"};
  const double ring_el[] = {0, 30, 60};
  double best_theta = -kPi / 4, best_score = -1;
  for (int k = 0; k < 72; ++k) {
    const double th = k * 2 * kPi / 72;
    double score = std::numeric_limits<double>::max();
    for (int i = 0; i < 3; ++i) {
      const double rr = r * (90 - ring_el[i]) / 90 - 8;
      const double lx = cx + rr * std::cos(th), ly = cy - rr * std::sin(th);
      for (const auto& m : markers) score = std::min(score, std::hypot(m.x - lx, m.y - ly));
      score = std::min(score, std::hypot(lx - (cx + r), ly - cy) + 10);  // stay off the "+x"
    }
    if (markers.empty()) score = -std::fabs(th - 7 * kPi / 4);
    if (score > best_score) best_score = score, best_theta = th;
  }
  for (int i = 0; i < 3; ++i) {
    const double rr = r * (90 - ring_el[i]) / 90 - 8;
    placed.push_back(c.Text(cx + rr * std::cos(best_theta), cy - rr * std::sin(best_theta) + 4, ring_text[i], 11,
                            Canvas::Anchor::kMiddle, 0, " fill=\"#777\""));
  }

  // Markers, then their labels in the first free place around them.
  for (const auto& m : markers) {
    const std::string color = kPalette[std::max(0, m.p->group) % 8];
    const bool hollow = m.p->direction[2] < 0;
    c.markers().push_back({m.x - 5.5, m.y - 5.5, m.x + 5.5, m.y + 5.5});
    c.raw() << "<circle cx=\"" << Num(m.x) << "\" cy=\"" << Num(m.y) << "\" r=\"5\" fill=\""
            << (hollow ? "white" : color) << "\" stroke=\"" << color << "\" stroke-width=\"1.5\">"
            << (m.p->tip.empty() ? std::string() : "<title>" + EscapeHtml(m.p->tip) + "</title>") << "</circle>\n";
  }
  auto hits_marker = [&](const SvgTextBox& b) {
    for (const auto& m : markers)
      if (Overlaps(b, m.x - 5.5, m.y - 5.5, m.x + 5.5, m.y + 5.5)) return true;
    return false;
  };
  auto hits_text = [&](const SvgTextBox& b) {
    for (const auto& t : placed)
      if (Overlaps(b, t.x0, t.y0, t.x1, t.y1)) return true;
    return false;
  };
  for (const auto& m : markers) {
    if (m.p->label.empty()) continue;
    const double size = 11;
    bool done = false;
    SvgTextBox fallback;
    double fallback_x = 0, fallback_y = 0;
    for (double dist : {8.0, 13.0, 20.0, 30.0, 42.0}) {
      for (int k = 0; k < 16 && !done; ++k) {
        const double a = k * 2 * kPi / 16;
        const double ox = dist * std::cos(a), oy = -dist * std::sin(a);
        // Anchor so that the text grows away from the marker.
        const Canvas::Anchor anchor = ox > 2    ? Canvas::Anchor::kStart
                                      : ox < -2 ? Canvas::Anchor::kEnd
                                                : Canvas::Anchor::kMiddle;
        const double tx = m.x + ox, ty = m.y + oy + (oy < -2 ? 0 : oy > 2 ? size * 0.8 : size * 0.35);
        const SvgTextBox b = Canvas::Measure(tx, ty, m.p->label, size, anchor, 0);
        if (dist == 8.0 && k == 0) fallback = b, fallback_x = tx, fallback_y = ty;
        const bool inside = b.x0 >= 1 && b.x1 <= width - 1 && b.y0 >= top && b.y1 <= height - 1;
        if (inside && !hits_marker(b) && !hits_text(b)) {
          placed.push_back(c.Text(tx, ty, m.p->label, size, anchor));
          done = true;
        }
      }
      if (done) break;
    }
    if (!done) placed.push_back(c.Text(fallback_x, fallback_y, m.p->label, size));
  }
  return c.Finish(width, height);
}

std::array<uint8_t, 3> ColorMap(double t) {
  // viridis at 9 evenly spaced points (matplotlib's table), linearly interpolated.
  static constexpr uint8_t kStops[9][3] = {{68, 1, 84},    {71, 44, 122},  {59, 81, 139},
                                           {44, 113, 142}, {33, 145, 140}, {39, 173, 129},
                                           {92, 200, 99},  {170, 220, 50}, {253, 231, 37}};
  if (!std::isfinite(t)) t = 0;
  t = std::clamp(t, 0.0, 1.0) * 8;
  const int i = std::min(7, static_cast<int>(t));
  const double f = t - i;
  std::array<uint8_t, 3> out{};
  for (int c = 0; c < 3; ++c)
    out[c] = static_cast<uint8_t>(std::lround(kStops[i][c] + f * (kStops[i + 1][c] - kStops[i][c])));
  return out;
}

SvgDocument RenderColorBar(const std::string& label, double max_value, int width) {
  Canvas c;
  const double w = std::max(120, width), x0 = 14, x1 = w - 34, bar_y = 24, bar_h = 14;
  c.Text(x0, 15, label, kFont);
  static int id = 0;  // unique gradient ids when several bars share a page
  const std::string gid = "photorig-cbar-" + std::to_string(++id);
  c.raw() << "<defs><linearGradient id=\"" << gid << "\">";
  for (int i = 0; i <= 8; ++i) {
    const auto rgb = ColorMap(i / 8.0);
    char col[8];
    std::snprintf(col, sizeof col, "#%02x%02x%02x", rgb[0], rgb[1], rgb[2]);
    c.raw() << "<stop offset=\"" << Num(i * 12.5) << "%\" stop-color=\"" << col << "\"/>";
  }
  c.raw() << "</linearGradient></defs>\n<rect x=\"" << Num(x0) << "\" y=\"" << Num(bar_y) << "\" width=\""
          << Num(x1 - x0) << "\" height=\"" << Num(bar_h) << "\" fill=\"url(#" << gid << ")\" stroke=\"#999\"/>\n";
  const double vmax = max_value > 0 && std::isfinite(max_value) ? max_value : 1;
  // Ticks that end on the bar's top when it is a round value (NiceCeil's), else round ticks below it.
  std::vector<double> ticks;
  double step = 0;
  for (int j = static_cast<int>(std::floor(std::log10(vmax))) - 2; j <= 1 && step == 0; ++j)
    for (double m : {1.0, 2.0, 2.5, 5.0}) {
      const double s = m * std::pow(10, j), k = vmax / s;
      if (k <= 5 + 1e-9 && std::fabs(k - std::round(k)) < 1e-6) {
        step = s;
        break;
      }
    }
  if (step > 0) {
    for (int k = 0; k * step <= vmax * (1 + 1e-9); ++k) ticks.push_back(k * step);
  } else {
    ticks = NiceTicks(0, vmax, 5);
    step = ticks.size() > 1 ? ticks[1] - ticks[0] : vmax;
  }
  for (double t : ticks) {
    if (t > vmax * (1 + 1e-9)) continue;
    const double x = x0 + (x1 - x0) * t / vmax;
    c.raw() << "<line x1=\"" << Num(x) << "\" y1=\"" << Num(bar_y + bar_h) << "\" x2=\"" << Num(x) << "\" y2=\""
            << Num(bar_y + bar_h + 4) << "\" stroke=\"#555\"/>\n";
    std::string text = FormatTick(t, step);
    if (std::fabs(t - vmax) < 1e-9 * vmax) text = "≥ " + text;
    c.Text(x, bar_y + bar_h + 16, text, 11, Canvas::Anchor::kMiddle);
  }
  return c.Finish(w, bar_y + bar_h + 24);
}

}  // namespace photorig::core
