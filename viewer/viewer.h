#pragma once
// photorig::viewer — real-time relighting of a fitted material (the paper's section 4,
// equation 5, and every other model the fit writes) with GLFW + OpenGL 3.3 core, and the
// offscreen snapshot that `photorig view --snapshot` and the parity tests use.
// docs/viewer.md is the user guide (controls, modes, performance).

#include <array>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/image.h"
#include "core/material.h"
#include "viewer/renderer.h"

namespace photorig::core {
struct Dataset;
}

namespace photorig::viewer {

// No OpenGL 3.3 context could be created (no display and no EGL driver, ...); what() gives
// each way tried and why it failed.
class GlUnavailable : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// --- snapshot ----------------------------------------------------------------------------------

struct SnapshotOptions {
  std::filesystem::path output;  // .png (8-bit display values) or .exr/.tif (float display values)
  RenderSettings render;         // light, view, mode, geometry, exposure, tone map, ...
  int width = 0;                 // 0: the material's width (plane) or 512 (sphere)
  int height = 0;                // 0: the material's height (plane) or 512 (sphere)
  TexturePrecision precision = TexturePrecision::kFloat;
  // kFloat: display values as floats. kSrgb8: the 8-bit sRGB target the interactive viewer
  // draws to (encoded on store, see RenderSettings::framebuffer_srgb), read back as codes / 255.
  TargetFormat target = TargetFormat::kFloat;
  int max_texture_size = 0;  // 0: GL_MAX_TEXTURE_SIZE; a smaller value forces downsampling
  // A dataset for DisplayMode::kPhoto / kError (the nearest captured photo is used).
  std::optional<std::filesystem::path> dataset;
  bool IsValid(std::string* why) const;
};

struct SnapshotSummary {
  bool ok = false;          // false: not run
  std::string gl_renderer;  // GL_RENDERER of the context used
  std::string gl_backend;   // how the context was made: "EGL surfaceless" or "GLFW"
  std::string shader;       // the shader specialisation (ShaderKey::ToString)
  int width = 0, height = 0;
  int downsample = 1;                 // > 1 when the material exceeded the texture limit
  int photo_index = -1;               // nearest photo used (kPhoto / kError)
  double milliseconds = 0;            // draw + read back
  std::vector<std::string> messages;  // warnings (downsampling, ...)
  std::string BriefReport() const;
};

// Renders one frame offscreen and writes it. Throws core::InputError for bad files and
// options, GlUnavailable when no GL 3.3 context can be created (EGL surfaceless and GLFW both
// tried, viewer/gl_context.h), ShaderError on shader or GL errors.
SnapshotSummary Snapshot(const core::Material& material, const SnapshotOptions& options);

// Renders to an image without writing it (same rules as Snapshot; tests and benchmarks).
core::Image RenderOffscreen(const core::Material& material, const SnapshotOptions& options,
                            SnapshotSummary* summary = nullptr);

// --- nearest captured photo --------------------------------------------------------------------

struct NearestPhoto {
  int index = -1;            // in dataset order
  double angle_degrees = 0;  // between the requested light and the photo's
  core::Image image;         // linear RGB, × exposure scale, ÷ the light's RGB intensity
};
// The photo whose light is closest in angle to `light` (dataset sample frame).
NearestPhoto LoadNearestPhoto(const core::Dataset& dataset, const std::array<float, 3>& light);
int NearestLight(const core::Dataset& dataset, const std::array<float, 3>& light, double* angle_degrees);

// --- interactive -------------------------------------------------------------------------------

struct ViewerOptions {
  int width = 1280;  // window size, screen pixels
  int height = 800;
  RenderSettings initial;  // starting light, view, mode, ...
  TexturePrecision precision = TexturePrecision::kHalf;
  std::optional<std::filesystem::path> dataset;  // enables side-by-side photo and error modes
  bool vsync = true;
  bool overlay = true;         // the status lines and the pane labels (key I)
  bool help = false;           // the keys overlay (key H or ?)
  bool zoom_to_sample = true;  // start zoomed to the sample mask's bounding box (key Z; X: whole frame)
  int max_frames = 0;          // > 0: close after that many frames (scripts, tests)
  // Keys applied before the first frame, as if pressed (scripts, tests), comma-separated: a
  // character ("z", "?", "+", "]") or a name (left, right, up, down, pageup, pagedown, escape),
  // optionally prefixed "shift+" or "ctrl+". ParseKeys checks them.
  std::string keys;
  // Writes the last frame's window contents here (8-bit PNG of the displayed codes).
  std::optional<std::filesystem::path> screenshot;
  bool IsValid(std::string* why) const;
};

struct ViewSummary {
  bool ok = false;
  int frames = 0;
  double mean_frame_ms = 0;
  std::string gl_renderer;
  // The last frame: each pane and the material's rectangle in it (x, y, width, height, window
  // pixels, origin top left; the rectangle reaches past its pane when zoomed in), the zoom (1:
  // the whole material fits the pane) and the keys overlay's box (all 0 when hidden).
  std::vector<std::array<int, 4>> panes, material_rects;
  double zoom = 1;
  std::array<int, 4> help_box = {0, 0, 0, 0};
  std::string BriefReport() const;
};

// A key of ViewerOptions::keys: GLFW key code and modifier bits; key 0 with codepoint '?'
// for the '?' character (typed, not a key).
struct ScriptedKey {
  int key = 0;
  int mods = 0;
  unsigned codepoint = 0;
};
// Parses ViewerOptions::keys; InputError naming the bad token and the accepted forms.
std::vector<ScriptedKey> ParseKeys(const std::string& keys);

// The keys overlay's lines (also `photorig view --help`'s footer source, docs/viewer.md).
const std::vector<std::string>& KeyHelpLines();

// Opens the window and runs until it is closed (or max_frames). Controls: docs/viewer.md.
ViewSummary RunViewer(const core::Material& material, const ViewerOptions& options);

// --- benchmark ---------------------------------------------------------------------------------

struct FrameBenchOptions {
  int width = 1920;
  int height = 1080;
  int frames = 120;  // timed frames (the light moves every frame)
  int warmup = 10;
  Geometry geometry = Geometry::kPlane;
  TexturePrecision precision = TexturePrecision::kHalf;
  bool swap = false;  // draw to the window and swap buffers (else an offscreen target + glFinish)
  // The straightforward shader, for comparison: everything per pixel (H, f_r, bases), RGBA16F
  // maps (precision is ignored), sRGB pow in the shader, every viewport pixel shaded.
  bool naive = false;
  bool srgb = true;                    // false: skip the sRGB encoding (to measure its share)
  bool framebuffer_srgb = true;        // RenderSettings::framebuffer_srgb (sRGB target)
  bool shade_at_material_size = true;  // RenderSettings::shade_at_material_size
  bool IsValid(std::string* why) const;
};

struct FrameBenchSummary {
  bool ok = false;
  double fps = 0;      // wall clock: frames / elapsed seconds
  double mean_ms = 0;  // wall-clock milliseconds per frame
  // CPU time of the whole process (every llvmpipe thread) per frame, and the frame rate that
  // would give on `cores` otherwise idle cores (a load-independent figure on a shared machine).
  double cpu_ms = 0;
  int cores = 1;
  double fps_idle_estimate = 0;
  std::string gl_renderer;
  std::string shader;
  std::string BriefReport() const;
};

FrameBenchSummary BenchmarkFrames(const core::Material& material, const FrameBenchOptions& options);

}  // namespace photorig::viewer
