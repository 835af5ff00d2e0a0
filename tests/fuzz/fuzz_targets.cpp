// One libFuzzer entry point per parser of user input. Built two ways:
//  - with clang -fsanitize=fuzzer (PHOTORIG_BUILD_FUZZERS=ON, tests/fuzz/run-fuzzers.sh) to fuzz;
//  - with corpus_replay.cpp as main, in the default test suite, replaying tests/fuzz/corpus/.
// The contract under test: any input either parses or raises core::InputError — never a
// crash, a CHECK, another exception type, or a NaN that slips through.
#include "tests/fuzz/fuzz_targets.h"

#include <ImfHeader.h>
#include <ImfIO.h>
#include <ImfInputFile.h>
#include <ImfStringAttribute.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <exception>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

#include "core/calibration_file.h"
#include "core/capture_set.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/exr_check.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/image_stream.h"
#include "core/json_util.h"
#include "core/material.h"
#include "core/png_inflate.h"
#include "core/text_reader.h"
#include "rig-config/rig.h"
#include "tests/fuzz/fuzz_util.h"

namespace photorig::fuzz {
namespace {

// OpenEXR reads the file from this (no file on disk).
class MemoryStream : public Imf::IStream {
 public:
  explicit MemoryStream(std::string_view bytes) : Imf::IStream("fuzz.exr"), bytes_(bytes) {}
  bool read(char c[], int n) override {
    if (n < 0 || at_ + std::size_t(n) > bytes_.size()) throw std::runtime_error("EXR: read past the end");
    std::memcpy(c, bytes_.data() + at_, std::size_t(n));
    at_ += std::size_t(n);
    return at_ < bytes_.size();
  }
  uint64_t tellg() override { return at_; }
  void seekg(uint64_t pos) override { at_ = std::min<uint64_t>(pos, bytes_.size()); }

 private:
  std::string_view bytes_;
  std::size_t at_ = 0;
};

}  // namespace

int FuzzLp(std::string_view text) {
  return Guard([&] {
    for (const auto& e : core::ParseLp(text, "fuzz.lp")) {
      if (!e.direction.allFinite() || std::abs(e.direction.norm() - 1.0) > 1e-9) __builtin_trap();
    }
  });
}

int FuzzCaptureJson(std::string_view text) {
  return Guard([&] {
    const auto j = core::JsonReader::Parse(std::string(text), "capture.json");
    const core::CaptureSet set = core::CaptureSetFromJson(j, "capture.json");
    // A set that parsed must serialise and parse again to the same document.
    const auto again = core::CaptureSetFromJson(core::ToJson(set), "again.json");
    if (again.frames.size() != set.frames.size() || again.states.size() != set.states.size()) __builtin_trap();
  });
}

int FuzzCalibrationJson(std::string_view text) {
  return Guard([&] {
    const auto j = core::JsonReader::Parse(std::string(text), "calibration.json");
    const core::Calibration c = core::CalibrationFromJson(j, "calibration.json");
    // What parsed must serialise (no NaN reaches a file) and parse again.
    core::CalibrationFromJson(core::ToJson(c), "again.json");
    for (const auto& led : c.leds) {
      if (!led.direction_in_sample.allFinite()) __builtin_trap();
    }
  });
}

int FuzzVectorLines(std::string_view text) {
  return Guard([&] {
    for (const auto& v : core::ParseVectorLines(text, "light_directions.txt", "light direction", true)) {
      if (!v.allFinite()) __builtin_trap();
    }
    core::ParseVectorLines(text, "light_intensities.txt", "intensity", false);
  });
}

int FuzzRigYaml(std::string_view text) {
  return Guard([&] { rigconfig::ParseRig(std::string(text), "fuzz.yaml"); });
}

int FuzzMaterialHeader(std::string_view text) {
  // Params and provenance: the text split at its first newline.
  const std::size_t nl = std::min(text.find('\n'), text.size());
  std::map<std::string, std::string> attributes = {{"photorig:format", core::kMaterialFormat},
                                                   {"photorig:model", "phong+srf"},
                                                   {"photorig:params", std::string(text.substr(0, nl))}};
  if (nl < text.size()) attributes["photorig:provenance"] = std::string(text.substr(nl + 1));
  return Guard([&] {
    const core::MaterialHeader h = core::ParseMaterialHeader(attributes, "fuzz.exr");
    if (!h.params.is_object() || !h.provenance.is_object()) __builtin_trap();
  });
}

int FuzzMaterialExr(std::string_view bytes) {
  if (bytes.size() > (1 << 20)) return 0;
  std::map<std::string, std::string> attributes;
  {  // What every reader checks first (core/exr_check.h): OpenEXR allocates declared sizes.
    std::istringstream in{std::string(bytes)};
    std::string why;
    if (!core::ExrAttributesFit(in, bytes.size(), &why)) return 0;
  }
  try {
    MemoryStream stream(bytes);
    Imf::InputFile file(stream, 1);
    const Imf::Header& header = file.header();
    const auto window = header.dataWindow();
    // A material's size: what ReadMaterial would allocate.
    if (int64_t(window.max.x) - window.min.x > (1 << 16) || int64_t(window.max.y) - window.min.y > (1 << 16)) return 0;
    for (auto it = header.begin(); it != header.end(); ++it)
      if (const auto* a = dynamic_cast<const Imf::StringAttribute*>(&it.attribute()))
        attributes[it.name()] = a->value();
  } catch (const std::exception&) {
    return 0;  // OpenEXR refused the file (ReadMaterial reports it as an InputError)
  }
  return Guard([&] { core::ParseMaterialHeader(attributes, "fuzz.exr"); });
}

int FuzzPngInflate(std::string_view bytes) {
  core::PngInflate png;
  if (!png.OpenMemory(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size())) return 0;
  if (png.width() <= 0 || png.height() <= 0) __builtin_trap();
  if (std::size_t(png.width()) * png.height() > (1 << 22)) return 0;  // keep each run small
  if (!png.Decode(png.height())) return 0;
  // Every row is addressable and of the size announced.
  unsigned sum = 0;
  for (int y = 0; y < png.height(); ++y) sum += png.row(y)[png.row_bytes() - 1];
  return static_cast<int>(sum & 0);
}

int FuzzImageFile(std::string_view bytes) {
  // Only the direct paths (libpng, PngInflate, libjpeg): anything else goes to OpenImageIO.
  const bool png = bytes.size() >= 8 && std::memcmp(bytes.data(), "\x89PNG\r\n\x1a\n", 8) == 0;
  const bool jpeg = bytes.size() >= 3 && std::memcmp(bytes.data(), "\xff\xd8\xff", 3) == 0;
  if (!png && !jpeg) return 0;
  const std::filesystem::path path = AsFile(bytes, png ? "fuzz.png" : "fuzz.jpg");
  return Guard([&] {
    const core::ImageInfo info = core::ReadImageInfo(path);
    if (info.width <= 0 || info.height <= 0) __builtin_trap();
    if (int64_t(info.width) * info.height > (1 << 20)) return;  // keep each run small
    const int channels = info.channels >= 3 ? 3 : 1;
    // The streaming fit's row reader (libjpeg / libpng row by row), 3 channels.
    auto reader = core::ImageRowReader::Open(path, {}, info.width, info.height, core::StackStorage::kUInt16);
    std::vector<uint16_t> rows(std::size_t(info.width) * 3 * 2);
    reader->Read(std::min(2, info.height), rows.data());
    if (info.height > 3) reader->Skip(1);
    if (jpeg) return;  // ReadImage and ReadImageRowsInto take JPEGs through OpenImageIO
    std::vector<uint16_t> pixels(std::size_t(info.width) * info.height * channels);
    const core::ImageView<uint16_t> view{pixels.data(), info.width, info.height, channels};
    core::ReadOptions read;
    read.channels = channels;
    core::ReadImageRowsInto(path, read, view, 0, info.height / 2 + 1);
    const core::Image image = core::ReadImage(path, read);
    if (image.width() != info.width || image.height() != info.height) __builtin_trap();
  });
}

}  // namespace photorig::fuzz
