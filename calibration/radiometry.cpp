#include "calibration/radiometry.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/error.h"

namespace photorig::calibration {

bool IntensityOptions::IsValid(std::string* why) const {
  if (!(dark_limit >= 0 && saturation > dark_limit)) {
    if (why) *why = "dark_limit, saturation: need 0 <= dark_limit < saturation";
    return false;
  }
  return true;
}

std::vector<Eigen::Vector3f> EstimateIntensities(const std::vector<const core::Image*>& images,
                                                 const core::LightSet& lights, const IntensityInput& input,
                                                 const IntensityOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "intensity options"}, why);
  PHOTORIG_CHECK_EQ(static_cast<int>(images.size()), lights.size());
  const bool near = lights.model == core::LightModel::kPoint;
  if (near) PHOTORIG_CHECK_EQ(input.points_mm.size(), input.pixels.size());
  std::vector<Eigen::Vector3f> out(images.size(), Eigen::Vector3f::Ones());
  double total = 0;
  int count = 0;
  for (std::size_t k = 0; k < images.size(); ++k) {
    const core::Image& im = *images[k];
    const core::Light& light = lights.lights[k];
    for (int c = 0; c < 3; ++c) {
      const int ch = std::min(c, im.channels() - 1);
      std::vector<float> ratios;
      ratios.reserve(input.pixels.size());
      for (std::size_t i = 0; i < input.pixels.size(); ++i) {
        const int p = input.pixels[i];
        const float v = im.data()[std::size_t(p) * im.channels() + ch];
        if (v <= o.dark_limit || v >= o.saturation) continue;
        double cos_t, scale = 1;
        if (near && light.position_in_sample_mm) {
          const Eigen::Vector3d d = *light.position_in_sample_mm - input.points_mm[i];
          cos_t = d.z() / d.norm();
          scale = d.squaredNorm() / light.position_in_sample_mm->squaredNorm();  // relative to the centre
        } else {
          cos_t = light.direction_in_sample.z();
        }
        if (cos_t < 0.05) continue;
        ratios.push_back(static_cast<float>(v * scale / cos_t));
      }
      if (ratios.empty()) continue;
      std::nth_element(ratios.begin(), ratios.begin() + ratios.size() / 2, ratios.end());
      out[k][c] = ratios[ratios.size() / 2];
      total += out[k][c];
      ++count;
    }
  }
  if (count > 0 && total > 0) {
    const float mean = static_cast<float>(total / count);
    for (auto& v : out) v /= mean;
  }
  return out;
}

bool FlatFieldOptions::IsValid(std::string* why) const {
  if (terms < 1 || terms > 3) {
    if (why) *why = "terms: must be in [1, 3]";
    return false;
  }
  return true;
}

std::string FlatFieldSummary::BriefReport() const {
  if (!usable) return "flat field: not usable: " + message;
  std::ostringstream s;
  s.precision(4);
  s << "flat field: radial vignetting";
  for (std::size_t i = 0; i < coefficients.size(); ++i) s << " a" << i + 1 << "=" << coefficients[i];
  s << ", rms residual " << 100 * rms_residual << "%";
  return s.str();
}

FlatFieldSummary FitFlatField(const core::Image& white, const FlatFieldOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "flat field options"}, why);
  FlatFieldSummary s;
  const int w = white.width(), h = white.height();
  if (white.empty()) {
    s.message = "empty image";
    return s;
  }
  const double cx = (w - 1) / 2.0, cy = (h - 1) / 2.0, norm = std::hypot(cx, cy);
  // Subsample for the fit (every 4th pixel): value = b · (1 + Σ a_i r^2i), linear in (b, b·a_i).
  std::vector<Eigen::VectorXd> rows;
  std::vector<double> values;
  for (int y = 0; y < h; y += 4) {
    for (int x = 0; x < w; x += 4) {
      double v = 0;
      for (int c = 0; c < white.channels(); ++c) v += white.at(x, y, c);
      v /= white.channels();
      if (!(v > 0.002 && v < 0.98)) continue;
      const double r2 = (std::pow(x - cx, 2) + std::pow(y - cy, 2)) / (norm * norm);
      Eigen::VectorXd row(o.terms + 1);
      row(0) = 1;
      for (int i = 1; i <= o.terms; ++i) row(i) = std::pow(r2, i);
      rows.push_back(row);
      values.push_back(v);
    }
  }
  if (rows.size() < 20) {
    s.message = "too few usable pixels (dark or saturated white target)";
    return s;
  }
  Eigen::MatrixXd a(rows.size(), o.terms + 1);
  Eigen::VectorXd b(rows.size());
  for (std::size_t i = 0; i < rows.size(); ++i) a.row(i) = rows[i].transpose(), b(i) = values[i];
  const Eigen::VectorXd x = a.colPivHouseholderQr().solve(b);
  if (!(x(0) > 0)) {
    s.message = "fit failed";
    return s;
  }
  for (int i = 1; i <= o.terms; ++i) s.coefficients.push_back(x(i) / x(0));
  double se = 0;
  for (std::size_t i = 0; i < rows.size(); ++i) se += std::pow((a.row(i) * x)(0) / b(i) - 1, 2);
  s.rms_residual = std::sqrt(se / rows.size());
  s.flat = core::Image(w, h, 1);
  float maxv = 0;
  for (int y = 0; y < h; ++y) {
    for (int xx = 0; xx < w; ++xx) {
      const double r2 = (std::pow(xx - cx, 2) + std::pow(y - cy, 2)) / (norm * norm);
      double v = 1;
      for (int i = 0; i < o.terms; ++i) v += s.coefficients[i] * std::pow(r2, i + 1);
      s.flat.at(xx, y) = static_cast<float>(std::max(1e-3, v));
      maxv = std::max(maxv, s.flat.at(xx, y));
    }
  }
  for (std::size_t i = 0; i < s.flat.size(); ++i) s.flat.data()[i] /= maxv;
  s.usable = true;
  s.message = "ok";
  return s;
}

IntensityInput BoardPaperPixels(const core::CameraGeometry& camera, const TagBoard& board,
                                const Eigen::Vector2d& hole_centre_mm, const Eigen::Vector2d& hole_size_mm,
                                int max_pixels, double margin_mm) {
  PHOTORIG_CHECK(max_pixels > 0 && margin_mm >= 0);
  const int width = camera.intrinsics.width, height = camera.intrinsics.height;
  const BoardTexture texture(board);
  const Eigen::Vector4d e = board.Extent();
  auto paper = [&](const Eigen::Vector3d& p) {
    if (p.x() < e[0] + margin_mm || p.x() > e[2] - margin_mm || p.y() < e[1] + margin_mm || p.y() > e[3] - margin_mm)
      return false;
    if (std::abs(p.x() - hole_centre_mm.x()) < hole_size_mm.x() / 2 + margin_mm &&
        std::abs(p.y() - hole_centre_mm.y()) < hole_size_mm.y() / 2 + margin_mm)
      return false;
    for (const Eigen::Vector2d& d :
         {Eigen::Vector2d(0, 0), Eigen::Vector2d(margin_mm, 0), Eigen::Vector2d(-margin_mm, 0),
          Eigen::Vector2d(0, margin_mm), Eigen::Vector2d(0, -margin_mm)})
      if (texture.At(p.head<2>() + d) < 0.5) return false;
    return true;
  };
  IntensityInput in;
  const int step = std::max(1, static_cast<int>(std::sqrt(double(width) * height / max_pixels)));
  for (int y = 0; y < height; y += step) {
    for (int x = 0; x < width; x += step) {
      const auto centre = camera.PointOnSample(x, y);
      if (!centre || !paper(*centre)) continue;
      bool all = true;
      for (double dx : {-0.5, 0.5})
        for (double dy : {-0.5, 0.5}) {
          const auto c = camera.PointOnSample(x + dx, y + dy);
          all = all && c && paper(*c);
        }
      if (!all) continue;
      in.pixels.push_back(y * width + x);
      in.points_mm.push_back(*centre);
    }
  }
  return in;
}

}  // namespace photorig::calibration
