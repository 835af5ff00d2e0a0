// GL tests of the viewer: run under `xvfb-run -a` (tests/viewer/CMakeLists.txt) on Mesa's
// llvmpipe. Every test skips (the binary then exits 77) only where no OpenGL 3.3 context can be
// created at all.
#include <epoxy/gl.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "core/error.h"
#include "core/image_io.h"
#include "core/material.h"
#include "core/material_model.h"
#include "tests/testing/testing.h"
#include "tests/viewer/synthetic.h"
#include "viewer/gl_context.h"
#include "viewer/renderer.h"
#include "viewer/viewer.h"

#ifdef PHOTORIG_HAVE_FIT
#include "core/material_model.h"
#include "fit/fit.h"
#include "fit/models.h"
#include "tests/fit/synthetic.h"
#endif

namespace photorig::viewer {
namespace {

using testing::MakeMaterial;
using testing::ReferenceRender;
using testing::SyntheticOptions;

// Largest |a - b| over the samples of two images of the same size.
float MaxAbsDifference(const core::Image& a, const core::Image& b) {
  EXPECT_EQ(a.width(), b.width());
  EXPECT_EQ(a.height(), b.height());
  float worst = 0;
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i)
    worst = std::max(worst, std::abs(a.data()[i] - b.data()[i]));
  return worst;
}

bool HaveGl(std::string* why) {
  static std::string reason;
  static const bool ok = [] { return GlContext::Create(GlContextOptions{}, &reason) != nullptr; }();
  *why = reason;
  return ok;
}

#define REQUIRE_GL()                                                       \
  do {                                                                     \
    std::string why_;                                                      \
    if (!HaveGl(&why_)) GTEST_SKIP() << "no OpenGL 3.3 context: " << why_; \
  } while (0)

// 8-bit code of a linear value as core::WriteImage writes it (clamp, sRGB, round).
int CpuCode(float linear) { return int(std::lround(core::LinearToSrgb(std::clamp(linear, 0.0f, 1.0f)) * 255.0f)); }
int GlCode(float display) { return int(std::lround(std::clamp(display, 0.0f, 1.0f) * 255.0f)); }

// Largest per-sample difference, in 8-bit codes, between the GL display image and the CPU image.
int MaxCodeDifference(const core::Image& gl, const core::Image& cpu, std::string* where) {
  EXPECT_EQ(gl.width(), cpu.width());
  EXPECT_EQ(gl.height(), cpu.height());
  int worst = 0;
  for (int y = 0; y < std::min(gl.height(), cpu.height()); ++y)
    for (int x = 0; x < std::min(gl.width(), cpu.width()); ++x)
      for (int c = 0; c < 3; ++c) {
        const int d = std::abs(GlCode(gl.at(x, y, c)) - CpuCode(cpu.at(x, y, c)));
        if (d > worst) {
          worst = d;
          *where = "pixel (" + std::to_string(x) + "," + std::to_string(y) + ") channel " + std::to_string(c) +
                   ": gl " + std::to_string(gl.at(x, y, c)) + " cpu " + std::to_string(cpu.at(x, y, c));
        }
      }
  return worst;
}

struct ParityCase {
  Model model;
  bool flat;
  bool camera;
  TexturePrecision precision;
  // kSrgb8: the interactive path (8-bit sRGB target encoding on store, quantised maps).
  TargetFormat target = TargetFormat::kFloat;
};

class Parity : public ::testing::TestWithParam<ParityCase> {};

TEST_P(Parity, GlEqualsCpuWithinOneCode) {
  REQUIRE_GL();
  const ParityCase pc = GetParam();
  SyntheticOptions o;
  o.model = pc.model;
  o.flat = pc.flat;
  o.camera = pc.camera;
  const core::Material m = MakeMaterial(o);
  const std::vector<std::array<float, 3>> lights = {
      {0, 0, 1}, {0.5f, 0.3f, 0.8f}, {-0.7f, 0.1f, 0.3f}, {0.2f, -0.9f, 0.1f}, {0.3f, 0.2f, -0.5f}};
  const std::vector<std::optional<std::array<float, 3>>> views = {std::nullopt,
                                                                  std::array<float, 3>{0.3f, -0.2f, 0.9f}};
  for (const auto& l : lights)
    for (const auto& v : views) {
      SnapshotOptions so;
      so.render.light = l;
      so.render.view = v;
      so.precision = pc.precision;
      so.target = pc.target;
      SnapshotSummary summary;
      const core::Image gl = RenderOffscreen(m, so, &summary);
      const core::Image cpu = ReferenceRender(m, l, v);
      std::string where;
      const int diff = MaxCodeDifference(gl, cpu, &where);
      EXPECT_LE(diff, 1) << ModelName(pc.model) << " L=(" << l[0] << "," << l[1] << "," << l[2] << ") "
                         << (v ? "view given" : "material view") << ": " << where;
#ifdef PHOTORIG_HAVE_FIT
      // The fit's own CPU reconstruction (the code `photorig render` runs).
      const fit::Reconstructor recon(m);
      std::optional<Eigen::Vector3f> ev;
      if (v) ev = Eigen::Vector3f((*v)[0], (*v)[1], (*v)[2]).normalized();
      const core::Image fit_cpu = recon.Render(Eigen::Vector3f(l[0], l[1], l[2]).normalized(), ev);
      EXPECT_LE(MaxCodeDifference(gl, fit_cpu, &where), 1) << "vs fit::Reconstructor: " << where;
#endif
    }
}

std::vector<ParityCase> AllCases() {
  std::vector<ParityCase> cases;
  for (Model m : AllModels())
    for (bool flat : {true, false}) cases.push_back({m, flat, false, TexturePrecision::kFloat});
  cases.push_back({Model::kPhongSrf, true, false, TexturePrecision::kHalf});
  cases.push_back({Model::kPhongSrf, false, false, TexturePrecision::kHalf});
  cases.push_back({Model::kPtm, true, false, TexturePrecision::kHalf});
  cases.push_back({Model::kPhongSrf, true, true, TexturePrecision::kFloat});
  cases.push_back({Model::kPhong, false, true, TexturePrecision::kFloat});
  // What the interactive viewer and the benchmark draw: half maps, sRGB target encoding on
  // store; and the quantised maps (--precision quantised).
  for (Model m : AllModels())
    for (bool flat : {true, false}) cases.push_back({m, flat, false, TexturePrecision::kHalf, TargetFormat::kSrgb8});
  cases.push_back({Model::kPhongSrf, true, true, TexturePrecision::kHalf, TargetFormat::kSrgb8});
  for (Model m : {Model::kPhongSrf, Model::kPtm, Model::kHsh3, Model::kPhongSrf2})
    for (bool flat : {true, false})
      cases.push_back({m, flat, false, TexturePrecision::kQuantised, TargetFormat::kSrgb8});
  cases.push_back({Model::kPhongSrf, true, false, TexturePrecision::kQuantised, TargetFormat::kFloat});
  return cases;
}

INSTANTIATE_TEST_SUITE_P(AllModels, Parity, ::testing::ValuesIn(AllCases()), [](const auto& test_info) {
  std::string name = ModelName(test_info.param.model);
  for (char& c : name)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return name + (test_info.param.flat ? "_flat" : "_normals") + (test_info.param.camera ? "_camera" : "") + "_" +
         ToString(test_info.param.precision) + (test_info.param.target == TargetFormat::kSrgb8 ? "_srgb8" : "");
});

#ifdef PHOTORIG_HAVE_FIT
// A display-valued material (params "encoding": "srgb": a fit of 8-bit codes, a web/.ptm/.rti
// read back) is drawn as fit::Reconstructor renders it: the sum decoded (a blend: the weighted
// sum), not shown as linear radiance.
TEST(Gl, DisplayValuedMaterialIsDecodedAsTheCpuDecodesIt) {
  REQUIRE_GL();
  for (Model model : {Model::kPhongSrf, Model::kPtm, Model::kHsh3, Model::kMultiPhongSrf, Model::kBlend}) {
    SCOPED_TRACE(ModelName(model));
    SyntheticOptions o;
    o.model = model;
    o.flat = false;
    core::Material m = MakeMaterial(o);
    const core::Material linear = m;
    m.params["encoding"] = "srgb";
    for (const auto& l : std::vector<std::array<float, 3>>{{0, 0, 1}, {0.5f, 0.3f, 0.8f}, {-0.7f, 0.1f, 0.3f}}) {
      SnapshotOptions so;
      so.render.light = l;
      const core::Image gl = RenderOffscreen(m, so, nullptr);
      const Eigen::Vector3f el = Eigen::Vector3f(l[0], l[1], l[2]).normalized();
      const core::Image cpu = fit::Reconstructor(m).Render(el, std::nullopt);
      std::string where;
      EXPECT_LE(MaxCodeDifference(gl, cpu, &where), 1) << where;
      // And it is not the linear reading of the same numbers (the decode is there to see).
      const core::Image as_linear = fit::Reconstructor(linear).Render(el, std::nullopt);
      EXPECT_GE(MaxCodeDifference(gl, as_linear, &where), 10) << where;
    }
  }
}
#endif

TEST(Gl, ContextIsCoreProfileWithErrorReporting) {
  REQUIRE_GL();
  std::string why;
  auto context = GlContext::Create(GlContextOptions{}, &why);
  ASSERT_TRUE(context) << why;
  GLint major = 0, minor = 0, profile = 0;
  glGetIntegerv(GL_MAJOR_VERSION, &major);
  glGetIntegerv(GL_MINOR_VERSION, &minor);
  glGetIntegerv(GL_CONTEXT_PROFILE_MASK, &profile);
  EXPECT_GE(major * 10 + minor, 33);
  EXPECT_TRUE(profile & GL_CONTEXT_CORE_PROFILE_BIT);
  EXPECT_GT(context->max_texture_size(), 0);
  EXPECT_TRUE(context->TakeErrors().empty());
  glBindTexture(GL_TEXTURE_2D, 987654);  // not a name from glGenTextures: an error in core profile
  const auto errors = context->TakeErrors();
  ASSERT_FALSE(errors.empty());
  EXPECT_THROW(
      {
        glBindTexture(GL_TEXTURE_2D, 987654);
        context->ThrowOnErrors("test");
      },
      std::runtime_error);
  std::cout << "renderer: " << context->renderer() << ", KHR_debug " << (context->has_debug_output() ? "on" : "absent")
            << "\n";
}

TEST(Gl, ShaderCompileAndLinkLogsAreReported) {
  REQUIRE_GL();
  std::string why;
  auto context = GlContext::Create(GlContextOptions{}, &why);
  ASSERT_TRUE(context) << why;
  try {
    BuildProgram(RelightVertexShader(), "#version 330 core\nout vec4 o; void main() { o = vec4(undefined_name); }\n",
                 "broken");
    FAIL() << "expected ShaderError";
  } catch (const ShaderError& e) {
    EXPECT_NE(std::string(e.what()).find("compile failed (broken, fragment)"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("undefined_name"), std::string::npos) << e.what();
  }
  try {  // compiles, but a stage without main() cannot link
    BuildProgram(RelightVertexShader(), "#version 330 core\nout vec4 o; void Shade() { o = vec4(1.0); }\n",
                 "mislinked");
    FAIL() << "expected ShaderError";
  } catch (const ShaderError& e) {
    EXPECT_NE(std::string(e.what()).find("link failed (mislinked)"), std::string::npos) << e.what();
  }
  context->TakeErrors();
}

TEST(Gl, EveryShaderSpecialisationCompiles) {
  REQUIRE_GL();
  std::string why;
  auto context = GlContext::Create(GlContextOptions{}, &why);
  ASSERT_TRUE(context) << why;
  for (Model model : AllModels()) {
    SyntheticOptions o;
    o.model = model;
    o.width = 8, o.height = 8;
    const PackedMaterial packed = PackMaterial(MakeMaterial(o), PackOptions{});
    int expected = 16 + 5 + (BenefitsFromQuantisation(packed) ? 4 : 0);
    if (!packed.parts.empty()) {  // a blend compiles its parts' programs
      expected = 0;
      for (const PackedMaterial& part : packed.parts) expected += 16 + 5 + (BenefitsFromQuantisation(part) ? 4 : 0);
    }
    Renderer renderer(packed, TexturePrecision::kQuantised);
    EXPECT_EQ(renderer.CompileAll(), expected) << ModelName(model);
  }
  EXPECT_TRUE(context->TakeErrors().empty());
}

TEST(Gl, DisplayModesShowWhatTheyPromise) {
  REQUIRE_GL();
  SyntheticOptions o;
  o.holes = false;
  core::Material m = MakeMaterial(o);
  const int s0 = m.FindChannel("s.R.x");
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x)
      for (int i = 0; i < 9; ++i) m.at(x, y, s0 + i) = x < m.width() / 2 ? 0.0f : 0.2f;
  SnapshotOptions so;
  so.render.light = {0, 0, 1};
  so.render.mode = DisplayMode::kResidual;
  const core::Image res = RenderOffscreen(m, so);
  EXPECT_EQ(GlCode(res.at(1, 1, 0)), 128);                              // s = 0: mid grey
  EXPECT_EQ(GlCode(res.at(m.width() - 1, 1, 0)), GlCode(0.5f + 0.2f));  // H = (0,0,1): s·H = s.z
  so.render.mode = DisplayMode::kNormals;
  const core::Image nrm = RenderOffscreen(m, so);
  EXPECT_EQ(GlCode(nrm.at(3, 3, 0)), 128);
  EXPECT_EQ(GlCode(nrm.at(3, 3, 2)), 255);
  so.render.mode = DisplayMode::kPhong;
  const core::Image phong = RenderOffscreen(m, so);
  EXPECT_EQ(GlCode(phong.at(1, 1, 0)), GlCode(phong.at(m.width() - 1, 1, 0)));  // no residual in f_r
  so.render.mode = DisplayMode::kFull;
  so.render.exposure_ev = 1.0f;
  so.render.tone = ToneMap::kReinhard;
  const core::Image tone = RenderOffscreen(m, so);
  const core::Image cpu = ReferenceRender(m, so.render.light, std::nullopt);
  const float e = 2.0f * cpu.at(1, 1, 1);
  EXPECT_NEAR(tone.at(1, 1, 1), core::LinearToSrgb(e / (1 + e)), 1.0f / 255);
}

TEST(Gl, SphereCentreSeesTheMaterialHeadOn) {
  REQUIRE_GL();
  SyntheticOptions o;
  o.holes = false;
  o.width = o.height = 16;
  core::Material m = MakeMaterial(o);
  for (int y = 0; y < 16; ++y)  // a uniform material, so the sphere's texture lookup does not matter
    for (int x = 0; x < 16; ++x)
      for (int c = 4; c < m.channels(); ++c) m.at(x, y, c) = m.at(0, 0, c);
  SnapshotOptions so;
  so.render.light = {0.3f, 0.4f, 0.866f};
  so.render.geometry = Geometry::kSphere;
  so.width = so.height = 65;
  const core::Image sphere = RenderOffscreen(m, so);
  const core::Image cpu = ReferenceRender(m, so.render.light, std::nullopt);
  for (int c = 0; c < 3; ++c) EXPECT_LE(std::abs(GlCode(sphere.at(32, 32, c)) - CpuCode(cpu.at(0, 0, c))), 1);
  EXPECT_EQ(GlCode(sphere.at(0, 0, 0)), 0);  // off the sphere: background
  // The limb facing away from the light is darker than the lit side.
  EXPECT_GT(sphere.at(32 + 18, 32 - 18, 1), sphere.at(32 - 18, 32 + 18, 1));
}

TEST(Gl, ShadingAtMaterialSizeThenScalingKeepsTexelCentres) {
  REQUIRE_GL();
  SyntheticOptions o;
  o.width = 20, o.height = 12;
  const core::Material m = MakeMaterial(o);
  SnapshotOptions so;
  so.render.light = {0.4f, -0.2f, 0.9f};
  so.precision = TexturePrecision::kQuantised;
  so.target = TargetFormat::kSrgb8;
  SnapshotSummary one_summary, big_summary;
  const core::Image one = RenderOffscreen(m, so, &one_summary);
  so.render.shade_at_material_size = true;
  so.width = 3 * o.width, so.height = 3 * o.height;
  const core::Image big = RenderOffscreen(m, so, &big_summary);
  EXPECT_NE(one_summary.shader.find("quantised"), std::string::npos) << one_summary.shader;
  // Pixel 3i+1 of the 3x image samples the intermediate exactly at texel i's centre.
  int worst = 0;
  for (int y = 0; y < o.height; ++y)
    for (int x = 0; x < o.width; ++x)
      for (int c = 0; c < 3; ++c)
        worst = std::max(worst, std::abs(GlCode(big.at(3 * x + 1, 3 * y + 1, c)) - GlCode(one.at(x, y, c))));
  EXPECT_LE(worst, 1);
}

// --- through the command line ----------------------------------------------------------------

std::string Photorig() { return (photorig::testing::BinDir() / "photorig").string(); }

TEST(Cli, SnapshotEqualsRenderWithinOneCode) {
  REQUIRE_GL();
  photorig::testing::TempDir dir;
  SyntheticOptions o;
  o.flat = false;
  core::Material m = MakeMaterial(o);
  core::WriteMaterial(dir / "m.exr", m);
  const std::string light = "0.4,-0.3,0.85";
  std::string out;
  const int rc = photorig::testing::RunCommand(Photorig() + " view " + (dir / "m.exr").string() + " --snapshot " +
                                                   (dir / "gl.png").string() + " --light=" + light,
                                               &out);
  ASSERT_EQ(rc, 0) << out;
  const core::Image gl = core::ReadImage(dir / "gl.png", core::ReadOptions{core::ReadOptions::Decode::kLinear});
  // The core-based reference, written the way `photorig render` writes (8-bit, sRGB).
  const core::Image cpu = ReferenceRender(m, {0.4f, -0.3f, 0.85f}, std::nullopt);
  core::WriteOptions wo;
  wo.bits = 8;
  core::WriteImage(dir / "cpu.png", cpu.view(), wo);
  const core::Image cpu_png = core::ReadImage(dir / "cpu.png", core::ReadOptions{core::ReadOptions::Decode::kLinear});
  EXPECT_LE(MaxAbsDifference(gl, cpu_png), 1.0f / 255 + 1e-6f);
  const int render_rc = photorig::testing::RunCommand(
      Photorig() + " render " + (dir / "m.exr").string() + " --light=" + light + " -o " + (dir / "render.png").string(),
      &out);
  ASSERT_EQ(render_rc, 0) << out;
  const core::Image rendered =
      core::ReadImage(dir / "render.png", core::ReadOptions{core::ReadOptions::Decode::kLinear});
  EXPECT_LE(MaxAbsDifference(gl, rendered), 1.0f / 255 + 1e-6f) << "GL snapshot vs photorig render";
}

// Without a display, --snapshot renders through Mesa's EGL surfaceless platform (the same
// image as `photorig render` within 1 code); without any GL driver it falls back to the CPU
// renderer, says why, and refuses the modes only GL draws.
TEST(Cli, SnapshotWithoutADisplay) {
  photorig::testing::TempDir dir;
  SyntheticOptions o;
  o.flat = false;
  core::WriteMaterial(dir / "m.exr", MakeMaterial(o));
  const std::string m = (dir / "m.exr").string(), light = " --light=0.4,-0.3,0.85";
  const std::string headless = "env -u DISPLAY -u WAYLAND_DISPLAY ";
  std::string out;
  ASSERT_EQ(
      photorig::testing::RunCommand(Photorig() + " render " + m + light + " -o " + (dir / "render.png").string(), &out),
      0)
      << out;
  const core::ReadOptions codes{core::ReadOptions::Decode::kLinear};
  const core::Image rendered = core::ReadImage(dir / "render.png", codes);
  // 1. EGL surfaceless.
  ASSERT_EQ(photorig::testing::RunCommand(
                headless + Photorig() + " view " + m + light + " --snapshot " + (dir / "egl.png").string(), &out),
            0)
      << out;
  if (out.find("via EGL surfaceless") == std::string::npos) {
    // Only a machine without Mesa's EGL may fall back here; anything else is a failure.
    ASSERT_TRUE(out.find("libEGL has no EGL_MESA_platform_surfaceless") != std::string::npos ||
                out.find("eglInitialize") != std::string::npos)
        << out;
    std::printf("no EGL surfaceless here: %s\n", out.c_str());
  } else {
    EXPECT_LE(MaxAbsDifference(core::ReadImage(dir / "egl.png", codes), rendered), 1.0f / 255 + 1e-6f) << out;
  }
  // 2. No GL driver at all (Mesa finds none): the CPU renderer, with the reason in the log.
  const std::string no_gl = headless + "LIBGL_DRIVERS_PATH=" + (dir / "no-drivers").string() + " ";
  ASSERT_EQ(photorig::testing::RunCommand(
                no_gl + Photorig() + " view " + m + light + " --snapshot " + (dir / "cpu.png").string(), &out),
            0)
      << out;
  EXPECT_NE(out.find("no OpenGL 3.3 context: EGL surfaceless: "), std::string::npos) << out;
  EXPECT_NE(out.find("GLFW: "), std::string::npos) << out;
  EXPECT_NE(out.find("rendering the snapshot on the CPU instead"), std::string::npos) << out;
  EXPECT_NE(out.find("CPU rendering"), std::string::npos) << out;
  EXPECT_EQ(MaxAbsDifference(core::ReadImage(dir / "cpu.png", codes), rendered), 0.0f)
      << "the CPU fallback is render's image";
  EXPECT_EQ(
      photorig::testing::RunCommand(
          no_gl + Photorig() + " view " + m + light + " --mode normals --snapshot " + (dir / "n.png").string(), &out),
      2)
      << out;
  EXPECT_NE(out.find("only --mode full on the plane"), std::string::npos) << out;
}

TEST(Cli, BadFilesGetClearErrors) {
  REQUIRE_GL();
  photorig::testing::TempDir dir;
  std::string out;
  auto view = [&](const std::string& file) {
    return photorig::testing::RunCommand(Photorig() + " view " + file + " --snapshot " + (dir / "x.png").string(),
                                         &out);
  };
  EXPECT_EQ(view((dir / "missing.exr").string()), 2);
  EXPECT_NE(out.find("not found"), std::string::npos) << out;

  core::WriteMaterial(dir / "good.exr", MakeMaterial(SyntheticOptions{}));
  {
    std::ifstream in(dir / "good.exr", std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream cut(dir / "truncated.exr", std::ios::binary);
    cut.write(bytes.data(), std::streamsize(bytes.size() / 2));
  }
  EXPECT_EQ(view((dir / "truncated.exr").string()), 2) << out;
  EXPECT_NE(out.find("truncated.exr"), std::string::npos) << out;

  core::Image img(8, 8, 3, 0.5f);
  core::WriteImage(dir / "foreign.exr", img.view(), core::WriteOptions{32});
  EXPECT_EQ(view((dir / "foreign.exr").string()), 2) << out;
  EXPECT_NE(out.find("not a photorig material"), std::string::npos) << out;

  photorig::testing::WriteText(dir / "text.exr", "hello, I am not an image\n");
  EXPECT_EQ(view((dir / "text.exr").string()), 2) << out;
  EXPECT_NE(out.find("text.exr"), std::string::npos) << out;

  core::Material odd = MakeMaterial(SyntheticOptions{});
  odd.model = "mystery";
  core::WriteMaterial(dir / "odd.exr", odd);
  EXPECT_EQ(view((dir / "odd.exr").string()), 2) << out;
  EXPECT_NE(out.find("mystery"), std::string::npos) << out;

  EXPECT_EQ(photorig::testing::RunCommand(Photorig() + " view " + (dir / "good.exr").string() + " --snapshot " +
                                              (dir / "x.png").string() + " --light=1,2",
                                          &out),
            2);
  EXPECT_NE(out.find("--light"), std::string::npos) << out;
}

TEST(Cli, OversizedMaterialsAreDownsampledWithAMessage) {
  REQUIRE_GL();
  photorig::testing::TempDir dir;
  SyntheticOptions o;
  o.width = 64;
  o.height = 20;
  core::WriteMaterial(dir / "big.exr", MakeMaterial(o));
  std::string out;
  ASSERT_EQ(photorig::testing::RunCommand(Photorig() + " view " + (dir / "big.exr").string() +
                                              " --max-texture-size 16 --snapshot " + (dir / "small.png").string(),
                                          &out),
            0)
      << out;
  EXPECT_NE(out.find("downsampled by 4"), std::string::npos) << out;
  const core::ImageInfo info = core::ReadImageInfo(dir / "small.png");
  EXPECT_EQ(info.width, 16);
  EXPECT_EQ(info.height, 5);
}

TEST(Cli, InteractiveViewerRunsAFewFrames) {
  REQUIRE_GL();
  photorig::testing::TempDir dir;
  core::WriteMaterial(dir / "m.exr", MakeMaterial(SyntheticOptions{}));
  std::string out;
  ASSERT_EQ(photorig::testing::RunCommand(Photorig() + " view " + (dir / "m.exr").string() +
                                              " --frames 5 --no-vsync --window 320x240 --geometry sphere",
                                          &out),
            0)
      << out;
  EXPECT_NE(out.find("5 frames"), std::string::npos) << out;
}

TEST(Cli, NearestPhotoAndErrorModesWithADataset) {
  REQUIRE_GL();
  photorig::testing::TempDir dir;
  SyntheticOptions o;
  o.holes = false;
  const core::Material m = MakeMaterial(o);
  core::WriteMaterial(dir / "m.exr", m);
  // A tiny .lp dataset whose photos ARE the reference renders: the error must be ~0.
  const std::vector<std::array<float, 3>> lights = {{0, 0, 1}, {0.6f, 0, 0.8f}, {0, 0.6f, 0.8f}};
  std::string lp = "3\n";
  for (std::size_t k = 0; k < lights.size(); ++k) {
    const core::Image img = ReferenceRender(m, lights[k], std::nullopt);
    core::WriteOptions wo;
    wo.bits = 16;
    const std::string name = "img" + std::to_string(k) + ".tif";
    core::WriteImage(dir / name, img.view(), wo);
    lp += name + " " + std::to_string(lights[k][0]) + " " + std::to_string(lights[k][1]) + " " +
          std::to_string(lights[k][2]) + "\n";
  }
  photorig::testing::WriteText(dir / "set.lp", lp);
  SnapshotOptions so;
  so.render.light = {0.55f, 0.05f, 0.83f};  // nearest: light 1
  so.render.mode = DisplayMode::kPhoto;
  so.dataset = dir / "set.lp";
  SnapshotSummary summary;
  const core::Image photo = RenderOffscreen(m, so, &summary);
  EXPECT_EQ(summary.photo_index, 1);
  const core::Image expect = ReferenceRender(m, lights[1], std::nullopt);
  std::string where;
  EXPECT_LE(MaxCodeDifference(photo, expect, &where), 1) << where;
  so.render.light = lights[2];
  so.render.mode = DisplayMode::kError;
  so.render.error_gain = 1.0f;
  const core::Image err = RenderOffscreen(m, so, &summary);
  EXPECT_EQ(summary.photo_index, 2);
  int worst = 0;
  for (std::size_t i = 0; i < err.size(); ++i) worst = std::max(worst, GlCode(err.data()[i]));
  EXPECT_LE(worst, 8) << "error mode against the photo of the same light";  // sRGB of 16-bit + half-float noise
  std::string out;
  EXPECT_EQ(photorig::testing::RunCommand(Photorig() + " view " + (dir / "m.exr").string() +
                                              " --mode error --snapshot " + (dir / "x.png").string(),
                                          &out),
            2)
      << out;
  EXPECT_NE(out.find("needs a dataset"), std::string::npos) << out;
}

// --- the interactive viewer's screen: keys overlay, pane labels, zoom -------------------------

// A smooth lambert material (albedo gradients, flat normals) whose mask is a rectangle inside
// the frame: what a capture of a sample on a rig looks like.
core::Material SampleInFrame() {
  core::Material m(64, 48, core::MaterialChannels(core::MaterialModel::kLambert));
  m.model = core::ModelName(core::MaterialModel::kLambert);
  const int mask = m.RequireChannel("mask"), nz = m.RequireChannel("normal.z");
  const int a[3] = {m.RequireChannel("albedo.R"), m.RequireChannel("albedo.G"), m.RequireChannel("albedo.B")};
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x) {
      m.at(x, y, mask) = (x >= 16 && x < 40 && y >= 12 && y < 30) ? 1.0f : 0.0f;
      m.at(x, y, nz) = 1.0f;
      m.at(x, y, a[0]) = 0.1f + 0.8f * x / m.width();
      m.at(x, y, a[1]) = 0.1f + 0.8f * y / m.height();
      m.at(x, y, a[2]) = 0.5f + 0.3f * std::sin(0.2f * x + 0.15f * y);
    }
  return m;
}

struct Shot {
  ViewSummary summary;
  core::Image image;  // window codes / 255, top row first
};

Shot ViewerShot(const core::Material& m, const std::string& keys, bool overlay = false,
                std::optional<std::filesystem::path> dataset = std::nullopt, int width = 320, int height = 240) {
  photorig::testing::TempDir dir;
  ViewerOptions o;
  o.width = width;
  o.height = height;
  o.vsync = false;
  o.max_frames = 2;
  o.overlay = overlay;
  o.zoom_to_sample = false;
  o.keys = keys;
  o.dataset = dataset;
  o.screenshot = dir / "shot.png";
  Shot shot;
  shot.summary = RunViewer(m, o);
  core::ReadOptions read;
  read.decode = core::ReadOptions::Decode::kLinear;  // the codes as they are
  read.channels = 3;
  shot.image = core::ReadImage(dir / "shot.png", read);
  return shot;
}

int Code(const core::Image& im, int x, int y, int c) { return int(std::lround(im.at(x, y, c) * 255.0f)); }

// Pixels (any channel) that differ by more than `threshold` codes, and their bounding box.
struct Diff {
  int count = 0, x0 = 1 << 30, y0 = 1 << 30, x1 = -1, y1 = -1, worst = 0;
};
Diff Compare(const core::Image& a, const core::Image& b, int threshold) {
  Diff d;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x) {
      int m = 0;
      for (int c = 0; c < 3; ++c) m = std::max(m, std::abs(Code(a, x, y, c) - Code(b, x, y, c)));
      d.worst = std::max(d.worst, m);
      if (m <= threshold) continue;
      ++d.count;
      d.x0 = std::min(d.x0, x), d.y0 = std::min(d.y0, y), d.x1 = std::max(d.x1, x), d.y1 = std::max(d.y1, y);
    }
  return d;
}

TEST(Screen, KeysOverlayTogglesWithHAndQuestionMark) {
  REQUIRE_GL();
  const core::Material m = SampleInFrame();
  auto shot = [&](const std::string& keys) { return ViewerShot(m, keys, false, std::nullopt, 800, 600); };
  const Shot plain = shot("");
  const Shot help = shot("h");
  ASSERT_EQ(plain.image.width(), 800);
  ASSERT_EQ(plain.image.height(), 600);
  EXPECT_EQ(plain.summary.help_box[2], 0) << "the keys overlay is hidden by default";
  const auto box = help.summary.help_box;
  ASSERT_GT(box[2], 100);
  ASSERT_GT(box[3], 100);
  const Diff d = Compare(plain.image, help.image, 2);
  std::printf("keys overlay: %d pixels changed within (%d,%d)-(%d,%d); box (%d,%d) %dx%d\n", d.count, d.x0, d.y0, d.x1,
              d.y1, box[0], box[1], box[2], box[3]);
  EXPECT_GT(d.count, box[2] * box[3] / 4) << "the box darkens what is under it and writes the keys";
  EXPECT_EQ(box[0] + box[2], 800) << "top right";
  EXPECT_GE(d.x0, box[0]);
  EXPECT_GE(d.y0, box[1]);
  EXPECT_LT(d.x1, box[0] + box[2]);
  EXPECT_LT(d.y1, box[1] + box[3]);
  // '?' shows the same overlay; a second 'h' hides it again.
  EXPECT_EQ(Compare(help.image, shot("?").image, 1).count, 0);
  EXPECT_EQ(Compare(plain.image, shot("h,h").image, 1).count, 0);
  EXPECT_EQ(Compare(plain.image, shot("?,h").image, 1).count, 0);
}

TEST(Screen, ZoomToTheSampleShowsTheMaskBoxEnlarged) {
  REQUIRE_GL();
  const core::Material m = SampleInFrame();
  const Shot whole = ViewerShot(m, "");
  const Shot zoomed = ViewerShot(m, "z");
  EXPECT_DOUBLE_EQ(whole.summary.zoom, 1.0);
  ASSERT_EQ(zoomed.summary.material_rects.size(), 1u);
  const auto ra = whole.summary.material_rects[0], rc = zoomed.summary.material_rects[0];
  const auto pane = zoomed.summary.panes[0];
  // The mask box (x 16..40 of 64, y 12..30 of 48) fills 95% of the pane's limiting side,
  // centred: 320x240 pane, box 24x18 texels -> 12.67 px a texel (zoom 2.53 over the fit's 5).
  const double texel = double(rc[2]) / m.width();
  std::printf("zoom %.3f: material %dx%d at (%d,%d), %.3f px a texel\n", zoomed.summary.zoom, rc[2], rc[3], rc[0],
              rc[1], texel);
  EXPECT_NEAR(zoomed.summary.zoom, 0.95 * std::min(320.0 / 24, 240.0 / 18) / 5.0, 1e-9);
  const double box_x0 = rc[0] + 16 * texel, box_x1 = rc[0] + 40 * texel;
  const double box_y0 = rc[1] + 12 * texel, box_y1 = rc[1] + 30 * texel;
  EXPECT_NEAR(0.5 * (box_x0 + box_x1), pane[0] + 0.5 * pane[2], 1.0);
  EXPECT_NEAR(0.5 * (box_y0 + box_y1), pane[1] + 0.5 * pane[3], 1.0);
  EXPECT_NEAR(box_x1 - box_x0, 0.95 * pane[2], 2.0);
  // Every pixel of the zoomed box equals the whole view's pixel at the same material point
  // (bilinear between the whole view's pixels), and differs from the whole view's own pixel.
  const core::Image& a = whole.image;
  const core::Image& c = zoomed.image;
  double sum_same = 0, sum_other = 0;
  int n = 0, worst = 0;
  for (int y = int(box_y0) + 3; y < int(box_y1) - 3; ++y)
    for (int x = int(box_x0) + 3; x < int(box_x1) - 3; ++x) {
      const double u = (x + 0.5 - rc[0]) / rc[2], v = (y + 0.5 - rc[1]) / rc[3];
      const double ax = ra[0] + u * ra[2] - 0.5, ay = ra[1] + v * ra[3] - 0.5;
      const int x0 = int(std::floor(ax)), y0 = int(std::floor(ay));
      const double fx = ax - x0, fy = ay - y0;
      for (int ch = 0; ch < 3; ++ch) {
        const double expect = (1 - fy) * ((1 - fx) * Code(a, x0, y0, ch) + fx * Code(a, x0 + 1, y0, ch)) +
                              fy * ((1 - fx) * Code(a, x0, y0 + 1, ch) + fx * Code(a, x0 + 1, y0 + 1, ch));
        const double d = std::abs(Code(c, x, y, ch) - expect);
        sum_same += d;
        worst = std::max(worst, int(std::lround(d)));
        sum_other += std::abs(Code(c, x, y, ch) - Code(a, x, y, ch));
        ++n;
      }
    }
  ASSERT_GT(n, 3 * 200 * 150);
  std::printf("zoomed box against the whole view's crop: mean %.3f codes, worst %d; against the unzoomed pixel %.1f\n",
              sum_same / n, worst, sum_other / n);
  EXPECT_LT(sum_same / n, 1.0);
  EXPECT_LE(worst, 4);
  EXPECT_GT(sum_other / n, 10.0);
  // X goes back to the whole frame; PageUp zooms in about the centre.
  EXPECT_EQ(Compare(whole.image, ViewerShot(m, "z,x").image, 1).count, 0);
  EXPECT_NEAR(ViewerShot(m, "pageup").summary.zoom, 1.25, 1e-12);
}

TEST(Screen, PanesAreLabelledWithADataset) {
  REQUIRE_GL();
  photorig::testing::TempDir dir;
  const core::Material m = SampleInFrame();
  std::string lp = "2\n";
  const std::vector<std::array<float, 3>> lights = {{0, 0, 1}, {0.6f, 0, 0.8f}};
  for (std::size_t k = 0; k < lights.size(); ++k) {
    const core::Image img = ReferenceRender(m, lights[k], std::nullopt);
    core::WriteOptions wo;
    wo.bits = 16;
    core::WriteImage(dir / ("img" + std::to_string(k) + ".tif"), img.view(), wo);
    lp += "img" + std::to_string(k) + ".tif " + std::to_string(lights[k][0]) + " " + std::to_string(lights[k][1]) +
          " " + std::to_string(lights[k][2]) + "\n";
  }
  photorig::testing::WriteText(dir / "set.lp", lp);
  const Shot bare = ViewerShot(m, "", false, dir / "set.lp");
  const Shot labelled = ViewerShot(m, "", true, dir / "set.lp");
  ASSERT_EQ(labelled.summary.panes.size(), 2u);
  const auto left = labelled.summary.panes[0], right = labelled.summary.panes[1];
  // Labels sit at each pane's bottom left; the info lines at the top left.
  auto changed_in = [&](int x0, int y0, int x1, int y1) {
    int n = 0;
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) n += std::abs(Code(bare.image, x, y, 0) - Code(labelled.image, x, y, 0)) > 20;
    return n;
  };
  const int bottom = labelled.image.height();
  const int left_label = changed_in(left[0], bottom - 40, left[0] + left[2] / 2, bottom);
  const int right_label = changed_in(right[0], bottom - 40, right[0] + right[2] / 2, bottom);
  const int info = changed_in(0, 0, left[2], 40);
  std::printf("label pixels: left pane %d, right pane %d; info lines %d\n", left_label, right_label, info);
  EXPECT_GT(left_label, 100);
  EXPECT_GT(right_label, 100);
  EXPECT_GT(info, 300);
  // Nothing changes in the middle of the panes (the sample).
  EXPECT_EQ(changed_in(left[0] + left[2] / 4, 100, left[0] + 3 * left[2] / 4, 180), 0);
}

TEST(Cli, ViewerKeysAndScreenshotOptionsAreChecked) {
  REQUIRE_GL();
  photorig::testing::TempDir dir;
  core::WriteMaterial(dir / "m.exr", SampleInFrame());
  std::string out;
  EXPECT_EQ(photorig::testing::RunCommand(
                Photorig() + " view " + (dir / "m.exr").string() + " --frames 1 --keys z,bogus", &out),
            2);
  EXPECT_NE(out.find("unknown key 'bogus'"), std::string::npos) << out;
  EXPECT_EQ(photorig::testing::RunCommand(
                Photorig() + " view " + (dir / "m.exr").string() + " --screenshot " + (dir / "s.png").string(), &out),
            2);
  EXPECT_NE(out.find("needs --frames"), std::string::npos) << out;
  ASSERT_EQ(photorig::testing::RunCommand(Photorig() + " view " + (dir / "m.exr").string() +
                                              " --frames 2 --no-vsync --window 200x150 --keys z,? --screenshot " +
                                              (dir / "s.png").string(),
                                          &out),
            0)
      << out;
  const core::ImageInfo info = core::ReadImageInfo(dir / "s.png");
  EXPECT_EQ(info.width, 200);
  EXPECT_EQ(info.height, 150);
}

#ifdef PHOTORIG_HAVE_FIT
// Every model of the catalogue (core/material_model.h) round-trips through the whole chain:
// fit -> material EXR -> CPU render (fit::Reconstructor, what `photorig render` runs) -> GL. A
// new catalogue entry is held to all four by this test alone.
TEST(Catalogue, EveryModelRoundTripsFitExrRenderGl) {
  REQUIRE_GL();
  fit::testing::SyntheticOptions so;
  so.width = 24, so.height = 20, so.lights = 24;
  so.s_amplitude = 0.05;
  const fit::testing::Synthetic syn = fit::testing::MakeSynthetic(so);
  photorig::testing::TempDir dir;
  const std::vector<std::array<float, 3>> lights = {{0, 0, 1}, {0.5f, 0.3f, 0.8f}, {-0.6f, 0.2f, 0.5f}};
  for (core::MaterialModel model : core::AllModels()) {
    SCOPED_TRACE(core::ModelName(model));
    fit::FitOptions fo;
    fo.model = model;
    fo.normals.mode = fit::NormalsOptions::Mode::kFlat;
    fo.threads = 2;
    const fit::FitResult fitted = fit::FitLoaded(syn.dataset, syn.stack, syn.mask, fo);
    ASSERT_EQ(fitted.material.model, core::ModelName(model));
    if (core::IsBlend(model)) {  // the shared channels, then its parts' under "b<k>."
      const auto& names = fitted.material.channel_names();
      ASSERT_GE(names.size(), 5u);
      EXPECT_EQ(std::vector<std::string>(names.begin(), names.begin() + 4), core::MaterialChannels(model));
      for (std::size_t i = 4; i < names.size(); ++i) EXPECT_EQ(names[i][0], 'b') << names[i];
    } else {
      EXPECT_EQ(fitted.material.channel_names(), core::MaterialChannels(model));
    }
    // A fit of its own model family reproduces the synthetic lobe + s·H data: every model
    // explains most of it (relative MSE well under the data's own energy).
    EXPECT_LT(fitted.summary.fit.RelMse(), 0.2) << fitted.summary.BriefReport();

    // EXR: the same channels (the file sorts them), values and params.
    const auto path = dir / (std::string(core::ModelName(model)) + ".exr");
    core::WriteMaterial(path, fitted.material);
    const core::Material back = core::ReadMaterial(path);
    EXPECT_EQ(back.model, fitted.material.model);
    EXPECT_EQ(back.params, fitted.material.params);
    ASSERT_EQ(back.channels(), fitted.material.channels());
    for (const std::string& name : fitted.material.channel_names()) {
      const int a = fitted.material.FindChannel(name), b = back.FindChannel(name);
      ASSERT_GE(b, 0) << name;
      for (int y = 0; y < back.height(); ++y)
        for (int x = 0; x < back.width(); ++x) ASSERT_EQ(back.at(x, y, b), fitted.material.at(x, y, a)) << name;
    }

    // CPU render of the file = of the fit; GL render of the file within one 8-bit code of it.
    const fit::Reconstructor from_fit(fitted.material), from_file(back);
    EXPECT_EQ(from_file.kind(), model);
    for (const auto& l : lights) {
      const Eigen::Vector3f light = Eigen::Vector3f(l[0], l[1], l[2]).normalized();
      const core::Image cpu = from_file.Render(light, std::nullopt);
      const core::Image cpu_fit = from_fit.Render(light, std::nullopt);
      ASSERT_EQ(cpu.size(), cpu_fit.size());
      for (std::size_t i = 0; i < cpu.size(); ++i) ASSERT_EQ(cpu.data()[i], cpu_fit.data()[i]);
      float peak = 0;
      for (std::size_t i = 0; i < cpu.size(); ++i) peak = std::max(peak, cpu.data()[i]);
      EXPECT_GT(peak, 0.05f) << "the render is dark: nothing was fitted";
      SnapshotOptions snap;
      snap.render.light = l;
      const core::Image gl = RenderOffscreen(back, snap);
      std::string where;
      EXPECT_LE(MaxCodeDifference(gl, cpu, &where), 1) << "L=(" << l[0] << "," << l[1] << "," << l[2] << "): " << where;
    }
  }
}
#endif

}  // namespace
}  // namespace photorig::viewer
