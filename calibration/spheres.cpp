#include "calibration/spheres.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <deque>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace photorig::calibration {
namespace {

bool Fail(std::string* why, const std::string& m) {
  if (why) *why = m;
  return false;
}

// Kåsa's algebraic circle fit, then a few Gauss–Newton steps on the geometric distance.
std::optional<SphereCircle> FitCircle(const std::vector<Eigen::Vector2d>& pts) {
  if (pts.size() < 5) return std::nullopt;
  Eigen::MatrixXd a(pts.size(), 3);
  Eigen::VectorXd b(pts.size());
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : pts) mean += p;
  mean /= static_cast<double>(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Eigen::Vector2d p = pts[i] - mean;
    a(i, 0) = p.x();
    a(i, 1) = p.y();
    a(i, 2) = 1;
    b(i) = -(p.x() * p.x() + p.y() * p.y());
  }
  const Eigen::Vector3d s = a.colPivHouseholderQr().solve(b);
  Eigen::Vector2d c(-s(0) / 2, -s(1) / 2);
  double r2 = c.squaredNorm() - s(2);
  if (!(r2 > 0)) return std::nullopt;
  double r = std::sqrt(r2);
  for (int it = 0; it < 10; ++it) {
    Eigen::Matrix3d jtj = Eigen::Matrix3d::Zero();
    Eigen::Vector3d jtr = Eigen::Vector3d::Zero();
    for (const auto& q : pts) {
      const Eigen::Vector2d p = q - mean;
      const Eigen::Vector2d d = p - c;
      const double n = d.norm();
      if (n < 1e-12) continue;
      const Eigen::Vector3d j(-d.x() / n, -d.y() / n, -1);
      const double res = n - r;
      jtj += j * j.transpose();
      jtr += j * res;
    }
    const Eigen::Vector3d step = jtj.ldlt().solve(-jtr);
    if (!step.allFinite()) break;
    c += step.head<2>();
    r += step(2);
    if (step.norm() < 1e-10) break;
  }
  if (!(r > 0) || !c.allFinite()) return std::nullopt;
  return SphereCircle{c + mean, r};
}

cv::Mat Luminance(const core::Image& image, int x0, int y0, int w, int h) {
  cv::Mat m(h, w, CV_32F);
  const int c = image.channels();
  for (int y = 0; y < h; ++y) {
    float* row = m.ptr<float>(y);
    for (int x = 0; x < w; ++x) {
      if (c >= 3) {
        row[x] = 0.2126f * image.at(x0 + x, y0 + y, 0) + 0.7152f * image.at(x0 + x, y0 + y, 1) +
                 0.0722f * image.at(x0 + x, y0 + y, 2);
      } else {
        row[x] = image.at(x0 + x, y0 + y, 0);
      }
    }
  }
  return m;
}

// The spot model of HighlightOptions::spot_fit_min_clipped_px fitted to the pixels of
// `lum` where `use` is set: bg + A·Px(x)·Py(y), P the unit Gaussian of σ centred at (x0, y0)
// integrated over the pixel. Pixels with `clipped` set contribute min(0, model − value).
// Levenberg–Marquardt on (x0, y0, log A, log σ, bg) from `start`; nullopt when it does not
// converge to a finite σ in [0.15, 8] px. Returns (x0, y0, σ).
std::optional<Eigen::Vector3d> FitClippedSpot(const cv::Mat& lum, const cv::Mat& use, const cv::Mat& clipped,
                                              const Eigen::Vector2d& start, double background, double amplitude) {
  struct Px {
    int x, y;
    double v;
    bool clip;
  };
  std::vector<Px> px;
  for (int y = 0; y < lum.rows; ++y)
    for (int x = 0; x < lum.cols; ++x)
      if (use.at<uint8_t>(y, x)) px.push_back({x, y, lum.at<float>(y, x), clipped.at<uint8_t>(y, x) != 0});
  if (px.size() < 12) return std::nullopt;
  using Vec5 = Eigen::Matrix<double, 5, 1>;
  Vec5 p;
  p << start.x(), start.y(), std::log(std::max(1e-6, amplitude)), std::log(1.0), background;
  const auto residuals = [&](const Vec5& q, Eigen::VectorXd* r) {
    const double sigma = std::exp(q(3)), a = std::exp(q(2));
    const double inv = 1.0 / (std::sqrt(2.0) * sigma);
    r->resize(static_cast<Eigen::Index>(px.size()));
    double cost = 0;
    for (std::size_t i = 0; i < px.size(); ++i) {
      const double gx = 0.5 * (std::erf((px[i].x + 0.5 - q(0)) * inv) - std::erf((px[i].x - 0.5 - q(0)) * inv));
      const double gy = 0.5 * (std::erf((px[i].y + 0.5 - q(1)) * inv) - std::erf((px[i].y - 0.5 - q(1)) * inv));
      double e = q(4) + a * gx * gy - px[i].v;
      if (px[i].clip) e = std::min(0.0, e);
      (*r)(static_cast<Eigen::Index>(i)) = e;
      cost += e * e;
    }
    return cost;
  };
  Eigen::VectorXd r, rp, rm;
  double cost = residuals(p, &r);
  double lambda = 1e-3;
  bool converged = false;
  for (int it = 0; it < 60 && !converged; ++it) {
    Eigen::MatrixXd j(static_cast<Eigen::Index>(px.size()), 5);
    for (int k = 0; k < 5; ++k) {
      const double h = k < 2 ? 1e-4 : 1e-5 * std::max(1.0, std::abs(p(k)));
      Vec5 qp = p, qm = p;
      qp(k) += h, qm(k) -= h;
      residuals(qp, &rp);
      residuals(qm, &rm);
      j.col(k) = (rp - rm) / (2 * h);
    }
    const Eigen::Matrix<double, 5, 5> jtj = j.transpose() * j;
    const Vec5 jtr = j.transpose() * r;
    bool stepped = false;
    for (int tries = 0; tries < 10 && !stepped; ++tries) {
      Eigen::Matrix<double, 5, 5> a = jtj;
      a.diagonal() += lambda * jtj.diagonal().cwiseMax(1e-12);
      const Vec5 step = a.ldlt().solve(-jtr);
      if (!step.allFinite()) break;
      Vec5 q = p + step;
      q(3) = std::clamp(q(3), std::log(0.1), std::log(10.0));
      const double c = residuals(q, &rp);
      if (c < cost) {
        converged = (cost - c) < 1e-12 * std::max(1.0, cost) || step.head<2>().norm() < 1e-6;
        p = q, cost = c, r = rp;
        lambda = std::max(1e-9, lambda / 3);
        stepped = true;
      } else {
        lambda *= 4;
      }
    }
    if (!stepped) converged = true;  // no step lowers the cost: at the minimum (or stuck)
  }
  const double sigma = std::exp(p(3));
  if (!p.allFinite() || sigma < 0.15 || sigma > 8) return std::nullopt;
  return Eigen::Vector3d(p(0), p(1), sigma);
}

}  // namespace

std::optional<SphereCircle> FitCircleToPoints(const std::vector<Eigen::Vector2d>& points) { return FitCircle(points); }

std::optional<SphereCircle> CircleFromMask(const core::ImageView<const float>& mask) {
  std::vector<Eigen::Vector2d> pts;
  const auto v = [&](int x, int y) { return mask.at(x, y, 0) > 0.5f ? 1.0 : 0.0; };
  for (int y = 0; y < mask.height(); ++y) {
    for (int x = 0; x + 1 < mask.width(); ++x) {
      if (v(x, y) != v(x + 1, y)) pts.emplace_back(x + 0.5, y);
    }
  }
  for (int y = 0; y + 1 < mask.height(); ++y) {
    for (int x = 0; x < mask.width(); ++x) {
      if (v(x, y) != v(x, y + 1)) pts.emplace_back(x, y + 0.5);
    }
  }
  if (pts.size() < 10) return std::nullopt;
  return FitCircle(pts);
}

bool FindSphereOptions::IsValid(std::string* why) const {
  if (min_radius_px < 0 || max_radius_px < 0) return Fail(why, "min_radius_px, max_radius_px: must be >= 0");
  if (max_radius_px > 0 && min_radius_px > max_radius_px)
    return Fail(why, "min_radius_px: must not exceed max_radius_px");
  if (polarity < -1 || polarity > 1) return Fail(why, "polarity: must be -1, 0 or +1");
  return true;
}

std::optional<SphereCircle> FindSphere(const core::Image& image, const FindSphereOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "sphere search"}, why);
  if (image.empty()) return std::nullopt;
  cv::Mat lum = Luminance(image, 0, 0, image.width(), image.height());
  // Work on a copy at most ~800 px wide (Hough is quadratic in the radius range).
  const double scale = std::min(1.0, 800.0 / std::max(image.width(), image.height()));
  cv::Mat small;
  cv::resize(lum, small, cv::Size(), scale, scale, cv::INTER_AREA);
  double lo, hi;
  cv::minMaxLoc(small, &lo, &hi);
  cv::Mat u8;
  small.convertTo(u8, CV_8U, 255.0 / std::max(1e-6, hi - lo), -lo * 255.0 / std::max(1e-6, hi - lo));
  cv::GaussianBlur(u8, u8, cv::Size(0, 0), 2.0);
  const double short_side = std::min(u8.cols, u8.rows);
  const int rmin = static_cast<int>(options.min_radius_px > 0 ? options.min_radius_px * scale : short_side / 20);
  const int rmax = static_cast<int>(options.max_radius_px > 0 ? options.max_radius_px * scale : short_side / 2);
  std::vector<cv::Vec3f> circles;
  cv::HoughCircles(u8, circles, cv::HOUGH_GRADIENT, 1.0, short_side, 60, 20, rmin, rmax);
  if (circles.empty()) return std::nullopt;
  SphereCircle guess{{circles[0][0] / scale, circles[0][1] / scale}, circles[0][2] / scale};
  // Refine: the strongest radial gradient along rays around the guess, full resolution.
  cv::Mat blurred;
  cv::GaussianBlur(lum, blurred, cv::Size(0, 0), 1.0);
  std::vector<Eigen::Vector2d> edge;
  const int rays = 180;
  for (int k = 0; k < rays; ++k) {
    const double a = 2 * M_PI * k / rays;
    const Eigen::Vector2d dir(std::cos(a), std::sin(a));
    double best = 0, best_r = -1;
    float prev = -1;
    for (double r = guess.radius_px * 0.85; r <= guess.radius_px * 1.15; r += 0.5) {
      const Eigen::Vector2d p = guess.centre_px + r * dir;
      if (p.x() < 1 || p.y() < 1 || p.x() >= lum.cols - 2 || p.y() >= lum.rows - 2) break;
      cv::Mat patch;
      cv::getRectSubPix(blurred, cv::Size(1, 1), cv::Point2f(static_cast<float>(p.x()), static_cast<float>(p.y())),
                        patch);
      const float val = patch.at<float>(0, 0);
      if (prev >= 0) {
        const double g = options.polarity == 0 ? std::abs(val - prev) : options.polarity * (val - prev);
        if (g > best) best = g, best_r = r - 0.25;
      }
      prev = val;
    }
    if (best_r > 0) edge.push_back(guess.centre_px + best_r * dir);
  }
  auto fit = FitCircle(edge);
  if (!fit) return guess;
  // Robust refit: drop edge points far from the circle (a shadow or a highlight at the rim
  // hides the outline there) by a median-absolute-deviation rule, a few times.
  for (int pass = 0; pass < 5; ++pass) {
    std::vector<double> res;
    for (const auto& p : edge) res.push_back(std::abs((p - fit->centre_px).norm() - fit->radius_px));
    std::vector<double> sorted = res;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double limit = std::max(0.5, 3.0 * 1.4826 * sorted[sorted.size() / 2]);
    std::vector<Eigen::Vector2d> kept;
    for (std::size_t i = 0; i < edge.size(); ++i)
      if (res[i] <= limit) kept.push_back(edge[i]);
    if (kept.size() < 10 || kept.size() == edge.size()) break;
    auto refit = FitCircle(kept);
    if (!refit) break;
    fit = refit;
    edge = kept;
  }
  return fit;
}

SphereCircle ProjectSphere(const core::CameraIntrinsics& in, const Eigen::Vector3d& c, double radius_mm) {
  const double d = c.norm();
  PHOTORIG_CHECK_GT(d, radius_mm);
  const Eigen::Vector3d axis = c / d;
  const double sin_t = radius_mm / d, cos_t = std::sqrt(1 - sin_t * sin_t);
  Eigen::Vector3d u = axis.cross(Eigen::Vector3d::UnitX());
  if (u.norm() < 1e-6) u = axis.cross(Eigen::Vector3d::UnitY());
  u.normalize();
  const Eigen::Vector3d v = axis.cross(u);
  std::vector<Eigen::Vector2d> pts;
  for (int k = 0; k < 72; ++k) {
    const double a = 2 * M_PI * k / 72;
    const Eigen::Vector3d ray = cos_t * axis + sin_t * (std::cos(a) * u + std::sin(a) * v);
    pts.push_back(in.Project(ray));
  }
  auto fit = FitCircle(pts);
  PHOTORIG_CHECK(fit.has_value());
  return *fit;
}

Eigen::Vector3d SphereCentreFromCircle(const core::CameraIntrinsics& in, const SphereCircle& circle, double radius_mm) {
  Eigen::MatrixXd a(72, 3);
  for (int k = 0; k < 72; ++k) {
    const double t = 2 * M_PI * k / 72;
    const Eigen::Vector2d p = circle.centre_px + circle.radius_px * Eigen::Vector2d(std::cos(t), std::sin(t));
    a.row(k) = in.Unproject(p.x(), p.y()).normalized().transpose();
  }
  // Outline rays r satisfy r·axis = cos θ: solve r·w = 1, axis = w/|w|, cos θ = 1/|w|.
  const Eigen::Vector3d w = a.colPivHouseholderQr().solve(Eigen::VectorXd::Ones(72));
  const double cos_t = std::min(1.0 - 1e-12, 1.0 / w.norm());
  const double sin_t = std::sqrt(1 - cos_t * cos_t);
  return w.normalized() * (radius_mm / sin_t);
}

bool SphereOutlineOptions::IsValid(std::string* why) const {
  if (!(search_fraction > 0 && search_fraction <= 0.5)) return Fail(why, "search_fraction: must be in (0, 0.5]");
  if (rays < 16 || rays > 4096) return Fail(why, "rays: must be in [16, 4096]");
  if (!(blur_sigma_px >= 0 && blur_sigma_px <= 5)) return Fail(why, "blur_sigma_px: must be in [0, 5]");
  if (!(min_kept_fraction > 0 && min_kept_fraction <= 1)) return Fail(why, "min_kept_fraction: must be in (0, 1]");
  if (!(max_rms_px > 0)) return Fail(why, "max_rms_px: must be > 0");
  return true;
}

SphereOutline MeasureSphereOutline(const core::Image& image, const core::CameraIntrinsics& in,
                                   const SphereCircle& predicted, const SphereOutlineOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "sphere outline options"}, why);
  SphereOutline out;
  const double r0 = predicted.radius_px;
  const double reach = r0 * (1 + o.search_fraction) + 4;
  const int x0 = std::max(0, static_cast<int>(std::floor(predicted.centre_px.x() - reach)));
  const int y0 = std::max(0, static_cast<int>(std::floor(predicted.centre_px.y() - reach)));
  const int x1 = std::min(image.width() - 1, static_cast<int>(std::ceil(predicted.centre_px.x() + reach)));
  const int y1 = std::min(image.height() - 1, static_cast<int>(std::ceil(predicted.centre_px.y() + reach)));
  if (r0 < 4 || x1 - x0 < 8 || y1 - y0 < 8) {
    out.note = "sphere too small or outside the image";
    return out;
  }
  cv::Mat lum = Luminance(image, x0, y0, x1 - x0 + 1, y1 - y0 + 1);
  if (o.blur_sigma_px > 0) cv::GaussianBlur(lum, lum, cv::Size(0, 0), o.blur_sigma_px);
  auto sample = [&](double x, double y, double* v) {
    x -= x0, y -= y0;
    const int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y));
    if (ix < 0 || iy < 0 || ix + 1 >= lum.cols || iy + 1 >= lum.rows) return false;
    const double fx = x - ix, fy = y - iy;
    *v = (1 - fy) * ((1 - fx) * lum.at<float>(iy, ix) + fx * lum.at<float>(iy, ix + 1)) +
         fy * ((1 - fx) * lum.at<float>(iy + 1, ix) + fx * lum.at<float>(iy + 1, ix + 1));
    return true;
  };
  // Along each ray: the strongest step (central difference over ±0.5 px), sub-pixel by a parabola.
  const double step = 0.1;
  std::vector<Eigen::Vector2d> edge;
  for (int k = 0; k < o.rays; ++k) {
    const double a = 2 * M_PI * k / o.rays;
    const Eigen::Vector2d dir(std::cos(a), std::sin(a));
    std::vector<double> g;
    bool inside = true;
    for (double r = r0 * (1 - o.search_fraction); r <= r0 * (1 + o.search_fraction) && inside; r += step) {
      double va, vb;
      const Eigen::Vector2d pa = predicted.centre_px + (r - 0.5) * dir, pb = predicted.centre_px + (r + 0.5) * dir;
      inside = sample(pa.x(), pa.y(), &va) && sample(pb.x(), pb.y(), &vb);
      if (inside) g.push_back(std::abs(vb - va));
    }
    if (!inside || g.size() < 5) continue;
    const std::size_t i = std::max_element(g.begin(), g.end()) - g.begin();
    if (i == 0 || i + 1 >= g.size()) continue;
    const double den = g[i - 1] - 2 * g[i] + g[i + 1];
    const double off = den < 0 ? std::clamp(0.5 * (g[i - 1] - g[i + 1]) / den, -0.5, 0.5) : 0.0;
    edge.push_back(predicted.centre_px + (r0 * (1 - o.search_fraction) + (i + off) * step) * dir);
  }
  // The cone of outline rays: r·axis = cos θ for unit rays r — solve r·w = 1 (w = axis / cos θ),
  // dropping points far from it (a highlight or a shadow on the rim) a few times.
  std::vector<Eigen::Vector3d> rays;
  for (const auto& p : edge) rays.push_back(in.Unproject(p.x(), p.y()).normalized());
  std::vector<bool> keep(rays.size(), true);
  Eigen::Vector3d w = Eigen::Vector3d::Zero();
  const double px_per_rad = in.fx;
  for (int pass = 0; pass < 6; ++pass) {
    Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
    Eigen::Vector3d atb = Eigen::Vector3d::Zero();
    int n = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
      if (!keep[i]) continue;
      ata += rays[i] * rays[i].transpose();
      atb += rays[i];
      ++n;
    }
    if (n < 20) {
      out.note = "too few outline points (" + std::to_string(n) + ")";
      return out;
    }
    w = ata.ldlt().solve(atb);
    if (!w.allFinite() || w.norm() <= 1) {
      out.note = "no cone fits the outline";
      return out;
    }
    const Eigen::Vector3d axis = w.normalized();
    const double cos_t = 1 / w.norm();
    std::vector<double> res(rays.size()), kept_res;
    for (std::size_t i = 0; i < rays.size(); ++i) {
      // Angular distance from the cone, in pixels (≈ fx · radians).
      res[i] = std::abs(std::acos(std::clamp(rays[i].dot(axis), -1.0, 1.0)) - std::acos(cos_t)) * px_per_rad;
      if (keep[i]) kept_res.push_back(res[i]);
    }
    std::nth_element(kept_res.begin(), kept_res.begin() + kept_res.size() / 2, kept_res.end());
    const double limit = std::max(0.1, 3.0 * 1.4826 * kept_res[kept_res.size() / 2]);
    bool changed = false;
    double se = 0;
    int kept = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
      const bool k = res[i] <= limit;
      changed = changed || (k != keep[i]);
      keep[i] = k;
      if (k) se += res[i] * res[i], ++kept;
    }
    out.rms_px = std::sqrt(se / std::max(1, kept));
    if (!changed) break;
  }
  out.edge_px.clear();
  out.rejected = 0;
  for (std::size_t i = 0; i < edge.size(); ++i) {
    if (keep[i])
      out.edge_px.push_back(edge[i]);
    else
      ++out.rejected;
  }
  if (out.edge_px.size() < std::max<std::size_t>(20, static_cast<std::size_t>(o.min_kept_fraction * o.rays))) {
    out.note =
        "too few outline points (" + std::to_string(out.edge_px.size()) + " of " + std::to_string(o.rays) + " rays)";
    return out;
  }
  if (out.rms_px > o.max_rms_px) {
    out.note = "outline not clean (rms " + std::to_string(out.rms_px) + " px)";
    return out;
  }
  out.axis_in_cam = w.normalized();
  const double cos_t = 1 / w.norm();
  out.sin_half_angle = std::sqrt(std::max(0.0, 1 - cos_t * cos_t));
  out.ok = true;
  return out;
}

namespace {

double FresnelGlass(double cos_i) {
  const double n = 1.5, st2 = (1 - cos_i * cos_i) / (n * n), ct = std::sqrt(std::max(0.0, 1 - st2));
  const double rs = (cos_i - n * ct) / (cos_i + n * ct), rp = (n * cos_i - ct) / (n * cos_i + ct);
  return 0.5 * (rs * rs + rp * rp);
}

// Where the mirrored ray of the sphere point at ρ (orthographic view from above, the sphere
// resting on the plane) meets the plane, in radii from the centre's foot; below ρ = 1/√2 the ray
// goes up. Capped at `cap`.
double MirroredPlaneRadius(double rho, double cap) {
  const double nz = std::sqrt(std::max(0.0, 1 - rho * rho)), down = 1 - 2 * nz * nz;
  if (down <= 0) return cap;
  return std::min(cap, rho + 2 * nz * rho * (1 + nz) / down);
}

// FitRimModel's samples along `rays` rays from `circle`'s centre, at lo + i·dr (i < n), bilinear;
// each ray's plane level (the median over R + 6…15 px) and its value at 0.9 R. Rays that leave
// the image, or whose plane is not bright, are left out.
struct RimRay {
  std::vector<double> v;  // profile at lo + i·dr
  double plane = 0;       // the plane's level beyond the limb
  double inside = 0;      // at 0.9 R
};
std::vector<RimRay> SampleRimRays(const core::Image& image, const SphereCircle& circle, int rays, double lo, double dr,
                                  int n) {
  const double r0 = circle.radius_px;
  auto sample = [&](double x, double y, bool* ok) {
    const int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y));
    if (ix < 0 || iy < 0 || ix + 1 >= image.width() || iy + 1 >= image.height()) {
      *ok = false;
      return 0.0;
    }
    const double fx = x - ix, fy = y - iy;
    return (1 - fy) * ((1 - fx) * image.at(ix, iy) + fx * image.at(ix + 1, iy)) +
           fy * ((1 - fx) * image.at(ix, iy + 1) + fx * image.at(ix + 1, iy + 1));
  };
  std::vector<RimRay> prof;
  for (int k = 0; k < rays; ++k) {
    const double a = 2 * M_PI * k / rays;
    const Eigen::Vector2d u(std::cos(a), std::sin(a));
    RimRay ray;
    ray.v.resize(n);
    bool ok = true;
    for (int i = 0; i < n && ok; ++i) {
      const Eigen::Vector2d p = circle.centre_px + (lo + i * dr) * u;
      ray.v[i] = sample(p.x(), p.y(), &ok);
    }
    if (!ok) continue;
    std::vector<double> beyond;
    for (double r = r0 + 6; r <= r0 + 15; r += 1) beyond.push_back(ray.v[static_cast<int>((r - lo) / dr)]);
    std::nth_element(beyond.begin(), beyond.begin() + beyond.size() / 2, beyond.end());
    ray.plane = beyond[beyond.size() / 2];
    if (!(ray.plane > 0)) continue;
    ray.inside = ray.v[static_cast<int>((0.9 * r0 - lo) / dr)];
    prof.push_back(std::move(ray));
  }
  return prof;
}

}  // namespace

RimFit FitRimModel(const core::Image& image, const SphereCircle& circle) {
  RimFit out;
  const double r0 = circle.radius_px, dr = 0.5, cap = 1.2, sigma_max = 5;
  const int rays = 120;
  if (!(r0 >= 25)) {
    out.note = "the sphere is under 25 px in radius";
    return out;
  }
  // Samples along each ray: the profile from 0.9 R − 3σmax − 3 px to R + 15 px, and the plane
  // out to `cap` R (for the mirrored points).
  const double lo = 0.9 * r0 - 3 * sigma_max - 3, hi = cap * r0 + 2;
  const int n = static_cast<int>((hi - lo) / dr) + 1;
  const std::vector<RimRay> prof = SampleRimRays(image, circle, rays, lo, dr, n);
  std::vector<double> planes, insides;
  for (const RimRay& ray : prof) planes.push_back(ray.plane), insides.push_back(ray.inside);
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  if (prof.size() < rays / 2) {
    out.note = "the rim runs out of the image on most rays";
    return out;
  }
  if (!(median(planes) > 1.5 * median(insides))) {
    out.note = "the sphere is not darker than the plane around it";
    return out;
  }
  // Residuals over r in [0.9 R0, R0 + 5]; the model at each sample is the average over its cell
  // of the piecewise model (inside: reflectance × mirrored plane; outside: the plane's level).
  const int i0 = static_cast<int>(std::ceil((0.9 * r0 - lo) / dr)), i1 = static_cast<int>((r0 + 5 - lo) / dr);
  // The piecewise model at every sample of every ray for one radius (inside: reflectance ×
  // mirrored plane, `a`; outside: the plane's level, `b`), over the residuals' span widened by
  // the widest blur; then the blurred residual for each σ. Metal: the constant reflectance k
  // solved by least squares per (R, σ).
  const int wide = static_cast<int>(std::ceil(3 * sigma_max / dr)), m0 = i0 - wide, m1 = i1 + wide;
  std::vector<double> a(prof.size() * (m1 - m0 + 1)), b(a.size());
  auto build = [&](double radius, bool glass) {
    for (std::size_t ri = 0; ri < prof.size(); ++ri) {
      const RimRay& ray = prof[ri];
      double* pa = &a[ri * (m1 - m0 + 1)];
      double* pb = &b[ri * (m1 - m0 + 1)];
      for (int i = m0; i <= m1; ++i) {
        const double r = lo + i * dr, inside = std::clamp((radius - (r - 0.5 * dr)) / dr, 0.0, 1.0);
        if (inside <= 0) {
          pa[i - m0] = 0;
          pb[i - m0] = ray.plane;
          continue;
        }
        const double rho = std::min(r, radius - 1e-6) / radius;
        const double qi = std::clamp((MirroredPlaneRadius(rho, cap) * radius - lo) / dr, 0.0, n - 1.001);
        const int qf = static_cast<int>(qi);
        const double mirrored = ray.v[qf] + (qi - qf) * (ray.v[qf + 1] - ray.v[qf]);
        const double refl = glass ? FresnelGlass(std::sqrt(std::max(0.0, 1 - rho * rho))) : 1.0;
        pa[i - m0] = inside * refl * mirrored;
        pb[i - m0] = (1 - inside) * ray.plane;
      }
    }
  };
  std::vector<double> ga((i1 - i0 + 1) * prof.size()), gb(ga.size());
  auto cost = [&](double sigma, bool glass, double* k_out) {
    const int taps = static_cast<int>(std::ceil(3 * sigma / dr));
    std::vector<double> g(2 * taps + 1);
    double gs = 0;
    for (int t = -taps; t <= taps; ++t) gs += g[t + taps] = std::exp(-0.5 * std::pow(t * dr / sigma, 2));
    for (double& x : g) x /= gs;
    double saa = 0, sab = 0;
    for (std::size_t ri = 0; ri < prof.size(); ++ri) {
      const RimRay& ray = prof[ri];
      const double* pa = &a[ri * (m1 - m0 + 1)];
      const double* pb = &b[ri * (m1 - m0 + 1)];
      for (int i = i0; i <= i1; ++i) {
        double sa = 0, sb = 0;
        for (int t = -taps; t <= taps; ++t) sa += g[t + taps] * pa[i + t - m0], sb += g[t + taps] * pb[i + t - m0];
        const std::size_t j = ri * (i1 - i0 + 1) + (i - i0);
        ga[j] = sa / ray.plane;
        gb[j] = (ray.v[i] - sb) / ray.plane;  // what the inside part must explain
        saa += ga[j] * ga[j];
        sab += ga[j] * gb[j];
      }
    }
    const double k = glass ? 1.0 : std::clamp(sab / std::max(1e-12, saa), 0.0, 1.0);
    double e = 0;
    for (std::size_t j = 0; j < ga.size(); ++j) {
      const double res = std::abs(gb[j] - k * ga[j]), h = 0.1;  // Huber: glints and dust
      e += res < h ? res * res : h * (2 * res - h);
    }
    if (k_out) *k_out = k;
    return std::sqrt(e / std::max<std::size_t>(1, ga.size()));
  };
  for (const bool glass : {true, false}) {
    double best = 1e30, best_r = r0, best_s = 1, k = 0;
    // Coarse grid, then finer around the best.
    for (double d = -3; d <= 6; d += 0.5) {
      build(r0 + d, glass);
      for (double sg = 0.5; sg <= sigma_max; sg += 0.5) {
        const double c = cost(sg, glass, nullptr);
        if (c < best) best = c, best_r = r0 + d, best_s = sg;
      }
    }
    const double cr = best_r, cs = best_s;
    for (double d = -0.5; d <= 0.5 + 1e-9; d += 0.125) {
      build(cr + d, glass);
      for (double sg = std::max(0.25, cs - 0.5); sg <= std::min(sigma_max, cs + 0.5) + 1e-9; sg += 0.125) {
        const double c = cost(sg, glass, nullptr);
        if (c < best) best = c, best_r = cr + d, best_s = sg;
      }
    }
    build(best_r, glass);
    cost(best_s, glass, &k);
    if (glass) {
      out.glass_radius_px = best_r, out.glass_sigma_px = best_s, out.glass_rms = best;
    } else {
      out.metal_radius_px = best_r, out.metal_sigma_px = best_s, out.metal_rms = best, out.metal_k = k;
    }
  }
  out.ok = true;
  out.glass = out.glass_rms < out.metal_rms;
  return out;
}

bool HighlightOptions::IsValid(std::string* why) const {
  if (!(inner_fraction > 0 && inner_fraction <= 1)) return Fail(why, "inner_fraction: must be in (0, 1]");
  if (!(threshold_fraction > 0 && threshold_fraction < 1)) return Fail(why, "threshold_fraction: must be in (0, 1)");
  if (!(min_contrast >= 0)) return Fail(why, "min_contrast: must be >= 0");
  if (!(noise_sigmas >= 0)) return Fail(why, "noise_sigmas: must be >= 0");
  if (!(saturation > 0)) return Fail(why, "saturation: must be > 0");
  if (!(smooth_sigma_px >= 0 && smooth_sigma_px <= 10)) return Fail(why, "smooth_sigma_px: must be in [0, 10]");
  if (centroid_grow_px < 0 || centroid_grow_px > 10) return Fail(why, "centroid_grow_px: must be in [0, 10]");
  if (outline_min_saturated_px < 0) return Fail(why, "outline_min_saturated_px: must be >= 0");
  if (spot_fit_min_clipped_px < 0) return Fail(why, "spot_fit_min_clipped_px: must be >= 0");
  return true;
}

namespace {

// The square around a sphere's image: luminance, smoothed, and the disc searched.
struct SpherePatch {
  int x0 = 0, y0 = 0, w = 0, h = 0;
  cv::Mat lum, smooth, in_mask;
  float peak = -1e30f;
  int px = -1, py = -1;  // the peak
  double bg = 0, noise = 0;
};

// The patch of `circle` in `image`; nullopt (and h->note) when it is too small or outside.
std::optional<SpherePatch> CropSphere(const core::Image& image, const SphereCircle& circle, const HighlightOptions& o,
                                      Highlight* h) {
  SpherePatch p;
  const double r = circle.radius_px;
  p.x0 = std::max(0, static_cast<int>(std::floor(circle.centre_px.x() - r - 1)));
  p.y0 = std::max(0, static_cast<int>(std::floor(circle.centre_px.y() - r - 1)));
  const int x1 = std::min(image.width() - 1, static_cast<int>(std::ceil(circle.centre_px.x() + r + 1)));
  const int y1 = std::min(image.height() - 1, static_cast<int>(std::ceil(circle.centre_px.y() + r + 1)));
  if (r <= 1 || x1 <= p.x0 || y1 <= p.y0) {
    h->note = "sphere outside the image";
    return std::nullopt;
  }
  p.w = x1 - p.x0 + 1;
  p.h = y1 - p.y0 + 1;
  const int w = p.w, hh = p.h;
  p.lum = Luminance(image, p.x0, p.y0, w, hh);
  // (A separate buffer: `cv::Mat smooth = lum` would share lum's pixels, and the blur would
  // then smooth lum itself — the centroid, the saturation count and the spot's edge.)
  if (o.smooth_sigma_px > 0) {
    cv::GaussianBlur(p.lum, p.smooth, cv::Size(0, 0), o.smooth_sigma_px);
  } else {
    p.smooth = p.lum;
  }
  const double cx = circle.centre_px.x() - p.x0, cy = circle.centre_px.y() - p.y0;
  const double r_in2 = std::pow(r * o.inner_fraction, 2);
  std::vector<float> inside;
  inside.reserve(std::size_t(w) * hh);
  p.in_mask = cv::Mat(hh, w, CV_8U, cv::Scalar(0));
  for (int y = 0; y < hh; ++y) {
    for (int x = 0; x < w; ++x) {
      if ((x - cx) * (x - cx) + (y - cy) * (y - cy) > r_in2) continue;
      p.in_mask.at<uint8_t>(y, x) = 1;
      const float v = p.smooth.at<float>(y, x);
      inside.push_back(v);
      if (v > p.peak) p.peak = v, p.px = x, p.py = y;
    }
  }
  if (inside.size() < 10 || p.px < 0) {
    h->note = "sphere too small";
    return std::nullopt;
  }
  std::vector<float> sorted = inside;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  p.bg = sorted[sorted.size() / 2];
  for (float& v : sorted) v = static_cast<float>(std::abs(v - p.bg));
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  p.noise = 1.4826 * sorted[sorted.size() / 2];
  return p;
}

// The blob: 8-connected pixels above the threshold t, grown from the peak, with its
// thresholded centroid sums.
struct Blob {
  cv::Mat mask;
  std::vector<Eigen::Vector2d> pixels;
  double sw = 0, sx = 0, sy = 0;
  int saturated = 0, area = 0;
};

Blob GrowBlob(const SpherePatch& p, double t, const HighlightOptions& o) {
  const int w = p.w, hh = p.h;
  Blob b;
  b.mask = cv::Mat(hh, w, CV_8U, cv::Scalar(0));
  std::deque<std::pair<int, int>> queue{{p.px, p.py}};
  b.mask.at<uint8_t>(p.py, p.px) = 1;
  while (!queue.empty()) {
    const auto [x, y] = queue.front();
    queue.pop_front();
    const double v = std::min<double>(p.smooth.at<float>(y, x), o.saturation);
    if (p.lum.at<float>(y, x) >= o.saturation) ++b.saturated;
    const double wgt = std::max(0.0, v - t) + 1e-9;
    b.sw += wgt, b.sx += wgt * x, b.sy += wgt * y;
    ++b.area;
    b.pixels.emplace_back(x, y);
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const int nx = x + dx, ny = y + dy;
        if (nx < 0 || ny < 0 || nx >= w || ny >= hh || b.mask.at<uint8_t>(ny, nx) || !p.in_mask.at<uint8_t>(ny, nx))
          continue;
        if (p.smooth.at<float>(ny, nx) < t) continue;
        b.mask.at<uint8_t>(ny, nx) = 1;
        queue.emplace_back(nx, ny);
      }
    }
  }
  return b;
}

// The whole spot's centroid (the blob and a ring of centroid_grow_px), and for a clipped spot
// the centre of its half-maximum outline.
void RefineOnTheSpot(const SpherePatch& p, const Blob& blob, const HighlightOptions& o, Highlight* h) {
  const int w = p.w, hh = p.h, x0 = p.x0, y0 = p.y0;
  const double bg = p.bg;
  const cv::Mat& smooth = p.smooth;
  const cv::Mat& in_mask = p.in_mask;
  // The whole spot: (value − background) over the blob and a ring around it.
  cv::Mat spot;
  const int k = 2 * o.centroid_grow_px + 1;
  cv::dilate(blob.mask, spot, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k)));
  double tw = 0, tx = 0, ty = 0;
  for (int y = 0; y < hh; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!spot.at<uint8_t>(y, x) || !in_mask.at<uint8_t>(y, x)) continue;
      const double v = std::max(0.0, std::min<double>(smooth.at<float>(y, x), o.saturation) - bg);
      tw += v, tx += v * x, ty += v * y;
    }
  }
  if (tw > 0) h->pixel = {x0 + tx / tw, y0 + ty / tw};
  // A clipped spot (saturated, or flattened by the camera's encoding): its top pixels lie
  // within 10% of its maximum.
  double vmax = bg;
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < w; ++x)
      if (spot.at<uint8_t>(y, x) && in_mask.at<uint8_t>(y, x)) vmax = std::max<double>(vmax, smooth.at<float>(y, x));
  vmax = std::min(vmax, o.saturation);
  int top = 0;
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < w; ++x)
      top += spot.at<uint8_t>(y, x) && in_mask.at<uint8_t>(y, x) && smooth.at<float>(y, x) >= bg + 0.9 * (vmax - bg);
  if (o.outline_min_saturated_px > 0 && top >= o.outline_min_saturated_px) {
    // Sub-pixel crossings of the half-maximum level between 4-neighbours of the spot.
    const double level = 0.5 * (vmax + bg);
    std::vector<Eigen::Vector2d> outline;
    auto cross = [&](int xa, int ya, int xb, int yb) {
      if (xb >= w || yb >= hh || !spot.at<uint8_t>(ya, xa) || !spot.at<uint8_t>(yb, xb)) return;
      if (!in_mask.at<uint8_t>(ya, xa) || !in_mask.at<uint8_t>(yb, xb)) return;
      const double va = std::min<double>(smooth.at<float>(ya, xa), o.saturation);
      const double vb = std::min<double>(smooth.at<float>(yb, xb), o.saturation);
      if ((va >= level) == (vb >= level)) return;
      const double f = (level - va) / (vb - va);
      outline.emplace_back(xa + f * (xb - xa), ya + f * (yb - ya));
    };
    for (int y = 0; y < hh; ++y) {
      for (int x = 0; x < w; ++x) {
        cross(x, y, x + 1, y);
        cross(x, y, x, y + 1);
      }
    }
    const auto fit = outline.size() >= 8 ? FitCircle(outline) : std::nullopt;
    if (fit && (fit->centre_px - (h->pixel - Eigen::Vector2d(x0, y0))).norm() < 1.0 + 0.5 * fit->radius_px)
      h->pixel = {x0 + fit->centre_px.x(), y0 + fit->centre_px.y()};
  }
}

// A spot clipped at `saturation`: the fitted centre of its clipped top (FitClippedSpot).
void FitTheClippedTop(const SpherePatch& p, const Blob& blob, const HighlightOptions& o, Highlight* h) {
  const int w = p.w, hh = p.h, x0 = p.x0, y0 = p.y0;
  const double bg = p.bg;
  const cv::Mat& lum = p.lum;
  const cv::Mat& in_mask = p.in_mask;
  // The clipped top: pixels of the blob at or above `saturation`.
  const double top_level = o.saturation;
  int top = 0;
  for (const auto& q : blob.pixels) top += lum.at<float>(int(q.y()), int(q.x())) >= top_level;
  if (top >= o.spot_fit_min_clipped_px) {
    // The blob and a ring of 3 px around it, inside the sphere.
    cv::Mat use, clipped(hh, w, CV_8U, cv::Scalar(0));
    cv::dilate(blob.mask, use, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(7, 7)));
    use &= in_mask;
    double energy = 0;
    for (int y = 0; y < hh; ++y) {
      for (int x = 0; x < w; ++x) {
        if (!use.at<uint8_t>(y, x)) continue;
        const double v = lum.at<float>(y, x);
        clipped.at<uint8_t>(y, x) = v >= top_level;
        energy += std::max(0.0, v - bg);
      }
    }
    const Eigen::Vector2d start = h->pixel - Eigen::Vector2d(x0, y0);
    const auto fit = FitClippedSpot(lum, use, clipped, start, bg, std::max(energy, 2 * M_PI * (top_level - bg)));
    if (fit && (fit->head<2>() - start).norm() < 1.5) {
      h->pixel = {x0 + fit->x(), y0 + fit->y()};
      h->spot_fitted = true;
      h->spot_sigma_px = fit->z();
    }
  }
}

// How sure the highlight is: contrast, uniqueness (no second bright blob), compactness, and
// not at the rim.
void Confidence(const SpherePatch& p, const Blob& blob, double needed, Highlight* h) {
  const int w = p.w, hh = p.h;
  const double bg = p.bg, peak = p.peak;
  // Uniqueness: the brightest pixel outside the (dilated) blob.
  cv::Mat grown;
  cv::dilate(blob.mask, grown, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(7, 7)));
  float second = static_cast<float>(bg);
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < w; ++x)
      if (p.in_mask.at<uint8_t>(y, x) && !grown.at<uint8_t>(y, x)) second = std::max(second, p.smooth.at<float>(y, x));
  const double uniqueness = std::clamp((peak - second) / (peak - bg), 0.0, 1.0);
  double rmax = 0.5;
  const Eigen::Vector2d c_local(blob.sx / blob.sw, blob.sy / blob.sw);
  for (const auto& q : blob.pixels) rmax = std::max(rmax, (q - c_local).norm() + 0.5);
  const double compactness = std::clamp(blob.area / (M_PI * rmax * rmax), 0.0, 1.0);
  const double contrast = 1.0 - std::exp(-(peak - bg) / (2.0 * needed));
  const double rim = h->rim_fraction < 0.85 ? 1.0 : std::max(0.0, 1.0 - (h->rim_fraction - 0.85) / 0.15);
  h->confidence = std::clamp(contrast * uniqueness * std::sqrt(compactness) * rim, 0.0, 1.0);
  h->uniqueness = uniqueness;
  if (uniqueness < 0.5) h->note += "a second bright blob; ";
  if (rim < 1) h->note += "grazing (near the rim); ";
  if (blob.saturated > 0) h->note += std::to_string(blob.saturated) + " saturated pixels; ";
}

}  // namespace

Highlight FindHighlight(const core::Image& image, const SphereCircle& circle, const HighlightOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "highlight options"}, why);
  Highlight h;
  const std::optional<SpherePatch> patch = CropSphere(image, circle, o, &h);
  if (!patch) return h;
  const SpherePatch& p = *patch;
  h.peak = p.peak;
  h.background = p.bg;
  const double needed = std::max(o.min_contrast, o.noise_sigmas * p.noise);
  if (p.peak - p.bg < needed) {
    h.note = "no highlight (contrast " + std::to_string(p.peak - p.bg) + " < " + std::to_string(needed) + ")";
    return h;
  }
  const Blob blob = GrowBlob(p, p.bg + o.threshold_fraction * (p.peak - p.bg), o);
  h.found = true;
  h.pixel = {p.x0 + blob.sx / blob.sw, p.y0 + blob.sy / blob.sw};
  if (o.centroid_grow_px > 0) RefineOnTheSpot(p, blob, o, &h);
  if (o.spot_fit_min_clipped_px > 0) FitTheClippedTop(p, blob, o, &h);
  h.area_px = blob.area;
  h.saturated_px = blob.saturated;
  h.rim_fraction = (h.pixel - circle.centre_px).norm() / circle.radius_px;
  Confidence(p, blob, needed, &h);
  return h;
}

std::optional<Eigen::Vector3d> ReflectOrthographic(const SphereCircle& circle, const Eigen::Vector2d& pixel) {
  const double nx = (pixel.x() - circle.centre_px.x()) / circle.radius_px;
  const double ny = -(pixel.y() - circle.centre_px.y()) / circle.radius_px;
  const double r2 = nx * nx + ny * ny;
  if (r2 >= 1) return std::nullopt;
  const Eigen::Vector3d n(nx, ny, std::sqrt(1 - r2));
  const Eigen::Vector3d v = Eigen::Vector3d::UnitZ();
  return (2 * n.dot(v) * n - v).normalized();
}

std::optional<SphereReflection> ReflectPerspective(const core::CameraIntrinsics& in, const Eigen::Vector3d& c,
                                                   double radius_mm, const Eigen::Vector2d& pixel) {
  const Eigen::Vector3d d = in.Unproject(pixel.x(), pixel.y()).normalized();
  const double b = d.dot(c);
  const double disc = b * b - c.squaredNorm() + radius_mm * radius_mm;
  if (disc < 0) return std::nullopt;
  const double t = b - std::sqrt(disc);
  if (t <= 0) return std::nullopt;
  SphereReflection s;
  s.point_in_cam = t * d;
  s.normal_in_cam = (s.point_in_cam - c).normalized();
  const Eigen::Vector3d v = -d;
  s.light_dir_in_cam = (2 * s.normal_in_cam.dot(v) * s.normal_in_cam - v).normalized();
  return s;
}

double ReflectionAngleSigma(double radius_px, double rim_fraction, double pixel_sigma) {
  const double rho = std::min(rim_fraction, 0.99);
  return 2 * pixel_sigma / (radius_px * std::sqrt(1 - rho * rho));
}

}  // namespace photorig::calibration
