// OpenCV's left01..14 chessboards (../shared/data/opencv_chessboard): the intrinsics must
// agree with the reference left_intrinsics.yml within 0.5% in focal length and 1 px in the
// principal point.
#include <gtest/gtest.h>

#include <cstdio>

#include "calibration/intrinsics.h"
#include "core/fs.h"
#include "tests/testing/testing.h"

namespace photorig::calibration {
namespace {

// The camera_matrix data of an OpenCV YAML file: fx, cx, fy, cy.
std::array<double, 4> ReferenceCamera(const std::filesystem::path& yml) {
  const std::string text = core::ReadFile(yml);
  const auto at = text.find("camera_matrix");
  const auto data = text.find("data: [", at);
  double v[9];
  EXPECT_EQ(std::sscanf(text.c_str() + data, "data: [ %lf, %lf, %lf, %lf, %lf, %lf", &v[0], &v[1], &v[2], &v[3], &v[4],
                        &v[5]),
            6);
  return {v[0], v[2], v[4], v[5]};
}

TEST(RealChessboard, AgreesWithReferenceIntrinsics) {
  PHOTORIG_REQUIRE_DATA(dir, "opencv_chessboard");
  ChessboardOptions copt;
  copt.board = {9, 6, 25.0};
  std::vector<ViewObservations> views;
  for (int i = 1; i <= 14; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "left%02d.jpg", i);
    if (!std::filesystem::exists(dir / name)) continue;
    const auto v = DetectChessboard(ReadGrey((dir / name).string()), copt, name);
    if (v) views.push_back(*v);
  }
  ASSERT_GE(views.size(), 10u);
  const IntrinsicsSummary s = CalibrateIntrinsics(views, 640, 480);
  ASSERT_TRUE(s.usable) << s.message;
  std::printf("%s\n", s.BriefReport().c_str());
  const auto ref = ReferenceCamera(dir / "left_intrinsics.yml");
  const double focal = 0.5 * (s.intrinsics.fx + s.intrinsics.fy);
  const double ref_focal = 0.5 * (ref[0] + ref[2]);
  std::printf("focal %.3f vs %.3f (%.3f%%), cx %.3f vs %.3f, cy %.3f vs %.3f\n", focal, ref_focal,
              100 * (focal - ref_focal) / ref_focal, s.intrinsics.cx, ref[1], s.intrinsics.cy, ref[3]);
  EXPECT_LT(std::abs(s.intrinsics.fx - ref[0]) / ref[0], 0.005);
  EXPECT_LT(std::abs(s.intrinsics.fy - ref[2]) / ref[2], 0.005);
  EXPECT_LT(std::abs(s.intrinsics.cx - ref[1]), 1.0);
  EXPECT_LT(std::abs(s.intrinsics.cy - ref[3]), 1.0);
  EXPECT_LT(s.rms_px, 0.6);
  EXPECT_FALSE(s.scores.empty());
}

}  // namespace
}  // namespace photorig::calibration
