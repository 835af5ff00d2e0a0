#include "viewer/viewer.h"

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <epoxy/gl.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <iomanip>
#include <map>
#include <sstream>
#include <thread>

#include "core/dataset.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/log.h"
#include "viewer/font.h"
#include "viewer/gl_context.h"
#include "viewer/gl_texture.h"

namespace photorig::viewer {
namespace {

constexpr double kRadToDeg = 57.29577951308232;

struct Rect {
  int x = 0, y = 0, width = 0, height = 0;
};

// The largest rectangle of the content's aspect ratio centred in `area` (GL coordinates).
Rect FitRect(int content_w, int content_h, const Rect& area) {
  const double scale = std::min(double(area.width) / content_w, double(area.height) / content_h);
  Rect r;
  r.width = std::max(1, int(std::lround(content_w * scale)));
  r.height = std::max(1, int(std::lround(content_h * scale)));
  r.x = area.x + (area.width - r.width) / 2;
  r.y = area.y + (area.height - r.height) / 2;
  return r;
}

std::array<float, 3> Normalized(std::array<float, 3> v) {
  const float n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  if (n > 0) v = {v[0] / n, v[1] / n, v[2] / n};
  return v;
}

// Cursor → a direction on the upper hemisphere (x right, y up, z toward the viewer).
std::array<float, 3> HemisphereFromCursor(double cx, double cy, int width, int height) {
  const double radius = 0.5 * std::min(width, height);
  double x = (cx - 0.5 * width) / radius, y = (0.5 * height - cy) / radius;
  double r2 = x * x + y * y;
  if (r2 > 0.999) {
    const double s = std::sqrt(0.999 / r2);
    x *= s, y *= s, r2 = 0.999;
  }
  return {float(x), float(y), float(std::sqrt(1.0 - r2))};
}

// Moves a direction by azimuth / elevation steps (degrees), keeping it above the horizon.
std::array<float, 3> Nudge(const std::array<float, 3>& d, double d_azimuth, double d_elevation) {
  double el = std::asin(std::clamp(double(d[2]), -1.0, 1.0)) * kRadToDeg;
  double az = std::atan2(double(d[1]), double(d[0])) * kRadToDeg;
  el = std::clamp(el + d_elevation, 1.0, 90.0);
  az += d_azimuth;
  const double e = el / kRadToDeg, a = az / kRadToDeg;
  return {float(std::cos(e) * std::cos(a)), float(std::cos(e) * std::sin(a)), float(std::sin(e))};
}

std::string FormatDirection(const std::array<float, 3>& d) {
  std::ostringstream s;
  // Rounded to 2 decimals first, so that -0.001 prints as 0.00, not -0.00.
  auto r = [](float v) { return std::round(v * 100.0f) / 100.0f + 0.0f; };
  s << std::fixed << std::setprecision(2) << r(d[0]) << " " << r(d[1]) << " " << r(d[2]);
  const double el = std::asin(std::clamp(double(d[2]), -1.0, 1.0)) * kRadToDeg;
  const double az = std::atan2(double(d[1]), double(d[0])) * kRadToDeg;
  s << std::setprecision(0) << " (EL " << el << " AZ " << az << ")";
  return s.str();
}

// The overlay: lines of text in the bitmap font over a translucent box, top left.
class Overlay {
 public:
  Overlay() {
    program_ = BuildProgram(TextVertexShader(), TextFragmentShader(), "overlay text");
    viewport_loc_ = glGetUniformLocation(program_, "u_viewport");
    font_loc_ = glGetUniformLocation(program_, "u_font");
    const FontAtlas atlas = BuildFontAtlas();
    atlas_w_ = atlas.width;
    atlas_h_ = atlas.height;
    TextureSpec spec;
    spec.width = atlas.width, spec.height = atlas.height;
    spec.internal_format = GL_R8, spec.format = GL_RED, spec.data = atlas.pixels.data();
    font_ = UploadTexture(spec);
    glGenVertexArrays(1, &vao_);
    glGenBuffers(1, &vbo_);
    glBindVertexArray(vao_);
    glBindBuffer(GL_ARRAY_BUFFER, vbo_);
    glEnableVertexAttribArray(0);
    glEnableVertexAttribArray(1);
    glEnableVertexAttribArray(2);
    glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, 8 * sizeof(float), reinterpret_cast<void*>(0));
    glVertexAttribPointer(1, 2, GL_FLOAT, GL_FALSE, 8 * sizeof(float), reinterpret_cast<void*>(2 * sizeof(float)));
    glVertexAttribPointer(2, 4, GL_FLOAT, GL_FALSE, 8 * sizeof(float), reinterpret_cast<void*>(4 * sizeof(float)));
    glBindVertexArray(0);
  }
  ~Overlay() {
    glDeleteProgram(program_);
    glDeleteTextures(1, &font_);
    glDeleteBuffers(1, &vbo_);
    glDeleteVertexArrays(1, &vao_);
  }
  Overlay(const Overlay&) = delete;
  Overlay& operator=(const Overlay&) = delete;

  // A box of text lines whose top-left corner is at (x, y): window pixels, origin top left.
  struct Box {
    std::vector<std::string> lines;
    int x = 0, y = 0;
  };
  // The size of a box of these lines at this scale.
  static std::array<int, 2> Size(const std::vector<std::string>& lines, int scale) {
    std::size_t longest = 0;
    for (const auto& l : lines) longest = std::max(longest, l.size());
    const int pad = 4 * scale;
    return {int(longest) * kCellWidth * scale + 2 * pad, int(lines.size()) * kCellHeight * scale + 2 * pad};
  }

  void Draw(const std::vector<Box>& boxes, int viewport_w, int viewport_h, int scale) {
    std::vector<float> v;
    auto quad = [&](float x0, float y0, float x1, float y1, float u0, float v0, float u1, float v1, float a) {
      const float c[4] = {1.0f, 1.0f, 1.0f, a};
      const float bg[4] = {0.0f, 0.0f, 0.0f, a};
      const float* col = u0 < 0 ? bg : c;
      const float corners[6][4] = {{x0, y0, u0, v0}, {x1, y0, u1, v0}, {x0, y1, u0, v1},
                                   {x1, y0, u1, v0}, {x1, y1, u1, v1}, {x0, y1, u0, v1}};
      for (const auto& k : corners) v.insert(v.end(), {k[0], k[1], k[2], k[3], col[0], col[1], col[2], col[3]});
    };
    const float pad = 4.0f * scale;
    for (const Box& box : boxes) {
      const auto size = Size(box.lines, scale);
      const float bx = float(box.x), by = float(box.y);
      quad(bx, by, bx + size[0], by + size[1], -1, -1, -1, -1, 0.6f);
      for (std::size_t row = 0; row < box.lines.size(); ++row) {
        for (std::size_t i = 0; i < box.lines[row].size(); ++i) {
          int cc = 0, cr = 0;
          AtlasCell(box.lines[row][i], &cc, &cr);
          const float x0 = bx + pad + i * kCellWidth * scale, y0 = by + pad + row * kCellHeight * scale;
          const float u0 = float(cc * kCellWidth) / atlas_w_, v0 = float(cr * kCellHeight) / atlas_h_;
          const float u1 = float((cc + 1) * kCellWidth) / atlas_w_, v1 = float((cr + 1) * kCellHeight) / atlas_h_;
          quad(x0, y0, x0 + kCellWidth * scale, y0 + kCellHeight * scale, u0, v0, u1, v1, 1.0f);
        }
      }
    }
    glViewport(0, 0, viewport_w, viewport_h);
    glEnable(GL_BLEND);
    glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
    glUseProgram(program_);
    glUniform2f(viewport_loc_, float(viewport_w), float(viewport_h));
    glUniform1i(font_loc_, 0);
    glActiveTexture(GL_TEXTURE0);
    glBindTexture(GL_TEXTURE_2D, font_);
    glBindVertexArray(vao_);
    glBindBuffer(GL_ARRAY_BUFFER, vbo_);
    glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(v.size() * sizeof(float)), v.data(), GL_STREAM_DRAW);
    glDrawArrays(GL_TRIANGLES, 0, GLsizei(v.size() / 8));
    glBindVertexArray(0);
    glDisable(GL_BLEND);
  }

 private:
  GLuint program_ = 0, font_ = 0, vao_ = 0, vbo_ = 0;
  GLint viewport_loc_ = -1, font_loc_ = -1;
  int atlas_w_ = 1, atlas_h_ = 1;
};

std::unique_ptr<GlContext> RequireContext(const GlContextOptions& options) {
  std::string why;
  auto context = GlContext::Create(options, &why);
  if (!context) throw GlUnavailable("no OpenGL 3.3 context: " + why);
  return context;
}

// One hidden context for every offscreen render of the process (creating a context costs far
// more than a small render). Not thread-safe: GL contexts are current per thread anyway.
GlContext& OffscreenContext() {
  static std::unique_ptr<GlContext> context;
  if (!context) {
    GlContextOptions gl;
    gl.width = 16;
    gl.height = 16;
    context = RequireContext(gl);
  }
  context->MakeCurrent();
  return *context;
}

PackedMaterial PackForContext(const core::Material& material, const GlContext& context, int max_texture_size,
                              std::vector<std::string>* messages) {
  PackOptions pack;
  pack.max_texture_size = context.max_texture_size() > 0 ? context.max_texture_size() : 16384;
  if (max_texture_size > 0) pack.max_texture_size = std::min(pack.max_texture_size, max_texture_size);
  PackSummary summary;
  PackedMaterial packed = PackMaterial(material, pack, &summary);
  if (!summary.message.empty()) {
    PHOTORIG_LOG(kWarning) << material.source.string() << ": " << summary.message;
    if (messages) messages->push_back(summary.message);
  }
  return packed;
}

}  // namespace

// --- snapshot ----------------------------------------------------------------------------------

bool SnapshotOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (width < 0 || height < 0)
    return fail("snapshot size must be positive (got " + std::to_string(width) + "x" + std::to_string(height) + ")");
  if (width > 16384 || height > 16384) return fail("snapshot size must be at most 16384x16384");
  const auto& l = render.light;
  if (!(std::isfinite(l[0]) && std::isfinite(l[1]) && std::isfinite(l[2])) ||
      l[0] * l[0] + l[1] * l[1] + l[2] * l[2] < 1e-12f)
    return fail("light must be a finite non-zero vector");
  if (render.view) {
    const auto& v = *render.view;
    if (!(std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2])) ||
        v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < 1e-12f)
      return fail("view must be a finite non-zero vector");
  }
  if (!std::isfinite(render.exposure_ev) || std::abs(render.exposure_ev) > 30)
    return fail("exposure must be within ±30 EV");
  if ((render.mode == DisplayMode::kPhoto || render.mode == DisplayMode::kError) && !dataset)
    return fail(std::string("mode '") + ToString(render.mode) + "' needs a dataset");
  if (max_texture_size < 0) return fail("max_texture_size must be >= 0");
  return true;
}

std::string SnapshotSummary::BriefReport() const {
  if (!ok) return "snapshot not run";
  std::ostringstream s;
  s << width << "x" << height << " on " << gl_renderer << " via " << gl_backend << " [" << shader << "] in "
    << std::fixed << std::setprecision(1) << milliseconds << " ms";
  if (downsample > 1) s << ", material downsampled by " << downsample;
  if (photo_index >= 0) s << ", photo #" << photo_index;
  return s.str();
}

int NearestLight(const core::Dataset& dataset, const std::array<float, 3>& light, double* angle_degrees) {
  const auto l = Normalized(light);
  int best = -1;
  double best_dot = -2;
  for (int k = 0; k < dataset.lights.size(); ++k) {
    const auto& d = dataset.lights.lights[k].direction_in_sample;
    const double dot = d.x() * l[0] + d.y() * l[1] + d.z() * l[2];
    if (dot > best_dot) best_dot = dot, best = k;
  }
  if (angle_degrees) *angle_degrees = std::acos(std::clamp(best_dot, -1.0, 1.0)) * kRadToDeg;
  return best;
}

NearestPhoto LoadNearestPhoto(const core::Dataset& dataset, const std::array<float, 3>& light) {
  NearestPhoto out;
  out.index = NearestLight(dataset, light, &out.angle_degrees);
  if (out.index < 0) core::ThrowInput(dataset.descriptor, 0, "dataset has no lights");
  core::ReadOptions read = dataset.read;
  read.channels = 3;
  out.image = core::ReadImage(dataset.images[out.index], read);
  const double scale = out.index < int(dataset.exposure_scale.size()) ? dataset.exposure_scale[out.index] : 1.0;
  const Eigen::Vector3f intensity = dataset.lights.lights[out.index].intensity;
  float* p = out.image.data();
  for (std::size_t i = 0; i < out.image.size(); i += 3)
    for (int c = 0; c < 3; ++c) p[i + c] = float(p[i + c] * scale / std::max(1e-6f, intensity[c]));
  return out;
}

core::Image RenderOffscreen(const core::Material& material, const SnapshotOptions& options, SnapshotSummary* summary) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError(core::InputLocation{"", 0, 0, "snapshot"}, why);
  SnapshotSummary local;
  SnapshotSummary& s = summary ? *summary : local;
  GlContext* context = &OffscreenContext();
  context->TakeErrors();  // errors of earlier users of the context are not this render's
  s.gl_renderer = context->renderer();
  s.gl_backend = context->backend();
  PackedMaterial packed = PackForContext(material, *context, options.max_texture_size, &s.messages);
  s.downsample = packed.downsample;
  const bool sphere = options.render.geometry == Geometry::kSphere;
  int width = options.width, height = options.height;
  if (width == 0 && height == 0) {
    width = sphere ? 512 : packed.width;
    height = sphere ? 512 : packed.height;
  } else if (width == 0 || height == 0) {
    // One side given: keep the material's aspect ratio.
    const double aspect = sphere ? 1.0 : double(packed.width) / packed.height;
    if (width == 0) width = std::max(1, int(std::lround(height * aspect)));
    if (height == 0) height = std::max(1, int(std::lround(width / aspect)));
  }
  std::optional<core::Dataset> dataset;
  Renderer renderer(std::move(packed), options.precision);
  if (options.dataset) {
    dataset = core::OpenDataset(*options.dataset);
    NearestPhoto photo = LoadNearestPhoto(*dataset, options.render.light);
    s.photo_index = photo.index;
    renderer.SetPhoto(photo.image);
  }
  context->ThrowOnErrors("material upload");
  const auto start = std::chrono::steady_clock::now();
  OffscreenTarget target(width, height, options.target);
  target.Bind();
  const auto& bg = options.render.background;
  glClearColor(bg[0], bg[1], bg[2], 1.0f);
  glClear(GL_COLOR_BUFFER_BIT);
  RenderSettings settings = options.render;
  settings.light = Normalized(settings.light);
  if (settings.view) settings.view = Normalized(*settings.view);
  const Rect rect = sphere ? FitRect(1, 1, Rect{0, 0, width, height})
                           : FitRect(renderer.material().width, renderer.material().height, Rect{0, 0, width, height});
  renderer.Draw(settings, rect.x, rect.y, rect.width, rect.height);
  core::Image image = target.ReadRgb();
  context->ThrowOnErrors("snapshot draw");
  s.milliseconds = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  s.shader = renderer.last_shader();
  s.width = width;
  s.height = height;
  s.ok = true;
  return image;
}

SnapshotSummary Snapshot(const core::Material& material, const SnapshotOptions& options) {
  SnapshotSummary summary;
  core::Image image = RenderOffscreen(material, options, &summary);
  core::WriteOptions write;
  // The shader already produced display values (sRGB-encoded unless settings.srgb is off):
  // write them as they are.
  write.bits = 8;
  const std::string ext = options.output.extension().string();
  if (ext == ".exr") write.bits = 32;
  if (ext == ".tif" || ext == ".tiff") write.bits = 16;
  write.encode = core::WriteOptions::Encode::kLinear;
  write.metadata["photorig:light"] = FormatDirection(options.render.light);
  core::WriteImage(options.output, image.view(), write);
  return summary;
}

// --- interactive -------------------------------------------------------------------------------

bool ViewerOptions::IsValid(std::string* why) const {
  if (width < 64 || height < 64 || width > 16384 || height > 16384) {
    if (why)
      *why = "window size must be within 64..16384 (got " + std::to_string(width) + "x" + std::to_string(height) + ")";
    return false;
  }
  if (max_frames < 0) {
    if (why) *why = "max_frames must be >= 0";
    return false;
  }
  return true;
}

std::string ViewSummary::BriefReport() const {
  if (!ok) return "viewer not run";
  std::ostringstream s;
  s << frames << " frames, " << std::fixed << std::setprecision(2) << mean_frame_ms << " ms/frame on " << gl_renderer;
  return s.str();
}

const std::vector<std::string>& KeyHelpLines() {
  static const std::vector<std::string> lines = {
      "KEYS         (H OR ? HIDES THIS)", "LEFT DRAG    LIGHT",
      "ARROWS       LIGHT (SHIFT: FINE)", "RIGHT DRAG   VIEW (CTRL+ARROWS)",
      "SCROLL       ZOOM (PGUP, PGDN)",   "MIDDLE DRAG  PAN (W A S D)",
      "Z            ZOOM TO THE SAMPLE",  "X            WHOLE FRAME",
      "1-6, M       MODE: FULL, PHONG,",  "             RESIDUAL, NORMALS,",
      "             PHOTO, ERROR",        "C            SIDE-BY-SIDE PHOTO",
      "G            PLANE / SPHERE",      "W A S D      SPIN THE SPHERE",
      "+ - 0        EXPOSURE, RESET",     "T            TONE MAP",
      "[ ]          RESIDUAL/ERROR GAIN", "I            INFO AND LABELS",
      "R            RESET LIGHT, VIEW",   "Q, ESC       QUIT",
  };
  return lines;
}

std::vector<ScriptedKey> ParseKeys(const std::string& keys) {
  static const std::map<std::string, int> names = {
      {"left", GLFW_KEY_LEFT},     {"right", GLFW_KEY_RIGHT},    {"up", GLFW_KEY_UP},
      {"down", GLFW_KEY_DOWN},     {"pageup", GLFW_KEY_PAGE_UP}, {"pagedown", GLFW_KEY_PAGE_DOWN},
      {"escape", GLFW_KEY_ESCAPE}, {"+", GLFW_KEY_EQUAL},        {"=", GLFW_KEY_EQUAL},
      {"-", GLFW_KEY_MINUS},       {"[", GLFW_KEY_LEFT_BRACKET}, {"]", GLFW_KEY_RIGHT_BRACKET}};
  std::vector<ScriptedKey> out;
  std::size_t start = 0;
  while (start <= keys.size() && !keys.empty()) {
    const std::size_t end = std::min(keys.find(',', start), keys.size());
    std::string token = keys.substr(start, end - start);
    const std::string original = token;
    ScriptedKey k;
    for (const auto& [prefix, bit] :
         {std::pair<std::string, int>{"shift+", GLFW_MOD_SHIFT}, {"ctrl+", GLFW_MOD_CONTROL}})
      if (token.size() > prefix.size() && token.compare(0, prefix.size(), prefix) == 0) {
        k.mods |= bit;
        token = token.substr(prefix.size());
      }
    std::string lower = token;
    for (char& c : lower) c = char(std::tolower(static_cast<unsigned char>(c)));
    if (lower == "?") {
      k.codepoint = '?';
    } else if (names.count(lower)) {
      k.key = names.at(lower);
    } else if (lower.size() == 1 && lower[0] >= 'a' && lower[0] <= 'z') {
      k.key = GLFW_KEY_A + (lower[0] - 'a');
    } else if (lower.size() == 1 && lower[0] >= '0' && lower[0] <= '9') {
      k.key = GLFW_KEY_0 + (lower[0] - '0');
    } else {
      throw core::InputError(core::InputLocation{"", 0, 0, "--keys"},
                             "unknown key '" + original +
                                 "'; expected comma-separated keys: a letter, a digit, ? + - = [ ], or left, right, "
                                 "up, down, pageup, pagedown, escape, optionally after shift+ or ctrl+");
    }
    out.push_back(k);
    start = end + 1;
  }
  return out;
}

namespace {

struct ViewState {
  RenderSettings settings;
  bool overlay = true;
  bool help = false;
  bool compare = true;
  bool has_dataset = false;
  bool quit = false;
  // Zoom and pan of the plane: `zoom` × the scale at which the whole material fits its pane;
  // the material point (u right, v down, 0..1) shown at the pane's centre.
  double zoom = 1;
  double centre_u = 0.5, centre_v = 0.5;
  bool fit_sample_pending = false;  // zoom to the sample mask's box at the next frame
  double zoom_steps = 0;            // scroll / keys since the last frame (× 1.25 each)
  bool zoom_at_cursor = false;
};

void ApplyKey(ViewState* st, int key, int mods) {
  RenderSettings& s = st->settings;
  const bool shift = (mods & GLFW_MOD_SHIFT) != 0;
  const bool plane = s.geometry == Geometry::kPlane;
  const double step = shift ? 1.0 : 5.0;
  const double pan = 0.1 / st->zoom;  // a tenth of the pane per key
  auto& target =
      (mods & GLFW_MOD_CONTROL) ? *(s.view ? &*s.view : (s.view = std::array<float, 3>{0, 0, 1}, &*s.view)) : s.light;
  switch (key) {
    case GLFW_KEY_ESCAPE:
    case GLFW_KEY_Q:
      st->quit = true;
      break;
    case GLFW_KEY_LEFT:
      target = Nudge(target, step, 0);
      break;
    case GLFW_KEY_RIGHT:
      target = Nudge(target, -step, 0);
      break;
    case GLFW_KEY_UP:
      target = Nudge(target, 0, step);
      break;
    case GLFW_KEY_DOWN:
      target = Nudge(target, 0, -step);
      break;
    case GLFW_KEY_1:
      s.mode = DisplayMode::kFull;
      break;
    case GLFW_KEY_2:
      s.mode = DisplayMode::kPhong;
      break;
    case GLFW_KEY_3:
      s.mode = DisplayMode::kResidual;
      break;
    case GLFW_KEY_4:
      s.mode = DisplayMode::kNormals;
      break;
    case GLFW_KEY_5:
      if (st->has_dataset) s.mode = DisplayMode::kPhoto;
      break;
    case GLFW_KEY_6:
      if (st->has_dataset) s.mode = DisplayMode::kError;
      break;
    case GLFW_KEY_M: {
      const int count = st->has_dataset ? 6 : 4;
      s.mode = static_cast<DisplayMode>((static_cast<int>(s.mode) + 1) % count);
      break;
    }
    case GLFW_KEY_G:
      s.geometry = s.geometry == Geometry::kPlane ? Geometry::kSphere : Geometry::kPlane;
      break;
    case GLFW_KEY_EQUAL:
    case GLFW_KEY_KP_ADD:
      s.exposure_ev += 0.25f;
      break;
    case GLFW_KEY_MINUS:
    case GLFW_KEY_KP_SUBTRACT:
      s.exposure_ev -= 0.25f;
      break;
    case GLFW_KEY_0:
      s.exposure_ev = 0;
      break;
    case GLFW_KEY_T:
      s.tone = static_cast<ToneMap>((static_cast<int>(s.tone) + 1) % 3);
      break;
    case GLFW_KEY_RIGHT_BRACKET:
      s.residual_gain *= 2;
      s.error_gain *= 2;
      break;
    case GLFW_KEY_LEFT_BRACKET:
      s.residual_gain /= 2;
      s.error_gain /= 2;
      break;
    case GLFW_KEY_A:
      if (plane)
        st->centre_u -= pan;
      else
        s.sphere_yaw -= 0.1f;
      break;
    case GLFW_KEY_D:
      if (plane)
        st->centre_u += pan;
      else
        s.sphere_yaw += 0.1f;
      break;
    case GLFW_KEY_W:
      if (plane)
        st->centre_v -= pan;
      else
        s.sphere_pitch -= 0.1f;
      break;
    case GLFW_KEY_S:
      if (plane)
        st->centre_v += pan;
      else
        s.sphere_pitch += 0.1f;
      break;
    case GLFW_KEY_PAGE_UP:
      st->zoom_steps += 1;
      break;
    case GLFW_KEY_PAGE_DOWN:
      st->zoom_steps -= 1;
      break;
    case GLFW_KEY_Z:
      st->fit_sample_pending = true;
      st->zoom_steps = 0;
      break;
    case GLFW_KEY_X:
      st->zoom = 1, st->centre_u = st->centre_v = 0.5;
      st->fit_sample_pending = false;
      st->zoom_steps = 0;
      break;
    case GLFW_KEY_C:
      st->compare = !st->compare;
      break;
    case GLFW_KEY_H:
      st->help = !st->help;
      break;
    case GLFW_KEY_I:
      st->overlay = !st->overlay;
      break;
    case GLFW_KEY_R:
      s.light = {0, 0, 1}, s.view.reset(), s.exposure_ev = 0, s.sphere_yaw = s.sphere_pitch = 0;
      break;
    default:
      break;
  }
}

void ApplyChar(ViewState* st, unsigned codepoint) {
  if (codepoint == '?') st->help = !st->help;  // a character: wherever the layout puts it
}

void OnKey(GLFWwindow* window, int key, int /*scancode*/, int action, int mods) {
  if (action != GLFW_PRESS && action != GLFW_REPEAT) return;
  ApplyKey(static_cast<ViewState*>(glfwGetWindowUserPointer(window)), key, mods);
}

void OnChar(GLFWwindow* window, unsigned codepoint) {
  ApplyChar(static_cast<ViewState*>(glfwGetWindowUserPointer(window)), codepoint);
}

void OnScroll(GLFWwindow* window, double /*dx*/, double dy) {
  auto* st = static_cast<ViewState*>(glfwGetWindowUserPointer(window));
  st->zoom_steps += dy;
  st->zoom_at_cursor = true;
}

// The sample mask's bounding box in material uv (u0, v0, u1, v1; v down), or nullopt when the
// mask is empty.
std::optional<std::array<double, 4>> MaskBox(const core::Material& material) {
  const int mask = material.FindChannel("mask");
  if (mask < 0) return std::nullopt;
  int x0 = material.width(), y0 = material.height(), x1 = -1, y1 = -1;
  for (int y = 0; y < material.height(); ++y)
    for (int x = 0; x < material.width(); ++x)
      if (material.at(x, y, mask) > 0.5f)
        x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
  if (x1 < 0) return std::nullopt;
  return std::array<double, 4>{double(x0) / material.width(), double(y0) / material.height(),
                               double(x1 + 1) / material.width(), double(y1 + 1) / material.height()};
}

// The material's rectangle in a pane (GL coordinates) at the view's zoom and centre.
Rect ZoomedRect(int content_w, int content_h, const Rect& pane, const ViewState& st) {
  const double scale = std::min(double(pane.width) / content_w, double(pane.height) / content_h) * st.zoom;
  Rect r;
  r.width = std::max(1, int(std::lround(content_w * scale)));
  r.height = std::max(1, int(std::lround(content_h * scale)));
  r.x = int(std::lround(pane.x + 0.5 * pane.width - st.centre_u * r.width));
  r.y = int(std::lround(pane.y + 0.5 * pane.height - (1.0 - st.centre_v) * r.height));
  return r;
}

const char* PaneLabel(DisplayMode mode) {
  switch (mode) {
    case DisplayMode::kFull:
      return "MODEL";
    case DisplayMode::kPhong:
      return "MODEL: LOBE F_R ONLY";
    case DisplayMode::kResidual:
      return "MODEL: PER-PIXEL TERMS ONLY";
    case DisplayMode::kNormals:
      return "NORMALS";
    case DisplayMode::kPhoto:
      return "PHOTO";
    case DisplayMode::kError:
      return "ERROR |MODEL - PHOTO|";
  }
  return "?";
}

// The window's pixels (back buffer, before the swap), top row first, codes / 255.
core::Image ReadWindow(int width, int height) {
  std::vector<unsigned char> bytes(std::size_t(width) * height * 4);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
  glReadBuffer(GL_BACK);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, width, height, GL_RGBA, GL_UNSIGNED_BYTE, bytes.data());
  core::Image image(width, height, 3);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      for (int c = 0; c < 3; ++c) image.at(x, y, c) = bytes[(std::size_t(height - 1 - y) * width + x) * 4 + c] / 255.0f;
  return image;
}

// The photos shown beside the model: the one of the light nearest to the model's, decoded once
// (the last 16 kept).
struct PhotoCache {
  std::map<int, core::Image> photos;
  std::deque<int> order;
  int index = -1;    // the photo shown (dataset light), -1 = none yet
  double angle = 0;  // degrees between its light and the model's

  void Show(const core::Dataset& dataset, const std::array<float, 3>& light, Renderer* renderer) {
    const int k = NearestLight(dataset, light, &angle);
    if (k == index || k < 0) return;
    auto it = photos.find(k);
    if (it == photos.end()) {
      NearestPhoto p = LoadNearestPhoto(dataset, light);
      it = photos.emplace(k, std::move(p.image)).first;
      order.push_back(k);
      if (order.size() > 16) photos.erase(order.front()), order.pop_front();
    }
    renderer->SetPhoto(it->second);
    index = k;
  }
};

// A middle-button drag: whether it was down at the last frame, and where (GL coordinates).
struct PanDrag {
  bool active = false;
  double x = 0, y = 0;
};

// The frame's zoom and pan of the plane (the sphere fits its pane): the pending zoom to the
// sample's box, the scroll / key steps about the cursor (gx, gy: GL coordinates), the middle
// drag; the centre clamped to the material.
void UpdateZoomAndPan(const std::vector<Rect>& panes, int cw, int ch, bool sphere, const GLint max_viewport[2],
                      const std::optional<std::array<double, 4>>& mask_box, double gx, double gy, bool middle,
                      PanDrag* pan, ViewState* state) {
  ViewState& st = *state;
  const Rect& pane0 = panes[0];
  const double fit_scale = std::min(double(pane0.width) / cw, double(pane0.height) / ch);
  // The largest zoom whose rectangle the GL viewport can hold.
  const double max_zoom =
      std::max(1.0, std::min(double(max_viewport[0]) / (cw * fit_scale), double(max_viewport[1]) / (ch * fit_scale)));
  if (st.fit_sample_pending) {
    st.fit_sample_pending = false;
    st.zoom = 1, st.centre_u = st.centre_v = 0.5;
    if (mask_box && !sphere) {
      const auto& b = *mask_box;
      // The box fills 95% of the pane's limiting side (never smaller than the whole frame).
      const double s = 0.95 * std::min(pane0.width / ((b[2] - b[0]) * cw), pane0.height / ((b[3] - b[1]) * ch));
      st.zoom = std::max(1.0, s / fit_scale);
      if (st.zoom > 1) st.centre_u = 0.5 * (b[0] + b[2]), st.centre_v = 0.5 * (b[1] + b[3]);
    }
  }
  // The pane under the cursor.
  const Rect* cursor_pane = &panes[0];
  for (const Rect& p : panes)
    if (gx >= p.x && gx < p.x + p.width) cursor_pane = &p;
  if (st.zoom_steps != 0 && !sphere) {
    const double before = st.zoom;
    st.zoom = std::clamp(st.zoom * std::pow(1.25, st.zoom_steps), 0.25, max_zoom);
    if (st.zoom_at_cursor && st.zoom != before) {
      // Keep the material point under the cursor where it is.
      ViewState old = st;
      old.zoom = before;
      const Rect r0 = ZoomedRect(cw, ch, *cursor_pane, old);
      const double u = (gx - r0.x) / r0.width, v = 1.0 - (gy - r0.y) / r0.height;
      const Rect r1 = ZoomedRect(cw, ch, *cursor_pane, st);
      const double pcx = cursor_pane->x + 0.5 * cursor_pane->width, pcy = cursor_pane->y + 0.5 * cursor_pane->height;
      st.centre_u = u - (gx - pcx) / r1.width;
      st.centre_v = v + (gy - pcy) / r1.height;
    }
  }
  st.zoom_steps = 0;
  st.zoom_at_cursor = false;
  if (sphere) st.zoom = 1, st.centre_u = st.centre_v = 0.5;
  // Middle drag pans.
  if (middle && pan->active && !sphere) {
    const Rect r = ZoomedRect(cw, ch, *cursor_pane, st);
    st.centre_u -= (gx - pan->x) / r.width;
    st.centre_v += (gy - pan->y) / r.height;
  }
  pan->active = middle, pan->x = gx, pan->y = gy;
  st.centre_u = std::clamp(st.centre_u, 0.0, 1.0);
  st.centre_v = std::clamp(st.centre_v, 0.0, 1.0);
}

// The overlay's boxes: the info lines and each pane's label (when the overlay is on), the key
// help (top right, below the info where they would overlap; its box in *help_box, else 0s).
// `photo`: the photos when a data set is shown.
std::vector<Overlay::Box> OverlayBoxes(const ViewState& st, core::MaterialModel model,
                                       const std::deque<double>& frame_ms, const PhotoCache* photo,
                                       const std::vector<Rect>& panes, const std::vector<RenderSettings>& pane_settings,
                                       int fb_w, int fb_h, int text_scale, std::array<int, 4>* help_box) {
  std::vector<Overlay::Box> boxes;
  if (st.overlay) {
    double mean = 0;
    for (double ms : frame_ms) mean += ms;
    mean = frame_ms.empty() ? 0 : mean / frame_ms.size();
    std::ostringstream l1, l2, l3, l4, l5;
    l1 << "LIGHT " << FormatDirection(st.settings.light);
    l2 << "MODE " << ToString(st.settings.mode) << "  " << ModelName(model) << "  " << ToString(st.settings.geometry)
       << "  TONE " << ToString(st.settings.tone) << "  EV " << std::showpos << std::fixed << std::setprecision(2)
       << st.settings.exposure_ev;
    l3 << "FRAME " << std::fixed << std::setprecision(2) << mean << " MS";
    if (mean > 0) l3 << " (" << std::setprecision(0) << 1000.0 / mean << " FPS)";
    l5 << "ZOOM " << std::fixed << std::setprecision(1) << st.zoom << "X   H OR ?: KEYS";
    std::vector<std::string> lines = {l1.str(), l2.str(), l3.str(), l5.str()};
    if (st.settings.view) lines.push_back("VIEW " + FormatDirection(*st.settings.view));
    if (photo && photo->index >= 0) {
      l4 << "PHOTO #" << photo->index << " (" << std::fixed << std::setprecision(1) << photo->angle << " DEG AWAY)";
      lines.push_back(l4.str());
    }
    boxes.push_back({lines, 0, 0});
    // Each pane's label, at its bottom left.
    for (std::size_t i = 0; i < panes.size(); ++i) {
      std::string label = PaneLabel(pane_settings[i].mode);
      if (pane_settings[i].mode == DisplayMode::kPhoto && photo && photo->index >= 0)
        label += " #" + std::to_string(photo->index);
      if (pane_settings[i].mode == DisplayMode::kError) {
        std::ostringstream g;
        g << " X" << std::setprecision(3) << pane_settings[i].error_gain;
        label += g.str();
      }
      if (pane_settings[i].mode == DisplayMode::kFull || pane_settings[i].mode == DisplayMode::kPhong ||
          pane_settings[i].mode == DisplayMode::kResidual)
        label += std::string(" (") + ModelName(model) + ")";
      const auto size = Overlay::Size({label}, text_scale);
      const int top = fb_h - panes[i].y - panes[i].height;  // the pane's top, window pixels
      boxes.push_back({{label}, panes[i].x + 4 * text_scale, top + panes[i].height - size[1] - 4 * text_scale});
    }
  }
  *help_box = {0, 0, 0, 0};
  if (st.help) {
    // Top right; below the info lines where the two would overlap.
    const auto size = Overlay::Size(KeyHelpLines(), text_scale);
    const int x = std::max(0, fb_w - size[0]);
    int y = 0;
    if (!boxes.empty() && x < Overlay::Size(boxes[0].lines, text_scale)[0])
      y = Overlay::Size(boxes[0].lines, text_scale)[1] + 4 * text_scale;
    boxes.push_back({KeyHelpLines(), x, y});
    *help_box = {x, y, size[0], size[1]};
  }
  return boxes;
}

}  // namespace

ViewSummary RunViewer(const core::Material& material, const ViewerOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError(core::InputLocation{"", 0, 0, "view"}, why);
  const std::vector<ScriptedKey> script = ParseKeys(options.keys);
  ViewSummary summary;
  std::optional<core::Dataset> dataset;
  if (options.dataset) dataset = core::OpenDataset(*options.dataset);
  GlContextOptions gl;
  gl.width = options.width;
  gl.height = options.height;
  gl.visible = true;
  gl.vsync = options.vsync;
  gl.title = "photorig view - " + material.source.filename().string();
  auto context = RequireContext(gl);
  summary.gl_renderer = context->renderer();
  PHOTORIG_LOG(kInfo) << "OpenGL " << context->version() << " on " << context->renderer()
                      << (context->has_debug_output() ? " (KHR_debug on)" : "");
  Renderer renderer(PackForContext(material, *context, 0, nullptr), options.precision);
  Overlay overlay;
  context->ThrowOnErrors("viewer set-up");
  GLint max_viewport[2] = {8192, 8192};
  glGetIntegerv(GL_MAX_VIEWPORT_DIMS, max_viewport);
  const std::optional<std::array<double, 4>> mask_box = MaskBox(material);

  ViewState state;
  state.settings = options.initial;
  state.settings.background = {0.08f, 0.08f, 0.09f};
  state.settings.shade_at_material_size = true;  // a material smaller than the window: shade once per texel
  state.overlay = options.overlay;
  state.help = options.help;
  state.has_dataset = dataset.has_value();
  state.fit_sample_pending = options.zoom_to_sample;
  for (const ScriptedKey& k : script) {
    if (k.codepoint)
      ApplyChar(&state, k.codepoint);
    else
      ApplyKey(&state, k.key, k.mods);
  }
  glfwSetWindowUserPointer(context->window(), &state);
  glfwSetKeyCallback(context->window(), OnKey);
  glfwSetCharCallback(context->window(), OnChar);
  glfwSetScrollCallback(context->window(), OnScroll);

  PhotoCache photo;
  std::deque<double> frame_ms;
  double total_ms = 0;
  PanDrag pan;
  auto last = std::chrono::steady_clock::now();
  while (!glfwWindowShouldClose(context->window()) && !state.quit &&
         (options.max_frames == 0 || summary.frames < options.max_frames)) {
    glfwPollEvents();
    int win_w = 0, win_h = 0, fb_w = 0, fb_h = 0;
    glfwGetWindowSize(context->window(), &win_w, &win_h);
    glfwGetFramebufferSize(context->window(), &fb_w, &fb_h);
    if (fb_w <= 0 || fb_h <= 0) continue;  // minimised
    const double px_per_screen = win_w > 0 ? double(fb_w) / win_w : 1.0;
    double cx = 0, cy = 0;
    glfwGetCursorPos(context->window(), &cx, &cy);
    if (glfwGetMouseButton(context->window(), GLFW_MOUSE_BUTTON_LEFT) == GLFW_PRESS)
      state.settings.light = HemisphereFromCursor(cx, cy, win_w, win_h);
    if (glfwGetMouseButton(context->window(), GLFW_MOUSE_BUTTON_RIGHT) == GLFW_PRESS)
      state.settings.view = HemisphereFromCursor(cx, cy, win_w, win_h);

    const bool compare = dataset && state.compare;
    if (dataset) photo.Show(*dataset, state.settings.light, &renderer);

    // Panes (GL coordinates), and the zoom: only the plane zooms (the sphere fits its pane).
    std::vector<Rect> panes;
    if (compare)
      panes = {Rect{0, 0, fb_w / 2, fb_h}, Rect{fb_w / 2, 0, fb_w - fb_w / 2, fb_h}};
    else
      panes = {Rect{0, 0, fb_w, fb_h}};
    const bool sphere = state.settings.geometry == Geometry::kSphere;
    const int cw = sphere ? 1 : renderer.material().width, ch = sphere ? 1 : renderer.material().height;
    // Cursor in GL coordinates.
    const double gx = cx * px_per_screen, gy = fb_h - cy * px_per_screen;
    const bool middle = glfwGetMouseButton(context->window(), GLFW_MOUSE_BUTTON_MIDDLE) == GLFW_PRESS;
    UpdateZoomAndPan(panes, cw, ch, sphere, max_viewport, mask_box, gx, gy, middle, &pan, &state);

    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    glViewport(0, 0, fb_w, fb_h);
    glClearColor(state.settings.background[0], state.settings.background[1], state.settings.background[2], 1.0f);
    glClear(GL_COLOR_BUFFER_BIT);
    std::vector<RenderSettings> pane_settings;
    if (compare) {
      RenderSettings left = state.settings, right = state.settings;
      if (left.mode == DisplayMode::kPhoto || left.mode == DisplayMode::kError) left.mode = DisplayMode::kFull;
      right.mode = state.settings.mode == DisplayMode::kError ? DisplayMode::kError : DisplayMode::kPhoto;
      pane_settings = {left, right};
    } else {
      RenderSettings s = state.settings;
      if (!renderer.has_photo() && (s.mode == DisplayMode::kPhoto || s.mode == DisplayMode::kError))
        s.mode = DisplayMode::kFull;
      pane_settings = {s};
    }
    summary.panes.clear();
    summary.material_rects.clear();
    std::vector<Rect> rects;
    for (std::size_t i = 0; i < panes.size(); ++i) {
      const Rect r = sphere ? FitRect(cw, ch, panes[i]) : ZoomedRect(cw, ch, panes[i], state);
      const std::array<int, 4> clip = {panes[i].x, panes[i].y, panes[i].width, panes[i].height};
      renderer.Draw(pane_settings[i], r.x, r.y, r.width, r.height, &clip);
      rects.push_back(r);
      summary.panes.push_back({panes[i].x, fb_h - panes[i].y - panes[i].height, panes[i].width, panes[i].height});
      summary.material_rects.push_back({r.x, fb_h - r.y - r.height, r.width, r.height});
    }
    summary.zoom = state.zoom;
    const int text_scale = fb_h >= 1000 ? 3 : (fb_h >= 480 ? 2 : 1);
    const std::vector<Overlay::Box> boxes =
        OverlayBoxes(state, renderer.material().model, frame_ms, dataset ? &photo : nullptr, panes, pane_settings, fb_w,
                     fb_h, text_scale, &summary.help_box);
    if (!boxes.empty()) overlay.Draw(boxes, fb_w, fb_h, text_scale);
    const bool last_frame = options.max_frames > 0 && summary.frames + 1 >= options.max_frames;
    if (options.screenshot && (last_frame || state.quit)) {
      core::Image shot = ReadWindow(fb_w, fb_h);
      core::WriteOptions write;
      write.bits = 8;
      write.encode = core::WriteOptions::Encode::kLinear;  // the displayed codes as they are
      core::WriteImage(*options.screenshot, shot.view(), write);
    }
    glfwSwapBuffers(context->window());
    if (summary.frames % 60 == 0) context->ThrowOnErrors("frame " + std::to_string(summary.frames));
    const auto now = std::chrono::steady_clock::now();
    const double ms = std::chrono::duration<double, std::milli>(now - last).count();
    last = now;
    frame_ms.push_back(ms);
    if (frame_ms.size() > 30) frame_ms.pop_front();
    total_ms += ms;
    ++summary.frames;
  }
  context->ThrowOnErrors("viewer");
  summary.mean_frame_ms = summary.frames ? total_ms / summary.frames : 0;
  summary.ok = true;
  return summary;
}

// --- benchmark ---------------------------------------------------------------------------------

bool FrameBenchOptions::IsValid(std::string* why) const {
  if (width < 1 || height < 1 || frames < 1 || warmup < 0) {
    if (why) *why = "FrameBenchOptions: width, height, frames must be >= 1 and warmup >= 0";
    return false;
  }
  return true;
}

std::string FrameBenchSummary::BriefReport() const {
  if (!ok) return "benchmark not run";
  std::ostringstream s;
  s << std::fixed << std::setprecision(1) << fps << " fps (" << std::setprecision(2) << mean_ms << " ms/frame; "
    << cpu_ms << " CPU ms/frame, ~" << std::setprecision(1) << fps_idle_estimate << " fps on " << cores
    << " idle cores) on " << gl_renderer << " [" << shader << "]";
  return s.str();
}

FrameBenchSummary BenchmarkFrames(const core::Material& material, const FrameBenchOptions& options) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  FrameBenchSummary summary;
  GlContextOptions gl;
  gl.width = options.width;
  gl.height = options.height;
  gl.debug = false;  // synchronous debug output costs time; errors are still checked below
  auto context = RequireContext(gl);
  if (options.swap && !context->window())
    throw GlUnavailable("benchmark --swap needs a window; the " + context->backend() + " context has none");
  summary.gl_renderer = context->renderer();
  Renderer renderer(PackForContext(material, *context, 0, nullptr),
                    options.naive ? TexturePrecision::kHalf : options.precision);
  std::unique_ptr<OffscreenTarget> target;
  // 8-bit, like the window's framebuffer (a float target would cost 4x the stores); sRGB-capable
  // as the viewer's window is (GlContext asks for GLFW_SRGB_CAPABLE).
  if (!options.swap)
    target = std::make_unique<OffscreenTarget>(options.width, options.height,
                                               options.framebuffer_srgb ? TargetFormat::kSrgb8 : TargetFormat::kRgba8);
  RenderSettings settings;
  settings.geometry = options.geometry;
  settings.hoist = !options.naive;
  settings.srgb = options.srgb;
  settings.framebuffer_srgb = options.framebuffer_srgb && !options.naive;
  settings.shade_at_material_size = options.shade_at_material_size && !options.naive;
  // The sphere fits the frame's height; the plane fills the frame (stretched if need be).
  const Rect rect = options.geometry == Geometry::kSphere ? FitRect(1, 1, Rect{0, 0, options.width, options.height})
                                                          : Rect{0, 0, options.width, options.height};
  auto frame = [&](int i) {
    const double a = 0.05 * i;
    settings.light = Normalized({float(0.6 * std::cos(a)), float(0.6 * std::sin(a)), 0.8f});
    if (target)
      target->Bind();
    else
      glBindFramebuffer(GL_FRAMEBUFFER, 0);
    renderer.Draw(settings, rect.x, rect.y, rect.width, rect.height);
    if (options.swap) glfwSwapBuffers(context->window());
  };
  for (int i = 0; i < options.warmup; ++i) frame(i);
  glFinish();
  auto cpu_seconds = [] {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
  };
  const double cpu_start = cpu_seconds();
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < options.frames; ++i) {
    frame(options.warmup + i);
    glFinish();  // llvmpipe renders lazily: make each frame complete before the next
  }
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  summary.cpu_ms = (cpu_seconds() - cpu_start) * 1000.0 / options.frames;
  summary.cores = std::max(1u, std::thread::hardware_concurrency());
  summary.fps_idle_estimate = summary.cpu_ms > 0 ? 1000.0 * summary.cores / summary.cpu_ms : 0;
  context->ThrowOnErrors("benchmark");
  summary.mean_ms = ms / options.frames;
  summary.fps = 1000.0 / summary.mean_ms;
  summary.shader = renderer.last_shader();
  summary.ok = true;
  return summary;
}

}  // namespace photorig::viewer
