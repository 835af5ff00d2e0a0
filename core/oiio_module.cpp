// libphotorig_oiio.so: core/oiio_module.h's Backend over OpenImageIO. Built as a module and
// loaded by core on first use; it depends on OpenImageIO and the standard library only.
#include "core/oiio_module.h"

#include <OpenImageIO/imageio.h>

#include <exception>

namespace photorig::core::oiio {
namespace {
namespace OIIO = OIIO_NAMESPACE;

OIIO::TypeDesc ToTypeDesc(PixelType type) {
  switch (type) {
    case PixelType::kUInt8:
      return OIIO::TypeDesc::UINT8;
    case PixelType::kUInt16:
      return OIIO::TypeDesc::UINT16;
    case PixelType::kHalf:
      return OIIO::TypeDesc::HALF;
    case PixelType::kFloat:
      break;
  }
  return OIIO::TypeDesc::FLOAT;
}

class OiioInput final : public Input {
 public:
  explicit OiioInput(std::unique_ptr<OIIO::ImageInput> in) : in_(std::move(in)) {
    const OIIO::ImageSpec& s = in_->spec();
    spec_.width = s.width;
    spec_.height = s.height;
    spec_.channels = s.nchannels;
    spec_.storage_bytes = static_cast<int>(s.format.size());
    spec_.bits_per_sample = s.get_int_attribute("oiio:BitsPerSample", int(s.format.size() * 8));
    spec_.is_float = s.format.is_floating_point();
    spec_.format = in_->format_name();
    spec_.channel_names = s.channelnames;
    spec_.alpha_channel = s.alpha_channel;
    for (const auto& p : s.extra_attribs)
      if (p.type() == OIIO::TypeString) spec_.attributes[p.name().string()] = p.get_string();
  }
  const Spec& spec() const override { return spec_; }
  bool ReadRows(int y0, int y1, PixelType type, void* data) override {
    try {
      return in_->read_scanlines(0, 0, y0, y1, 0, 0, spec_.channels, ToTypeDesc(type), data);
    } catch (const std::exception& e) {
      extra_error_ = e.what();
      return false;
    }
  }
  bool ReadImage(PixelType type, void* data) override {
    try {
      return in_->read_image(0, 0, 0, spec_.channels, ToTypeDesc(type), data);
    } catch (const std::exception& e) {
      extra_error_ = e.what();
      return false;
    }
  }
  std::string error() override { return extra_error_.empty() ? in_->geterror() : extra_error_; }

 private:
  std::unique_ptr<OIIO::ImageInput> in_;
  Spec spec_;
  std::string extra_error_;
};

class OiioOutput final : public Output {
 public:
  explicit OiioOutput(std::unique_ptr<OIIO::ImageOutput> out) : out_(std::move(out)) {}
  ~OiioOutput() override {
    if (out_ && open_) out_->close();
  }
  bool WriteRows(int y0, int y1, const float* data) override {
    try {
      if (y1 - y0 == out_->spec().height && y0 == 0) return out_->write_image(OIIO::TypeDesc::FLOAT, data);
      return out_->write_scanlines(y0, y1, 0, OIIO::TypeDesc::FLOAT, data);
    } catch (const std::exception& e) {
      extra_error_ = e.what();
      return false;
    }
  }
  bool Close() override {
    open_ = false;
    try {
      return out_->close();
    } catch (const std::exception& e) {
      extra_error_ = e.what();
      return false;
    }
  }
  std::string error() override { return extra_error_.empty() ? out_->geterror() : extra_error_; }
  bool open_ = true;

 private:
  std::unique_ptr<OIIO::ImageOutput> out_;
  std::string extra_error_;
};

class OiioBackend final : public Backend {
 public:
  int version() const override { return kInterfaceVersion; }

  std::unique_ptr<Input> Open(const std::string& path, std::string* error) override {
    try {
      auto in = OIIO::ImageInput::open(path);
      if (!in) {
        *error = OIIO::geterror();
        return nullptr;
      }
      return std::make_unique<OiioInput>(std::move(in));
    } catch (const std::exception& e) {
      *error = e.what();
      return nullptr;
    }
  }

  std::unique_ptr<Output> Create(const std::string& format, const std::string& path, const Spec& spec, PixelType type,
                                 std::string* error, bool* no_writer) override {
    *no_writer = false;
    try {
      OIIO::ImageSpec s(spec.width, spec.height, spec.channels, ToTypeDesc(type));
      if (!spec.channel_names.empty()) s.channelnames = spec.channel_names;
      s.alpha_channel = spec.alpha_channel;
      for (const auto& [k, v] : spec.attributes) s.attribute(k, v);
      auto out = OIIO::ImageOutput::create(format);
      if (!out) {
        *no_writer = true;
        *error = OIIO::geterror();
        return nullptr;
      }
      if (!out->open(path, s)) {
        *error = out->geterror();
        return nullptr;
      }
      return std::make_unique<OiioOutput>(std::move(out));
    } catch (const std::exception& e) {
      *error = e.what();
      return nullptr;
    }
  }
};

}  // namespace
}  // namespace photorig::core::oiio

extern "C" __attribute__((visibility("default"))) photorig::core::oiio::Backend* PhotorigOiioBackend() {
  static photorig::core::oiio::OiioBackend backend;
  return &backend;
}
