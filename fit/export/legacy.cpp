#include "fit/export/legacy.h"

#include <cmath>
#include <cstring>
#include <sstream>
#include <vector>

#include "core/error.h"
#include "core/fs.h"
#include "fit/export/quantize.h"
#include "fit/models.h"

namespace photorig::fit::exporter {
namespace {

const char* const kLetters[3] = {"R", "G", "B"};

core::Material EmptyDisplay(ModelKind kind, int w, int h) {
  core::Material m(w, h, MaterialChannels(kind));
  m.model = ModelName(kind);
  m.params = {{"basis", kind == ModelKind::kHsh2 || kind == ModelKind::kHsh3 ? "hsh" : "ptm6"},
              {"encoding", "srgb"},
              {"view", {0, 0, 1}},
              {"light_model", "directional"}};
  if (kind == ModelKind::kHsh2 || kind == ModelKind::kHsh3) m.params["order"] = kind == ModelKind::kHsh2 ? 2 : 3;
  const int mask = m.RequireChannel("mask"), nz = m.RequireChannel("normal.z");
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) m.at(x, y, mask) = 1.0f, m.at(x, y, nz) = 1.0f;
  return m;
}

std::vector<uint8_t> MaskOf(const core::Material& m) {
  const int c = m.RequireChannel("mask");
  std::vector<uint8_t> mask(std::size_t(m.width()) * m.height());
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x) mask[std::size_t(y) * m.width() + x] = m.at(x, y, c) > 0.5f;
  return mask;
}

// Copies mask and normals of `from` into `to` (same size).
void CopyGeometry(const core::Material& from, core::Material* to) {
  for (const char* n : {"mask", "normal.x", "normal.y", "normal.z"}) {
    const int a = from.FindChannel(n), b = to->FindChannel(n);
    if (a < 0 || b < 0) continue;
    for (int y = 0; y < from.height(); ++y)
      for (int x = 0; x < from.width(); ++x) to->at(x, y, b) = from.at(x, y, a);
  }
}

// `to`'s index of each of `from`'s channels by name (-1 where `to` has none): a display-valued
// material exported as it is has its own channel layout, not EmptyDisplay's.
std::vector<int> ChannelMap(const core::Material& from, const core::Material& to) {
  std::vector<int> map;
  for (const std::string& name : from.channel_names()) map.push_back(to.FindChannel(name));
  return map;
}

std::string Bytes(const std::vector<uint8_t>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size());
}

}  // namespace

core::Material QuantizePtm(const core::Material& display, double clip, std::string* bytes) {
  const auto kind = ParseModelName(display.model);
  PHOTORIG_CHECK(kind == ModelKind::kPtm || kind == ModelKind::kPtmLrgb);
  const bool lrgb = kind == ModelKind::kPtmLrgb;
  const int w = display.width(), h = display.height();
  const auto mask = MaskOf(display);
  std::vector<QuantGroup> groups(6);
  for (int j = 0; j < 6; ++j) {
    if (lrgb) {
      groups[j].channels = {display.RequireChannel("ptm.Y." + std::to_string(j))};
    } else {
      for (const char* c : kLetters)
        groups[j].channels.push_back(display.RequireChannel(std::string("ptm.") + c + "." + std::to_string(j)));
    }
    ChooseRange(display, mask, clip, true, &groups[j]);
    // The file's bias is an integer code: snap it, widening the scale so the range still fits.
    QuantGroup& g = groups[j];
    const float lo = -g.bias * g.scale, hi = lo + g.scale;
    const float b = std::round(255.0f * g.bias) / 255.0f;
    float s = g.scale;
    if (b < 1.0f) s = std::max(s, hi / (1.0f - b));
    if (b > 0.0f) s = std::max(s, -lo / b);
    g.bias = b, g.scale = std::max(s, 1e-6f);
  }
  core::Material q = EmptyDisplay(*kind, w, h);
  CopyGeometry(display, &q);
  const std::vector<int> to_q = ChannelMap(display, q);
  std::ostringstream head;
  head << "PTM_1.2\n" << (lrgb ? "PTM_FORMAT_LRGB" : "PTM_FORMAT_RGB") << "\n" << w << "\n" << h << "\n";
  head.precision(9);
  // a (0..255 display units) = (raw − bias) · scale = 255 · v, v our display value.
  for (int j = 0; j < 6; ++j) head << groups[j].scale << (j < 5 ? " " : "\n");
  for (int j = 0; j < 6; ++j) head << int(std::lround(255.0f * groups[j].bias)) << (j < 5 ? " " : "\n");
  std::vector<uint8_t> data;
  const int blocks = lrgb ? 1 : 3;
  data.reserve(std::size_t(w) * h * (lrgb ? 9 : 18));
  for (int c = 0; c < blocks; ++c)
    for (int row = h - 1; row >= 0; --row)  // bottom to top
      for (int x = 0; x < w; ++x)
        for (int j = 0; j < 6; ++j) {
          const int ch = groups[j].channels[lrgb ? 0 : c];
          const uint8_t code = Quantize(display.at(x, row, ch), groups[j]);
          data.push_back(code);
          q.at(x, row, to_q[ch]) = Dequantize(code, groups[j]);
        }
  if (lrgb) {
    int rgb[3];
    for (int c = 0; c < 3; ++c) rgb[c] = display.RequireChannel(std::string("rgb.") + kLetters[c]);
    for (int row = h - 1; row >= 0; --row)
      for (int x = 0; x < w; ++x)
        for (int c = 0; c < 3; ++c) {
          const float v = std::clamp(display.at(x, row, rgb[c]), 0.0f, 1.0f);
          const uint8_t code = static_cast<uint8_t>(std::lround(255.0f * v));
          data.push_back(code);
          q.at(x, row, q.RequireChannel(std::string("rgb.") + kLetters[c])) = code / 255.0f;
        }
  }
  if (bytes) *bytes = head.str() + Bytes(data);
  q.provenance = display.provenance;
  return q;
}

core::Material QuantizeRti(const core::Material& display, double clip, std::string* bytes) {
  const auto kind = ParseModelName(display.model);
  PHOTORIG_CHECK(kind == ModelKind::kHsh2 || kind == ModelKind::kHsh3);
  const int terms = LinearTerms(*kind);
  const int w = display.width(), h = display.height();
  const auto mask = MaskOf(display);
  std::vector<QuantGroup> groups(terms);
  for (int j = 0; j < terms; ++j) {
    for (const char* c : kLetters)
      groups[j].channels.push_back(display.RequireChannel(std::string("hsh.") + c + "." + std::to_string(j)));
    ChooseRange(display, mask, clip, true, &groups[j]);
  }
  core::Material q = EmptyDisplay(*kind, w, h);
  CopyGeometry(display, &q);
  const std::vector<int> to_q = ChannelMap(display, q);
  std::ostringstream head;
  head << "#HSH1.2\n3\n" << w << " " << h << " 3\n" << terms << " 2 1\n";
  std::string out = head.str();
  // a = (c / 255) · scale + bias: scale = s, bias = −b · s.
  std::vector<float> sc(terms), bi(terms);
  for (int j = 0; j < terms; ++j) sc[j] = groups[j].scale, bi[j] = -groups[j].bias * groups[j].scale;
  out.append(reinterpret_cast<const char*>(sc.data()), sizeof(float) * terms);
  out.append(reinterpret_cast<const char*>(bi.data()), sizeof(float) * terms);
  std::vector<uint8_t> data;
  data.reserve(std::size_t(w) * h * terms * 3);
  for (int row = 0; row < h; ++row)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        for (int j = 0; j < terms; ++j) {
          const int ch = groups[j].channels[c];
          const uint8_t code = Quantize(display.at(x, row, ch), groups[j]);
          data.push_back(code);
          q.at(x, row, to_q[ch]) = (code / 255.0f) * sc[j] + bi[j];
        }
  if (bytes) *bytes = out + Bytes(data);
  q.provenance = display.provenance;
  return q;
}

core::Material WritePtm(const std::filesystem::path& path, const core::Material& display, double clip) {
  std::string bytes;
  core::Material q = QuantizePtm(display, clip, &bytes);
  core::WriteFileAtomic(path, bytes);
  return q;
}

core::Material WriteRti(const std::filesystem::path& path, const core::Material& display, double clip) {
  std::string bytes;
  core::Material q = QuantizeRti(display, clip, &bytes);
  core::WriteFileAtomic(path, bytes);
  return q;
}

bool IsLegacyRtiPath(const std::filesystem::path& path) {
  const std::string ext = path.extension().string();
  return ext == ".ptm" || ext == ".rti" || ext == ".PTM" || ext == ".RTI";
}

namespace {

// A cursor over the file's bytes that reads '\n'-terminated header lines.
struct Cursor {
  const std::string& s;
  std::size_t pos = 0;
  int line = 0;
  bool Line(std::string* out) {
    if (pos >= s.size()) return false;
    const std::size_t e = s.find('\n', pos);
    if (e == std::string::npos) return false;
    *out = s.substr(pos, e - pos);
    if (!out->empty() && out->back() == '\r') out->pop_back();
    pos = e + 1;
    ++line;
    return true;
  }
};

}  // namespace

core::Material ReadLegacyRti(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) core::ThrowInput(path, 0, "file not found");
  const std::string s = core::ReadFile(path);
  Cursor cur{s};
  std::string l;
  const auto need = [&](const std::string& what) {
    if (!cur.Line(&l)) core::ThrowInput(path, cur.line + 1, "file ends in the header: expected " + what);
    return l;
  };
  const auto numbers = [&](const std::string& text, std::size_t count, const std::string& what) {
    std::istringstream in(text);
    std::vector<double> v;
    double d;
    while (in >> d) v.push_back(d);
    if (v.size() != count) core::ThrowInput(path, cur.line, "expected " + what);
    for (double x : v)
      if (!std::isfinite(x)) core::ThrowInput(path, cur.line, "non-finite number: expected " + what);
    return v;
  };
  const std::string first = need("'PTM_1.2' or '#HSH1.2'");
  if (first.rfind("PTM_1.", 0) == 0) {
    const std::string fmt = need("the format string");
    const bool lrgb = fmt == "PTM_FORMAT_LRGB";
    if (!lrgb && fmt != "PTM_FORMAT_RGB")
      core::ThrowInput(path, cur.line,
                       "unsupported PTM format '" + fmt + "': expected PTM_FORMAT_RGB or PTM_FORMAT_LRGB (raw)");
    if (lrgb && first != "PTM_1.2") core::ThrowInput(path, 1, "LRGB PTMs are read in version PTM_1.2 only");
    // Width and height: one line each, or both on one line.
    std::vector<double> wh;
    {
      std::istringstream in(need("the width"));
      double d;
      while (in >> d) wh.push_back(d);
      if (wh.size() == 1) {
        std::istringstream in2(need("the height"));
        while (in2 >> d) wh.push_back(d);
      }
    }
    if (wh.size() != 2 || wh[0] < 1 || wh[1] < 1 || wh[0] > 1 << 16 || wh[1] > 1 << 16 || wh[0] != std::floor(wh[0]) ||
        wh[1] != std::floor(wh[1]))
      core::ThrowInput(path, cur.line, "expected the width and height (positive integers)");
    const int w = int(wh[0]), h = int(wh[1]);
    const auto scale = numbers(need("6 scale floats"), 6, "6 scale floats");
    const auto bias = numbers(need("6 bias integers"), 6, "6 bias integers");
    const std::size_t n = std::size_t(w) * h * (lrgb ? 9 : 18);
    if (s.size() - cur.pos < n)
      core::ThrowInput(
          path, 0,
          "truncated: " + std::to_string(s.size() - cur.pos) + " bytes of coefficients, expected " + std::to_string(n));
    const ModelKind kind = lrgb ? ModelKind::kPtmLrgb : ModelKind::kPtm;
    core::Material m = EmptyDisplay(kind, w, h);
    const auto* data = reinterpret_cast<const uint8_t*>(s.data() + cur.pos);
    std::size_t i = 0;
    std::vector<int> ch(18);
    for (int c = 0; c < (lrgb ? 1 : 3); ++c)
      for (int j = 0; j < 6; ++j)
        ch[c * 6 + j] = m.RequireChannel(lrgb ? "ptm.Y." + std::to_string(j)
                                              : std::string("ptm.") + kLetters[c] + "." + std::to_string(j));
    for (int c = 0; c < (lrgb ? 1 : 3); ++c)
      for (int row = h - 1; row >= 0; --row)
        for (int x = 0; x < w; ++x)
          for (int j = 0; j < 6; ++j) m.at(x, row, ch[c * 6 + j]) = float((data[i++] - bias[j]) * scale[j] / 255.0);
    if (lrgb) {
      int rgb[3];
      for (int c = 0; c < 3; ++c) rgb[c] = m.RequireChannel(std::string("rgb.") + kLetters[c]);
      for (int row = h - 1; row >= 0; --row)
        for (int x = 0; x < w; ++x)
          for (int c = 0; c < 3; ++c) m.at(x, row, rgb[c]) = data[i++] / 255.0f;
    }
    m.source = path;
    m.provenance = {{"tool", "ptm file"}, {"file", path.filename().string()}};
    return m;
  }
  if (first.rfind("#HSH1.2", 0) == 0) {
    std::string t = need("the RTI type (3 = HSH)");
    while (!t.empty() && t[0] == '#') t = need("the RTI type (3 = HSH)");
    if (numbers(t, 1, "the RTI type 3 (HSH)")[0] != 3) core::ThrowInput(path, cur.line, "RTI type must be 3 (HSH)");
    const auto whb = numbers(need("width height bands"), 3, "width height bands");
    if (whb[2] != 3) core::ThrowInput(path, cur.line, "only 3 colour bands are read");
    const int w = int(whb[0]), h = int(whb[1]);
    if (w < 1 || h < 1 || w > 1 << 16 || h > 1 << 16) core::ThrowInput(path, cur.line, "bad width or height");
    const auto basis = numbers(need("terms basis_type element_size"), 3, "terms basis_type element_size");
    const int terms = int(basis[0]);
    if ((terms != 4 && terms != 9) || basis[2] != 1)
      core::ThrowInput(path, cur.line, "expected 4 or 9 HSH terms of 1 byte");
    const std::size_t need_bytes = sizeof(float) * 2 * terms + std::size_t(w) * h * 3 * terms;
    if (s.size() - cur.pos < need_bytes)
      core::ThrowInput(path, 0,
                       "truncated: " + std::to_string(s.size() - cur.pos) + " bytes after the header, expected " +
                           std::to_string(need_bytes));
    std::vector<float> sc(terms), bi(terms);
    std::memcpy(sc.data(), s.data() + cur.pos, sizeof(float) * terms);
    std::memcpy(bi.data(), s.data() + cur.pos + sizeof(float) * terms, sizeof(float) * terms);
    for (int j = 0; j < terms; ++j)
      if (!std::isfinite(sc[j]) || !std::isfinite(bi[j])) core::ThrowInput(path, 0, "non-finite scale or bias");
    const ModelKind kind = terms == 4 ? ModelKind::kHsh2 : ModelKind::kHsh3;
    core::Material m = EmptyDisplay(kind, w, h);
    std::vector<int> ch(3 * terms);
    for (int c = 0; c < 3; ++c)
      for (int j = 0; j < terms; ++j)
        ch[c * terms + j] = m.RequireChannel(std::string("hsh.") + kLetters[c] + "." + std::to_string(j));
    const auto* data = reinterpret_cast<const uint8_t*>(s.data() + cur.pos + sizeof(float) * 2 * terms);
    std::size_t i = 0;
    for (int row = 0; row < h; ++row)
      for (int x = 0; x < w; ++x)
        for (int c = 0; c < 3; ++c)
          for (int j = 0; j < terms; ++j) m.at(x, row, ch[c * terms + j]) = (data[i++] / 255.0f) * sc[j] + bi[j];
    m.source = path;
    m.provenance = {{"tool", "rti file"}, {"file", path.filename().string()}};
    return m;
  }
  core::ThrowInput(path, 1, "not a PTM 1.2 or HSH .rti file (first line '" + first.substr(0, 32) + "')");
}

}  // namespace photorig::fit::exporter
