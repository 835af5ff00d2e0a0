// photorig view MATERIAL [DATASET]: real-time relighting, or --snapshot for an offscreen frame.
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <map>
#include <sstream>

#include "cli/commands.h"
#include "cli/validators.h"
#include "cli/vector_option.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/log.h"
#include "core/material.h"
#include "fit/export/export.h"
#include "fit/models.h"
#include "viewer/viewer.h"

namespace photorig::cli {
namespace {

struct ViewArgs {
  std::string material;
  std::string dataset;
  std::string snapshot;
  std::string light = "0,0,1";
  std::string view;
  std::string size;
  std::string window = "1280x800";
  std::string mode = "full";
  std::string geometry = "plane";
  std::string tone = "clamp";
  std::string precision;
  float exposure = 0.0f;
  float residual_gain = 1.0f;
  float error_gain = 4.0f;
  int max_texture_size = 0;
  int frames = 0;
  bool no_vsync = false;
  bool no_overlay = false;
  bool show_keys = false;
  std::string zoom = "sample";
  std::string keys;
  std::string screenshot;
};

void ParseSize(const std::string& text, const std::string& option, int* w, int* h) {
  const auto x = text.find('x');
  try {
    if (x == std::string::npos) throw std::invalid_argument(text);
    std::size_t a = 0, b = 0;
    *w = std::stoi(text.substr(0, x), &a);
    *h = std::stoi(text.substr(x + 1), &b);
    if (a != x || b != text.size() - x - 1 || *w < 1 || *h < 1) throw std::invalid_argument(text);
  } catch (const std::exception&) {
    throw core::InputError(core::InputLocation{"", 0, 0, option},
                           "expected WxH with positive integers, got '" + text + "'");
  }
}

template <typename E>
E ParseEnum(const std::string& text, const std::string& option, const std::map<std::string, E>& names) {
  auto it = names.find(text);
  if (it != names.end()) return it->second;
  std::string list;
  for (const auto& [k, v] : names) list += (list.empty() ? "" : ", ") + k;
  throw core::InputError(core::InputLocation{"", 0, 0, option}, "expected one of " + list + ", got '" + text + "'");
}

void Run(const ViewArgs& a) {
  using namespace photorig::viewer;
  // A display-valued material (a web/.ptm/.rti read back, a fit of 8-bit codes: params
  // "encoding": "srgb") is decoded by the shaders, as fit::Reconstructor decodes it.
  const core::Material material = fit::exporter::OpenAnyMaterial(a.material);
  RenderSettings settings;
  settings.light = ParseDirection(a.light, "--light");
  if (!a.view.empty()) settings.view = ParseDirection(a.view, "--view");
  settings.mode = ParseEnum<DisplayMode>(a.mode, "--mode",
                                         {{"full", DisplayMode::kFull},
                                          {"phong", DisplayMode::kPhong},
                                          {"residual", DisplayMode::kResidual},
                                          {"normals", DisplayMode::kNormals},
                                          {"photo", DisplayMode::kPhoto},
                                          {"error", DisplayMode::kError}});
  settings.geometry =
      ParseEnum<Geometry>(a.geometry, "--geometry", {{"plane", Geometry::kPlane}, {"sphere", Geometry::kSphere}});
  settings.tone = ParseEnum<ToneMap>(
      a.tone, "--tone", {{"clamp", ToneMap::kClamp}, {"reinhard", ToneMap::kReinhard}, {"aces", ToneMap::kAces}});
  settings.exposure_ev = a.exposure;
  settings.residual_gain = a.residual_gain;
  settings.error_gain = a.error_gain;
  const std::map<std::string, TexturePrecision> precisions = {{"half", TexturePrecision::kHalf},
                                                              {"float", TexturePrecision::kFloat},
                                                              {"quantised", TexturePrecision::kQuantised}};
  std::optional<std::filesystem::path> dataset;
  if (!a.dataset.empty()) dataset = a.dataset;

  if (!a.snapshot.empty()) {
    CheckOutputs({{"--snapshot", a.snapshot}}, {a.material});
    SnapshotOptions options;
    options.output = a.snapshot;
    options.render = settings;
    if (!a.size.empty()) ParseSize(a.size, "--size", &options.width, &options.height);
    if (!a.precision.empty()) options.precision = ParseEnum(a.precision, "--precision", precisions);
    options.max_texture_size = a.max_texture_size;
    options.dataset = dataset;
    std::string why;
    if (!options.IsValid(&why)) throw core::InputError(core::InputLocation{"", 0, 0, "--snapshot"}, why);
    try {
      const SnapshotSummary summary = Snapshot(material, options);
      for (const auto& m : summary.messages) std::cerr << "photorig view: " << m << "\n";
      std::cout << "wrote " << a.snapshot << ": " << summary.BriefReport() << "\n";
      return;
    } catch (const GlUnavailable& e) {
      // Neither Mesa's EGL surfaceless platform nor a (hidden) window gave a context. The
      // full relighting on the plane is the CPU reconstruction `photorig render` writes (the
      // same formula; tests/viewer holds the GL path to it); the other modes need GL.
      if (settings.mode != DisplayMode::kFull || settings.geometry != Geometry::kPlane || !a.size.empty())
        throw core::InputError(core::InputLocation{"", 0, 0, "--snapshot"},
                               std::string(e.what()) +
                                   "; without OpenGL only --mode full on the plane at the material's size falls back "
                                   "to the CPU renderer (install Mesa's libegl-mesa0 and libgl1-mesa-dri, or run "
                                   "under `xvfb-run -a`)");
      PHOTORIG_LOG(kWarning) << e.what()
                             << "; rendering the snapshot on the CPU instead, as `photorig render` does (tone map "
                                "clamp, the same image within 1/255)";
    }
    const fit::Reconstructor recon(material);
    std::optional<Eigen::Vector3f> view;
    if (settings.view)
      view = Eigen::Vector3f((*settings.view)[0], (*settings.view)[1], (*settings.view)[2]).normalized();
    core::Image image =
        recon.Render(Eigen::Vector3f(settings.light[0], settings.light[1], settings.light[2]).normalized(), view);
    const float gain = std::exp2(a.exposure);
    for (std::size_t i = 0; i < image.size(); ++i) image.data()[i] *= gain;
    core::WriteOptions wo;
    wo.bits = std::filesystem::path(a.snapshot).extension() == ".exr" ? 32 : 8;
    if (wo.bits == 8) wo.encode = core::WriteOptions::Encode::kSrgb;
    core::WriteImage(a.snapshot, image.view(), wo);
    std::cout << "wrote " << a.snapshot << ": CPU rendering " << image.width() << "x" << image.height()
              << " (no OpenGL context)\n";
    return;
  }
  ViewerOptions options;
  options.initial = settings;
  ParseSize(a.window, "--window", &options.width, &options.height);
  if (!a.precision.empty()) options.precision = ParseEnum(a.precision, "--precision", precisions);
  options.dataset = dataset;
  options.vsync = !a.no_vsync;
  options.overlay = !a.no_overlay;
  options.help = a.show_keys;
  options.zoom_to_sample = ParseEnum<bool>(a.zoom, "--zoom", {{"sample", true}, {"frame", false}});
  options.keys = a.keys;
  ParseKeys(a.keys);  // a bad key is an error before the window opens
  if (!a.screenshot.empty()) {
    if (a.frames == 0)
      throw core::InputError(core::InputLocation{"", 0, 0, "--screenshot"},
                             "needs --frames N (the screenshot is the last frame's)");
    CheckOutputs({{"--screenshot", a.screenshot}}, {a.material});
    options.screenshot = a.screenshot;
  }
  options.max_frames = a.frames;
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError(core::InputLocation{"", 0, 0, "--window"}, why);
  ViewSummary summary;
  try {
    summary = RunViewer(material, options);
  } catch (const GlUnavailable& e) {
    throw GlUnavailable(std::string(e.what()) + "; the window needs a display (`--snapshot FILE` does not)");
  }
  std::cout << summary.BriefReport() << "\n";
}

}  // namespace

void RegisterView(CLI::App& app) {
  auto args = std::make_shared<ViewArgs>();
  CLI::App* sub =
      app.add_subcommand("view", "relight a material in real time (GLFW + OpenGL 3.3), or --snapshot to a PNG");
  std::string footer = "Keys (on screen with H or ?):\n";
  for (std::size_t i = 1; i < viewer::KeyHelpLines().size(); ++i) {
    std::string line = viewer::KeyHelpLines()[i];
    for (char& c : line) c = char(std::tolower(static_cast<unsigned char>(c)));
    footer += "  " + line + "\n";
  }
  footer +=
      "--snapshot renders offscreen: through EGL without a display (Mesa's surfaceless platform), else a\n"
      "hidden window; where no OpenGL 3.3 context can be made, --mode full on the plane falls back to the CPU\n"
      "renderer (as `photorig render`) and says so. See docs/viewer.md.";
  sub->footer(footer);
  sub->add_option("material", args->material, "material .exr written by `photorig fit`")->required();
  sub->add_option("dataset", args->dataset, "the captured dataset (enables side-by-side photo and error modes)");
  sub->add_option("--snapshot", args->snapshot, "render one frame offscreen to this .png (or .exr) and exit");
  AddDirectionOption(sub, "--light", &args->light, "light direction, normalised")->capture_default_str();
  AddDirectionOption(sub, "--view", &args->view, "view direction (default: the material's)");
  sub->add_option("--size", args->size, "snapshot size WxH (default: the material's size; 512x512 for a sphere)");
  sub->add_option("--window", args->window, "window size WxH")->capture_default_str();
  sub->add_option("--mode", args->mode, "full | phong | residual | normals | photo | error")->capture_default_str();
  sub->add_option("--geometry", args->geometry, "plane | sphere")->capture_default_str();
  sub->add_option("--tone", args->tone, "tone map: clamp | reinhard | aces")->capture_default_str();
  sub->add_option("--exposure", args->exposure, "exposure in stops (EV)")->capture_default_str()->check(Finite(64));
  sub->add_option("--residual-gain", args->residual_gain, "residual mode: 0.5 + gain * s.H")
      ->capture_default_str()
      ->check(Finite(1e6));
  sub->add_option("--error-gain", args->error_gain, "error mode: |render - photo| * gain")
      ->capture_default_str()
      ->check(NonNegative(1e6));
  sub->add_option("--precision", args->precision,
                  "texture precision half | float | quantised (14-bit, one fetch per 9 coefficients; default: float "
                  "for --snapshot, half interactive)");
  sub->add_option("--max-texture-size", args->max_texture_size,
                  "cap the texture size below GL_MAX_TEXTURE_SIZE (0 = GL's)")
      ->check(InRange(0, 65536));
  sub->add_option("--frames", args->frames, "interactive: close after this many frames (0 = run until closed)")
      ->check(InRange(0, 1e9));
  sub->add_flag("--no-vsync", args->no_vsync, "interactive: do not wait for vertical sync");
  sub->add_flag("--no-overlay", args->no_overlay,
                "interactive: start with the info lines and pane labels hidden (key I)");
  sub->add_flag("--show-keys", args->show_keys, "interactive: start with the keys shown (key H or ?)");
  sub->add_option("--zoom", args->zoom,
                  "interactive: start zoomed to the sample mask, or the whole frame: sample | frame")
      ->capture_default_str();
  sub->add_option("--keys", args->keys,
                  "interactive: keys pressed before the first frame, comma-separated (e.g. z,h or shift+left)");
  sub->add_option("--screenshot", args->screenshot, "interactive: write the last frame (with --frames) to this .png");
  sub->callback([args] { Run(*args); });
}

}  // namespace photorig::cli
