#include "viewer/shaders.h"

#include <algorithm>
#include <cctype>
#include <sstream>

namespace photorig::viewer {
namespace {

// sRGB encode (mirrors core::LinearToSrgb), exposure and tone map: the relighting shader's and
// the blend's combine pass's one Display().
const char* const kDisplayFunctions = R"GLSL(
float Srgb(float v) {
  if (v <= 0.0) return 0.0;
  return v <= 0.0031308 ? v * 12.92 : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
}

// core::SrgbToLinear of a display value, clamped to [0, 1] first (a display-valued material).
vec3 SrgbDecode(vec3 c) {
  c = clamp(c, 0.0, 1.0);
  return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), step(vec3(0.04045), c));
}

vec3 Display(vec3 c) {
  c *= u_exposure_scale;
#if TONE == 1
  c = c / (vec3(1.0) + max(c, vec3(0.0)));
#elif TONE == 2  // Narkowicz's ACES fit
  c = max(c, vec3(0.0));
  c = (c * (2.51 * c + 0.03)) / (c * (2.43 * c + 0.59) + 0.14);
#endif
  c = clamp(c, 0.0, 1.0);
#if ENCODE
  return vec3(Srgb(c.r), Srgb(c.g), Srgb(c.b));
#else
  return c;
#endif
}

)GLSL";

// Shared prelude: the Blinn-Phong lobe mirrors core/blinn_phong.h guard for guard, the bases
// mirror core/rti_basis.h (PtmBasis, HshBasis) and core/material_model.h (PixelBasis), sRGB
// mirrors core::LinearToSrgb.
const char* const kRelightBody = R"GLSL(
in vec2 v_uv;
out vec4 o_color;

uniform sampler2D u_normal_mask;            // normal.xyz, mask
#if QUANTISED_WORDS
uniform usampler2D u_words[QUANTISED_WORDS];  // 14-bit codes, nine per texel, mask bit 126
uniform float u_qoffset[COEF_COUNT];
uniform float u_qscale[COEF_COUNT];
#else
uniform sampler2D u_coef[COEF_PLANES];      // coefficients in file order, then the mask
#endif
#if PHOTO
uniform sampler2D u_photo;                  // linear RGB, normalised like the fit's input
#endif
uniform vec3 u_light;        // L, unit (plane: sample frame; sphere: display frame)
uniform vec3 u_view;         // V, unit
uniform vec3 u_half;         // normalize(L + V), computed once per frame on the CPU
uniform vec3 u_flat_fr;      // f_r for the flat normal, computed once per frame on the CPU
uniform vec3 u_flat_normal;
uniform vec3 u_kd;
uniform vec3 u_ks;
uniform vec3 u_n;
uniform vec3 u_ward;         // ward+srf: alpha_x, alpha_y, phi (core/ward.h)
uniform vec3 u_lobe_kd[4];   // multi-phong+srf: the lobe of each label
uniform vec3 u_lobe_ks[4];
uniform vec3 u_lobe_n[4];
uniform float u_basis[9];    // light basis of ptm / hsh, once per frame
uniform float u_exposure_scale;  // 2^EV
uniform float u_residual_gain;
uniform float u_error_gain;
uniform vec3 u_background;
uniform vec2 u_source_size;      // the material file's size in pixels
uniform vec4 u_intrinsics;       // fx, fy, cx, cy (per-pixel view)
uniform mat3 u_sample_from_cam;
uniform mat3 u_object_from_world;  // sphere spin

const float kPi = 3.14159265358979;
#if RAW
#define OFF_COLOR vec4(0.0)
#else
#define OFF_COLOR vec4(u_background, 1.0)
#endif

float ClampedPow(float c, float e) { return c > 0.0 ? exp(e * log(c)) : 0.0; }

vec3 HalfVector(vec3 l, vec3 v) {
  vec3 h = l + v;
  float n2 = dot(h, h);
  return n2 > 1e-24 ? h * (1.0 / sqrt(n2)) : vec3(0.0);
}

vec3 BlinnPhong(vec3 n, vec3 l, vec3 h) {
  float nl = dot(n, l);
  if (!(nl > 0.0)) return vec3(0.0);
  float nh = dot(n, h);
  return u_kd * nl + u_ks * vec3(ClampedPow(nh, u_n.r), ClampedPow(nh, u_n.g), ClampedPow(nh, u_n.b));
}

// core/ward.h, guard for guard: tangent from the global angle, projected onto the plane ⊥ N.
vec3 WardLobe(vec3 n, vec3 l, vec3 v, vec3 h) {
  float nl = dot(n, l);
  if (!(nl > 0.0)) return vec3(0.0);
  vec3 t = vec3(cos(u_ward.z), sin(u_ward.z), 0.0);
  vec3 px = t - dot(t, n) * n;
  if (!(dot(px, px) > 1e-8)) {
    t = vec3(-sin(u_ward.z), cos(u_ward.z), 0.0);
    px = t - dot(t, n) * n;
  }
  vec3 x = px * (1.0 / sqrt(dot(px, px)));
  vec3 y = cross(n, x);
  float hn = dot(h, n);
  float spec = 0.0;
  if (hn > 0.0) {
    float ax = dot(h, x) / u_ward.x, ay = dot(h, y) / u_ward.y;
    float e = (ax * ax + ay * ay) / (hn * hn);
    if (!(e > 60.0)) spec = sqrt(nl / max(dot(n, v), 0.05)) * exp(-e);
  }
  return u_kd * nl + u_ks * spec;
}

void PtmBasis(vec3 l, out float b[9]) {
  b[0] = l.x * l.x; b[1] = l.y * l.y; b[2] = l.x * l.y; b[3] = l.x; b[4] = l.y; b[5] = 1.0;
  b[6] = 0.0; b[7] = 0.0; b[8] = 0.0;
}

void HshBasis(int order, vec3 l, out float h[9]) {
  float z = min(1.0, max(0.0, l.z));
  float phi = (l.x == 0.0 && l.y == 0.0) ? 0.0 : atan(l.y, l.x);
  float t = sqrt(max(0.0, z - z * z));
  h[0] = 1.0 / sqrt(2.0 * kPi);
  h[1] = sqrt(6.0 / kPi) * cos(phi) * t;
  h[2] = sqrt(3.0 / (2.0 * kPi)) * (-1.0 + 2.0 * z);
  h[3] = sqrt(6.0 / kPi) * sin(phi) * t;
  h[4] = 0.0; h[5] = 0.0; h[6] = 0.0; h[7] = 0.0; h[8] = 0.0;
  if (order < 3) return;
  h[4] = sqrt(30.0 / kPi) * cos(2.0 * phi) * (-z + z * z);
  h[5] = sqrt(30.0 / kPi) * cos(phi) * (-1.0 + 2.0 * z) * t;
  h[6] = sqrt(5.0 / (2.0 * kPi)) * (1.0 - 6.0 * z + 6.0 * z * z);
  h[7] = sqrt(30.0 / kPi) * sin(phi) * (-1.0 + 2.0 * z) * t;
  h[8] = sqrt(30.0 / kPi) * (-z + z * z) * sin(2.0 * phi);
}

DISPLAY_FUNCTIONS
float Finite(float v) { return (isnan(v) || isinf(v)) ? 0.0 : v; }

#define COEF(i) C[(i) / 4][(i) % 4]

void main() {
  vec2 uv = v_uv;
  vec3 L = u_light;
  vec3 V = u_view;
  vec3 H = u_half;
#if SPHERE
  vec2 s = vec2(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0);
  float r2 = dot(s, s);
  if (r2 > 1.0) { o_color = OFF_COLOR; return; }
  vec3 no = u_object_from_world * vec3(s, sqrt(1.0 - r2));   // sphere normal, object frame
  uv = vec2(0.5 + atan(no.x, no.z) / (2.0 * kPi), acos(clamp(no.y, -1.0, 1.0)) / kPi);
  vec3 t = vec3(no.z, 0.0, -no.x);
  t = dot(t, t) > 1e-12 ? normalize(t) : vec3(1.0, 0.0, 0.0);
  vec3 b = cross(no, t);
  vec3 lo = u_object_from_world * u_light;
  vec3 vo = u_object_from_world * u_view;
  L = vec3(dot(lo, t), dot(lo, b), dot(lo, no));   // tangent (sample) frame
  V = vec3(dot(vo, t), dot(vo, b), dot(vo, no));
  H = HalfVector(L, V);
#endif
  vec4 C[COEF_PLANES];
  FETCH_COEFFICIENTS
  float mask = COEF(COEF_COUNT);
#if FLAT && !SPHERE
  vec3 N = u_flat_normal;
#else
  vec3 N = texture(u_normal_mask, uv).xyz;
#endif
  if (!(mask > 0.5)) { o_color = OFF_COLOR; return; }
#if PER_PIXEL_VIEW && !SPHERE
  vec2 px = uv * u_source_size;
  vec3 ray = u_sample_from_cam * vec3((px.x - u_intrinsics.z) / u_intrinsics.x,
                                      (px.y - u_intrinsics.w) / u_intrinsics.y, 1.0);
  V = -normalize(ray);
  H = HalfVector(L, V);
#endif
#if NAIVE
  H = HalfVector(L, V);
#endif
  vec3 fr = vec3(0.0);
  vec3 res = vec3(0.0);
  vec3 f;
  // The lobe f_r (core::LobeKind).
#if LOBE_BLINN_PHONG
#if FLAT && !SPHERE && !PER_PIXEL_VIEW && !NAIVE
  fr = u_flat_fr;
#else
  fr = BlinnPhong(N, L, H);
#endif
#elif LOBE_WARD
  fr = WardLobe(N, L, V, H);
#elif LOBE_BLINN_PHONG_PER_LABEL
  int lab = clamp(int(floor(COEF(LABEL_SLOT) + 0.5)), 0, 3);
  float nl = dot(N, L);
  float nh = dot(N, H);
  vec3 ln = u_lobe_n[lab];
  fr = nl > 0.0 ? u_lobe_kd[lab] * nl + u_lobe_ks[lab] * vec3(ClampedPow(nh, ln.r), ClampedPow(nh, ln.g), ClampedPow(nh, ln.b))
                : vec3(0.0);
#endif
  // The per-pixel terms res_c = Σ_j a_cj b_j (core::Basis; core/material_model.h PixelBasis and
  // LightBasis, core/rti_basis.h).
#if BASIS_HALF_VECTOR
  res = vec3(dot(vec3(COEF(0), COEF(1), COEF(2)), H), dot(vec3(COEF(3), COEF(4), COEF(5)), H),
             dot(vec3(COEF(6), COEF(7), COEF(8)), H));
#elif PIXEL_BASIS
  float bas[9];
#if FLAT && !SPHERE && !PER_PIXEL_VIEW && !NAIVE
  for (int j = 0; j < 9; ++j) bas[j] = u_basis[j];   // N, L and H are the same for every pixel
#else
  float nl = max(0.0, dot(N, L));
#if BASIS_NORMAL_DOT_LIGHT
  bas[0] = nl;
#elif BASIS_HALF_VECTOR_AND_SHADING
  bas[0] = H.x; bas[1] = H.y; bas[2] = H.z; bas[3] = nl;
#elif BASIS_HALF_VECTOR_QUADRATIC
  bas[0] = H.x; bas[1] = H.y; bas[2] = H.z; bas[3] = H.x * H.x; bas[4] = H.y * H.y; bas[5] = H.x * H.y;
#endif
#endif
  LINEAR_MODEL
#elif LIGHT_BASIS
  float bas[9];
#if SPHERE || NAIVE
#if BASIS_PTM
  PtmBasis(L, bas);
#elif BASIS_HSH2
  HshBasis(2, L, bas);
#elif BASIS_HSH3
  HshBasis(3, L, bas);
#endif
#else
  for (int j = 0; j < 9; ++j) bas[j] = u_basis[j];
#endif
  LINEAR_MODEL
#endif
  f = fr + res;
#if LOBE_NONE  // the terms are the whole model: "f_r only" shows it, the residual view is 0
  fr = f;
  res = vec3(0.0);
#endif
  f = vec3(Finite(f.r), Finite(f.g), Finite(f.b));
#if DECODE  // a display-valued material: the sum is an sRGB code / 255 (not with RAW: see the combine)
  f = SrgbDecode(f);
  fr = SrgbDecode(fr);
#endif
#if RAW  // a blend's part: the linear quantity of the mode, summed by the combine pass (alpha = mask)
#if MODE == 1
  o_color = vec4(fr, 1.0);
#elif MODE == 2
  o_color = vec4(res, 1.0);
#else
  o_color = vec4(f, 1.0);
#endif
  return;
#endif
  vec3 outc;
#if MODE == 1
  outc = Display(fr);
#elif MODE == 2
  outc = clamp(vec3(0.5) + u_residual_gain * res, 0.0, 1.0);
#elif MODE == 3
  outc = clamp(vec3(0.5) + 0.5 * N, 0.0, 1.0);
#elif MODE == 4 && PHOTO
  outc = Display(texture(u_photo, uv).rgb);
#elif MODE == 5 && PHOTO
  outc = Display(abs(f - texture(u_photo, uv).rgb) * u_error_gain);
#else
  outc = Display(f);
#endif
  o_color = vec4(outc, 1.0);
}
)GLSL";

// The shader is specialised by the model's lobe and basis, not by the model: a new catalogue
// entry that combines an existing lobe and basis needs no GLSL. "LOBE_BLINN_PHONG" for
// ("LOBE_", "blinn-phong"): the name upper case, other characters as '_'.
std::string DefineName(const std::string& prefix, const char* name) {
  std::string out = prefix;
  for (const char* c = name; *c; ++c)
    out += std::isalnum(static_cast<unsigned char>(*c)) ? char(std::toupper(static_cast<unsigned char>(*c))) : '_';
  return out;
}

struct LobeDefine {
  core::LobeKind lobe;
  const char* name;
};
constexpr LobeDefine kLobeDefines[] = {{core::LobeKind::kNone, "none"},
                                       {core::LobeKind::kBlinnPhong, "blinn-phong"},
                                       {core::LobeKind::kWard, "ward"},
                                       {core::LobeKind::kBlinnPhongPerLabel, "blinn-phong-per-label"}};
struct BasisDefine {
  core::Basis basis;
  const char* name;
};
constexpr BasisDefine kBasisDefines[] = {{core::Basis::kNone, "none"},
                                         {core::Basis::kHalfVector, "half-vector"},
                                         {core::Basis::kPtm, "ptm"},
                                         {core::Basis::kHsh2, "hsh2"},
                                         {core::Basis::kHsh3, "hsh3"},
                                         {core::Basis::kNormalDotLight, "normal-dot-light"},
                                         {core::Basis::kHalfVectorAndShading, "half-vector-and-shading"},
                                         {core::Basis::kHalfVectorQuadratic, "half-vector-quadratic"}};

// The index of a coefficient channel among the uploaded slots (CoefficientChannels), or -1.
int SlotOf(Model model, const std::string& channel) {
  const auto& names = CoefficientChannels(model);
  const auto it = std::find(names.begin(), names.end(), channel);
  return it == names.end() ? -1 : int(it - names.begin());
}

// The linear models' per-channel sums, unrolled in the CPU's order (j = 0, 1, ...).
std::string LinearModelCode(Model model) {
  std::ostringstream s;
  const int m = core::LinearTerms(model);
  if (core::ModelInfo(model).luminance) {  // res_c = rgb_c · Σ_j a_Yj b_j
    const int rgb = SlotOf(model, "rgb.R");
    s << "float lum = 0.0;";
    for (int j = 0; j < m; ++j) s << " lum += COEF(" << j << ") * bas[" << j << "];";
    s << " res = vec3(COEF(" << rgb << "), COEF(" << rgb + 1 << "), COEF(" << rgb + 2 << ")) * lum;";
    return s.str();
  }
  s << "res = vec3(0.0);";
  for (int c = 0; c < 3; ++c)
    for (int j = 0; j < m; ++j) s << " res[" << c << "] += COEF(" << c * m + j << ") * bas[" << j << "];";
  return s.str();
}

}  // namespace

const char* ToString(Geometry geometry) { return geometry == Geometry::kPlane ? "plane" : "sphere"; }

const char* ToString(DisplayMode mode) {
  switch (mode) {
    case DisplayMode::kFull:
      return "full";
    case DisplayMode::kPhong:
      return "phong";
    case DisplayMode::kResidual:
      return "residual";
    case DisplayMode::kNormals:
      return "normals";
    case DisplayMode::kPhoto:
      return "photo";
    case DisplayMode::kError:
      return "error";
  }
  return "?";
}

const char* ToString(ToneMap tone) {
  switch (tone) {
    case ToneMap::kClamp:
      return "clamp";
    case ToneMap::kReinhard:
      return "reinhard";
    case ToneMap::kAces:
      return "aces";
  }
  return "?";
}

std::string ShaderKey::ToString() const {
  std::ostringstream s;
  s << ModelName(model) << (flat ? " flat" : " normals") << (per_pixel_view ? " perspective" : "") << " "
    << viewer::ToString(geometry) << (photo ? " +photo" : "") << (naive ? " naive" : "") << " mode "
    << viewer::ToString(mode) << " tone " << viewer::ToString(tone) << (encode ? " srgb" : " linear-out");
  if (quantised_words > 0) s << " quantised " << quantised_words;
  if (raw) s << " raw";
  if (decode) s << " decode";
  return s.str();
}

const std::string& RelightVertexShader() {
  static const std::string source = R"GLSL(#version 330 core
out vec2 v_uv;
void main() {
  // Triangle strip over the viewport: (0,0) (1,0) (0,1) (1,1); v_uv.y = 0 at the top row.
  vec2 c = vec2(float(gl_VertexID & 1), float((gl_VertexID >> 1) & 1));
  v_uv = vec2(c.x, 1.0 - c.y);
  gl_Position = vec4(c * 2.0 - 1.0, 0.0, 1.0);
}
)GLSL";
  return source;
}

std::string RelightFragmentShader(const ShaderKey& key) {
  std::ostringstream s;
  s << "#version 330 core\n";
  // The catalogue entry (core/material_model.h) as defines: the model, its lobe, its basis.
  const core::MaterialModelInfo& info = core::ModelInfo(key.model);
  s << "// model " << ModelName(key.model) << "\n";
  for (const auto& d : kLobeDefines)
    s << "#define " << DefineName("LOBE_", d.name) << " " << (d.lobe == info.lobe) << "\n";
  for (const auto& d : kBasisDefines)
    s << "#define " << DefineName("BASIS_", d.name) << " " << (d.basis == info.basis) << "\n";
  s << "#define LIGHT_BASIS " << core::IsLightBasis(info.basis) << "\n"
    << "#define PIXEL_BASIS " << core::IsPixelBasis(info.basis) << "\n"
    << "#define LABEL_SLOT " << SlotOf(key.model, "label") << "\n";
  s << "#define COEF_PLANES " << key.coefficient_planes << "\n"
    << "#define COEF_COUNT " << key.coefficients << "\n"
    << "#define BASIS_TERMS " << core::LinearTerms(key.model) << "\n"
    << "#define FLAT " << (key.flat ? 1 : 0) << "\n"
    << "#define PER_PIXEL_VIEW " << (key.per_pixel_view ? 1 : 0) << "\n"
    << "#define SPHERE " << (key.geometry == Geometry::kSphere ? 1 : 0) << "\n"
    << "#define PHOTO " << (key.photo ? 1 : 0) << "\n"
    << "#define NAIVE " << (key.naive ? 1 : 0) << "\n";
  s << "#define QUANTISED_WORDS " << key.quantised_words << "\n"
    << "#define MODE " << static_cast<int>(key.mode) << "\n"
    << "#define TONE " << static_cast<int>(key.tone) << "\n"
    << "#define ENCODE " << (key.encode ? 1 : 0) << "\n"
    << "#define RAW " << (key.raw ? 1 : 0) << "\n"
    << "#define DECODE " << (key.decode ? 1 : 0) << "\n";
  s << "#define FETCH_COEFFICIENTS";
  if (key.quantised_words > 0) {
    // One RGBA32UI fetch per nine coefficients; each 14-bit field decoded as offset + scale · code
    // (QuantisedCoefficients), the mask from bit 126 of word 0.
    using Q = QuantisedCoefficients;
    for (int w = 0; w < key.quantised_words; ++w) s << " uvec4 W" << w << " = texture(u_words[" << w << "], uv);";
    for (int i = 0; i < key.coefficients; ++i) {
      const int w = i / Q::kSlotsPerWord, bit = Q::kBits * (i % Q::kSlotsPerWord), lo = bit % 32;
      const char comp = "xyzw"[bit / 32];
      std::ostringstream field;
      field << "(W" << w << "." << comp << " >> " << lo << "u)";
      if (lo + Q::kBits > 32)
        field << " | (W" << w << "."
              << "xyzw"[bit / 32 + 1] << " << " << 32 - lo << "u)";
      s << " C[" << i / 4 << "][" << i % 4 << "] = u_qoffset[" << i << "] + u_qscale[" << i << "] * float(("
        << field.str() << ") & " << ((1u << Q::kBits) - 1) << "u);";
    }
    s << " C[" << key.coefficients / 4 << "][" << key.coefficients % 4 << "] = float((W0.w >> 30u) & 1u);";
  } else {
    for (int i = 0; i < key.coefficient_planes; ++i) s << " C[" << i << "] = texture(u_coef[" << i << "], uv);";
  }
  const bool linear = core::IsLightBasis(info.basis) || core::IsPixelBasis(info.basis);
  s << "\n#define LINEAR_MODEL " << (linear ? LinearModelCode(key.model) : std::string()) << "\n";
  std::string body = kRelightBody;
  body.replace(body.find("DISPLAY_FUNCTIONS"), std::string("DISPLAY_FUNCTIONS").size(), kDisplayFunctions);
  s << body;
  return s.str();
}

std::string BlendCombineShader(DisplayMode mode, ToneMap tone, bool encode, bool photo, bool decode) {
  std::ostringstream s;
  s << "#version 330 core\n"
    << "#define MODE " << static_cast<int>(mode) << "\n#define TONE " << static_cast<int>(tone) << "\n#define ENCODE "
    << (encode ? 1 : 0) << "\n#define PHOTO " << (photo ? 1 : 0) << "\n#define DECODE " << (decode ? 1 : 0) << "\n";
  s << R"GLSL(
in vec2 v_uv;
out vec4 o_color;
uniform sampler2D u_sum;       // Σ_k w_k (part k's raw output), alpha Σ_k w_k mask = the mask
uniform ivec2 u_origin;        // the viewport's origin: u_sum texel = fragment - origin
uniform vec3 u_background;
uniform float u_exposure_scale;
uniform float u_residual_gain;
uniform float u_error_gain;
#if PHOTO
uniform sampler2D u_photo;
#endif
)GLSL"
    << kDisplayFunctions << R"GLSL(
void main() {
  vec4 sum = texelFetch(u_sum, ivec2(gl_FragCoord.xy) - u_origin, 0);
  if (!(sum.a > 0.5)) { o_color = vec4(u_background, 1.0); return; }
#if DECODE && MODE != 2  // a display-valued blend: its weighted sum is the display value
  sum.rgb = SrgbDecode(sum.rgb);
#endif
  vec3 outc;
#if MODE == 2
  outc = clamp(vec3(0.5) + u_residual_gain * sum.rgb, 0.0, 1.0);
#elif MODE == 5 && PHOTO
  outc = Display(abs(sum.rgb - texture(u_photo, v_uv).rgb) * u_error_gain);
#else
  outc = Display(sum.rgb);
#endif
  o_color = vec4(outc, 1.0);
}
)GLSL";
  return s.str();
}

const std::string& TextVertexShader() {
  static const std::string source = R"GLSL(#version 330 core
layout(location = 0) in vec2 a_pos;   // pixels, origin top left
layout(location = 1) in vec2 a_uv;
layout(location = 2) in vec4 a_color;
uniform vec2 u_viewport;
out vec2 v_uv;
out vec4 v_color;
void main() {
  v_uv = a_uv;
  v_color = a_color;
  gl_Position = vec4(a_pos.x / u_viewport.x * 2.0 - 1.0, 1.0 - a_pos.y / u_viewport.y * 2.0, 0.0, 1.0);
}
)GLSL";
  return source;
}

const std::string& TextFragmentShader() {
  static const std::string source = R"GLSL(#version 330 core
in vec2 v_uv;
in vec4 v_color;
uniform sampler2D u_font;
out vec4 o_color;
void main() {
  // uv < 0 marks the background box (no glyph lookup).
  float a = v_uv.x < 0.0 ? 1.0 : texture(u_font, v_uv).r;
  o_color = vec4(v_color.rgb, v_color.a * a);
}
)GLSL";
  return source;
}

}  // namespace photorig::viewer
