// photorig simulate RIG.yaml -o OUT [--material NAME|FILE] [--seed N]: renders a capture of a
// rig with a known answer — a capture set, the recorded device sequence and the ground truth
// (docs/simulator.md).
#include "sim/simulate.h"

#include <iostream>
#include <memory>

#include "cli/commands.h"
#include "cli/validators.h"
#include "core/error.h"
#include "rig-config/rig.h"
#include "sim/diy.h"

namespace photorig::cli {
namespace {

struct SimulateArgs {
  std::string rig = rigconfig::kDefaultRigName;
  std::string out;
  std::string material = "textured";
  uint64_t seed = 1;
  int threads = 0;
  bool exact = false;
  bool no_noise = false;
  bool no_recording = false;
  int supersampling = 4;
  int board_views = sim::SimulateOptions().board_views.count;
  bool diy = false;
  double diy_scale = 1.0;
  std::vector<int> diy_hide;
  bool diy_glass = false;
  double diy_background = sim::DiyOptions().background_albedo;
};

void Run(const SimulateArgs& a) {
  CheckOutputFolder(a.out, "-o");
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled(a.rig);
  sim::SimulateOptions o;
  o.scene.seed = a.seed;
  o.scene.threads = a.threads;
  o.scene.supersampling = a.supersampling;
  o.scene.material = sim::LoadMaterialSpec(a.material);
  if (a.exact) {
    o.scene.intrinsics_sigma = 0;
    o.scene.pose_sigma_mm = 0;
    o.scene.pose_sigma_deg = 0;
    o.scene.led_position_sigma_mm = 0;
    o.scene.led_intensity_sigma = 0;
  }
  if (a.diy) {
    sim::DiyOptions d;
    d.scene = o.scene;
    d.noise = !a.no_noise;
    d.scale = a.diy_scale;
    d.hide_frames = a.diy_hide;
    d.glass_spheres = a.diy_glass;
    d.background_albedo = a.diy_background;
    std::cout << sim::SimulateDiy(rig, d, a.out).BriefReport() << "\n";
    return;
  }
  o.sensor.noise = !a.no_noise;
  o.write_recording = !a.no_recording;
  o.board_views.count = a.board_views;
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError(core::InputLocation{"", 0, 0, "options"}, why);
  const sim::SimulateSummary s = sim::Simulate(rig, o, a.out);
  std::cout << s.BriefReport() << "\n";
}

}  // namespace

void RegisterSimulate(CLI::App& app) {
  auto args = std::make_shared<SimulateArgs>();
  CLI::App* sub = app.add_subcommand(
      "simulate",
      "simulate a capture of a rig with known ground truth: OUT/capture (a capture set), OUT/recording (the "
      "frames and GPIO events the devices would deliver) and OUT/truth");
  sub->add_option("rig", args->rig, "rig description (YAML) or a bundled rig: arc-8, dome-24 (default), dome-40");
  sub->add_option("-o,--output,--out", args->out, "output folder (created)")->required();
  sub->add_option("--material", args->material,
                  "material preset (textured, matte, glossy, flat) or a JSON file with its fields")
      ->capture_default_str();
  sub->add_option("--seed", args->seed, "random seed: the same seed gives the same bytes")->capture_default_str();
  sub->add_option("--threads", args->threads, "render threads (0 = all cores)")
      ->capture_default_str()
      ->check(Threads());
  sub->add_option("--supersampling", args->supersampling,
                  "n x n samples per board pixel, 1..16 (sphere pixels always get 8 x 8)")
      ->capture_default_str()
      ->check(InRange(1, 16));
  sub->add_flag("--exact", args->exact, "the truth equals the rig description (no pose/LED/intrinsics errors)");
  sub->add_flag("--no-noise", args->no_noise, "no shot or read noise (quantisation and black level stay)");
  sub->add_flag("--no-recording", args->no_recording, "skip OUT/recording (capture set and truth only)");
  sub->add_option("--board-views", args->board_views,
                  "hand-held board views for the intrinsics (capture-set states board_view00..; 0 = none)")
      ->capture_default_str()
      ->check(InRange(0, 100));
  sub->add_flag("--diy", args->diy,
                "a DIY dome's folder instead: OUT/images/*.jpg (EXIF focal length, spheres in view, no board) + "
                "OUT/truth");
  sub->add_option("--diy-scale", args->diy_scale, "--diy: frame size and focal length x this")->capture_default_str();
  sub->add_option("--diy-hide", args->diy_hide, "--diy: frames whose highlight on sphere 0 is hidden (LED indices)")
      ->delimiter(',');
  sub->add_flag("--diy-glass", args->diy_glass,
                "--diy: black glass spheres (Fresnel reflectance) that mirror the lit plane and shadow it");
  sub->add_option("--diy-background", args->diy_background, "--diy: albedo of the plane around the sample, [0, 1]")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  sub->callback([args] { Run(*args); });
}

}  // namespace photorig::cli
