#pragma once
// AprilTag detection behind a small RAII class: no apriltag_* or zarray_t types leave
// tags.cpp. One TagDetector owns one apriltag detector and its family; it is move-only
// and not thread-safe (use one per thread; the detector itself can use several threads).

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/image.h"

namespace photorig::calibration {

struct TagDetectorOptions {
  // Tag family: "tag36h11" (default, what photorig boards use), "tag25h9", "tag16h5",
  // "tagStandard41h12".
  std::string family = "tag36h11";
  // Quad detection on an image decimated by this factor (≥ 1): faster, coarser corners.
  // 1 keeps full resolution (the accuracy setting upstream's regression test uses).
  double quad_decimate = 1.0;
  // Gaussian blur (σ, pixels) before quad detection; 0 = none, negative = sharpen. [-5, 5].
  double quad_sigma = 0.0;
  // Snap quad edges to strong image gradients (helps most when quad_decimate > 1).
  bool refine_edges = true;
  // Sharpening of the decoded bits, ≥ 0 (upstream default 0.25).
  double decode_sharpening = 0.25;
  // Worker threads inside the detector, [1, 64].
  int threads = 1;
  // Bit errors corrected, [0, 3]; more finds damaged tags but costs memory and false hits.
  int max_hamming = 2;
  // Detections with a decision margin below this are dropped (a weak decode), ≥ 0.
  double min_decision_margin = 0.0;

  bool IsValid(std::string* why) const;
};

// AprilTag's own coordinates put the centre of pixel (0, 0) at (0.5, 0.5); TagDetection
// subtracts this so that it matches OpenCV and the rest of photorig (centre at (0, 0)).
inline constexpr double kAprilTagPixelOffset = 0.5;

// One detected tag. Corners are in pixels (x right, y down, the centre of the top-left pixel
// is (0, 0)), in AprilTag's order: counter-clockwise in the image starting at the tag's
// bottom-left (tag frame: (-1,-1), (1,-1), (1,1), (-1,1) with tag y pointing up on print).
struct TagDetection {
  int id = -1;
  int hamming = 0;             // bit errors corrected
  double decision_margin = 0;  // decode quality (higher is better)
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  std::array<Eigen::Vector2d, 4> corners{};
};

class TagDetector {
 public:
  // Throws core::InputError naming the option when `options` is not valid.
  explicit TagDetector(const TagDetectorOptions& options = {});
  ~TagDetector();
  TagDetector(TagDetector&&) noexcept;
  TagDetector& operator=(TagDetector&&) noexcept;
  TagDetector(const TagDetector&) = delete;
  TagDetector& operator=(const TagDetector&) = delete;

  // Detects tags in an 8-bit grey image; results sorted by id, then by x of the centre.
  std::vector<TagDetection> Detect(const core::ImageView<const uint8_t>& grey) const;

  const TagDetectorOptions& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// An 8-bit grey copy of a float image (linear values are re-encoded to sRGB first when
// `srgb` is set, which is how a camera would have delivered them). Owning.
struct GreyImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> pixels;
  core::ImageView<const uint8_t> view() const { return {pixels.data(), width, height, 1}; }
};
GreyImage ToGrey(const core::Image& image, bool srgb = true);
// Reads a file as 8-bit grey (the luma the file stores, without linearising).
GreyImage ReadGrey(const std::string& path);

}  // namespace photorig::calibration
