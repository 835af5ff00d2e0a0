#include "fit/export/web.h"

#include <cmath>
#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "fit/export/jpeg.h"

namespace photorig::fit::exporter {
namespace {

// relight's PTM basis (1, x, y, x², xy, y²) term j is our ptm6 term kPtmFromRelight[j]
// (core/rti_basis.h: x², y², xy, x, y, 1).
constexpr int kPtmFromRelight[6] = {5, 3, 4, 0, 2, 1};
const char* const kLetters[3] = {"R", "G", "B"};

std::vector<uint8_t> ReadBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) core::ThrowInput(path, 0, "cannot open file");
  return std::vector<uint8_t>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

}  // namespace

std::string WebPlanes::type() const { return kind == ModelKind::kHsh2 || kind == ModelKind::kHsh3 ? "hsh" : "ptm"; }
std::string WebPlanes::colorspace() const { return kind == ModelKind::kPtmLrgb ? "lrgb" : "rgb"; }

std::vector<std::string> WebPlaneChannels(ModelKind kind) {
  std::vector<std::string> out;
  switch (kind) {
    case ModelKind::kPtm:
      for (int j = 0; j < 6; ++j)
        for (const char* c : kLetters)
          out.push_back(std::string("ptm.") + c + "." + std::to_string(kPtmFromRelight[j]));
      break;
    case ModelKind::kPtmLrgb:
      for (const char* c : kLetters) out.push_back(std::string("rgb.") + c);
      for (int j = 0; j < 6; ++j) out.push_back("ptm.Y." + std::to_string(kPtmFromRelight[j]));
      break;
    case ModelKind::kHsh2:
    case ModelKind::kHsh3:
      for (int j = 0; j < LinearTerms(kind); ++j)
        for (const char* c : kLetters) out.push_back(std::string("hsh.") + c + "." + std::to_string(j));
      break;
    default:
      PHOTORIG_CHECK(false && "not a web type");
  }
  return out;
}

WebPlanes QuantizeWeb(const core::Material& display, int quality, double clip) {
  WebPlanes p;
  const auto kind = ParseModelName(display.model);
  PHOTORIG_CHECK(kind.has_value());
  p.kind = *kind;
  p.width = display.width();
  p.height = display.height();
  p.quality = quality;
  const int mask_c = display.RequireChannel("mask");
  p.mask.resize(std::size_t(p.width) * p.height);
  for (int y = 0; y < p.height; ++y)
    for (int x = 0; x < p.width; ++x) p.mask[std::size_t(y) * p.width + x] = display.at(x, y, mask_c) > 0.5f;
  for (const std::string& name : WebPlaneChannels(p.kind)) {
    QuantGroup g;
    g.channels = {display.RequireChannel(name)};
    if (name.rfind("rgb.", 0) == 0) {
      g.scale = 1.0f, g.bias = 0.0f;  // relight: the LRGB base colour has no scale or bias
    } else {
      ChooseRange(display, p.mask, clip, true, &g);
    }
    p.planes.push_back(g);
  }
  const int njpegs = (p.nplanes() + 2) / 3;
  std::vector<uint8_t> rgb(std::size_t(p.width) * p.height * 3);
  for (int i = 0; i < njpegs; ++i) {
    for (int y = 0; y < p.height; ++y)
      for (int x = 0; x < p.width; ++x)
        for (int k = 0; k < 3; ++k) {
          const int plane = 3 * i + k;
          const std::size_t o = (std::size_t(y) * p.width + x) * 3 + k;
          if (plane >= p.nplanes()) {
            rgb[o] = 0;
            continue;
          }
          const QuantGroup& g = p.planes[plane];
          rgb[o] = Quantize(display.at(x, y, g.channels[0]), g);
        }
    p.jpegs.push_back(EncodeJpeg(rgb.data(), p.width, p.height, quality));
    p.rgb.push_back(DecodeJpeg(p.jpegs.back(), "plane_" + std::to_string(i) + ".jpg", p.width, p.height));
  }
  return p;
}

core::Material DequantizeWeb(const WebPlanes& p) {
  core::Material m(p.width, p.height, MaterialChannels(p.kind));
  m.model = ModelName(p.kind);
  m.params = {{"basis", p.type() == "hsh" ? "hsh" : "ptm6"},
              {"encoding", "srgb"},
              {"view", {0, 0, 1}},
              {"light_model", "directional"}};
  if (p.kind == ModelKind::kHsh2 || p.kind == ModelKind::kHsh3) m.params["order"] = p.kind == ModelKind::kHsh2 ? 2 : 3;
  const auto names = WebPlaneChannels(p.kind);
  std::vector<int> ch;
  for (const auto& n : names) ch.push_back(m.RequireChannel(n));
  const int mask_c = m.RequireChannel("mask"), nz = m.RequireChannel("normal.z");
  for (int y = 0; y < p.height; ++y)
    for (int x = 0; x < p.width; ++x) {
      const std::size_t i = std::size_t(y) * p.width + x;
      m.at(x, y, mask_c) = p.mask.empty() || p.mask[i] ? 1.0f : 0.0f;
      m.at(x, y, nz) = 1.0f;
      for (int plane = 0; plane < p.nplanes(); ++plane) {
        const uint8_t c = p.rgb[plane / 3][i * 3 + plane % 3];
        m.at(x, y, ch[plane]) = Dequantize(c, p.planes[plane]);
      }
    }
  return m;
}

nlohmann::json WebInfo(const WebPlanes& p, const nlohmann::json& lights_flat, const nlohmann::json& extra) {
  nlohmann::json scale = nlohmann::json::array(), bias = nlohmann::json::array(), range = nlohmann::json::array();
  for (const auto& g : p.planes) {
    scale.push_back(g.scale);
    bias.push_back(g.bias);
    range.push_back(g.scale);
  }
  nlohmann::json info = {{"width", p.width},
                         {"height", p.height},
                         {"format", "jpg"},
                         {"type", p.type()},
                         {"colorspace", p.colorspace()},
                         {"nplanes", p.nplanes()},
                         {"quality", p.quality},
                         {"lights", lights_flat},
                         {"materials", nlohmann::json::array({{{"scale", scale}, {"bias", bias}, {"range", range}}})}};
  if (!extra.is_null()) info["photorig"] = extra;
  return info;
}

void WriteWebFiles(const std::filesystem::path& dir, const WebPlanes& p, const nlohmann::json& info) {
  for (std::size_t i = 0; i < p.jpegs.size(); ++i) {
    const auto& j = p.jpegs[i];
    core::WriteFileAtomic(dir / ("plane_" + std::to_string(i) + ".jpg"),
                          std::string_view(reinterpret_cast<const char*>(j.data()), j.size()));
  }
  core::Image mask(p.width, p.height, 1);
  for (std::size_t i = 0; i < p.mask.size(); ++i) mask.data()[i] = p.mask[i] ? 1.0f : 0.0f;
  core::WriteOptions wo;
  wo.bits = 8;
  wo.encode = core::WriteOptions::Encode::kLinear;
  core::WriteImage(dir / "mask.png", mask.view(), wo);
  core::WriteFileAtomic(dir / "info.json", info.dump(1) + "\n");
}

bool IsWebPath(const std::filesystem::path& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return std::filesystem::exists(path / "info.json", ec);
  return path.filename() == "info.json";
}

core::Material ReadWeb(const std::filesystem::path& path) {
  std::error_code ec;
  const std::filesystem::path dir = std::filesystem::is_directory(path, ec) ? path : path.parent_path();
  const std::filesystem::path info_path = dir / "info.json";
  if (!std::filesystem::exists(info_path, ec)) core::ThrowInput(info_path, 0, "web export has no info.json");
  nlohmann::json info;
  try {
    info = nlohmann::json::parse(core::ReadFile(info_path));
  } catch (const nlohmann::json::exception& e) {
    core::ThrowInput(info_path, 0,
                     std::string("truncated or invalid JSON (expected relight's info.json): ") + e.what());
  }
  const auto fail = [&](const std::string& key, const std::string& what) {
    throw core::InputError(core::InputLocation{info_path.string(), 0, 0, key}, what);
  };
  if (!info.is_object()) fail("", "expected a JSON object");
  const auto get_int = [&](const char* key) {
    if (!info.contains(key) || !info[key].is_number_integer() || info[key].get<int64_t>() <= 0 ||
        info[key].get<int64_t>() > 1 << 20)
      fail(key, std::string("'") + key + "' must be a positive integer");
    return info[key].get<int>();
  };
  const int width = get_int("width"), height = get_int("height"), nplanes = get_int("nplanes");
  const std::string type = info.value("type", std::string());
  const std::string cs = info.value("colorspace", std::string());
  WebPlanes p;
  p.width = width, p.height = height;
  if (type == "ptm" && cs == "rgb" && nplanes == 18) {
    p.kind = ModelKind::kPtm;
  } else if ((type == "ptm" || type == "lptm") && cs == "lrgb" && nplanes == 9) {
    p.kind = ModelKind::kPtmLrgb;
  } else if (type == "hsh" && cs == "rgb" && (nplanes == 27 || nplanes == 12)) {
    p.kind = nplanes == 27 ? ModelKind::kHsh3 : ModelKind::kHsh2;
  } else {
    fail("type", "unsupported web type '" + type + "', colorspace '" + cs + "', nplanes " + std::to_string(nplanes) +
                     ": expected ptm/rgb/18, ptm/lrgb/9 or hsh/rgb/12|27");
  }
  if (!info.contains("materials") || !info["materials"].is_array() || info["materials"].empty() ||
      !info["materials"][0].is_object())
    fail("materials", "'materials' must be an array holding one object {scale, bias}");
  const auto& mat = info["materials"][0];
  for (const char* key : {"scale", "bias"}) {
    if (!mat.contains(key) || !mat[key].is_array() || int(mat[key].size()) != nplanes)
      fail(std::string("materials[0].") + key, std::string("'") + key + "' must hold nplanes numbers");
    for (const auto& v : mat[key])
      if (!v.is_number() || !std::isfinite(v.get<double>()))
        fail(std::string("materials[0].") + key, std::string("'") + key + "' must hold finite numbers");
  }
  for (int i = 0; i < nplanes; ++i) {
    QuantGroup g;
    g.scale = mat["scale"][i].get<float>();
    g.bias = mat["bias"][i].get<float>();
    p.planes.push_back(g);
  }
  const int njpegs = (nplanes + 2) / 3;
  for (int i = 0; i < njpegs; ++i) {
    const auto plane = dir / ("plane_" + std::to_string(i) + ".jpg");
    if (!std::filesystem::exists(plane, ec))
      core::ThrowInput(plane, 0, "missing plane (info.json has nplanes " + std::to_string(nplanes) + ")");
    p.rgb.push_back(DecodeJpeg(ReadBytes(plane), plane, width, height));
  }
  const auto mask_path = dir / "mask.png";
  if (std::filesystem::exists(mask_path, ec)) {
    core::ReadOptions ro;
    ro.decode = core::ReadOptions::Decode::kLinear;
    ro.channels = 1;
    const core::Image mask = core::ReadImage(mask_path, ro);
    if (mask.width() != width || mask.height() != height)
      core::ThrowInput(mask_path, 0, "mask size differs from info.json's width × height");
    p.mask.resize(std::size_t(width) * height);
    for (std::size_t i = 0; i < p.mask.size(); ++i) p.mask[i] = mask.data()[i] > 0.5f;
  }
  core::Material m = DequantizeWeb(p);
  m.source = info_path;
  m.provenance = {{"tool", "web export"}, {"folder", dir.filename().string()}};
  if (info.contains("lights") && info["lights"].is_array() && info["lights"].size() % 3 == 0) {
    nlohmann::json lights = nlohmann::json::array();
    for (std::size_t i = 0; i + 2 < info["lights"].size(); i += 3)
      if (info["lights"][i].is_number() && info["lights"][i + 1].is_number() && info["lights"][i + 2].is_number())
        lights.push_back({info["lights"][i], info["lights"][i + 1], info["lights"][i + 2]});
    m.provenance["lights"] = lights;
  }
  return m;
}

}  // namespace photorig::fit::exporter
