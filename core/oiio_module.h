#pragma once
// Internal to core (not part of its API): OpenImageIO behind a small interface, in a module
// (libphotorig_oiio.so) that core loads with dlopen the first time it needs it.
//
// Why: OpenImageIO pulls in ~260 shared libraries, and loading and relocating them cost
// ~0.2-0.3 s of every process start (measured on `photorig --help`), more than the whole fit
// of a small set. The formats photorig reads and writes on its hot paths (8/16-bit PNG, JPEG,
// the material EXR) go through libpng, libjpeg and OpenEXR directly; OpenImageIO serves every
// other format and case (TIFF, float images, alpha, interlaced PNGs, reading EXRs ...), and
// a process that never meets one never loads it.
//
// The module is found, in order, at $PHOTORIG_OIIO_MODULE, at the path the build put it
// (compiled in), and as libphotorig_oiio.so beside the executable, in ../lib next to it and
// on the library search path. Nothing crosses the boundary but standard-library types: no
// exception leaves the module (errors come back as strings) and core throws its own.

#include <map>
#include <memory>
#include <string>
#include <vector>

namespace photorig::core::oiio {

// Bumped whenever the interface below changes; the loader refuses a module of another version.
inline constexpr int kInterfaceVersion = 1;

enum class PixelType { kUInt8, kUInt16, kHalf, kFloat };

struct Spec {
  int width = 0;
  int height = 0;
  int channels = 0;
  int bits_per_sample = 0;  // as the file says (oiio:BitsPerSample), e.g. 8, 12, 16, 32
  int storage_bytes = 0;    // bytes per sample of the format OIIO decodes natively (1 = 8-bit)
  bool is_float = false;
  std::string format;  // OIIO format name: "png", "jpeg", "tiff", "openexr", ...
  std::vector<std::string> channel_names;
  int alpha_channel = -1;                         // writers only: -1 = none
  std::map<std::string, std::string> attributes;  // string-valued header attributes
};

class Input {
 public:
  virtual ~Input() = default;
  virtual const Spec& spec() const = 0;
  // Rows [y0, y1), all channels, converted to `type` (floats clamped to [0,1] for integer
  // types), packed. False on a truncated or corrupt file (see error()).
  virtual bool ReadRows(int y0, int y1, PixelType type, void* data) = 0;
  // The whole image (scanline or tiled), as ReadRows.
  virtual bool ReadImage(PixelType type, void* data) = 0;
  virtual std::string error() = 0;
};

class Output {
 public:
  virtual ~Output() = default;
  // Rows [y0, y1) of spec.channels floats each, packed; converted to the file's type.
  virtual bool WriteRows(int y0, int y1, const float* data) = 0;
  virtual bool Close() = 0;
  virtual std::string error() = 0;
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual int version() const = 0;
  // Null (and *error set) when the file cannot be opened as an image.
  virtual std::unique_ptr<Input> Open(const std::string& path, std::string* error) = 0;
  // A writer chosen by `format` (a format name like "openexr", or a file name whose extension
  // picks it) writing `path`; spec.attributes become header attributes. Null when there is no
  // such writer or the file cannot be created (*error says which; *no_writer is set for the
  // former).
  virtual std::unique_ptr<Output> Create(const std::string& format, const std::string& path, const Spec& spec,
                                         PixelType type, std::string* error, bool* no_writer) = 0;
};

// The loaded backend; throws core::SystemError when the module cannot be loaded. Thread-safe.
Backend& Get();

}  // namespace photorig::core::oiio

// The module's one export.
extern "C" photorig::core::oiio::Backend* PhotorigOiioBackend();
