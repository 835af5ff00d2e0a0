// AprilTag's own regression images (../shared/data/apriltag_official_test): every tag found,
// every corner within 1 px of upstream's expected file (upstream checks 0.1 px with
// quad_decimate = 1, refine_edges = 0; we report how many meet that).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "calibration/tags.h"
#include "tests/testing/testing.h"

namespace photorig::calibration {
namespace {

struct Expected {
  int id;
  std::array<Eigen::Vector2d, 4> corners;
};

std::vector<Expected> ReadExpected(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::vector<Expected> out;
  std::string line;
  while (std::getline(in, line)) {
    Expected e{};
    double v[8];
    if (std::sscanf(line.c_str(), "%d, (%lf %lf), (%lf %lf), (%lf %lf), (%lf %lf)", &e.id, &v[0], &v[1], &v[2], &v[3],
                    &v[4], &v[5], &v[6], &v[7]) != 9)
      continue;
    // Upstream's files are in AprilTag's raw convention (pixel centres at +0.5); ours at 0.
    for (int k = 0; k < 4; ++k) e.corners[k] = {v[2 * k] - kAprilTagPixelOffset, v[2 * k + 1] - kAprilTagPixelOffset};
    out.push_back(e);
  }
  return out;
}

TEST(RealTags, OfficialRegressionImages) {
  PHOTORIG_REQUIRE_DATA(dir, "apriltag_official_test");
  TagDetectorOptions options;
  options.quad_decimate = 1;
  options.refine_edges = false;
  const TagDetector detector(options);
  int expected_total = 0, found = 0, corners_01 = 0, corners_total = 0;
  double worst = 0;
  for (const char* stem : {"33369213973_9d9bb4cc96_c", "34085369442_304b6bafd9_c", "34139872896_defdb2f8d9_c"}) {
    const auto expected = ReadExpected(dir / (std::string(stem) + ".txt"));
    ASSERT_FALSE(expected.empty()) << stem;
    const GreyImage grey = ReadGrey((dir / (std::string(stem) + ".jpg")).string());
    const auto detections = detector.Detect(grey.view());
    std::vector<bool> used(detections.size(), false);
    for (const Expected& e : expected) {
      ++expected_total;
      double best = 1e9;
      int best_i = -1;
      for (std::size_t i = 0; i < detections.size(); ++i) {
        if (used[i] || detections[i].id != e.id) continue;
        double m = 0;
        for (int k = 0; k < 4; ++k) m = std::max(m, (detections[i].corners[k] - e.corners[k]).norm());
        if (m < best) best = m, best_i = static_cast<int>(i);
      }
      ASSERT_GE(best_i, 0) << stem << ": tag " << e.id << " at (" << e.corners[0].transpose() << ") not found";
      used[best_i] = true;
      ++found;
      for (int k = 0; k < 4; ++k) {
        const double d = (detections[best_i].corners[k] - e.corners[k]).norm();
        worst = std::max(worst, d);
        ++corners_total;
        corners_01 += d <= 0.1;
        EXPECT_LE(d, 1.0) << stem << " tag " << e.id << " corner " << k;
      }
    }
  }
  EXPECT_EQ(expected_total, 47);
  EXPECT_EQ(found, 47);
  std::printf("apriltag_official_test: %d/%d tags found, %d/%d corners within 0.1 px, worst %.4f px\n", found,
              expected_total, corners_01, corners_total, worst);
  RecordProperty("corners_within_0_1px", corners_01);
}

}  // namespace
}  // namespace photorig::calibration
