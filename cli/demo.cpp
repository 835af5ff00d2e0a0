// photorig demo [-o DIR]: the whole pipeline on the bundled default rig, with no hardware.
//
//   simulate → photorigd (replay backend) → capture over the socket → calibrate → fit →
//   render previews → an HTML report → (the viewer, where a display exists)
//
// Each step runs the very command a user would type, printed before it runs, so any step can
// be repeated by hand. The daemon is a real process on a real Unix socket; the recording it
// replays is the simulator's. Ground truth for comparison is in DIR/sim/truth/.
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cli/commands.h"
#include "cli/validators.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/material.h"
#include "core/report_pages.h"
#include "core/subprocess.h"

namespace photorig::cli {
namespace {

namespace fs = std::filesystem;

struct DemoOptions {
  std::string out = "demo-out";
  std::string rig = "dome-24";
  int seed = 1;
  int holdout = 4;
  std::string model = "auto";
  bool view = true;   // open the viewer when a display exists
  bool keep = false;  // keep an existing output folder's contents
};

fs::path SelfDir() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path(".") : self.parent_path();
}

class Steps {
 public:
  explicit Steps(int total) : total_(total), start_(std::chrono::steady_clock::now()) {}

  // Runs one command of the pipeline; a failure stops the demo with the command named.
  void Run(const std::string& title, const std::vector<std::string>& argv) {
    ++index_;
    commands_.push_back(core::ShellJoin(argv));
    std::printf("\n[%d/%d] %s\n  $ %s\n", index_, total_, title.c_str(), core::ShellJoin(argv).c_str());
    std::fflush(stdout);
    const auto t0 = std::chrono::steady_clock::now();
    const int rc = core::Wait(core::Spawn(argv));
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    timings_.push_back({title, s});
    if (rc != 0) {
      core::ThrowErrno(
          "demo step '" + title + "' failed (exit code " + std::to_string(rc) + "): " + core::ShellJoin(argv), EIO);
    }
    std::printf("  (%.1f s)\n", s);
  }
  void Note(const std::string& title, double seconds) { timings_.push_back({title, seconds}); }
  // A command run outside Run() (the daemon, the renders), for the index page.
  void Record(const std::vector<std::string>& argv) { commands_.push_back(core::ShellJoin(argv)); }
  const std::vector<std::string>& commands() const { return commands_; }
  double Elapsed() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count(); }
  const std::vector<std::pair<std::string, double>>& timings() const { return timings_; }
  int next() { return ++index_; }
  int total() const { return total_; }

 private:
  int total_;
  int index_ = 0;
  std::chrono::steady_clock::time_point start_;
  std::vector<std::pair<std::string, double>> timings_;
  std::vector<std::string> commands_;
};

// The daemon, stopped (SIGTERM, then SIGKILL) when this goes out of scope.
class Daemon {
 public:
  Daemon(const std::vector<std::string>& argv, const fs::path& socket, const fs::path& log) : socket_(socket) {
    pid_ = core::Spawn(argv, {.log = log, .cwd = {}, .env = {}});
    // Ready when the socket exists; give up after 20 s.
    for (int i = 0; i < 400; ++i) {
      std::error_code ec;
      if (fs::exists(socket_, ec)) return;
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        core::ThrowErrno("photorigd exited at start; see " + log.string(), EIO);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    core::ThrowErrno("photorigd did not open its socket " + socket_.string() + " within 20 s; see " + log.string(),
                     ETIMEDOUT);
  }
  ~Daemon() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGTERM);
    for (int i = 0; i < 100; ++i) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ::kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

 private:
  fs::path socket_;
  pid_t pid_ = -1;
};

nlohmann::json ReadJsonOr(const fs::path& p) {
  std::ifstream in(p);
  if (!in) return nlohmann::json::object();
  try {
    return nlohmann::json::parse(in);
  } catch (const std::exception&) {
    return nlohmann::json::object();
  }
}

// The demo's index page (core/report_pages.h): what ran, how long, what was found, and links
// to each report.
// The sample's bounding box (x0, y0, x1, y1, exclusive) in a material's mask; the whole
// frame where the mask is empty.
std::array<int, 4> MaskBox(const core::Material& m) {
  const int mask = m.RequireChannel("mask");
  std::array<int, 4> b = {m.width(), m.height(), 0, 0};
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x)
      if (m.at(x, y, mask) > 0.5f)
        b = {std::min(b[0], x), std::min(b[1], y), std::max(b[2], x + 1), std::max(b[3], y + 1)};
  if (b[2] <= b[0]) b = {0, 0, m.width(), m.height()};
  return b;
}

// Writes `from`'s crop to `box` as `to`, pixels off `mask` light grey, as the fit page crops
// its relit views (an sRGB PNG: decoded and encoded again, the codes unchanged).
void CropPng(const fs::path& from, const fs::path& to, const std::array<int, 4>& box, const core::Material& mask) {
  core::ReadOptions read;
  read.decode = core::ReadOptions::Decode::kSrgb;
  read.channels = 3;
  const core::Image full = core::ReadImage(from, read);
  const int m = mask.RequireChannel("mask");
  const int w = std::min({box[2], full.width(), mask.width()}) - box[0];
  const int h = std::min({box[3], full.height(), mask.height()}) - box[1];
  core::Image crop(std::max(1, w), std::max(1, h), 3, 0.6f);  // 0.6 linear: the fit page's grey
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (mask.at(box[0] + x, box[1] + y, m) > 0.5f)
        for (int c = 0; c < 3; ++c) crop.at(x, y, c) = full.at(box[0] + x, box[1] + y, c);
  core::WriteOptions write;
  write.bits = 8;
  write.encode = core::WriteOptions::Encode::kSrgb;
  core::WriteImage(to, crop.view(), write);
}

struct TruthComparison {
  std::vector<std::pair<std::string, fs::path>> previews;
  fs::path material;
  nlohmann::json fit_eval = nlohmann::json::object(), truth_eval = nlohmann::json::object();
};

void WriteIndex(const DemoOptions& o, const fs::path& out, const Steps& steps, const fs::path& capture,
                const fs::path& material_report, const fs::path& truth,
                const std::vector<std::pair<std::string, fs::path>>& previews, const TruthComparison& compare) {
  core::DemoPageData d;
  d.rig = o.rig;
  d.seed = o.seed;
  d.seconds = steps.Elapsed();
  d.steps = steps.timings();
  d.commands = steps.commands();
  d.fit_report = ReadJsonOr(material_report);
  d.calibration = ReadJsonOr(capture / "calibration.json");
  d.fit_report_json = material_report;
  d.fit_report_html = fs::path(material_report).replace_extension(".html");
  d.calibration_report_dir = capture / "calibration-report";
  d.truth_dir = truth;
  // The fit page's relit views (the same three lights, cropped to the sample) where it wrote
  // them; else the full frames `photorig render` wrote.
  const fs::path files = fs::path(material_report).replace_extension("").string() + "_files";
  for (std::size_t i = 0; i < previews.size(); ++i) {
    const fs::path cropped = files / ("relit_" + std::to_string(i) + ".png");
    d.previews.push_back({previews[i].first, fs::exists(cropped) ? cropped : previews[i].second});
  }
  d.truth_previews = compare.previews;
  d.truth_material = compare.material;
  d.fit_eval = compare.fit_eval;
  d.truth_eval = compare.truth_eval;
  core::WriteDemoPage(out / "index.html", d);
}

void RunDemo(const DemoOptions& o) {
  const fs::path out = fs::absolute(o.out);
  const fs::path bin = SelfDir();
  const std::string photorig = (bin / "photorig").string();
  const std::string photorigd = (bin / "photorigd").string();
  if (!fs::exists(photorigd)) core::ThrowErrno("photorigd not found beside photorig (" + photorigd + ")", ENOENT);
  if (!o.keep && fs::exists(out)) {
    // Only a previous demo's folder is replaced: refuse anything else.
    if (!fs::exists(out / "index.html") && !fs::is_empty(out))
      throw core::InputError({out.string(), 0, 0, "-o"},
                             "folder exists and is not a photorig demo output; choose another -o");
    fs::remove_all(out);
  }
  fs::create_directories(out);
  const fs::path sim = out / "sim";
  const fs::path captures = out / "captures";
  const fs::path capture = captures / "demo";
  const fs::path socket = out / "photorigd.sock";
  const fs::path material = out / "material.exr";
  const fs::path report = out / "material.report.json";
  fs::create_directories(captures);

  std::printf(
      "photorig demo: the whole pipeline on the bundled rig '%s', no hardware.\n"
      "Output: %s\n",
      o.rig.c_str(), out.c_str());
  Steps steps(9);
  steps.Run("simulate the rig: recorded device sequence + ground truth",
            {photorig, "simulate", o.rig, "-o", sim.string(), "--seed", std::to_string(o.seed)});
  {
    const std::vector<std::string> daemon_argv = {photorigd,
                                                  "--rig",
                                                  o.rig,
                                                  "--backend",
                                                  "replay",
                                                  "--recording",
                                                  (sim / "recording").string(),
                                                  "--socket",
                                                  socket.string(),
                                                  "--data-root",
                                                  captures.string()};
    std::printf(
        "\n[%d/%d] start the capture daemon (replaying the recording through the fake GPIO and V4L2 devices)\n"
        "  $ %s &\n",
        steps.next(), steps.total(), core::ShellJoin(daemon_argv).c_str());
    const auto t0 = std::chrono::steady_clock::now();
    steps.Record(daemon_argv);
    Daemon daemon(daemon_argv, socket, out / "photorigd.log");
    steps.Note("start photorigd", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    steps.Run("capture through the daemon's socket",
              {photorig, "capture", "--socket", socket.string(), "start", "demo"});
  }
  // The intrinsics from the simulated user's hand-held board views (a calibration capture of
  // their own, taken once per lens); pose and lights from the daemon's board and sphere frames.
  steps.Run(
      "calibrate camera and lights from the captured board and sphere frames (intrinsics from the hand-held board "
      "views)",
      {photorig, "calibrate", capture.string(), "--intrinsics-from", (sim / "capture").string()});
  std::vector<std::string> fit = {
      photorig,        "fit",       capture.string(),         "-o", material.string(), "--report",
      report.string(), "--holdout", std::to_string(o.holdout)};
  if (o.model != "auto") fit.insert(fit.end(), {"--model", o.model});
  steps.Run("fit the material (lights 0, " + std::to_string(o.holdout) + ", ... held out and scored apart)", fit);

  std::vector<std::pair<std::string, fs::path>> previews;
  const std::vector<std::pair<std::string, std::string>> lights = {
      {"light from the right, 30 deg", "0.866,0,0.5"},
      {"light from the top, 60 deg", "0,0.5,0.866"},
      {"grazing light from the left, 10 deg", "-0.985,0,0.174"}};
  {
    const int step = steps.next();
    std::printf("\n[%d/%d] render relit previews on the CPU\n", step, steps.total());
    const auto t0 = std::chrono::steady_clock::now();
    int i = 0;
    for (const auto& [label, l] : lights) {
      const fs::path png = out / ("relit_" + std::to_string(i++) + ".png");
      const std::vector<std::string> argv = {photorig, "render", material.string(), "--light", l, "-o", png.string()};
      std::printf("  $ %s\n", core::ShellJoin(argv).c_str());
      steps.Record(argv);
      if (core::Wait(core::Spawn(argv)) != 0) core::ThrowErrno("render failed: " + core::ShellJoin(argv), EIO);
      previews.push_back({label, png});
    }
    steps.Note("render previews", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  // The answer the simulator knows, relit under the same lights and scored the same way.
  TruthComparison compare;
  compare.material = sim / "truth/material.exr";
  {
    const int step = steps.next();
    std::printf("\n[%d/%d] relight the ground truth (the simulator's material) under the same lights\n", step,
                steps.total());
    const auto t0 = std::chrono::steady_clock::now();
    const core::Material fitted = core::ReadMaterial(material);
    const std::array<int, 4> box = MaskBox(fitted);
    int i = 0;
    for (const auto& [label, l] : lights) {
      const fs::path png = sim / "truth" / ("relit_" + std::to_string(i) + ".png");
      const std::vector<std::string> argv = {photorig, "render",    compare.material.string(), "--light", l,
                                             "-o",     png.string()};
      std::printf("  $ %s\n", core::ShellJoin(argv).c_str());
      steps.Record(argv);
      if (core::Wait(core::Spawn(argv)) != 0) core::ThrowErrno("render failed: " + core::ShellJoin(argv), EIO);
      // Cropped to the fit's sample box, as the fit page crops its relit views.
      const fs::path cropped = out / ("truth_relit_" + std::to_string(i++) + ".png");
      CropPng(png, cropped, box, fitted);
      compare.previews.push_back({label, cropped});
    }
    steps.Note("relight the ground truth",
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  // Both on the calibration's sample mask (the pixels the fit saw; the truth's own mask is
  // the slightly larger true footprint).
  const fs::path fit_eval = out / "material.eval.json", truth_eval = out / "truth.eval.json";
  const fs::path sample_mask = capture / "sample_mask.png";
  std::vector<std::string> mask_option;
  if (fs::exists(sample_mask)) mask_option = {"--mask", sample_mask.string()};
  auto eval = [&](const fs::path& m, const fs::path& json) {
    std::vector<std::string> argv = {photorig, "eval", m.string(), capture.string(), "--report", json.string()};
    argv.insert(argv.end(), mask_option.begin(), mask_option.end());
    return argv;
  };
  steps.Run("score the fit on every light", eval(material, fit_eval));
  steps.Run("score the ground truth the same way", eval(compare.material, truth_eval));
  compare.fit_eval = ReadJsonOr(fit_eval);
  compare.truth_eval = ReadJsonOr(truth_eval);
  WriteIndex(o, out, steps, capture, report, sim / "truth", previews, compare);

  std::printf("\nphotorig demo: done in %.1f s.\n", steps.Elapsed());
  std::printf("  report        %s\n", (out / "index.html").c_str());
  std::printf("  capture set   %s\n", capture.c_str());
  std::printf("  calibration   %s\n", (capture / "calibration.json").c_str());
  std::printf("  material      %s\n", material.c_str());
  std::printf("  fit report    %s\n", report.c_str());
  std::printf("  ground truth  %s\n", (sim / "truth").c_str());
  std::printf("  compare       %s eval %s %s\n", photorig.c_str(), compare.material.c_str(), capture.c_str());
  std::printf("  relight it    %s view %s %s\n", photorig.c_str(), material.c_str(), capture.c_str());
  const char* display = std::getenv("DISPLAY");
  if (o.view && display != nullptr && *display != '\0' && isatty(STDIN_FILENO)) {
    std::printf("\nOpening the viewer (close its window to finish).\n");
    core::Wait(core::Spawn({photorig, "view", material.string(), capture.string()}));
  }
}

}  // namespace

void RegisterDemo(CLI::App& app) {
  auto o = std::make_shared<DemoOptions>();
  CLI::App* sub = app.add_subcommand("demo", "run the whole pipeline on the bundled default rig (no hardware)");
  sub->add_option("-o,--output,--out", o->out, "output folder (a previous demo's output there is replaced)")
      ->capture_default_str();
  sub->add_option("--rig", o->rig, "rig description: a bundled name or a YAML file")->capture_default_str();
  sub->add_option("--seed", o->seed, "simulator seed")->capture_default_str();
  sub->add_option("--holdout", o->holdout, "hold out every K-th light from the fit")
      ->capture_default_str()
      ->check(InRange(2, 1000));
  sub->add_option("--model", o->model, "model to fit (auto chooses)")->capture_default_str();
  sub->add_flag_callback(
      "--no-view", [o] { o->view = false; }, "do not open the viewer at the end");
  sub->callback([o] { RunDemo(*o); });
}

}  // namespace photorig::cli
