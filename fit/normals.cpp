#include "fit/normals.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>

#include "core/error.h"
#include "core/image_io.h"
#include "core/material.h"
#include "fit/parallel.h"

namespace photorig::fit {
namespace {

struct PsStats {
  double spread_sum = 0;
  int64_t pixels = 0, failed = 0;
  double flat_res = 0, ps_res = 0, energy = 0;
};

}  // namespace

bool NormalsOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(trim_dark >= 0 && trim_dark <= 0.45))
    return fail("trim_dark = " + std::to_string(trim_dark) + ": expected in [0, 0.45]");
  if (!(trim_bright >= 0 && trim_bright <= 0.45))
    return fail("trim_bright = " + std::to_string(trim_bright) + ": expected in [0, 0.45]");
  if (mode == Mode::kFile && file.empty()) return fail("normals file: empty path");
  if (!(auto_min_spread_deg >= 0)) return fail("auto_min_spread_deg must be >= 0");
  if (!(auto_min_gain >= 0 && auto_min_gain <= 1)) return fail("auto_min_gain must be in [0, 1]");
  return true;
}

std::string NormalsSummary::BriefReport() const {
  if (!run) return "normals: not run";
  std::ostringstream s;
  s << "normals: " << mode << " (" << reason << ")";
  if (mean_spread_deg > 0) s << ", PS spread " << mean_spread_deg << " deg";
  s << ", " << seconds << " s";
  return s.str();
}

std::vector<float> ReadNormalMap(const std::filesystem::path& file, int width, int height) {
  // A photorig material (a fit's output, or the simulator's truth) holds its normals as the
  // named channels normal.x/y/z among many others: take those, not the first three.
  const core::ImageInfo head = core::ReadImageInfo(file);
  const auto format = head.metadata.find("photorig:format");
  if (format != head.metadata.end() && format->second == core::kMaterialFormat) {
    const core::Material m = core::ReadMaterial(file);
    if (m.width() != width || m.height() != height)
      core::ThrowInput(file, 0,
                       "material is " + std::to_string(m.width()) + "x" + std::to_string(m.height()) +
                           ", the images are " + std::to_string(width) + "x" + std::to_string(height));
    const int cx = m.RequireChannel("normal.x"), cy = m.RequireChannel("normal.y"), cz = m.RequireChannel("normal.z");
    std::vector<float> out(3 * std::size_t(width) * height);
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) {
        Eigen::Vector3f n(m.at(x, y, cx), m.at(x, y, cy), m.at(x, y, cz));
        const float len = n.norm();
        n = (len > 1e-3f && std::isfinite(len)) ? Eigen::Vector3f(n / len) : Eigen::Vector3f::UnitZ();
        float* o = &out[3 * (std::size_t(y) * width + x)];
        o[0] = n.x(), o[1] = n.y(), o[2] = n.z();
      }
    }
    return out;
  }
  core::ReadOptions read;
  read.decode = core::ReadOptions::Decode::kLinear;
  read.channels = 3;
  core::ImageInfo info;
  const core::Image img = core::ReadImage(file, read, &info);
  if (img.width() != width || img.height() != height)
    core::ThrowInput(file, 0,
                     "normal map is " + std::to_string(img.width()) + "x" + std::to_string(img.height()) +
                         ", the images are " + std::to_string(width) + "x" + std::to_string(height));
  std::vector<float> out(3 * std::size_t(width) * height);
  const bool encoded = !info.is_float;  // integer files store (n + 1) / 2
  for (std::size_t p = 0; p < std::size_t(width) * height; ++p) {
    Eigen::Vector3f n(img.data()[3 * p], img.data()[3 * p + 1], img.data()[3 * p + 2]);
    if (encoded) n = 2.0f * n - Eigen::Vector3f::Ones();
    const float len = n.norm();
    if (!(len > 1e-3f) || !std::isfinite(len))
      n = Eigen::Vector3f::UnitZ();
    else
      n /= len;
    out[3 * p] = n.x(), out[3 * p + 1] = n.y(), out[3 * p + 2] = n.z();
  }
  return out;
}

NormalsSummary EstimateNormals(const NormalsOptions& options, const std::vector<int>& lights, FitInputs* in) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "--normals"}, why);
  const auto start = std::chrono::steady_clock::now();
  NormalsSummary summary;
  summary.run = true;
  auto done = [&]() {
    summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return summary;
  };
  if (options.mode == NormalsOptions::Mode::kFlat) {
    summary.mode = "flat";
    summary.reason = "requested";
    return done();
  }
  if (options.mode == NormalsOptions::Mode::kFile) {
    in->normals = ReadNormalMap(options.file, in->width, in->height);
    in->flat_normals = false;
    summary.mode = "file";
    summary.reason = "given: " + options.file.filename().string();
    return done();
  }

  // Trimmed Lambertian photometric stereo, band by band.
  const int width = in->width;
  const int band_rows = 8;
  const int rows = in->row_end - in->row_begin;
  const int bands = rows <= 0 ? 0 : (rows + band_rows - 1) / band_rows;
  std::vector<float> ps(in->normals.size(), 0.0f);
  for (std::size_t p = 0; p < ps.size() / 3; ++p) ps[3 * p + 2] = 1.0f;
  // Per band, summed in band order: the same figures whatever the threads (and run to run).
  std::vector<PsStats> stats(bands);
  const int nk = static_cast<int>(lights.size());
  ParallelFor(bands, options.threads, [&](int band, int) {
    const int y0 = in->row_begin + band * band_rows, y1 = std::min(in->row_end, y0 + band_rows);
    std::vector<int64_t> pix;
    for (int64_t p = int64_t(y0) * width; p < int64_t(y1) * width; ++p)
      if (in->mask[p]) pix.push_back(p);
    // Luminance per (pixel, light); negative = invalid (saturated or black).
    std::vector<float> lum(pix.size() * nk);
    for (int i = 0; i < nk; ++i) {
      const int k = lights[i];
      for (std::size_t j = 0; j < pix.size(); ++j) {
        float mx = 0, y = 0;
        for (int c = 0; c < 3; ++c) {
          const float s = in->Stored(k, pix[j], c);
          mx = std::max(mx, s);
          y += s * in->gain[k][c];
        }
        lum[j * nk + i] = (mx >= in->validity.saturation || mx <= in->validity.black) ? -1.0f : y / 3.0f;
      }
    }
    PsStats& st = stats[band];
    std::vector<std::pair<float, int>> order;
    for (std::size_t j = 0; j < pix.size(); ++j) {
      const int64_t p = pix[j];
      order.clear();
      for (int i = 0; i < nk; ++i)
        if (lum[j * nk + i] >= 0) order.emplace_back(lum[j * nk + i], i);
      std::sort(order.begin(), order.end());
      const int n = static_cast<int>(order.size());
      const int lo = static_cast<int>(std::floor(options.trim_dark * n));
      const int hi = n - static_cast<int>(std::floor(options.trim_bright * n));
      ++st.pixels;
      if (hi - lo < 3) {
        ++st.failed;
        continue;
      }
      Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
      Eigen::Vector3d b = Eigen::Vector3d::Zero();
      for (int q = lo; q < hi; ++q) {
        float l[3];
        in->LightAt(lights[order[q].second], p, l);
        const Eigen::Vector3d lv(l[0], l[1], l[2]);
        a += lv * lv.transpose();
        b += lv * order[q].first;
      }
      a.diagonal().array() += 1e-9 * a.trace();
      const Eigen::Vector3d g = a.ldlt().solve(b);
      const double albedo = g.norm();
      if (!(albedo > 1e-12) || !std::isfinite(albedo) || g.z() <= 0) {
        ++st.failed;
        continue;
      }
      const Eigen::Vector3d nrm = g / albedo;
      ps[3 * p] = float(nrm.x()), ps[3 * p + 1] = float(nrm.y()), ps[3 * p + 2] = float(nrm.z());
      st.spread_sum += std::acos(std::clamp(nrm.z(), -1.0, 1.0)) * 180.0 / M_PI;
      // Residuals on the same trimmed samples: PS (albedo·N) against flat (ρ fitted for N=z).
      double szz = 0, szy = 0;
      for (int q = lo; q < hi; ++q) {
        float l[3];
        in->LightAt(lights[order[q].second], p, l);
        const double z = std::max(0.0f, l[2]);
        szz += z * z, szy += z * order[q].first;
      }
      const double rho = szz > 0 ? szy / szz : 0.0;
      for (int q = lo; q < hi; ++q) {
        float l[3];
        in->LightAt(lights[order[q].second], p, l);
        const double y = order[q].first;
        const double fp = std::max(0.0, g.x() * l[0] + g.y() * l[1] + g.z() * l[2]);
        const double ff = rho * std::max(0.0f, l[2]);
        st.ps_res += (y - fp) * (y - fp);
        st.flat_res += (y - ff) * (y - ff);
        st.energy += y * y;
      }
    }
  });
  PsStats total;
  for (const auto& s : stats) {
    total.spread_sum += s.spread_sum, total.pixels += s.pixels, total.failed += s.failed;
    total.flat_res += s.flat_res, total.ps_res += s.ps_res, total.energy += s.energy;
  }
  const int64_t solved = total.pixels - total.failed;
  summary.mean_spread_deg = solved > 0 ? total.spread_sum / double(solved) : 0.0;
  summary.flat_residual = total.energy > 0 ? total.flat_res / total.energy : 0.0;
  summary.ps_residual = total.energy > 0 ? total.ps_res / total.energy : 0.0;
  summary.failed_pixels = total.failed;

  bool use_ps = options.mode == NormalsOptions::Mode::kPs;
  std::ostringstream reason;
  if (options.mode == NormalsOptions::Mode::kPs) {
    reason << "requested";
  } else {
    const double gain = summary.flat_residual > 0 ? 1.0 - summary.ps_residual / summary.flat_residual : 0.0;
    use_ps = summary.mean_spread_deg >= options.auto_min_spread_deg && gain >= options.auto_min_gain;
    reason << "auto: PS normals spread " << summary.mean_spread_deg << " deg (threshold " << options.auto_min_spread_deg
           << "), trimmed Lambertian residual " << summary.ps_residual << " vs flat " << summary.flat_residual
           << " (gain " << 100.0 * gain << "%, threshold " << 100.0 * options.auto_min_gain << "%) -> "
           << (use_ps ? "curved: ps" : "flat");
  }
  summary.reason = reason.str();
  if (use_ps) {
    in->normals = std::move(ps);
    in->flat_normals = false;
    summary.mode = "ps";
  } else {
    summary.mode = "flat";
  }
  return done();
}

const char* NormalsModeName(NormalsOptions::Mode mode) {
  switch (mode) {
    case NormalsOptions::Mode::kFlat:
      return "flat";
    case NormalsOptions::Mode::kPs:
      return "ps";
    case NormalsOptions::Mode::kAuto:
      return "auto";
    case NormalsOptions::Mode::kFile:
      return "file";
  }
  return "?";
}

}  // namespace photorig::fit
