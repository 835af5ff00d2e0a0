#include "calibration/pose.h"

#include <cmath>
#include <cstdint>
#include <opencv2/calib3d.hpp>
#include <sstream>
#include <vector>

#include "calibration/cv_eigen.h"
#include "core/error.h"

namespace photorig::calibration {

bool PoseOptions::IsValid(std::string* why) const {
  if (!(outlier_px > 0)) {
    if (why) *why = "outlier_px: must be > 0";
    return false;
  }
  if (min_points < 4) {
    if (why) *why = "min_points: must be >= 4";
    return false;
  }
  return true;
}

std::string PoseSummary::BriefReport() const {
  if (!usable) return "pose: not usable: " + message;
  std::ostringstream s;
  s.precision(4);
  const Eigen::Vector3d c = cam_from_sample.inverse().translation();
  s << "pose: camera at (" << c.x() << ", " << c.y() << ", " << c.z() << ") mm in the sample frame, rms " << rms_px
    << " px over " << points_used << " points (" << points_rejected << " rejected), σ rotation " << rotation_sigma_deg
    << "°, σ translation " << translation_sigma_mm << " mm";
  return s.str();
}

double RotationAngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180.0 / M_PI;
}

PoseSummary EstimatePose(const ViewObservations& view, const core::CameraIntrinsics& in, const PoseOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "pose options"}, why);
  PoseSummary s;
  if (view.size() < o.min_points) {
    s.message = std::to_string(view.size()) + " points; need " + std::to_string(o.min_points);
    return s;
  }
  const cv::Mat k = internal::CameraMatrix(in), d = internal::DistCoeffs(in);
  std::vector<int> use(view.size());
  for (int i = 0; i < view.size(); ++i) use[i] = i;
  cv::Mat rvec, tvec;
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    for (int i : use) {
      obj.emplace_back(view.object_mm[i].x(), view.object_mm[i].y(), view.object_mm[i].z());
      img.emplace_back(view.image_px[i].x(), view.image_px[i].y());
    }
    if (static_cast<int>(obj.size()) < o.min_points) {
      s.message = "too many outliers";
      return s;
    }
    bool ok = pass == 0 ? cv::solvePnP(obj, img, k, d, rvec, tvec, false, cv::SOLVEPNP_IPPE)
                        : cv::solvePnP(obj, img, k, d, rvec, tvec, true, cv::SOLVEPNP_ITERATIVE);
    if (!ok && pass == 0) ok = cv::solvePnP(obj, img, k, d, rvec, tvec, false, cv::SOLVEPNP_ITERATIVE);
    if (!ok) {
      s.message = "PnP failed";
      return s;
    }
    cv::solvePnPRefineLM(obj, img, k, d, rvec, tvec,
                         cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-12));
    if (pass == 0) {
      std::vector<cv::Point2d> proj;
      cv::projectPoints(internal::ToCv3d(view.object_mm), rvec, tvec, k, d, proj);
      std::vector<int> inliers;
      for (int i = 0; i < view.size(); ++i)
        if (std::hypot(proj[i].x - view.image_px[i].x(), proj[i].y - view.image_px[i].y()) <= o.outlier_px)
          inliers.push_back(i);
      if (inliers.size() == use.size()) break;
      use = inliers;
    }
  }
  s.cam_from_sample = internal::PoseFromRt(rvec, tvec);
  // Residuals, and the covariance from the Jacobian of the projection w.r.t. (rvec, tvec).
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  for (int i : use) {
    obj.emplace_back(view.object_mm[i].x(), view.object_mm[i].y(), view.object_mm[i].z());
    img.emplace_back(view.image_px[i].x(), view.image_px[i].y());
  }
  std::vector<cv::Point2d> proj_all, proj;
  cv::projectPoints(internal::ToCv3d(view.object_mm), rvec, tvec, k, d, proj_all);
  s.residual_px.resize(view.size());
  for (int i = 0; i < view.size(); ++i)
    s.residual_px[i] = std::hypot(proj_all[i].x - view.image_px[i].x(), proj_all[i].y - view.image_px[i].y());
  cv::Mat jac;
  cv::projectPoints(obj, rvec, tvec, k, d, proj, jac);
  double se = 0;
  for (std::size_t i = 0; i < obj.size(); ++i)
    se += std::pow(proj[i].x - img[i].x, 2) + std::pow(proj[i].y - img[i].y, 2);
  s.points_used = static_cast<int>(obj.size());
  s.points_rejected = view.size() - s.points_used;
  s.rms_px = std::sqrt(se / obj.size());
  const int dof = std::max(1, 2 * s.points_used - 6);
  const cv::Mat j6 = jac.colRange(0, 6);
  cv::Mat cov;
  if (cv::invert(j6.t() * j6, cov, cv::DECOMP_SVD) > 0) {
    cov *= se / dof;
    const double rv = std::sqrt(std::max(0.0, cov.at<double>(0, 0) + cov.at<double>(1, 1) + cov.at<double>(2, 2)));
    const double tv = std::sqrt(std::max(0.0, cov.at<double>(3, 3) + cov.at<double>(4, 4) + cov.at<double>(5, 5)));
    s.rotation_sigma_deg = rv * 180.0 / M_PI;
    s.translation_sigma_mm = tv;
  }
  s.usable = true;
  s.message = "ok";
  return s;
}

core::Image ViewDirectionMap(const core::CameraGeometry& camera) {
  const int w = camera.intrinsics.width, h = camera.intrinsics.height;
  PHOTORIG_CHECK(w > 0 && h > 0);
  core::Image out(w, h, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const Eigen::Vector3d v = camera.ViewDirInSample(x, y);
      for (int c = 0; c < 3; ++c) out.at(x, y, c) = static_cast<float>(v[c]);
    }
  }
  return out;
}

core::Image SampleMask(const core::CameraGeometry& camera, const Eigen::Vector2d& centre_mm,
                       const Eigen::Vector2d& size_mm) {
  const int w = camera.intrinsics.width, h = camera.intrinsics.height;
  PHOTORIG_CHECK(w > 0 && h > 0);
  PHOTORIG_CHECK(size_mm.x() > 0 && size_mm.y() > 0);
  // Inside flags at the (w + 1) × (h + 1) pixel corners, then a pixel is in when all four are.
  std::vector<uint8_t> corner(std::size_t(w + 1) * (h + 1));
  for (int y = 0; y <= h; ++y) {
    for (int x = 0; x <= w; ++x) {
      const auto p = camera.PointOnSample(x - 0.5, y - 0.5);
      corner[std::size_t(y) * (w + 1) + x] = p && std::abs(p->x() - centre_mm.x()) <= size_mm.x() / 2 &&
                                             std::abs(p->y() - centre_mm.y()) <= size_mm.y() / 2;
    }
  }
  core::Image out(w, h, 1);
  for (int y = 0; y < h; ++y) {
    const uint8_t* c0 = &corner[std::size_t(y) * (w + 1)];
    const uint8_t* c1 = c0 + (w + 1);
    for (int x = 0; x < w; ++x) out.at(x, y) = (c0[x] & c0[x + 1] & c1[x] & c1[x + 1]) ? 1.0f : 0.0f;
  }
  return out;
}

}  // namespace photorig::calibration
