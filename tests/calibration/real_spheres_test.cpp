// Mirror spheres on real photographs.
//  - simplertidome_marble_sphere: 40 JPEGs of a black glass sphere; the hidden .relight file
//    (ReLight) holds the sphere circle, the highlight pixel of every image and the directions.
//    Highlights within a median of 1 px, directions within a median of 1°.
//  - uw_psm_chrome: 12 images + mask of a chrome sphere; reference_lights_xiumingzhang.txt is
//    another implementation's result (not the truth): the differences are reported.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <future>
#include <nlohmann/json.hpp>

#include "calibration/calibrate_spheres.h"
#include "calibration/lights.h"
#include "calibration/spheres.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/text_reader.h"
#include "tests/testing/testing.h"

namespace photorig::calibration {
namespace {

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

TEST(RealSpheres, MarbleHighlightsAndDirectionsAgreeWithReLight) {
  PHOTORIG_REQUIRE_DATA(dir, "simplertidome_marble_sphere");
  const nlohmann::json relight = nlohmann::json::parse(core::ReadFile(dir / ".relight"));
  const auto& sphere = relight["spheres"][0];
  const SphereCircle reference{{sphere["center"][0].get<double>(), sphere["center"][1].get<double>()},
                               sphere["radius"].get<double>()};
  const auto& images = relight["images"];
  ASSERT_EQ(images.size(), sphere["lights"].size());
  // Load at full resolution; the mean image (a black sphere on a lit platform, highlights
  // averaged away) for the sphere search.
  std::vector<core::Image> frames(images.size());
  {
    // Two decoders at once (JPEG decoding dominates this test).
    auto load = [&](std::size_t first) {
      for (std::size_t k = first; k < images.size(); k += 2)
        frames[k] =
            core::ReadImage(dir / images[k]["filename"].get<std::string>(), {core::ReadOptions::Decode::kAuto, 1});
    };
    auto other = std::async(std::launch::async, load, 1);
    load(0);
    other.get();
  }
  core::Image mean_image(frames[0].width(), frames[0].height(), 1);
  for (const auto& f : frames)
    for (std::size_t i = 0; i < f.size(); ++i) mean_image.data()[i] += f.data()[i] / static_cast<float>(images.size());
  // The platform under the sphere is a larger circle: bound the radius (a user gives the same
  // hint on the command line).
  FindSphereOptions fso;
  fso.min_radius_px = 150;
  fso.max_radius_px = 500;
  const auto found = FindSphere(mean_image, fso);
  ASSERT_TRUE(found.has_value());
  const double centre_err = (found->centre_px - reference.centre_px).norm();
  const double radius_err = found->radius_px - reference.radius_px;
  std::printf(
      "sphere: found centre (%.2f, %.2f) r %.2f; ReLight (%.2f, %.2f) r %.2f: centre %.2f px, radius %+.2f px\n",
      found->centre_px.x(), found->centre_px.y(), found->radius_px, reference.centre_px.x(), reference.centre_px.y(),
      reference.radius_px, centre_err, radius_err);
  // ReLight's circle passes through three points a user clicked; ours is fitted to the whole
  // outline (steepest edge of the mean image). They differ by a few pixels.
  EXPECT_LT(centre_err, 10.0);
  EXPECT_LT(std::abs(radius_err), 10.0);
  // Which centre does the rim's physics support? The black-glass rim model (FitRimModel: Fresnel
  // reflection of the floor, blurred) on the mean with our centre and with ReLight's.
  const auto t0 = std::chrono::steady_clock::now();
  const RimFit rim_ours = FitRimModel(mean_image, *found);
  const double rim_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const RimFit rim_relight = FitRimModel(mean_image, reference);
  std::printf("rim model: %.2f s\n", rim_s);
  ASSERT_TRUE(rim_ours.ok && rim_relight.ok) << rim_ours.note << rim_relight.note;
  std::printf("rim model, our centre: limb r %.2f, σ %.2f, rms %.4f; ReLight's centre: limb r %.2f, σ %.2f, rms %.4f\n",
              rim_ours.glass_radius_px, rim_ours.glass_sigma_px, rim_ours.glass_rms, rim_relight.glass_radius_px,
              rim_relight.glass_sigma_px, rim_relight.glass_rms);
  EXPECT_TRUE(rim_ours.glass);
  EXPECT_LT(rim_ours.glass_rms, rim_relight.glass_rms);

  std::vector<double> px_err, deg_err, deg_err_ref_circle;
  int found_count = 0;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const Highlight h = FindHighlight(frames[k], *found);
    const Eigen::Vector2d ref_px(sphere["lights"][k][0].get<double>(), sphere["lights"][k][1].get<double>());
    const auto& d = images[k]["direction"];
    const Eigen::Vector3d ref_dir(d["x"].get<double>(), d["y"].get<double>(), d["z"].get<double>());
    if (!h.found) {
      std::printf("  image %2zu: no highlight (%s)\n", k, h.note.c_str());
      continue;
    }
    ++found_count;
    px_err.push_back((h.pixel - ref_px).norm());
    const auto dir_ours = ReflectOrthographic(*found, h.pixel);
    const auto dir_refc = ReflectOrthographic(reference, h.pixel);
    if (dir_ours) deg_err.push_back(AngleDeg(*dir_ours, ref_dir));
    if (dir_refc) deg_err_ref_circle.push_back(AngleDeg(*dir_refc, ref_dir));
    if (px_err.back() > 2)
      std::printf("  image %2zu: highlight (%.1f, %.1f) vs (%.1f, %.1f): %.2f px, confidence %.2f %s\n", k, h.pixel.x(),
                  h.pixel.y(), ref_px.x(), ref_px.y(), px_err.back(), h.confidence, h.note.c_str());
  }
  std::printf(
      "marble: %d/%zu highlights; median %.3f px (max %.2f) from ReLight; directions median %.3f° (max %.2f°), "
      "with ReLight's circle %.3f°\n",
      found_count, frames.size(), Median(px_err), *std::max_element(px_err.begin(), px_err.end()), Median(deg_err),
      *std::max_element(deg_err.begin(), deg_err.end()), Median(deg_err_ref_circle));
  // The sub-pixel position's variants (centroid over the grown spot; outline circle of a
  // clipped spot), for the record.
  for (const auto& [grow, outline] : std::vector<std::pair<int, int>>{{0, 0}, {2, 0}, {0, 4}, {2, 4}}) {
    HighlightOptions ho;
    ho.centroid_grow_px = grow;
    ho.outline_min_saturated_px = outline;
    std::vector<double> e;
    for (std::size_t k = 0; k < frames.size(); ++k) {
      const Highlight h = FindHighlight(frames[k], *found, ho);
      if (h.found)
        e.push_back(
            (h.pixel - Eigen::Vector2d(sphere["lights"][k][0].get<double>(), sphere["lights"][k][1].get<double>()))
                .norm());
    }
    std::printf("marble: centroid_grow_px %d, outline_min_saturated_px %d: median %.3f px from ReLight\n", grow,
                outline, Median(e));
  }
  EXPECT_GE(found_count, 38);
  EXPECT_LT(Median(px_err), 1.0);
  // Directions on ReLight's own circle compare our highlight → reflection with theirs; on our
  // circle they also carry the circle difference above.
  EXPECT_LT(Median(deg_err_ref_circle), 1.0);
  EXPECT_LT(Median(deg_err), 4.0);
}

// `calibrate spheres` on the marble folder with no circle given: the search and the full-size
// outline, the highlights and directions against ReLight's; every light found or flagged.
TEST(RealSpheres, MarbleFolderCalibratedWithoutAGivenCircle) {
  PHOTORIG_REQUIRE_DATA(dir, "simplertidome_marble_sphere");
  const nlohmann::json relight = nlohmann::json::parse(core::ReadFile(dir / ".relight"));
  const auto& sphere = relight["spheres"][0];
  testing::TempDir out;
  CalibrateSpheresOptions o;
  o.output = out / "calibration.json";
  o.threads = 2;
  const CalibrateSpheresSummary r = CalibrateSpheres(dir, o);
  ASSERT_TRUE(r.usable) << r.message;
  ASSERT_EQ(r.spheres.size(), 1u) << r.BriefReport();
  ASSERT_EQ(r.images.size(), relight["images"].size());
  const FoundSphere& sp = r.spheres[0];
  std::printf("marble folder: circle (%.2f, %.2f) r %.2f; ReLight (%.2f, %.2f) r %.2f\n", sp.circle.centre_px.x(),
              sp.circle.centre_px.y(), sp.circle.radius_px, sphere["center"][0].get<double>(),
              sphere["center"][1].get<double>(), sphere["radius"].get<double>());
  std::vector<double> px_err, deg_err;
  for (std::size_t k = 0; k < r.images.size(); ++k) {
    ASSERT_EQ(r.images[k], relight["images"][k]["filename"].get<std::string>());
    const bool flagged =
        std::any_of(r.flags.begin(), r.flags.end(), [&](const HighlightFlag& f) { return f.image == int(k); });
    const auto& d = relight["images"][k]["direction"];
    const Eigen::Vector3d ref_dir(d["x"].get<double>(), d["y"].get<double>(), d["z"].get<double>());
    const Eigen::Vector2d ref_px(sphere["lights"][k][0].get<double>(), sphere["lights"][k][1].get<double>());
    EXPECT_TRUE(sp.used[k] || flagged) << r.images[k] << ": neither used nor flagged";
    if (!sp.used[k]) continue;
    px_err.push_back((sp.highlights[k].pixel - ref_px).norm());
    deg_err.push_back(AngleDeg(sp.directions[k], ref_dir));
  }
  std::printf("marble folder: %zu/%zu used, %zu flags; highlights median %.3f px, directions median %.3f deg\n",
              px_err.size(), r.images.size(), r.flags.size(), Median(px_err), Median(deg_err));
  for (const auto& f : r.flags) std::printf("  flag %s: %s: %s\n", f.file.c_str(), f.kind.c_str(), f.detail.c_str());
  // 25 of 40 are used (the outer ring's glints lie beside the rim band that mirrors the lit
  // floor and are flagged "doubled"); every other one is flagged (asserted above).
  EXPECT_GE(px_err.size(), 20u);
  EXPECT_LT(Median(px_err), 0.5);
  // The outline is found on every ray; our circle differs from ReLight's three clicked points by
  // 5.8 px in centre and 4 px in radius, which the directions carry (1.9°; the issue asks 0.35°:
  // not met — the rim's physics puts the centre at ours, not ReLight's: docs/calibration.md
  // "The marble's outline against ReLight's circle"); on ReLight's circle they meet it.
  EXPECT_GE(sp.outline_points, 330);
  EXPECT_LT(Median(deg_err), 2.5);
  // The rim is black glass's (FitRimModel): the limb 1.5 px outside the steepest step (319.82 px).
  const bool glass_note = std::any_of(r.notes.begin(), r.notes.end(), [](const std::string& n) {
    return n.find("a glass sphere's rim") != std::string::npos;
  });
  EXPECT_TRUE(glass_note) << r.BriefReport();
  EXPECT_GT(sp.circle.radius_px, 320.5);
  EXPECT_LT(sp.circle.radius_px, 323.5);
  CalibrateSpheresOptions given = o;
  given.spheres = {
      {{sphere["center"][0].get<double>(), sphere["center"][1].get<double>()}, sphere["radius"].get<double>()}};
  given.write_report = false;
  const CalibrateSpheresSummary g = CalibrateSpheres(dir, given);
  ASSERT_TRUE(g.usable) << g.message;
  std::vector<double> deg_given;
  for (std::size_t k = 0; k < g.images.size(); ++k) {
    if (!g.spheres[0].used[k]) continue;
    const auto& d = relight["images"][k]["direction"];
    deg_given.push_back(AngleDeg(g.spheres[0].directions[k],
                                 Eigen::Vector3d(d["x"].get<double>(), d["y"].get<double>(), d["z"].get<double>())));
  }
  std::printf("marble folder on ReLight's circle: directions median %.3f deg\n", Median(deg_given));
  EXPECT_LT(Median(deg_given), 0.35);
}

TEST(RealSpheres, ChromeDirectionsAgainstAnotherImplementation) {
  PHOTORIG_REQUIRE_DATA(dir, "uw_psm_chrome");
  const core::Image mask = core::ReadImage(dir / "chrome" / "chrome.mask.png", {core::ReadOptions::Decode::kLinear, 1});
  const auto circle = CircleFromMask(mask.view());
  ASSERT_TRUE(circle.has_value());
  std::printf("chrome sphere from mask: centre (%.2f, %.2f) r %.2f px\n", circle->centre_px.x(), circle->centre_px.y(),
              circle->radius_px);
  // Reference: first line the count, then one "x y z" per image (x right, y up, z toward camera).
  const std::string text = core::ReadFile(dir / "reference_lights_xiumingzhang.txt");
  std::istringstream in(text);
  int n = 0;
  in >> n;
  ASSERT_EQ(n, 12);
  std::vector<double> diffs;
  for (int k = 0; k < n; ++k) {
    Eigen::Vector3d ref;
    in >> ref.x() >> ref.y() >> ref.z();
    const core::Image img = core::ReadImage(dir / "chrome" / ("chrome." + std::to_string(k) + ".png"),
                                            {core::ReadOptions::Decode::kAuto, 1});
    const Highlight h = FindHighlight(img, *circle);
    ASSERT_TRUE(h.found) << "image " << k << ": " << h.note;
    const auto d = ReflectOrthographic(*circle, h.pixel);
    ASSERT_TRUE(d.has_value());
    diffs.push_back(AngleDeg(*d, ref.normalized()));
    std::printf("  chrome.%d: highlight (%.2f, %.2f) conf %.2f -> (%.3f, %.3f, %.3f) vs (%.3f, %.3f, %.3f): %.2f°\n", k,
                h.pixel.x(), h.pixel.y(), h.confidence, d->x(), d->y(), d->z(), ref.x(), ref.y(), ref.z(),
                diffs.back());
  }
  std::printf("uw_psm_chrome: median %.2f°, max %.2f° from reference_lights_xiumingzhang.txt\n", Median(diffs),
              *std::max_element(diffs.begin(), diffs.end()));
  // Another implementation, not the truth: a loose bound that still catches a wrong frame or a
  // missed highlight (those give tens of degrees).
  EXPECT_LT(Median(diffs), 10.0);
}

// The uw chrome sphere is invisible against its black surround but for the glint: the search
// has no outline to find and must say so (it once calibrated 7 lights on a 10 px circle around a
// glint); with the mask's circle given, the folder calibrates.
TEST(RealSpheres, UwChromeFolderNeedsItsCircle) {
  PHOTORIG_REQUIRE_DATA(dir, "uw_psm_chrome");
  testing::TempDir out;
  CalibrateSpheresOptions o;
  o.output = out / "calibration.json";
  o.threads = 2;
  o.write_report = false;
  testing::ExpectInputError([&] { CalibrateSpheres(dir / "chrome", o); },
                            {"no mirror sphere found", "of 360 rays", "--sphere"});
  const core::Image mask = core::ReadImage(dir / "chrome" / "chrome.mask.png", {core::ReadOptions::Decode::kLinear, 1});
  const auto circle = CircleFromMask(mask.view());
  ASSERT_TRUE(circle.has_value());
  o.spheres = {*circle};
  const CalibrateSpheresSummary r = CalibrateSpheres(dir / "chrome", o);
  ASSERT_TRUE(r.usable) << r.message;
  const std::string text = core::ReadFile(dir / "reference_lights_xiumingzhang.txt");
  std::istringstream in(text);
  int count = 0;
  in >> count;
  std::vector<Eigen::Vector3d> ref(count);
  for (auto& v : ref) in >> v.x() >> v.y() >> v.z();
  std::vector<double> deg;
  for (std::size_t k = 0; k < r.images.size(); ++k) {
    if (!r.spheres[0].used[k]) continue;
    const std::string& f = r.images[k];  // chrome.N.png, sorted by name
    const int index = std::stoi(f.substr(7, f.size() - 11));
    deg.push_back(AngleDeg(r.spheres[0].directions[k], ref.at(index).normalized()));
  }
  std::printf(
      "uw_psm_chrome folder on the mask's circle: %zu/%zu used, %zu flags; median %.2f deg from the reference\n",
      deg.size(), r.images.size(), r.flags.size(), Median(deg));
  EXPECT_GE(deg.size(), 8u);
  EXPECT_LT(Median(deg), 10.0);
}

}  // namespace
}  // namespace photorig::calibration
