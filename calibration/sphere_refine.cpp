#include "calibration/sphere_refine.h"

#include <Eigen/Dense>
#include <cmath>
#include <optional>

#include "calibration/format.h"
#include "calibration/lights.h"
#include "calibration/spheres.h"
#include "core/error.h"

namespace photorig::calibration {

bool SphereRefineOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(offset_prior_mm > 0)) return fail("offset_prior_mm: must be > 0");
  if (iterations < 1 || iterations > 100) return fail("iterations: must be in [1, 100]");
  if (min_leds < 3) return fail("min_leds: must be >= 3");
  if (!(max_offset_mm > 0)) return fail("max_offset_mm: must be > 0");
  return true;
}

std::string SphereRefineSummary::BriefReport() const {
  std::string s = applied ? "sphere centres refined jointly over " + std::to_string(leds) +
                                " LEDs: rays miss their LEDs by " + FormatFixed(rms_before_deg, 3) + "° rms before, " +
                                FormatFixed(rms_after_deg, 3) + "° after; offsets"
                          : "sphere centres not refined: " + message;
  if (applied)
    for (const auto& d : offsets_in_cam_mm) s += " " + FormatFixed(1000 * d.norm(), 1) + " µm";
  return s;
}

SphereRefineSummary RefineSphereCentres(const core::CameraGeometry& camera, const std::vector<double>& radii,
                                        const std::vector<SphereHighlightObservation>& obs,
                                        std::vector<Eigen::Vector3d>* centres, const SphereRefineOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "sphere refinement options"}, why);
  PHOTORIG_CHECK(centres != nullptr);
  PHOTORIG_CHECK_EQ(centres->size(), radii.size());
  SphereRefineSummary s;
  const int ns = static_cast<int>(centres->size());
  s.offsets_in_cam_mm.assign(ns, Eigen::Vector3d::Zero());
  int nl = 0;
  for (const auto& ob : obs) {
    PHOTORIG_CHECK(ob.sphere >= 0 && ob.sphere < ns);
    PHOTORIG_CHECK(ob.led >= 0);
    nl = std::max(nl, ob.led + 1);
  }
  // LEDs seen on two or more spheres.
  std::vector<int> spheres_seen(nl, 0);
  {
    std::vector<std::vector<bool>> seen(nl, std::vector<bool>(ns, false));
    for (const auto& ob : obs) seen[ob.led][ob.sphere] = true;
    for (int k = 0; k < nl; ++k)
      for (int si = 0; si < ns; ++si) spheres_seen[k] += seen[k][si];
  }
  for (int k = 0; k < nl; ++k) s.leds += spheres_seen[k] >= 2;
  if (ns < 2 || s.leds < o.min_leds) {
    s.message =
        std::to_string(s.leds) + " LEDs seen on two or more spheres (" + std::to_string(o.min_leds) + " needed)";
    return s;
  }
  const Eigen::Isometry3d sample_from_cam = camera.cam_from_sample.inverse();
  const int np = 3 * ns;
  // Residuals for offsets x (3 per sphere): per ray, its angular miss of its LED's
  // triangulation (2 components, in units of its σ, × √weight), then the prior.
  auto residuals = [&](const Eigen::VectorXd& x, double* rms_deg) {
    std::vector<std::optional<LightRay>> ray(obs.size());
    std::vector<std::vector<LightRay>> per_led(nl);
    for (std::size_t i = 0; i < obs.size(); ++i) {
      const auto& ob = obs[i];
      if (spheres_seen[ob.led] < 2) continue;
      const Eigen::Vector3d c = (*centres)[ob.sphere] + x.segment<3>(3 * ob.sphere);
      const auto refl = ReflectPerspective(camera.intrinsics, c, radii[ob.sphere], ob.pixel);
      if (!refl) continue;
      ray[i] = LightRay{sample_from_cam * refl->point_in_cam, sample_from_cam.linear() * refl->light_dir_in_cam,
                        ob.sigma_rad, ob.weight};
      per_led[ob.led].push_back(*ray[i]);
    }
    std::vector<std::optional<Eigen::Vector3d>> led(nl);
    for (int k = 0; k < nl; ++k) {
      if (per_led[k].size() < 2) continue;
      const NearLightEstimate e = TriangulateRays(per_led[k]);
      if (e.ok) led[k] = e.position_mm;
    }
    Eigen::VectorXd r = Eigen::VectorXd::Zero(2 * static_cast<Eigen::Index>(obs.size()) + np);
    double se = 0;
    int n = 0;
    for (std::size_t i = 0; i < obs.size(); ++i) {
      if (!ray[i] || !led[obs[i].led]) continue;
      const Eigen::Vector3d d = ray[i]->direction.normalized();
      const Eigen::Vector3d to = (*led[obs[i].led] - ray[i]->origin_mm).normalized();
      const Eigen::Vector3d miss = to - d.dot(to) * d;
      const Eigen::Vector3d a = d.unitOrthogonal(), b = d.cross(a);
      const double k = std::sqrt(ray[i]->weight) / ray[i]->sigma_rad;
      r(2 * i) = k * miss.dot(a);
      r(2 * i + 1) = k * miss.dot(b);
      se += miss.squaredNorm();
      ++n;
    }
    for (int j = 0; j < np; ++j) r(2 * static_cast<Eigen::Index>(obs.size()) + j) = x(j) / o.offset_prior_mm;
    if (rms_deg) *rms_deg = n > 0 ? std::sqrt(se / n) * 180 / M_PI : 0;
    return r;
  };
  Eigen::VectorXd x = Eigen::VectorXd::Zero(np);
  Eigen::VectorXd r = residuals(x, &s.rms_before_deg);
  double cost = r.squaredNorm();
  double lambda = 1e-4;
  const double h = 1e-5;  // mm
  for (int it = 0; it < o.iterations; ++it) {
    Eigen::MatrixXd j(r.size(), np);
    for (int q = 0; q < np; ++q) {
      Eigen::VectorXd xp = x, xm = x;
      xp(q) += h, xm(q) -= h;
      j.col(q) = (residuals(xp, nullptr) - residuals(xm, nullptr)) / (2 * h);
    }
    const Eigen::MatrixXd jtj = j.transpose() * j;
    const Eigen::VectorXd jtr = j.transpose() * r;
    bool stepped = false;
    for (int tries = 0; tries < 8 && !stepped; ++tries) {
      Eigen::MatrixXd a = jtj;
      a.diagonal() *= 1 + lambda;
      const Eigen::VectorXd step = a.ldlt().solve(-jtr);
      if (!step.allFinite()) break;
      const Eigen::VectorXd xn = x + step;
      const Eigen::VectorXd rn = residuals(xn, nullptr);
      const double c = rn.squaredNorm();
      if (c < cost) {
        const bool small = step.norm() < 1e-6;
        x = xn, r = rn, cost = c;
        lambda = std::max(1e-8, lambda / 4);
        stepped = true;
        if (small) it = o.iterations;
      } else {
        lambda *= 8;
      }
    }
    if (!stepped) break;
  }
  double worst = 0;
  for (int si = 0; si < ns; ++si) worst = std::max(worst, x.segment<3>(3 * si).norm());
  if (!x.allFinite() || worst > o.max_offset_mm) {
    s.message = "the refined offsets (up to " + FormatFixed(worst, 3) + " mm) exceed max_offset_mm";
    return s;
  }
  residuals(x, &s.rms_after_deg);
  for (int si = 0; si < ns; ++si) {
    s.offsets_in_cam_mm[si] = x.segment<3>(3 * si);
    (*centres)[si] += s.offsets_in_cam_mm[si];
  }
  s.applied = true;
  s.message = "ok";
  return s;
}

}  // namespace photorig::calibration
