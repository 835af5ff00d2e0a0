#include "calibration/intrinsics.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "calibration/cv_eigen.h"
#include "calibration/format.h"
#include "core/error.h"
#include "core/log.h"

namespace photorig::calibration {
namespace {

bool Fail(std::string* why, const std::string& m) {
  if (why) *why = m;
  return false;
}

int ModelFlags(const std::string& model) {
  if (model == "none") return cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3 | cv::CALIB_ZERO_TANGENT_DIST;
  if (model == "radial2") return cv::CALIB_FIX_K3 | cv::CALIB_ZERO_TANGENT_DIST;
  if (model == "radial3") return cv::CALIB_ZERO_TANGENT_DIST;
  if (model == "brown5") return 0;
  if (model == "rational8") return cv::CALIB_RATIONAL_MODEL;
  PHOTORIG_CHECK(false);
  return 0;
}

struct CvViews {
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
};

CvViews Select(const std::vector<ViewObservations>& views, const std::vector<int>& idx) {
  CvViews c;
  for (int i : idx) {
    c.object.push_back(internal::ToCv3f(views[i].object_mm));
    c.image.push_back(internal::ToCv2f(views[i].image_px));
  }
  return c;
}

struct CalibResult {
  core::CameraIntrinsics intr;
  std::vector<cv::Mat> rvecs, tvecs;
  double rms = 0;
};

CalibResult RunCalibration(const std::vector<ViewObservations>& views, const std::vector<int>& idx, int width,
                           int height, const std::string& model, const IntrinsicsOptions& o) {
  CvViews c = Select(views, idx);
  int flags = ModelFlags(model);
  cv::Mat k = cv::Mat::eye(3, 3, CV_64F);
  cv::Mat dist = cv::Mat::zeros(1, model == "rational8" ? 8 : 5, CV_64F);
  if (o.guess) {
    k = internal::CameraMatrix(*o.guess);
    if (o.fix_aspect_ratio) k.at<double>(1, 1) = k.at<double>(0, 0);
    flags |= cv::CALIB_USE_INTRINSIC_GUESS;
    if (idx.size() < 3) flags |= cv::CALIB_FIX_PRINCIPAL_POINT;
  }
  if (o.fix_aspect_ratio) flags |= cv::CALIB_FIX_ASPECT_RATIO;
  CalibResult r;
  r.rms = cv::calibrateCamera(c.object, c.image, cv::Size(width, height), k, dist, r.rvecs, r.tvecs, flags,
                              cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
  r.intr.width = width;
  r.intr.height = height;
  r.intr.fx = k.at<double>(0, 0);
  r.intr.fy = k.at<double>(1, 1);
  r.intr.cx = k.at<double>(0, 2);
  r.intr.cy = k.at<double>(1, 2);
  r.intr.distortion_model = model;
  const int n = DistortionCoefficientCount(model);
  for (int i = 0; i < n; ++i) r.intr.distortion.push_back(dist.at<double>(0, i));
  return r;
}

// Sum of squared reprojection errors of one view under a pose (and each point's, when asked).
double SquaredError(const ViewObservations& v, const core::CameraIntrinsics& in, const cv::Mat& rvec,
                    const cv::Mat& tvec, std::vector<double>* per_point = nullptr) {
  std::vector<cv::Point2d> proj;
  cv::projectPoints(internal::ToCv3d(v.object_mm), rvec, tvec, internal::CameraMatrix(in), internal::DistCoeffs(in),
                    proj);
  double s = 0;
  for (int i = 0; i < v.size(); ++i) {
    const double dx = proj[i].x - v.image_px[i].x(), dy = proj[i].y - v.image_px[i].y();
    s += dx * dx + dy * dy;
    if (per_point) per_point->push_back(dx * dx + dy * dy);
  }
  return s;
}

// Pose of a view under fixed intrinsics (for held-out views and rejected ones).
bool PoseOf(const ViewObservations& v, const core::CameraIntrinsics& in, cv::Mat* rvec, cv::Mat* tvec) {
  const auto obj = internal::ToCv3d(v.object_mm);
  const auto img = internal::ToCv2d(v.image_px);
  const cv::Mat k = internal::CameraMatrix(in), d = internal::DistCoeffs(in);
  if (!cv::solvePnP(obj, img, k, d, *rvec, *tvec, false, cv::SOLVEPNP_IPPE)) {
    if (!cv::solvePnP(obj, img, k, d, *rvec, *tvec, false, cv::SOLVEPNP_ITERATIVE)) return false;
  }
  cv::solvePnPRefineLM(obj, img, k, d, *rvec, *tvec);
  return true;
}

std::string Fmt(double v, int prec = 3) { return FormatFixed(v, prec); }

}  // namespace

int DistortionCoefficientCount(const std::string& model) {
  if (model == "none") return 0;
  if (model == "radial2") return 2;
  if (model == "radial3" || model == "brown5") return 5;
  if (model == "rational8") return 8;
  return -1;
}

ViewObservations BoardObservations(const std::vector<TagDetection>& detections, const TagBoard& board,
                                   const std::string& name) {
  ViewObservations v;
  v.name = name;
  for (const TagDetection& d : detections) {
    const auto corners = board.Corners(d.id);
    if (!corners) continue;
    for (int k = 0; k < 4; ++k) {
      v.image_px.push_back(d.corners[k]);
      v.object_mm.push_back((*corners)[k]);
    }
  }
  return v;
}

bool ChessboardOptions::IsValid(std::string* why) const {
  if (!board.IsValid(why)) return false;
  if (subpixel_window < 1 || subpixel_window > 30) return Fail(why, "subpixel_window: must be in [1, 30]");
  return true;
}

std::optional<ViewObservations> DetectChessboard(const GreyImage& grey, const ChessboardOptions& o,
                                                 const std::string& name) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "chessboard"}, why);
  const cv::Mat m(grey.height, grey.width, CV_8UC1, const_cast<uint8_t*>(grey.pixels.data()));
  std::vector<cv::Point2f> corners;
  int flags = cv::CALIB_CB_NORMALIZE_IMAGE;
  if (o.adaptive_threshold) flags |= cv::CALIB_CB_ADAPTIVE_THRESH;
  if (!cv::findChessboardCorners(m, cv::Size(o.board.cols, o.board.rows), corners, flags)) return std::nullopt;
  cv::cornerSubPix(m, corners, cv::Size(o.subpixel_window, o.subpixel_window), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
  ViewObservations v;
  v.name = name;
  for (int j = 0; j < o.board.rows; ++j) {
    for (int i = 0; i < o.board.cols; ++i) {
      const cv::Point2f& p = corners[std::size_t(j) * o.board.cols + i];
      v.image_px.emplace_back(p.x, p.y);
      v.object_mm.emplace_back(i * o.board.square_mm, j * o.board.square_mm, 0.0);
    }
  }
  return v;
}

bool IntrinsicsOptions::IsValid(std::string* why) const {
  if (models.empty() && force_model.empty()) return Fail(why, "models: list at least one distortion model");
  for (const auto& m : models)
    if (DistortionCoefficientCount(m) < 0)
      return Fail(why, "models: unknown model '" + m + "' (none, radial2, radial3, brown5, rational8)");
  if (!force_model.empty() && DistortionCoefficientCount(force_model) < 0)
    return Fail(why, "force_model: unknown model '" + force_model + "'");
  if (!(reject_factor > 1)) return Fail(why, "reject_factor: must be > 1");
  if (!(reject_min_px > 0)) return Fail(why, "reject_min_px: must be > 0");
  if (min_views < 1) return Fail(why, "min_views: must be >= 1");
  if (min_points_per_view < 4) return Fail(why, "min_points_per_view: must be >= 4");
  if (!(min_improvement >= 0 && min_improvement < 1)) return Fail(why, "min_improvement: must be in [0, 1)");
  if (!(min_t_statistic >= 0)) return Fail(why, "min_t_statistic: must be >= 0");
  return true;
}

std::string IntrinsicsSummary::BriefReport() const {
  std::ostringstream s;
  if (!usable) return "intrinsics: not usable: " + message;
  int kept = 0;
  for (bool k : view_kept) kept += k;
  s << "intrinsics: fx " << Fmt(intrinsics.fx, 2) << " fy " << Fmt(intrinsics.fy, 2) << " cx " << Fmt(intrinsics.cx, 2)
    << " cy " << Fmt(intrinsics.cy, 2) << " px, model " << intrinsics.distortion_model << ", rms " << Fmt(rms_px)
    << " px, " << kept << "/" << view_kept.size() << " views kept. " << model_reason;
  return s.str();
}

IntrinsicsSummary CalibrateIntrinsics(const std::vector<ViewObservations>& views, int width, int height,
                                      const IntrinsicsOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "intrinsics options"}, why);
  PHOTORIG_CHECK(width > 0 && height > 0);
  IntrinsicsSummary s;
  const int n = static_cast<int>(views.size());
  s.view_names.resize(n);
  s.view_rms_px.assign(n, 0.0);
  s.view_kept.assign(n, false);
  s.cam_from_board.assign(n, Eigen::Isometry3d::Identity());
  std::vector<int> kept;
  for (int i = 0; i < n; ++i) {
    s.view_names[i] = views[i].name;
    if (views[i].size() >= o.min_points_per_view) kept.push_back(i);
  }
  const bool few = static_cast<int>(kept.size()) < 3;
  if (static_cast<int>(kept.size()) < o.min_views || (few && !o.guess)) {
    s.message = std::to_string(kept.size()) + " views with >= " + std::to_string(o.min_points_per_view) +
                " points; need " + std::to_string(std::max(o.min_views, o.guess ? 1 : 3)) +
                (o.guess ? "" : " (or an initial guess)");
    return s;
  }
  // The model used to judge views: the most general one asked for (a bad view is bad under any).
  std::vector<std::string> models = o.force_model.empty() ? o.models : std::vector<std::string>{o.force_model};
  if (few && o.force_model.empty()) models = {"none"};  // one plane cannot separate distortion from pose
  std::string judge = models.front();
  for (const auto& m : models)
    if (DistortionCoefficientCount(m) > DistortionCoefficientCount(judge)) judge = m;

  // Rejection: drop the worst view while it is far above the median.
  CalibResult r = RunCalibration(views, kept, width, height, judge, o);
  while (static_cast<int>(kept.size()) > std::max(o.min_views, 3)) {
    std::vector<double> rms(kept.size());
    for (std::size_t j = 0; j < kept.size(); ++j)
      rms[j] = std::sqrt(SquaredError(views[kept[j]], r.intr, r.rvecs[j], r.tvecs[j]) / views[kept[j]].size());
    std::vector<double> sorted = rms;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double median = sorted[sorted.size() / 2];
    const std::size_t worst = std::max_element(rms.begin(), rms.end()) - rms.begin();
    if (rms[worst] <= std::max(o.reject_factor * median, o.reject_min_px)) break;
    PHOTORIG_LOG(kInfo) << "intrinsics: rejecting view '" << views[kept[worst]].name << "' (rms " << rms[worst]
                        << " px vs median " << median << ")";
    kept.erase(kept.begin() + static_cast<std::ptrdiff_t>(worst));
    r = RunCalibration(views, kept, width, height, judge, o);
  }

  // Model comparison on held-out views (k-fold, at most 10 folds; leave-one-out below that).
  std::string chosen = models.front();
  if (models.size() > 1 && kept.size() >= 4) {
    const int folds = std::min<int>(10, static_cast<int>(kept.size()));
    std::vector<std::vector<double>> point_se;  // per model, per held-out point (same order)
    for (const auto& m : models) {
      std::vector<double> pts;
      ModelScore score;
      score.model = m;
      score.train_rms_px = RunCalibration(views, kept, width, height, m, o).rms;
      double se = 0;
      int count = 0;
      for (int f = 0; f < folds; ++f) {
        std::vector<int> train, test;
        for (std::size_t j = 0; j < kept.size(); ++j)
          (static_cast<int>(j) % folds == f ? test : train).push_back(kept[j]);
        const CalibResult fr = RunCalibration(views, train, width, height, m, o);
        for (int t : test) {
          cv::Mat rvec, tvec;
          if (!PoseOf(views[t], fr.intr, &rvec, &tvec)) {
            pts.insert(pts.end(), views[t].size(), 1e6);
            continue;
          }
          se += SquaredError(views[t], fr.intr, rvec, tvec, &pts);
          count += views[t].size();
        }
      }
      score.holdout_rms_px = count > 0 ? std::sqrt(se / count) : 1e9;
      s.scores.push_back(score);
      point_se.push_back(std::move(pts));
    }
    // Paired t statistic of the per-point improvement of model b over model a.
    const auto paired_t = [&](std::size_t a, std::size_t b) {
      const auto& x = point_se[a];
      const auto& y = point_se[b];
      if (x.size() != y.size() || x.size() < 2) return 0.0;
      double mean = 0;
      for (std::size_t i = 0; i < x.size(); ++i) mean += x[i] - y[i];
      mean /= static_cast<double>(x.size());
      double var = 0;
      for (std::size_t i = 0; i < x.size(); ++i) var += std::pow(x[i] - y[i] - mean, 2);
      var /= static_cast<double>(x.size() - 1);
      return var > 0 ? mean / std::sqrt(var / static_cast<double>(x.size())) : 0.0;
    };
    std::size_t best = 0;
    for (std::size_t i = 1; i < s.scores.size(); ++i) {
      s.scores[i].t_vs_simpler = paired_t(best, i);
      if (s.scores[i].holdout_rms_px < s.scores[best].holdout_rms_px * (1 - o.min_improvement) &&
          s.scores[i].t_vs_simpler >= o.min_t_statistic)
        best = i;
    }
    chosen = s.scores[best].model;
    std::ostringstream reason;
    reason << "Distortion model '" << chosen << "' chosen on held-out views (" << folds << "-fold): held-out rms";
    for (const auto& sc : s.scores)
      reason << " " << sc.model << " " << Fmt(sc.holdout_rms_px) << " px (t " << Fmt(sc.t_vs_simpler, 1) << ");";
    reason << " a more complex model is chosen when it lowers the held-out error by >= "
           << Fmt(o.min_improvement * 100, 0) << "% with paired t >= " << Fmt(o.min_t_statistic, 1)
           << " against the best simpler one.";
    s.model_reason = reason.str();
  } else {
    s.model_reason = "Distortion model '" + chosen + "' " +
                     (o.force_model.empty() ? (few ? "(fewer than 3 views: distortion is not identifiable)"
                                                   : "(too few views to compare models on held-out views)")
                                            : "(forced)") +
                     ".";
  }
  r = RunCalibration(views, kept, width, height, chosen, o);
  s.intrinsics = r.intr;
  s.rms_px = r.rms;
  for (std::size_t j = 0; j < kept.size(); ++j) {
    const int i = kept[j];
    s.view_kept[i] = true;
    s.cam_from_board[i] = internal::PoseFromRt(r.rvecs[j], r.tvecs[j]);
    s.view_rms_px[i] = std::sqrt(SquaredError(views[i], r.intr, r.rvecs[j], r.tvecs[j]) / views[i].size());
  }
  for (int i = 0; i < n; ++i) {
    if (s.view_kept[i] || views[i].size() < 4) continue;
    cv::Mat rvec, tvec;
    if (PoseOf(views[i], r.intr, &rvec, &tvec))
      s.view_rms_px[i] = std::sqrt(SquaredError(views[i], r.intr, rvec, tvec) / views[i].size());
  }
  s.usable = std::isfinite(r.rms) && r.intr.fx > 0 && r.intr.fy > 0;
  s.message = s.usable ? "ok" : "calibration diverged";
  return s;
}

}  // namespace photorig::calibration
