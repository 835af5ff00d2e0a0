#include "fit/export/deepzoom.h"

#include <vips/vips.h>

#include <mutex>
#include <string>

#include "core/error.h"

namespace photorig::fit::exporter {

nlohmann::json WriteDeepZoom(const std::filesystem::path& dir, std::size_t planes, int quality) {
  static std::once_flag once;
  std::call_once(once, [] {
    if (VIPS_INIT("photorig")) core::ThrowErrno("libvips failed to start: " + std::string(vips_error_buffer()), EIO);
  });
  nlohmann::json files = nlohmann::json::array();
  for (std::size_t i = 0; i < planes; ++i) {
    const std::string stem = "plane_" + std::to_string(i);
    VipsImage* in = vips_image_new_from_file((dir / (stem + ".jpg")).c_str(), nullptr);
    if (!in) core::ThrowErrno("libvips: cannot read " + stem + ".jpg: " + vips_error_buffer(), EIO);
    const std::string suffix = ".jpg[Q=" + std::to_string(quality) + ",subsample-mode=off]";
    const int rc = vips_dzsave(in, (dir / stem).c_str(), "tile_size", 256, "overlap", 0, "depth",
                               VIPS_FOREIGN_DZ_DEPTH_ONETILE, "suffix", suffix.c_str(), nullptr);
    g_object_unref(in);
    if (rc) core::ThrowErrno("libvips dzsave failed for " + stem + ": " + vips_error_buffer(), EIO);
    files.push_back(stem + ".dzi");
  }
  return {{"layout", "deepzoom"}, {"tile_size", 256}, {"overlap", 0}, {"files", files}};
}

}  // namespace photorig::fit::exporter
