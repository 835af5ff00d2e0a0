// CPU-side viewer tests: material packing, downsampling, per-frame constants, shader text, font.
#include <gtest/gtest.h>

#include <set>

#include "core/blinn_phong.h"
#include "core/error.h"
#include "core/rti_basis.h"
#include "tests/testing/testing.h"
#include "tests/viewer/synthetic.h"
#include "viewer/font.h"
#include "viewer/material_layout.h"
#include "viewer/shaders.h"

namespace photorig::viewer {
namespace {

using testing::MakeMaterial;
using testing::SyntheticOptions;

TEST(Layout, PacksEveryModelWithTheMaskAfterTheCoefficients) {
  for (Model model : AllModels()) {
    SyntheticOptions o;
    o.model = model;
    const core::Material m = MakeMaterial(o);
    PackSummary summary;
    const PackedMaterial p = PackMaterial(m, PackOptions{}, &summary);
    SCOPED_TRACE(ModelName(model));
    EXPECT_TRUE(summary.ok);
    EXPECT_EQ(p.downsample, 1);
    EXPECT_EQ(p.coefficients, int(CoefficientChannels(model).size()));
    ASSERT_EQ(int(p.planes.size()), 1 + p.coefficient_planes());
    for (int y = 0; y < m.height(); y += 5)
      for (int x = 0; x < m.width(); x += 3) {
        const std::size_t o4 = (std::size_t(y) * p.width + x) * 4;
        EXPECT_EQ(p.planes[0][o4 + 3], m.at(x, y, 0));
        for (int i = 0; i < p.coefficients; ++i)
          EXPECT_EQ(p.planes[1 + i / 4][o4 + i % 4], m.at(x, y, m.FindChannel(CoefficientChannels(model)[i])));
        const int i = p.coefficients;  // the mask slot
        EXPECT_EQ(p.planes[1 + i / 4][o4 + i % 4], m.at(x, y, 0));
      }
  }
}

TEST(Layout, DetectsFlatSamples) {
  SyntheticOptions o;
  o.flat = true;
  EXPECT_TRUE(PackMaterial(MakeMaterial(o), PackOptions{}).flat_normal.has_value());
  o.flat = false;
  EXPECT_FALSE(PackMaterial(MakeMaterial(o), PackOptions{}).flat_normal.has_value());
}

TEST(Layout, RejectsUnknownModelsAndMissingChannels) {
  core::Material m = MakeMaterial(SyntheticOptions{});
  m.source = "bad.exr";
  m.model = "brdf-of-the-future";
  try {
    PackMaterial(m, PackOptions{});
    FAIL() << "expected InputError";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.exr"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("brdf-of-the-future"), std::string::npos) << e.what();
  }
  core::Material partial(4, 4, {"mask", "normal.x", "normal.y", "normal.z", "s.R.x"});
  partial.model = "phong+srf";
  partial.source = "partial.exr";
  EXPECT_THROW(PackMaterial(partial, PackOptions{}), core::InputError);
  core::Material no_lobe = MakeMaterial(SyntheticOptions{});
  no_lobe.params.erase("ks");
  EXPECT_THROW(PackMaterial(no_lobe, PackOptions{}), core::InputError);
}

TEST(Layout, DownsamplesToTheTextureLimitWithAMessage) {
  SyntheticOptions o;
  o.width = 40;
  o.height = 9;
  const core::Material m = MakeMaterial(o);
  PackOptions po;
  po.max_texture_size = 16;
  PackSummary s;
  const PackedMaterial p = PackMaterial(m, po, &s);
  EXPECT_EQ(p.downsample, 4);
  EXPECT_EQ(p.width, 10);
  EXPECT_EQ(p.height, 3);
  EXPECT_LE(p.width, po.max_texture_size);
  EXPECT_NE(s.message.find("downsampled by 4"), std::string::npos) << s.message;
  EXPECT_NE(s.message.find("GL_MAX_TEXTURE_SIZE"), std::string::npos) << s.message;
  // A box average: the mask of a 4x4 block with holes lies strictly between 0 and 1 somewhere.
  bool fractional = false;
  for (int i = 0; i < p.width * p.height; ++i) fractional |= p.planes[0][i * 4 + 3] > 0 && p.planes[0][i * 4 + 3] < 1;
  EXPECT_TRUE(fractional);
  PackOptions bad;
  bad.max_texture_size = 0;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("max_texture_size"), std::string::npos);
}

TEST(Layout, FrameConstantsAreTheCoreFormula) {
  SyntheticOptions o;
  const PackedMaterial p = PackMaterial(MakeMaterial(o), PackOptions{});
  for (const std::array<float, 3>& l :
       {std::array<float, 3>{0, 0, 1}, {0.6f, 0, 0.8f}, {0, -0.28f, 0.96f}, {1, 0, 0}, {0, 0.6f, -0.8f}}) {
    const std::array<float, 3> v = {0, 0, 1};
    const FrameConstants k = ComputeFrameConstants(p, l, v);
    float h[3];
    core::HalfVector(l.data(), v.data(), h);
    const float n[3] = {0, 0, 1};
    for (int c = 0; c < 3; ++c) {
      EXPECT_EQ(k.half[c], h[c]);
      EXPECT_EQ(k.flat_fr[c], core::BlinnPhong(n, l.data(), v.data(), p.lobe.kd[c], p.lobe.ks[c], p.lobe.n[c]));
    }
    if (l[2] <= 0) {
      EXPECT_EQ(k.flat_fr[0], 0.0f);  // below the horizon
    }
  }
}

TEST(Layout, HshBasisIsOrthonormalOnTheHemisphere) {
  // ∫ h_i h_j dω over the upper hemisphere = δ_ij (Gautron et al. 2004).
  const int steps = 200;
  double gram[9][9] = {};
  for (int a = 0; a < steps; ++a)
    for (int b = 0; b < 2 * steps; ++b) {
      const double theta = (a + 0.5) / steps * M_PI / 2, phi = (b + 0.5) / (2 * steps) * 2 * M_PI;
      const float l[3] = {float(std::sin(theta) * std::cos(phi)), float(std::sin(theta) * std::sin(phi)),
                          float(std::cos(theta))};
      float h[9];
      core::HshBasis(3, l, h);
      const double dw = std::sin(theta) * (M_PI / 2 / steps) * (2 * M_PI / (2 * steps));
      for (int i = 0; i < 9; ++i)
        for (int j = 0; j < 9; ++j) gram[i][j] += h[i] * h[j] * dw;
    }
  for (int i = 0; i < 9; ++i)
    for (int j = 0; j < 9; ++j) EXPECT_NEAR(gram[i][j], i == j ? 1.0 : 0.0, 2e-3) << i << "," << j;
}

TEST(Layout, QuantisedCoefficientsDecodeWithinHalfAStep) {
  for (Model model : AllModels()) {
    SyntheticOptions o;
    o.model = model;
    const PackedMaterial p = PackMaterial(MakeMaterial(o), PackOptions{});
    const QuantisedCoefficients q = QuantiseCoefficients(p);
    SCOPED_TRACE(ModelName(model));
    ASSERT_EQ(q.words, std::max(1, (p.coefficients + 8) / 9));
    ASSERT_EQ(int(q.offset.size()), p.coefficients);
    float worst = 0;
    for (std::size_t px = 0; px < std::size_t(p.width) * p.height; ++px) {
      const bool mask = p.planes[1 + p.coefficients / 4][px * 4 + p.coefficients % 4] > 0.5f;
      EXPECT_EQ((q.texels[0][px * 4 + 3] >> 30) & 1u, mask ? 1u : 0u);
      if (!mask) continue;
      for (int i = 0; i < p.coefficients; ++i) {
        // Decode as the shader does (viewer/shaders.cpp FETCH_COEFFICIENTS).
        const std::uint32_t* t = &q.texels[std::size_t(i / 9)][px * 4];
        const int bit = 14 * (i % 9);
        std::uint32_t code = t[bit / 32] >> (bit % 32);
        if (bit % 32 + 14 > 32) code |= t[bit / 32 + 1] << (32 - bit % 32);
        code &= 16383u;
        const float v = q.offset[std::size_t(i)] + q.scale[std::size_t(i)] * float(code);
        const float want = p.planes[1 + i / 4][px * 4 + i % 4];
        EXPECT_LE(std::abs(v - want), 0.5f * q.scale[std::size_t(i)] * 1.0001f + 1e-7f);
        worst = std::max(worst, std::abs(v - want));
      }
    }
    EXPECT_FLOAT_EQ(worst, q.max_error);
    if (p.coefficients > 0) {
      EXPECT_LT(q.max_error, 1e-4f);  // synthetic ranges are within ±1.2
    }
  }
}

// The shader is specialised by the catalogue entry's lobe and basis (core/material_model.h).
TEST(Shaders, EverySpecialisationNamesItsLobeAndBasisAndFetchesItsPlanes) {
  for (Model model : AllModels()) {
    SCOPED_TRACE(ModelName(model));
    SyntheticOptions o;
    o.model = model;
    const PackedMaterial p = PackMaterial(MakeMaterial(o), PackOptions{});
    ShaderKey key{model, p.coefficient_planes(), p.coefficients};
    const std::string fs = RelightFragmentShader(key);
    EXPECT_EQ(fs.rfind("#version 330 core", 0), 0u);
    EXPECT_NE(fs.find(std::string("// model ") + ModelName(model) + "\n"), std::string::npos);
    const core::MaterialModelInfo& info = core::ModelInfo(model);
    const bool phong = info.lobe == core::LobeKind::kBlinnPhong, srf = info.basis == core::Basis::kHalfVector;
    EXPECT_NE(fs.find(std::string("#define LOBE_BLINN_PHONG ") + (phong ? "1" : "0")), std::string::npos);
    EXPECT_NE(fs.find(std::string("#define BASIS_HALF_VECTOR ") + (srf ? "1" : "0")), std::string::npos);
    EXPECT_NE(fs.find(std::string("#define LIGHT_BASIS ") + (core::IsLightBasis(info.basis) ? "1" : "0")),
              std::string::npos);
    EXPECT_NE(fs.find("C[" + std::to_string(p.coefficient_planes() - 1) + "] = texture"), std::string::npos);
    EXPECT_EQ(fs.find("C[" + std::to_string(p.coefficient_planes()) + "] = texture"), std::string::npos);
  }
}

TEST(Font, EveryOverlayCharacterHasADistinctGlyph) {
  const std::string chars = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ.,-+:=()/%#[]_";
  std::set<std::vector<uint8_t>> seen;
  for (char c : chars) {
    const uint8_t* rows = GlyphRows(c);
    std::vector<uint8_t> v(rows, rows + kGlyphHeight);
    int bits = 0;
    for (uint8_t r : v) {
      EXPECT_EQ(r & ~0x1F, 0) << c;
      bits += __builtin_popcount(r);
    }
    EXPECT_GT(bits, 0) << c;
    EXPECT_TRUE(seen.insert(v).second) << "duplicate glyph for '" << c << "'";
  }
  EXPECT_EQ(GlyphRows('a'), GlyphRows('A'));
  EXPECT_EQ(GlyphRows('~'), GlyphRows('?'));  // unknown characters
  const FontAtlas atlas = BuildFontAtlas();
  int lit = 0;
  for (uint8_t p : atlas.pixels) lit += p != 0;
  EXPECT_GT(lit, 300);
}

}  // namespace
}  // namespace photorig::viewer
