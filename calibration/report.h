#pragma once
// The calibration report: an HTML page with PNG plots drawn here (OpenCV drawing, no
// plotting library): reprojection error per view, the LEDs on a dome diagram (azimuth
// around, elevation inward), and the residual per light.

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

struct ReportData {
  std::string title = "photorig calibration";
  std::vector<std::string> summary_lines;  // BriefReports, the model choice and its reason
  std::vector<std::string> view_names;
  std::vector<double> view_rms_px;
  std::vector<bool> view_kept;
  std::vector<ReportLed> leds;
};

struct ReportFiles {
  std::filesystem::path html, reprojection_png, dome_png, residuals_png;
};

// Writes report.html and the PNGs into `dir` (created). Plots with no data are left out.
ReportFiles WriteReport(const std::filesystem::path& dir, const ReportData& data);

}  // namespace photorig::calibration
