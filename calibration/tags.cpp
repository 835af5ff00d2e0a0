#include "calibration/tags.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagStandard41h12.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/image_io.h"

namespace photorig::calibration {
namespace {

struct Family {
  const char* name;
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
};
constexpr Family kFamilies[] = {
    {"tag36h11", tag36h11_create, tag36h11_destroy},
    {"tag25h9", tag25h9_create, tag25h9_destroy},
    {"tag16h5", tag16h5_create, tag16h5_destroy},
    {"tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy},
};

const Family* FindFamily(const std::string& name) {
  for (const Family& f : kFamilies) {
    if (name == f.name) return &f;
  }
  return nullptr;
}

}  // namespace

bool TagDetectorOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!FindFamily(family))
    return fail("family: '" + family + "' is not one of tag36h11, tag25h9, tag16h5, tagStandard41h12");
  if (!(quad_decimate >= 1.0 && quad_decimate <= 16.0))
    return fail("quad_decimate: " + std::to_string(quad_decimate) + " is not in [1, 16]");
  if (!(quad_sigma >= -5.0 && quad_sigma <= 5.0))
    return fail("quad_sigma: " + std::to_string(quad_sigma) + " is not in [-5, 5]");
  if (!(decode_sharpening >= 0.0 && decode_sharpening <= 10.0)) return fail("decode_sharpening: must be in [0, 10]");
  if (threads < 1 || threads > 64) return fail("threads: " + std::to_string(threads) + " is not in [1, 64]");
  if (max_hamming < 0 || max_hamming > 3)
    return fail("max_hamming: " + std::to_string(max_hamming) + " is not in [0, 3]");
  if (!(min_decision_margin >= 0)) return fail("min_decision_margin: must be >= 0");
  return true;
}

struct TagDetector::Impl {
  TagDetectorOptions options;
  const Family* family = nullptr;
  apriltag_family_t* tf = nullptr;
  apriltag_detector_t* td = nullptr;

  ~Impl() {
    if (td) apriltag_detector_destroy(td);
    if (tf) family->destroy(tf);
  }
};

TagDetector::TagDetector(const TagDetectorOptions& options) : impl_(std::make_unique<Impl>()) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "tag detector"}, why);
  impl_->options = options;
  impl_->family = FindFamily(options.family);
  impl_->tf = impl_->family->create();
  impl_->td = apriltag_detector_create();
  PHOTORIG_CHECK(impl_->tf != nullptr && impl_->td != nullptr);
  apriltag_detector_add_family_bits(impl_->td, impl_->tf, options.max_hamming);
  impl_->td->quad_decimate = static_cast<float>(options.quad_decimate);
  impl_->td->quad_sigma = static_cast<float>(options.quad_sigma);
  impl_->td->refine_edges = options.refine_edges;
  impl_->td->decode_sharpening = options.decode_sharpening;
  impl_->td->nthreads = options.threads;
  impl_->td->debug = false;
}

TagDetector::~TagDetector() = default;
TagDetector::TagDetector(TagDetector&&) noexcept = default;
TagDetector& TagDetector::operator=(TagDetector&&) noexcept = default;

const TagDetectorOptions& TagDetector::options() const { return impl_->options; }

std::vector<TagDetection> TagDetector::Detect(const core::ImageView<const uint8_t>& grey) const {
  PHOTORIG_CHECK(impl_ != nullptr);
  PHOTORIG_CHECK_EQ(grey.channels(), 1);
  std::vector<TagDetection> out;
  if (grey.empty()) return out;
  // apriltag reads through image_u8_t without taking ownership; it never writes the input.
  image_u8_t im{grey.width(), grey.height(), static_cast<int32_t>(grey.row_stride()),
                const_cast<uint8_t*>(grey.data())};
  zarray_t* detections = apriltag_detector_detect(impl_->td, &im);
  PHOTORIG_CHECK(detections != nullptr);
  for (int i = 0; i < zarray_size(detections); ++i) {
    apriltag_detection_t* det = nullptr;
    zarray_get(detections, i, &det);
    if (det->decision_margin < impl_->options.min_decision_margin) continue;
    TagDetection t;
    t.id = det->id;
    t.hamming = det->hamming;
    t.decision_margin = det->decision_margin;
    // AprilTag puts pixel (0, 0)'s centre at (0.5, 0.5); photorig (like OpenCV) at (0, 0).
    t.centre = {det->c[0] - kAprilTagPixelOffset, det->c[1] - kAprilTagPixelOffset};
    for (int k = 0; k < 4; ++k)
      t.corners[k] = {det->p[k][0] - kAprilTagPixelOffset, det->p[k][1] - kAprilTagPixelOffset};
    out.push_back(t);
  }
  apriltag_detections_destroy(detections);
  std::sort(out.begin(), out.end(), [](const TagDetection& a, const TagDetection& b) {
    return a.id != b.id ? a.id < b.id : a.centre.x() < b.centre.x();
  });
  return out;
}

GreyImage ToGrey(const core::Image& image, bool srgb) {
  GreyImage g;
  g.width = image.width();
  g.height = image.height();
  g.pixels.resize(std::size_t(g.width) * g.height);
  const int c = image.channels();
  for (int y = 0; y < g.height; ++y) {
    for (int x = 0; x < g.width; ++x) {
      float v;
      if (c >= 3) {
        v = 0.299f * image.at(x, y, 0) + 0.587f * image.at(x, y, 1) + 0.114f * image.at(x, y, 2);
      } else {
        v = image.at(x, y, 0);
      }
      v = std::clamp(v, 0.0f, 1.0f);
      if (srgb) v = core::LinearToSrgb(v);
      g.pixels[std::size_t(y) * g.width + x] = static_cast<uint8_t>(std::lround(v * 255.0f));
    }
  }
  return g;
}

GreyImage ReadGrey(const std::string& path) {
  cv::Mat m = cv::imread(path, cv::IMREAD_GRAYSCALE);
  if (m.empty()) core::ThrowInput(path, 0, "cannot read this image (expected a PNG, JPEG or TIFF file)");
  if (m.depth() != CV_8U) m.convertTo(m, CV_8U, 1.0 / 257.0);
  GreyImage g;
  g.width = m.cols;
  g.height = m.rows;
  g.pixels.resize(std::size_t(g.width) * g.height);
  for (int y = 0; y < m.rows; ++y) std::memcpy(g.pixels.data() + std::size_t(y) * g.width, m.ptr<uint8_t>(y), g.width);
  return g;
}

}  // namespace photorig::calibration
