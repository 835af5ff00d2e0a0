#include "calibration/lights.h"

#include <Eigen/Dense>
#include <cmath>
#include <sstream>

#include "calibration/format.h"
#include "core/error.h"

namespace photorig::calibration {
namespace {

std::string Fmt(double v, int prec = 2) { return FormatFixed(v, prec); }

}  // namespace

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI;
}

NearLightEstimate TriangulateRays(const std::vector<LightRay>& rays) {
  NearLightEstimate e;
  e.rays = static_cast<int>(rays.size());
  if (rays.size() < 2) return e;
  // Iteratively reweighted: the weights need ρ (distance along each ray), start with ρ = 1.
  std::vector<double> rho(rays.size(), 1.0);
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  for (int it = 0; it < 5; ++it) {
    info.setZero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < rays.size(); ++i) {
      const Eigen::Vector3d d = rays[i].direction.normalized();
      const Eigen::Matrix3d p = Eigen::Matrix3d::Identity() - d * d.transpose();
      const double w = rays[i].weight / std::pow(rho[i] * rays[i].sigma_rad, 2);
      info += w * p;
      rhs += w * p * rays[i].origin_mm;
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(info);
    if (eig.eigenvalues()(0) <= eig.eigenvalues()(2) * 1e-12) return e;  // parallel rays
    x = info.ldlt().solve(rhs);
    for (std::size_t i = 0; i < rays.size(); ++i)
      rho[i] = std::max(1e-6, (x - rays[i].origin_mm).dot(rays[i].direction.normalized()));
  }
  double se = 0, chi2 = 0, wsum = 0;
  for (std::size_t i = 0; i < rays.size(); ++i) {
    const double a = AngleDeg(rays[i].direction, x - rays[i].origin_mm);
    se += rays[i].weight * a * a;
    wsum += rays[i].weight;
    chi2 += rays[i].weight * std::pow(a * M_PI / 180.0 / rays[i].sigma_rad, 2);
  }
  e.rms_angle_deg = std::sqrt(se / wsum);
  e.chi2 = chi2;
  const int dof = 2 * static_cast<int>(rays.size()) - 3;
  const double scale = dof > 0 ? std::max(1.0, chi2 / dof) : 1.0;
  const Eigen::Matrix3d cov = info.inverse() * scale;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  e.sigma_mm = std::sqrt(std::max(0.0, eig.eigenvalues()(2)));
  e.position_mm = x;
  e.ok = x.allFinite() && std::isfinite(e.sigma_mm);
  return e;
}

Eigen::Vector3d MeanDirection(const std::vector<LightRay>& rays, double* rms_deg) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (const auto& r : rays) m += r.weight * r.direction.normalized() / (r.sigma_rad * r.sigma_rad);
  if (m.norm() < 1e-12) m = Eigen::Vector3d::UnitZ();
  m.normalize();
  if (rms_deg) {
    double se = 0, w = 0;
    for (const auto& r : rays) se += r.weight * std::pow(AngleDeg(m, r.direction), 2), w += r.weight;
    *rms_deg = w > 0 ? std::sqrt(se / w) : 0;
  }
  return m;
}

bool LightModelOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(max_reduced_chi2 > 0)) return fail("max_reduced_chi2: must be > 0");
  if (!(min_chi2_ratio >= 1)) return fail("min_chi2_ratio: must be >= 1");
  if (!(max_direction_spread_deg > 0)) return fail("max_direction_spread_deg: must be > 0");
  return true;
}

nlohmann::json LightModelChoice::ToJson() const {
  return {{"directional_reduced_chi2", directional_reduced_chi2},
          {"near_reduced_chi2", near_reduced_chi2},
          {"directional_rms_deg", directional_rms_deg},
          {"near_rms_deg", near_rms_deg}};
}

LightModelChoice ChooseLightModel(const std::vector<std::vector<LightRay>>& rays, const LightModelOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "light model options"}, why);
  LightModelChoice c;
  double chi_dir = 0, chi_near = 0, se_dir = 0, se_near = 0;
  int dof_dir = 0, dof_near = 0, n_rays = 0;
  for (const auto& led : rays) {
    if (led.size() < 2) continue;
    bool distinct = false;
    for (const auto& r : led) distinct |= (r.origin_mm - led[0].origin_mm).norm() > 1e-6;
    if (!distinct) continue;
    const NearLightEstimate near = TriangulateRays(led);
    if (!near.ok) continue;
    const Eigen::Vector3d mean = MeanDirection(led);
    for (const auto& r : led) {
      const double a_dir = AngleDeg(mean, r.direction) * M_PI / 180;
      const double a_near = AngleDeg(near.position_mm - r.origin_mm, r.direction) * M_PI / 180;
      chi_dir += r.weight * std::pow(a_dir / r.sigma_rad, 2);
      chi_near += r.weight * std::pow(a_near / r.sigma_rad, 2);
      se_dir += a_dir * a_dir;
      se_near += a_near * a_near;
      ++n_rays;
    }
    dof_dir += 2 * static_cast<int>(led.size()) - 2;
    dof_near += 2 * static_cast<int>(led.size()) - 3;
    ++c.leds_compared;
  }
  if (c.leds_compared == 0) {
    c.model = core::LightModel::kDirectional;
    c.reason =
        "directional: no LED was seen from two or more distinct points (one sphere), so near-light "
        "positions are not observable";
    return c;
  }
  c.directional_reduced_chi2 = chi_dir / std::max(1, dof_dir);
  c.near_reduced_chi2 = chi_near / std::max(1, dof_near);
  c.directional_rms_deg = std::sqrt(se_dir / n_rays) * 180 / M_PI;
  c.near_rms_deg = std::sqrt(se_near / n_rays) * 180 / M_PI;
  const bool dir_ok = c.directional_reduced_chi2 <= o.max_reduced_chi2;
  const bool near_better = c.near_reduced_chi2 * o.min_chi2_ratio <= c.directional_reduced_chi2;
  std::ostringstream s;
  s << "over " << c.leds_compared << " LEDs seen from several points: one direction per LED leaves "
    << Fmt(c.directional_rms_deg, 3) << "° rms (reduced χ² " << Fmt(c.directional_reduced_chi2)
    << "), one position per LED " << Fmt(c.near_rms_deg, 3) << "° rms (reduced χ² " << Fmt(c.near_reduced_chi2)
    << ") against the highlights' noise";
  if (!dir_ok && near_better) {
    c.model = core::LightModel::kPoint;
    c.reason = "near (point) lights: " + s.str() +
               "; the directional model does not explain the measurements within their noise";
  } else {
    c.model = core::LightModel::kDirectional;
    c.reason = "directional: " + s.str() +
               (dir_ok ? "; directions already explain the measurements within their noise"
                       : "; the near model does not do clearly better");
  }
  return c;
}

LightModelChoice ChooseLightModelFromPositions(const std::vector<Eigen::Vector3d>& positions,
                                               const Eigen::Vector2d& centre, const Eigen::Vector2d& size,
                                               const LightModelOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "light model options"}, why);
  LightModelChoice c;
  double worst = 0;
  for (const auto& p : positions) {
    const Eigen::Vector3d at_centre = p - Eigen::Vector3d(centre.x(), centre.y(), 0);
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d corner(centre.x() + ((k & 1) ? 0.5 : -0.5) * size.x(),
                                   centre.y() + ((k & 2) ? 0.5 : -0.5) * size.y(), 0);
      worst = std::max(worst, AngleDeg(at_centre, p - corner));
    }
  }
  c.leds_compared = static_cast<int>(positions.size());
  c.directional_rms_deg = worst;
  const std::string s = "the direction to an LED varies by up to " + Fmt(worst) + "° over the " + Fmt(size.x(), 0) +
                        "×" + Fmt(size.y(), 0) + " mm sample (threshold " + Fmt(o.max_direction_spread_deg) + "°)";
  if (worst > o.max_direction_spread_deg) {
    c.model = core::LightModel::kPoint;
    c.reason = "near (point) lights from the rig's LED positions: " + s;
  } else {
    c.model = core::LightModel::kDirectional;
    c.reason = "directional from the rig's LED positions: " + s;
  }
  return c;
}

}  // namespace photorig::calibration
