// The report writer (core/html_report.h) and the plot writer (core/svg_plot.h): escaping of
// every text and attribute, round ticks, and labels that are whole, inside the canvas and
// clear of each other and of the markers.
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "core/html_report.h"
#include "core/svg_plot.h"
#include "tests/testing/testing.h"

namespace photorig::core {
namespace {

const std::string kHostile = "<img src=x onerror=alert(1)>";

// Separating-axis test for two convex quadrilaterals (text rectangles, possibly rotated).
bool QuadsOverlap(const SvgTextBox& a, const SvgTextBox& b) {
  for (const SvgTextBox* q : {&a, &b}) {
    for (int e = 0; e < 4; ++e) {
      const auto& p0 = q->corners[e];
      const auto& p1 = q->corners[(e + 1) % 4];
      const double nx = p0[1] - p1[1], ny = p1[0] - p0[0];
      double amin = 1e300, amax = -1e300, bmin = 1e300, bmax = -1e300;
      for (const auto& c : a.corners)
        amin = std::min(amin, c[0] * nx + c[1] * ny), amax = std::max(amax, c[0] * nx + c[1] * ny);
      for (const auto& c : b.corners)
        bmin = std::min(bmin, c[0] * nx + c[1] * ny), bmax = std::max(bmax, c[0] * nx + c[1] * ny);
      if (amax <= bmin + 1e-6 || bmax <= amin + 1e-6) return false;
    }
  }
  return true;
}

void ExpectCleanLayout(const SvgDocument& d) {
  ASSERT_FALSE(d.texts.empty());
  for (std::size_t i = 0; i < d.texts.size(); ++i) {
    const auto& t = d.texts[i];
    EXPECT_GE(t.x0, 0) << "'" << t.text << "' leaves the canvas on the left";
    EXPECT_GE(t.y0, 0) << "'" << t.text << "' leaves the canvas at the top";
    EXPECT_LE(t.x1, d.width) << "'" << t.text << "' is cut on the right";
    EXPECT_LE(t.y1, d.height) << "'" << t.text << "' is cut at the bottom";
    for (std::size_t j = i + 1; j < d.texts.size(); ++j)
      EXPECT_FALSE(QuadsOverlap(t, d.texts[j])) << "'" << t.text << "' overlaps '" << d.texts[j].text << "'";
    for (const auto& m : d.markers)
      EXPECT_FALSE(t.x0 < m[2] && m[0] < t.x1 && t.y0 < m[3] && m[1] < t.y1)
          << "'" << t.text << "' overlaps a marker at " << m[0] << "," << m[1];
  }
}

bool HasText(const SvgDocument& d, const std::string& s) {
  for (const auto& t : d.texts)
    if (t.text == s) return true;
  return false;
}

TEST(Html, EscapesTextAndAttributes) {
  EXPECT_EQ(EscapeHtml("a<b>&\"c'"), "a&lt;b&gt;&amp;&quot;c&#39;");
  HtmlPage page("fit of " + kHostile);
  page.Paragraph(Html("dataset ") + Html::Bold(kHostile));
  page.Figures({{Html::Image("out\" onerror=\"alert(1).png", kHostile), Html(kHostile)}});
  page.Paragraph(Html::Link("report #1 100%.json", "report"));
  HtmlTable t;
  t.header = {"model", kHostile};
  t.AddRow({Html(kHostile), Html("1")}, HtmlTable::RowKind::kChosen);
  page.Table(t);
  const std::string html = page.Render();
  EXPECT_EQ(html.find("<img src=x"), std::string::npos) << html;
  EXPECT_EQ(html.find("onerror=\"alert"), std::string::npos) << html;
  EXPECT_NE(html.find("&lt;img src=x onerror=alert(1)&gt;"), std::string::npos);
  // The output name stays inside its src attribute, percent-encoded as a URL.
  EXPECT_NE(html.find("src=\"out%22%20onerror%3D%22alert%281%29.png\""), std::string::npos) << html;
  EXPECT_NE(html.find("href=\"report%20%231%20100%25.json\""), std::string::npos) << html;
  EXPECT_NE(html.find("<tr class=\"chosen\">"), std::string::npos);
  EXPECT_NE(html.find("<title>fit of &lt;img"), std::string::npos);
}

TEST(Html, UrlKeepsFoldersAndUnreservedCharacters) {
  EXPECT_EQ(UrlFromPath("material_files/light-3_error.png"), "material_files/light-3_error.png");
  EXPECT_EQ(UrlFromPath("a b/ü.png"), "a%20b/%C3%BC.png");
}

TEST(Html, Numbers) {
  EXPECT_EQ(FormatNumber(3.14159, 3), "3.14");
  EXPECT_EQ(FormatNumber(std::nan(""), 3), "–");
  EXPECT_EQ(FormatPercent(0.01234, 2), "1.23 %");
}

TEST(Plot, TicksAreRound) {
  const std::vector<double> t = NiceTicks(0, 0.937, 6);
  ASSERT_GE(t.size(), 3u);
  EXPECT_LE(t.size(), 6u);
  EXPECT_DOUBLE_EQ(t.front(), 0);
  EXPECT_GE(t.back(), 0.937);
  const double step = t[1] - t[0];
  const double mant = step / std::pow(10, std::floor(std::log10(step)));
  EXPECT_TRUE(std::fabs(mant - 1) < 1e-9 || std::fabs(mant - 2) < 1e-9 || std::fabs(mant - 5) < 1e-9) << step;
  for (double v : t) EXPECT_NEAR(std::remainder(v, step), 0, 1e-9 * step) << v;
  EXPECT_EQ(FormatTick(0.4, 0.2), "0.4");
  EXPECT_EQ(FormatTick(20, 10), "20");
  EXPECT_EQ(FormatTick(0.25, 0.05), "0.25");
  const std::vector<double> u = NiceTicks(3.1, 87.4, 6);
  EXPECT_LE(u.front(), 3.1);
  EXPECT_GE(u.back(), 87.4);
  EXPECT_LE(u.size(), 6u);
  EXPECT_DOUBLE_EQ(NiceCeil(0.037), 0.05);
  EXPECT_DOUBLE_EQ(NiceCeil(0.2), 0.2);
  EXPECT_DOUBLE_EQ(NiceCeil(2.2), 2.5);
}

TEST(Plot, LongCategoryLabelsAreWholeAndClear) {
  Plot p;
  p.title = "RMS reprojection error per view (red = rejected); a title long enough to need a second line of text";
  p.y.label = "RMS error (px)";
  PlotSeries bars;
  bars.style = PlotSeries::Style::kBars;
  for (int i = 0; i < 14; ++i) {
    p.categories.push_back("capture/frames/board_view_" + std::to_string(100 + i) + ".png");
    bars.y.push_back(0.2 + 0.05 * i);
    bars.flagged.push_back(i == 3);
  }
  p.series.push_back(bars);
  p.flag_meaning = "rejected";
  const SvgDocument d = RenderPlot(p);
  ExpectCleanLayout(d);
  for (const auto& c : p.categories) EXPECT_TRUE(HasText(d, c)) << c << " not drawn whole";
  EXPECT_NE(d.svg.find("rejected"), std::string::npos);
}

TEST(Plot, PointsAndLinesWithEscapedText) {
  Plot p;
  p.title = "error against elevation " + kHostile;
  p.x.label = "elevation (deg)";
  p.y.label = "RMSE (8-bit sRGB)";
  PlotSeries a, b;
  a.name = "fitted";
  b.name = "held out";
  b.style = PlotSeries::Style::kLine;
  for (int i = 0; i < 30; ++i) {
    a.x.push_back(5 + 2.7 * i), a.y.push_back(1 + 0.1 * i);
    b.x.push_back(7 + 2.7 * i), b.y.push_back(2 + 0.05 * i);
  }
  p.series = {a, b};
  const SvgDocument d = RenderPlot(p);
  ExpectCleanLayout(d);
  EXPECT_EQ(d.svg.find("<img"), std::string::npos);
  EXPECT_NE(d.svg.find("&lt;img"), std::string::npos);
  // Every tick label is a round number.
  for (const auto& t : d.texts) {
    char* end = nullptr;
    const double v = std::strtod(t.text.c_str(), &end);
    if (end == t.text.c_str() || *end != '\0') continue;
    const double mag = std::pow(10, std::floor(std::log10(std::max(std::fabs(v), 1e-12))));
    EXPECT_NEAR(v / mag, std::round(v / mag * 2) / 2, 1e-9) << "tick '" << t.text << "' is not round";
  }
}

TEST(Plot, DomeLabelsAvoidEachOtherAndTheLights) {
  DomePlot dome;
  dome.title = "LEDs over the sample (seen from above)";
  dome.groups = {"fitted", "held out"};
  // A 24-LED dome in three rings, LED 0 on the +x axis at 10° (where "0°" used to sit).
  for (int i = 0; i < 24; ++i) {
    const double el = (10 + 30 * (i / 8)) * std::numbers::pi / 180;
    const double az = (i % 8) * 2 * std::numbers::pi / 8 + (i / 8) * 0.2;
    DomePoint pt;
    pt.direction = {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
    pt.label = "LED " + std::to_string(i);
    pt.group = i % 8 == 0 ? 1 : 0;
    dome.points.push_back(pt);
  }
  const SvgDocument d = RenderDome(dome);
  EXPECT_EQ(d.markers.size(), 24u);
  ExpectCleanLayout(d);
  EXPECT_TRUE(HasText(d, "0°"));
  EXPECT_TRUE(HasText(d, "LED 0"));
}

TEST(Plot, ColorMapAndBar) {
  const auto lo = ColorMap(0), hi = ColorMap(1), mid = ColorMap(0.5);
  EXPECT_EQ(lo[0], 68);
  EXPECT_EQ(hi[1], 231);
  EXPECT_EQ(mid[1], 145);
  EXPECT_EQ(ColorMap(-3), lo);
  const SvgDocument bar = RenderColorBar("|measured − predicted| (linear)", 0.05);
  ExpectCleanLayout(bar);
  EXPECT_TRUE(HasText(bar, "≥ 0.05"));
  EXPECT_TRUE(HasText(bar, "0"));
}

}  // namespace
}  // namespace photorig::core
