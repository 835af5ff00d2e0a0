// Units of the calibration library that need no data: options validation, boards (files,
// printable output), the detector's RAII, circle fits, the flat field, intensities, report.
#include <gtest/gtest.h>

#include <fstream>

#include "calibration/board.h"
#include "calibration/intrinsics.h"
#include "calibration/lights.h"
#include "calibration/radiometry.h"
#include "calibration/report.h"
#include "calibration/spheres.h"
#include "calibration/tags.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "rig-config/rig.h"
#include "tests/testing/testing.h"

namespace photorig::calibration {
namespace {

TEST(TagDetectorOptions, RejectsBadValuesNamingTheField) {
  TagDetectorOptions o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why));
  o.quad_decimate = 0.5;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("quad_decimate"), std::string::npos);
  o = {};
  o.family = "tag99h1";
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("family"), std::string::npos);
  EXPECT_THROW(TagDetector{o}, core::InputError);
}

TEST(TagDetector, IsMovableAndFindsNothingOnBlank) {
  TagDetector a;
  TagDetector b(std::move(a));
  GreyImage blank;
  blank.width = 64;
  blank.height = 48;
  blank.pixels.assign(64 * 48, 200);
  EXPECT_TRUE(b.Detect(blank.view()).empty());
}

TEST(Board, GridLayoutHoleAndCorners) {
  GridBoardOptions o;
  o.rows = 3;
  o.cols = 4;
  o.tag_size_mm = 10;
  o.spacing_mm = 5;
  TagBoard b = MakeGridBoard(o);
  ASSERT_EQ(b.tags.size(), 12u);
  EXPECT_EQ(b.tags[0].id, 0);
  EXPECT_NEAR(b.tags[0].centre_mm.x(), -22.5, 1e-12);  // column 0 at −x
  EXPECT_NEAR(b.tags[0].centre_mm.y(), 15.0, 1e-12);   // row 0 at +y
  const auto c = b.Corners(0);
  ASSERT_TRUE(c.has_value());
  EXPECT_NEAR((*c)[0].x(), -27.5, 1e-12);  // bottom-left
  EXPECT_NEAR((*c)[0].y(), 10.0, 1e-12);
  EXPECT_FALSE(b.Corners(99).has_value());
  o.hole_mm = {10, 10};
  EXPECT_LT(MakeGridBoard(o).tags.size(), 12u);
  o.spacing_mm = 1;  // < tag_size / 4: no room for the white border
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("spacing_mm"), std::string::npos);
}

TEST(Board, FromRigKeepsEveryCellForDetectionAndSkipsTheSampleForPrinting) {
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-24");
  const auto all = BoardFromRig(rig, false);
  const auto print = BoardFromRig(rig, true);
  ASSERT_TRUE(all && print);
  EXPECT_EQ(all->tags.size(), std::size_t(rig.targets.board->rows * rig.targets.board->cols));
  EXPECT_LT(print->tags.size(), all->tags.size());
  EXPECT_NEAR(all->tags[5].centre_mm.x(), rig.targets.board->TagCentre(0, 5).x(), 1e-12);
}

TEST(Board, FilesRoundTripAndPrintable) {
  photorig::testing::TempDir dir;
  GridBoardOptions o;
  o.rows = 2;
  o.cols = 3;
  const TagBoard b = MakeGridBoard(o);
  BoardRenderOptions r;
  r.dpi = 100;
  const BoardFiles f = WritePrintableBoard(dir / "board", b, r);
  const TagBoard back = ReadBoard(f.json);
  ASSERT_EQ(back.tags.size(), b.tags.size());
  EXPECT_EQ(back.tags[4].id, b.tags[4].id);
  EXPECT_NEAR(back.tags[4].centre_mm.y(), b.tags[4].centre_mm.y(), 1e-9);
  EXPECT_NE(core::ReadFile(f.svg).find("<svg"), std::string::npos);
  // The printed PNG is detectable and every tag is found.
  const GreyImage png = ReadGrey(f.png.string());
  EXPECT_EQ(png.width, RenderBoard(b, r).image.width);
  TagDetector det;
  EXPECT_EQ(det.Detect(png.view()).size(), b.tags.size());
  // A malformed definition names the key.
  photorig::testing::WriteText(dir / "bad.json", R"({"format": "photorig.board/1", "tag_size_mm": -1, "tags": []})");
  EXPECT_THROW(ReadBoard(dir / "bad.json"), core::InputError);
}

TEST(Spheres, CircleFromMaskIsSubPixel) {
  core::Image mask(200, 160, 1);
  const Eigen::Vector2d c(101.3, 77.6);
  const double r = 51.2;
  for (int y = 0; y < 160; ++y)
    for (int x = 0; x < 200; ++x) mask.at(x, y) = (Eigen::Vector2d(x, y) - c).norm() < r ? 1.0f : 0.0f;
  const auto fit = CircleFromMask(mask.view());
  ASSERT_TRUE(fit.has_value());
  EXPECT_LT((fit->centre_px - c).norm(), 0.05);
  EXPECT_NEAR(fit->radius_px, r, 0.3);
  EXPECT_FALSE(CircleFromMask(core::Image(20, 20, 1).view()).has_value());
}

TEST(Spheres, OrthographicReflectionOfTheCentreIsTheView) {
  const SphereCircle c{{50, 50}, 20};
  const auto d = ReflectOrthographic(c, {50, 50});
  ASSERT_TRUE(d.has_value());
  EXPECT_LT(AngleDeg(*d, Eigen::Vector3d::UnitZ()), 1e-9);
  // Halfway up the sphere the normal is 30° from the view: the light 60° from it, toward +y.
  const auto up = ReflectOrthographic(c, {50, 40});
  ASSERT_TRUE(up.has_value());
  EXPECT_NEAR(AngleDeg(*up, Eigen::Vector3d::UnitZ()), 60.0, 1e-9);
  EXPECT_GT(up->y(), 0);
  EXPECT_FALSE(ReflectOrthographic(c, {80, 50}).has_value());
}

TEST(Lights, ParallelRaysCannotBeTriangulated) {
  std::vector<LightRay> rays = {{{0, 0, 0}, {0, 0, 1}}, {{10, 0, 0}, {0, 0, 1}}};
  EXPECT_FALSE(TriangulateRays(rays).ok);
  rays[1].direction = Eigen::Vector3d(-10, 0, 100).normalized();
  const NearLightEstimate e = TriangulateRays(rays);
  ASSERT_TRUE(e.ok);
  EXPECT_LT((e.position_mm - Eigen::Vector3d(0, 0, 100)).norm(), 1e-6);
  // One sphere: near lights are not observable, the choice says so.
  const LightModelChoice c = ChooseLightModel({{rays[0]}});
  EXPECT_EQ(c.model, core::LightModel::kDirectional);
  EXPECT_NE(c.reason.find("not observable"), std::string::npos);
}

TEST(Lights, FromRigPositionsNearWhenTheSampleIsLargeAgainstTheDistance) {
  const std::vector<Eigen::Vector3d> close = {{100, 0, 100}};
  EXPECT_EQ(ChooseLightModelFromPositions(close, {0, 0}, {40, 40}).model, core::LightModel::kPoint);
  const std::vector<Eigen::Vector3d> far = {{10000, 0, 10000}};
  EXPECT_EQ(ChooseLightModelFromPositions(far, {0, 0}, {40, 40}).model, core::LightModel::kDirectional);
}

TEST(Radiometry, FlatFieldRecoversVignetting) {
  core::Image white(160, 120, 3);
  const double cx = 79.5, cy = 59.5, norm = std::hypot(cx, cy);
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) {
      const double r2 = (std::pow(x - cx, 2) + std::pow(y - cy, 2)) / (norm * norm);
      for (int c = 0; c < 3; ++c) white.at(x, y, c) = static_cast<float>(0.6 * (1 - 0.3 * r2));
    }
  const FlatFieldSummary s = FitFlatField(white);
  ASSERT_TRUE(s.usable) << s.message;
  EXPECT_NEAR(s.coefficients[0], -0.3, 1e-3);
  EXPECT_NEAR(s.flat.at(80, 60), 1.0, 1e-3);
  EXPECT_NEAR(s.flat.at(0, 0), 0.7, 2e-3);
  EXPECT_FALSE(FitFlatField(core::Image(160, 120, 1, 0.0f)).usable);
}

TEST(Radiometry, IntensitiesOfALambertianTarget) {
  core::LightSet lights;
  std::vector<core::Image> images;
  const std::vector<double> power = {1.0, 2.0};
  const std::vector<Eigen::Vector3d> dirs = {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0.6, 0, 0.8)};
  IntensityInput in;
  for (int i = 0; i < 100; ++i) in.pixels.push_back(i);
  for (int k = 0; k < 2; ++k) {
    core::Light l;
    l.direction_in_sample = dirs[k];
    lights.lights.push_back(l);
    images.emplace_back(10, 10, 3, static_cast<float>(0.3 * power[k] * dirs[k].z()));
  }
  const auto out = EstimateIntensities({&images[0], &images[1]}, lights, in);
  EXPECT_NEAR(out[1].x() / out[0].x(), 2.0, 1e-5);
  EXPECT_NEAR((out[0].sum() + out[1].sum()) / 6, 1.0, 1e-5);
}

TEST(Report, WritesPageAndPlots) {
  photorig::testing::TempDir dir;
  ReportData d;
  d.summary_lines = {"a line"};
  d.view_names = {"frames/v1.png", "frames/<img src=x onerror=alert(1)>v2.png"};
  d.view_rms_px = {0.2, 1.5};
  d.view_kept = {true, false};
  d.leds = {{0, Eigen::Vector3d(1, 0, 1).normalized(), 0.1, 0.9, "spheres"},
            {1, Eigen::Vector3d(0, 1, 1).normalized(), 0.3, 0.2, "sphere"}};
  const ReportFiles f = WriteReport(dir.path(), d);
  const std::string html = core::ReadFile(f.html);
  EXPECT_NE(html.find("<svg"), std::string::npos);
  EXPECT_NE(html.find("&lt;img src=x onerror=alert(1)&gt;v2.png"), std::string::npos);
  EXPECT_EQ(html.find("<img src=x"), std::string::npos);
  for (const auto& p : {f.reprojection_svg, f.dome_svg, f.residuals_svg}) {
    const std::string svg = core::ReadFile(p);
    EXPECT_NE(svg.find("<svg"), std::string::npos) << p;
    EXPECT_NE(svg.find("</svg>"), std::string::npos) << p;
  }
}

TEST(Intrinsics, TooFewViewsIsNotUsable) {
  const IntrinsicsSummary s = CalibrateIntrinsics({}, 640, 480);
  EXPECT_FALSE(s.usable);
  EXPECT_NE(s.BriefReport().find("not usable"), std::string::npos);
  IntrinsicsOptions o;
  o.models = {"fisheye"};
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("models"), std::string::npos);
}

}  // namespace
}  // namespace photorig::calibration
