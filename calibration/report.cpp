#include "calibration/report.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "calibration/format.h"
#include "core/error.h"
#include "core/fs.h"

namespace photorig::calibration {
namespace {

const cv::Scalar kInk(40, 40, 40), kGrid(215, 215, 215), kBar(180, 110, 40), kBad(40, 40, 200);

void WritePng(const std::filesystem::path& path, const cv::Mat& m) {
  core::AtomicFile out(path);
  if (!cv::imwrite(out.temp_path().string(), m)) core::ThrowErrno("writing " + path.string());
  out.Commit();
}

void Text(cv::Mat& m, const std::string& s, cv::Point p, double scale = 0.45, cv::Scalar c = kInk) {
  cv::putText(m, s, p, cv::FONT_HERSHEY_SIMPLEX, scale, c, 1, cv::LINE_AA);
}

std::string Fmt(double v, int prec = 2) { return FormatFixed(v, prec); }

// A bar chart of values with labels under the bars; bars flagged `bad` are red.
cv::Mat BarChart(const std::string& title, const std::string& unit, const std::vector<std::string>& labels,
                 const std::vector<double>& values, const std::vector<bool>& bad) {
  const int n = static_cast<int>(values.size());
  const int left = 60, right = 20, top = 40, bottom = 74;  // 2 px gap + 70 px labels + 2
  const int bar_w = std::clamp(600 / std::max(1, n), 8, 40);
  const int w = left + right + bar_w * n, h = 330;  // bottom: room for the 70 px rotated labels
  cv::Mat m(h, std::max(w, 360), CV_8UC3, cv::Scalar(255, 255, 255));
  double vmax = 1e-9;
  for (double v : values) vmax = std::max(vmax, v);
  vmax *= 1.1;
  const int plot_h = h - top - bottom;
  for (int g = 0; g <= 4; ++g) {
    const int y = top + plot_h - plot_h * g / 4;
    cv::line(m, {left, y}, {left + bar_w * n, y}, kGrid, 1);
    Text(m, Fmt(vmax * g / 4, vmax < 1 ? 3 : 2), {4, y + 4}, 0.38);
  }
  for (int i = 0; i < n; ++i) {
    const int x = left + i * bar_w;
    const int bh = static_cast<int>(plot_h * values[i] / vmax);
    cv::rectangle(m, {x + 2, top + plot_h - bh}, {x + bar_w - 2, top + plot_h},
                  bad.size() > std::size_t(i) && bad[i] ? kBad : kBar, cv::FILLED);
    if (n <= 40 || i % 2 == 0) {
      cv::Mat label(14, 70, CV_8UC3, cv::Scalar(255, 255, 255));
      Text(label, labels[i].substr(0, 10), {0, 11}, 0.35);
      cv::Mat rot;
      cv::rotate(label, rot, cv::ROTATE_90_COUNTERCLOCKWISE);
      const int lx = x + bar_w / 2 - 7, ly = top + plot_h + 2;
      if (lx >= 0 && lx + 14 <= m.cols && ly + 70 <= m.rows) rot.copyTo(m(cv::Rect(lx, ly, 14, 70)));
    }
  }
  Text(m, title + " (" + unit + ")", {left, 24}, 0.55);
  return m;
}

// LEDs seen from above: azimuth around the circle, elevation 0° at the rim and 90° at the centre.
cv::Mat Dome(const std::vector<ReportLed>& leds) {
  const int size = 460, r = 200;
  const int c = size / 2;  // x of the centre; y is 20 px lower, under the title
  cv::Mat m(size + 20, size, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::Mat plot = m(cv::Rect(0, 20, size, size));
  for (int el = 0; el < 90; el += 30) cv::circle(plot, {c, c}, r * (90 - el) / 90, kGrid, 1, cv::LINE_AA);
  cv::line(plot, {c - r, c}, {c + r, c}, kGrid, 1);
  cv::line(plot, {c, c - r}, {c, c + r}, kGrid, 1);
  Text(plot, "+x", {c + r + 4, c + 4}, 0.4);
  Text(plot, "+y", {c - 8, c - r - 6}, 0.4);
  Text(plot, "0 deg", {c + r - 40, c - 4}, 0.35);
  Text(plot, "30", {c + r * 2 / 3 - 14, c - 4}, 0.35);
  Text(plot, "60", {c + r / 3 - 14, c - 4}, 0.35);
  for (const ReportLed& l : leds) {
    const Eigen::Vector3d d = l.direction.normalized();
    const double el = std::asin(std::clamp(d.z(), -1.0, 1.0)) * 180 / M_PI;
    const double az = std::atan2(d.y(), d.x());
    const double rr = r * (90 - std::max(0.0, el)) / 90;
    const cv::Point p(c + static_cast<int>(rr * std::cos(az)), c - static_cast<int>(rr * std::sin(az)));
    const cv::Scalar col = l.confidence >= 0.5 ? kBar : kBad;
    cv::circle(plot, p, 5, col, cv::FILLED, cv::LINE_AA);
    Text(plot, std::to_string(l.id), p + cv::Point(6, -4), 0.35);
  }
  Text(m, "LEDs over the sample (seen from above; red = low confidence)", {8, 18}, 0.42);
  return m;
}

}  // namespace

ReportFiles WriteReport(const std::filesystem::path& dir, const ReportData& d) {
  std::filesystem::create_directories(dir);
  ReportFiles f;
  f.html = dir / "report.html";
  std::ostringstream html;
  html << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>" << d.title
       << "</title><style>body{font-family:sans-serif;max-width:1000px;margin:2em auto}td,th{padding:2px "
          "8px;text-align:right}"
          "</style></head><body>\n<h1>"
       << d.title << "</h1>\n<ul>\n";
  for (const auto& line : d.summary_lines) html << "<li>" << line << "</li>\n";
  html << "</ul>\n";
  if (!d.view_rms_px.empty()) {
    std::vector<bool> bad;
    for (std::size_t i = 0; i < d.view_rms_px.size(); ++i) bad.push_back(i < d.view_kept.size() && !d.view_kept[i]);
    f.reprojection_png = dir / "reprojection.png";
    WritePng(f.reprojection_png,
             BarChart("RMS reprojection error per view (red = rejected)", "px", d.view_names, d.view_rms_px, bad));
    html << "<h2>Reprojection error per view</h2><img src=\"reprojection.png\">\n";
  }
  if (!d.leds.empty()) {
    f.dome_png = dir / "dome.png";
    WritePng(f.dome_png, Dome(d.leds));
    std::vector<std::string> labels;
    std::vector<double> res;
    std::vector<bool> bad;
    for (const auto& l : d.leds) {
      labels.push_back("LED " + std::to_string(l.id));
      res.push_back(l.residual_deg);
      bad.push_back(l.confidence < 0.5);
    }
    f.residuals_png = dir / "residuals.png";
    WritePng(f.residuals_png, BarChart("Residual per light", "deg", labels, res, bad));
    html << "<h2>LEDs</h2><img src=\"dome.png\">\n<h2>Residual per light</h2><img src=\"residuals.png\">\n"
         << "<table><tr><th>LED</th><th>x</th><th>y</th><th>z</th><th>elevation °</th><th>residual "
            "°</th><th>confidence</th>"
            "<th>source</th></tr>\n";
    for (const auto& l : d.leds) {
      html << "<tr><td>" << l.id << "</td><td>" << Fmt(l.direction.x(), 4) << "</td><td>" << Fmt(l.direction.y(), 4)
           << "</td><td>" << Fmt(l.direction.z(), 4) << "</td><td>"
           << Fmt(std::asin(std::clamp(l.direction.z(), -1.0, 1.0)) * 180 / M_PI, 1) << "</td><td>"
           << Fmt(l.residual_deg, 3) << "</td><td>" << Fmt(l.confidence, 2) << "</td><td>" << l.source
           << "</td></tr>\n";
    }
    html << "</table>\n";
  }
  html << "</body></html>\n";
  core::WriteFileAtomic(f.html, html.str());
  return f;
}

}  // namespace photorig::calibration
