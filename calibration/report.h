#pragma once
// The calibration report: an HTML page on the shared report writer (core/html_report.h) with
// vector plots (core/svg_plot.h): reprojection error per view, the LEDs on a dome diagram
// (azimuth around, elevation inward), and the residual per light. Each plot is inline in the
// page and also written as an .svg file beside it (the demo's index shows them).

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

namespace photorig::calibration {

struct ReportLed {
  int id = 0;
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  // sample frame, unit
  double residual_deg = 0;                               // rms angle of its measurements around the model
  double confidence = 1;
  std::string source;
};

// An image file beside the page, with its caption.
struct ReportImage {
  std::string file;  // relative to the report's folder
  std::string title;
  std::string caption;
};

// A highlight flagged by frame name (DIY folders).
struct ReportFlag {
  std::string file, sphere, kind, detail;
};

struct ReportData {
  std::string title = "photorig calibration";
  std::vector<std::string> summary_lines;  // BriefReports, the model choice and its reason
  std::vector<std::string> notes;          // what each step did
  // DIY folders (calibrate spheres): the flags table (shown when `show_flags`, "every light
  // found" when empty), each sphere's image with its highlights marked, and the sample mask.
  bool show_flags = false;
  std::vector<ReportFlag> flags;
  std::vector<ReportImage> spheres;
  std::vector<ReportImage> mask;
  std::vector<std::string> view_names;
  std::vector<double> view_rms_px;
  std::vector<bool> view_kept;
  std::vector<ReportLed> leds;
};

struct ReportFiles {
  std::filesystem::path html, reprojection_svg, dome_svg, residuals_svg;  // empty: not written
};

// Writes report.html and the SVGs into `dir` (created). Plots with no data are left out.
ReportFiles WriteReport(const std::filesystem::path& dir, const ReportData& data);

}  // namespace photorig::calibration
