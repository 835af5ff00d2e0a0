#pragma once
// Report parts built from the on-disk reports (docs/formats.md) that more than one page shows,
// on the shared writer (core/html_report.h): the fit report's model-selection table (the fit's
// page and the demo's index) and the demo's index page.

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "core/html_report.h"

namespace photorig::core {

// The fit report's "selection" object as a table: each candidate with its lobe fit, its
// cross-validated error and (when the report has it) the standard error over folds, storage,
// folds scored and time; the chosen row marked, dropped and unscored rows labelled.
HtmlTable FitSelectionTable(const nlohmann::json& selection);

// What the demo's index shows. Paths are absolute or relative to the working directory;
// the page links them relative to itself.
struct DemoPageData {
  std::string rig;
  int seed = 0;
  double seconds = 0;                                     // whole demo
  std::vector<std::pair<std::string, double>> steps;      // title, seconds
  std::vector<std::string> commands;                      // the command lines run, in order
  nlohmann::json fit_report = nlohmann::json::object();   // material.report.json (empty: none)
  nlohmann::json calibration = nlohmann::json::object();  // calibration.json (empty: none)
  std::filesystem::path fit_report_json, fit_report_html;
  std::filesystem::path calibration_report_dir;                         // holds report.html and its .svg plots
  std::filesystem::path truth_dir;                                      // the simulator's answer
  std::vector<std::pair<std::string, std::filesystem::path>> previews;  // caption, PNG
  // The simulator's truth material relit under the same lights (cropped alike), and
  // `photorig eval` of the fit and of the truth on the capture set (empty: not run).
  std::vector<std::pair<std::string, std::filesystem::path>> truth_previews;
  std::filesystem::path truth_material;
  nlohmann::json fit_eval = nlohmann::json::object(), truth_eval = nlohmann::json::object();
};

// Writes the demo's index page to `path`.
void WriteDemoPage(const std::filesystem::path& path, const DemoPageData& data);

}  // namespace photorig::core
