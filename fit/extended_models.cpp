#include "fit/extended_models.h"

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <sstream>

#include "core/blinn_phong.h"
#include "core/error.h"
#include "core/timer.h"
#include "fit/metrics.h"
#include "fit/parallel.h"

namespace photorig::fit {
namespace {

using Clock = std::chrono::steady_clock;
using core::Since;  // core/timer.h

constexpr double kPi = 3.14159265358979323846;
// Largest specular peak ks of a cluster's own lobe (normalised radiance: 1 = a white diffuser
// under a unit light seen head-on).
constexpr double kMaxClusterPeak = 2.0;

// The inputs restricted to a subset of their masked pixels (mask replaced).
FitInputs WithMask(const FitInputs& in, const std::vector<uint8_t>& keep) {
  FitInputs out = in;
  out.mask_pixels = 0;
  for (int64_t p = 0; p < in.pixels(); ++p) {
    out.mask[p] = in.mask[p] && keep[p];
    out.mask_pixels += out.mask[p];
  }
  return out;
}

struct WardObservations {
  std::vector<WardSample> samples;       // the specular samples of every light, light by light
  std::vector<std::size_t> begin, size;  // per light: its samples
  std::vector<double> mean_n_dot_l;      // per light
  std::vector<std::array<double, 3>> target;
  int per = 0;          // pixels in each light's mean (1 for pooled observations)
  bool pooled = false;  // one observation per sampled pixel and light (WardFitOptions::mode)
};

constexpr std::size_t kMaxPooledWardObservations = 4096;

// Pooled observations (WardFitOptions::mode): one per sampled pixel and light, its own
// radiance as the target (count 1).
WardObservations BuildPooledWardObservations(const FitInputs& in, const std::vector<int>& lights, int sample_pixels) {
  WardObservations o;
  const std::vector<int64_t> px = EvenMaskedPixels(in, sample_pixels);
  o.per = 1;
  o.pooled = true;
  // At most kMaxPooledWardObservations (light, pixel) pairs: every stride-th of the light-major
  // grid, so each light sees its own rotating subset of the pixels (on 84 lights × 512 pixels,
  // 47 pixels a light; Ceres' cost grows with the residuals, the lobe's 9 parameters do not need
  // more).
  const std::size_t pairs = lights.size() * px.size();
  const std::size_t stride =
      std::max<std::size_t>(1, (pairs + kMaxPooledWardObservations - 1) / kMaxPooledWardObservations);
  std::size_t q = 0;
  for (int k : lights)
    for (int64_t p : px) {
      if (q++ % stride != 0) continue;
      float s[3];
      in.StoredRgb(k, p, s);
      if (in.validity.Saturated(s)) continue;
      float l[3], v[3];
      in.LightAt(k, p, l);
      in.ViewAt(p, v);
      WardSample w;
      double nl = 0;
      o.begin.push_back(o.samples.size());
      if (MakeWardSample(in.NormalAt(p), l, v, &w, &nl)) o.samples.push_back(w);
      o.size.push_back(o.samples.size() - o.begin.back());
      o.mean_n_dot_l.push_back(nl);
      o.target.push_back({double(s[0]) * in.gain[k][0], double(s[1]) * in.gain[k][1], double(s[2]) * in.gain[k][2]});
    }
  return o;
}

WardObservations BuildWardObservations(const FitInputs& in, const std::vector<int>& lights,
                                       const WardFitOptions& options) {
  const int sample_pixels = options.sample_pixels;
  if (ResolveLobeMode(options.mode, in.flat_normals) == LobeFitOptions::Mode::kPooled)
    return BuildPooledWardObservations(in, lights, sample_pixels);
  WardObservations o;
  const bool uniform = in.flat_normals && in.light_model == core::LightModel::kDirectional && !in.per_pixel_view;
  const std::vector<int64_t> model_px = EvenMaskedPixels(in, uniform ? 1 : sample_pixels);
  if (model_px.empty()) return o;
  o.per = int(model_px.size());
  const std::vector<int64_t> data_px = uniform ? EvenMaskedPixels(in, in.mask_pixels) : model_px;
  for (int k : lights) {
    std::array<double, 3> sum = {0, 0, 0};
    for (int64_t p : data_px)
      for (int c = 0; c < 3; ++c) sum[c] += in.Stored(k, p, c) * in.gain[k][c];
    for (int c = 0; c < 3; ++c) sum[c] /= double(data_px.size());
    o.target.push_back(sum);
    o.begin.push_back(o.samples.size());
    double nl_sum = 0;
    for (int64_t p : model_px) {
      float l[3], v[3];
      in.LightAt(k, p, l);
      in.ViewAt(p, v);
      WardSample w;
      double nl = 0;
      if (MakeWardSample(in.NormalAt(p), l, v, &w, &nl)) o.samples.push_back(w);
      nl_sum += nl;
    }
    o.size.push_back(o.samples.size() - o.begin.back());
    o.mean_n_dot_l.push_back(nl_sum / double(model_px.size()));
  }
  return o;
}

WardCost MakeWardCost(const WardObservations& o, std::size_t i, bool anisotropic) {
  WardCost f;
  f.samples = o.samples.data() + o.begin[i];
  f.samples_count = int(o.size[i]);
  f.count = o.per;
  f.mean_n_dot_l = o.mean_n_dot_l[i];
  f.anisotropic = anisotropic;
  for (int c = 0; c < 3; ++c) f.target[c] = o.target[i][c];
  return f;
}

struct WardStart {
  double kd[3], ks[3], shape[3];
};

// The solver's parameters as WardParams in canonical form: αx >= αy (the highlight's long axis
// is φ), φ in [0, π).
WardParams ToWardParams(const WardStart& x) {
  WardParams w;
  for (int c = 0; c < 3; ++c) w.kd[c] = x.kd[c], w.ks[c] = x.ks[c];
  w.alpha_x = core::ClampWardAlpha(core::WardAlphaFromParameter(x.shape[0]));
  w.alpha_y = core::ClampWardAlpha(core::WardAlphaFromParameter(x.shape[1]));
  double phi = x.shape[2];
  if (w.alpha_x < w.alpha_y) std::swap(w.alpha_x, w.alpha_y), phi += kPi / 2;
  phi = std::fmod(phi, kPi);
  if (phi < 0) phi += kPi;
  w.phi = std::isfinite(phi) ? phi : 0.0;
  return w;
}

// α = WardAlphaFromParameter(u) and dα/du.
double WardAlphaAndSlope(double u, double* slope) {
  const double range = std::log(core::kMaxWardAlpha / core::kMinWardAlpha);
  const double sigmoid = 1.0 / (1.0 + std::exp(-u));
  const double alpha = core::kMinWardAlpha * std::exp(sigmoid * range);
  *slope = alpha * range * sigmoid * (1.0 - sigmoid);
  return alpha;
}

// The cost function of SolveWard: EvaluateWardCost.
class WardCostFunction final : public ceres::SizedCostFunction<3, 3, 3, 3> {
 public:
  explicit WardCostFunction(const WardCost& cost) : cost_(cost) {}
  bool Evaluate(double const* const* x, double* residual, double** jacobians) const override {
    EvaluateWardCost(cost_, x[0], x[1], x[2], residual, jacobians ? jacobians[0] : nullptr,
                     jacobians ? jacobians[1] : nullptr, jacobians ? jacobians[2] : nullptr);
    return true;
  }

 private:
  WardCost cost_;
};

// Pooled observations in batches: one residual block of 3 × size residuals, each observation's
// as WardCostFunction's (Ceres' cost per block dominates at one observation a block).
class WardBatchCostFunction final : public ceres::CostFunction {
 public:
  explicit WardBatchCostFunction(std::vector<WardCost> costs) : costs_(std::move(costs)) {
    set_num_residuals(3 * int(costs_.size()));
    for (int b = 0; b < 3; ++b) mutable_parameter_block_sizes()->push_back(3);
  }
  bool Evaluate(double const* const* x, double* residual, double** jacobians) const override {
    for (std::size_t i = 0; i < costs_.size(); ++i)
      EvaluateWardCost(costs_[i], x[0], x[1], x[2], residual + 3 * i,
                       jacobians && jacobians[0] ? jacobians[0] + 9 * i : nullptr,
                       jacobians && jacobians[1] ? jacobians[1] + 9 * i : nullptr,
                       jacobians && jacobians[2] ? jacobians[2] + 9 * i : nullptr);
    return true;
  }

 private:
  std::vector<WardCost> costs_;
};

}  // namespace

void EvaluateWardCost(const WardCost& f, const double* kd, const double* ks, const double* shape, double* residual,
                      double* jacobian_kd, double* jacobian_ks, double* jacobian_shape) {
  // As WardCost::operator(): e = (hx²/αx² + hy²/αy²) / |t⊥|² / (H·N)², S = Σ scale · exp(−e).
  double dax = 0, day = 0;
  const double ax = WardAlphaAndSlope(shape[0], &dax);
  const double ay = f.anisotropic ? WardAlphaAndSlope(shape[1], &day) : ax;
  if (!f.anisotropic) day = dax;  // α_y = α_x: both follow u_x
  const double inv_ax2 = 1.0 / (ax * ax), inv_ay2 = 1.0 / (ay * ay);
  const double da = -2.0 * inv_ax2 / ax * dax, db = -2.0 * inv_ay2 / ay * day;  // d(1/α²)/du
  const double c = std::cos(shape[2]), s = std::sin(shape[2]);
  double spec = 0, dspec[3] = {0, 0, 0};
  for (int i = 0; i < f.samples_count; ++i) {
    const WardSample& w = f.samples[i];
    double tx = c, ty = s;
    double d = tx * w.n_x + ty * w.n_y;
    double norm2 = 1.0 - 2.0 * d * d + d * d * w.n2;
    if (!(norm2 > 1e-8)) {
      tx = -s, ty = c;
      d = tx * w.n_x + ty * w.n_y;
      norm2 = 1.0 - 2.0 * d * d + d * d * w.n2;
    }
    const double inv_norm2 = 1.0 / norm2;
    const double hx = tx * w.h_x + ty * w.h_y - d * w.h_dot_n;
    const double hy = tx * w.c_x + ty * w.c_y;
    const double q = hx * hx * inv_ax2 + hy * hy * inv_ay2, k = inv_norm2 * w.inv_hn2;
    const double e = q * k;
    if (e > core::kMaxWardExponent) continue;
    const double term = w.spec_scale * std::exp(-e);
    spec += term;
    if (!jacobian_shape) continue;
    // d(tx, ty)/dφ = (−ty, tx) for either axis.
    const double dtx = -ty, dty = tx;
    const double dd = dtx * w.n_x + dty * w.n_y;
    const double dnorm2 = (-4.0 * d + 2.0 * d * w.n2) * dd;
    const double dhx = dtx * w.h_x + dty * w.h_y - dd * w.h_dot_n, dhy = dtx * w.c_x + dty * w.c_y;
    const double de_dphi =
        2.0 * (hx * dhx * inv_ax2 + hy * dhy * inv_ay2) * k - q * w.inv_hn2 * dnorm2 * inv_norm2 * inv_norm2;
    const double de_da = hx * hx * k, de_db = hy * hy * k;
    if (f.anisotropic) {
      dspec[0] -= term * de_da * da;
      dspec[1] -= term * de_db * db;
    } else {
      dspec[0] -= term * (de_da * da + de_db * db);
    }
    dspec[2] -= term * de_dphi;
  }
  const double inv = 1.0 / f.count;
  for (int ch = 0; ch < 3; ++ch) residual[ch] = kd[ch] * f.mean_n_dot_l + ks[ch] * spec * inv - f.target[ch];
  for (int ch = 0; ch < 3; ++ch)
    for (int j = 0; j < 3; ++j) {
      if (jacobian_kd) jacobian_kd[3 * ch + j] = ch == j ? f.mean_n_dot_l : 0.0;
      if (jacobian_ks) jacobian_ks[3 * ch + j] = ch == j ? spec * inv : 0.0;
      if (jacobian_shape) jacobian_shape[3 * ch + j] = ks[ch] * dspec[j] * inv;
    }
}

namespace {

double SolveWard(const WardObservations& o, const WardFitOptions& options, bool anisotropic, int threads, WardStart* x,
                 int* iterations, std::string* termination) {
  ceres::Problem problem;
  if (o.pooled) {  // many one-sample observations, in batches
    constexpr std::size_t kBatch = 256;
    for (std::size_t b = 0; b < o.target.size(); b += kBatch) {
      std::vector<WardCost> batch;
      for (std::size_t i = b; i < std::min(o.target.size(), b + kBatch); ++i)
        batch.push_back(MakeWardCost(o, i, anisotropic));
      problem.AddResidualBlock(new WardBatchCostFunction(std::move(batch)), nullptr, x->kd, x->ks, x->shape);
    }
  } else {
    for (std::size_t i = 0; i < o.target.size(); ++i)
      problem.AddResidualBlock(new WardCostFunction(MakeWardCost(o, i, anisotropic)), nullptr, x->kd, x->ks, x->shape);
  }
  for (int c = 0; c < 3; ++c) {
    problem.SetParameterLowerBound(x->kd, c, 0.0);
    problem.SetParameterLowerBound(x->ks, c, 0.0);
  }
  // |u| <= 20 keeps the sigmoid and its derivative finite (α within 1e-8 of the range ends).
  for (int i = 0; i < 2; ++i) {
    x->shape[i] = std::clamp(x->shape[i], -20.0, 20.0);
    problem.SetParameterLowerBound(x->shape, i, -20.0);
    problem.SetParameterUpperBound(x->shape, i, 20.0);
  }
  if (!anisotropic) problem.SetManifold(x->shape, new ceres::SubsetManifold(3, {1, 2}));
  ceres::Solver::Options so;
  // Pooled: thousands of residuals for 9 parameters, where the normal equations are the cheap way.
  so.linear_solver_type = o.pooled ? ceres::DENSE_NORMAL_CHOLESKY : ceres::DENSE_QR;
  so.max_num_iterations = options.max_iterations;
  so.function_tolerance = options.function_tolerance;
  so.parameter_tolerance = options.parameter_tolerance;
  so.num_threads = std::max(1, threads);
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  *iterations += int(summary.iterations.size());
  *termination = summary.message;
  return summary.final_cost;
}

std::vector<BlinnPhongParams> FitClusterLobes(const FitInputs& in, const std::vector<int>& lights,
                                              const std::vector<uint8_t>& labels, int k, const LobeFitOptions& lobe) {
  std::vector<BlinnPhongParams> out;
  std::optional<BlinnPhongParams> global;
  for (int c = 0; c < k; ++c) {
    std::vector<uint8_t> keep(labels.size());
    for (std::size_t p = 0; p < labels.size(); ++p) keep[p] = labels[p] == c;
    const FitInputs sub = WithMask(in, keep);
    BlinnPhongParams params = sub.mask_pixels > 0 ? FitLobe(sub, lights, lobe).params : BlinnPhongParams{};
    // A peak the cluster's lights never saw can come out unbounded (ks >> 1 behind a sharp n:
    // measured on uw_psm gray, leave-one-out); such a lobe falls back to the lobe of all pixels.
    if (k > 1 && *std::max_element(params.ks.begin(), params.ks.end()) > kMaxClusterPeak) {
      if (!global) global = FitLobe(in, lights, lobe).params;
      params = *global;
    }
    out.push_back(params);
  }
  return out;
}

// Fills a multi-phong+srf material from labels and lobes: label channel, params, s.
LinearFitSummary FillMulti(const FitInputs& in, const std::vector<int>& lights, const std::vector<uint8_t>& labels,
                           const std::vector<BlinnPhongParams>& lobes, const LinearFitOptions& linear,
                           core::Material* mat) {
  const int label = mat->RequireChannel("label");
  for (int64_t p = 0; p < in.pixels(); ++p) mat->data()[std::size_t(p) * mat->channels() + label] = float(labels[p]);
  mat->params.update(LobesToJson(lobes));
  const PixelLobe fn = [&](int64_t p, const float* n, const float* l, const float* v, float* rgb) {
    float half[3];
    core::HalfVector(l, v, half);
    PhongLobe(lobes[std::min<std::size_t>(labels[p], lobes.size() - 1)], n, l, half, rgb);
  };
  return FitSrfOverLobe(in, lights, fn, linear, mat);
}

}  // namespace

bool MakeWardSample(const float* n, const float* l, const float* v, WardSample* w, double* n_dot_l) {
  const double nn[3] = {n[0], n[1], n[2]}, ll[3] = {l[0], l[1], l[2]}, vv[3] = {v[0], v[1], v[2]};
  const double nl = core::Dot3(nn, ll);
  *n_dot_l = nl > 0 ? nl : 0.0;
  if (!(nl > 0)) return false;
  double h[3];
  core::HalfVector(ll, vv, h);
  const double hn = core::Dot3(h, nn);
  if (!(hn > 0)) return false;
  const double nv = std::max(core::Dot3(nn, vv), core::kMinCosView);
  w->spec_scale = std::sqrt(nl / nv);
  w->inv_hn2 = 1.0 / (hn * hn);
  w->h_dot_n = hn;
  w->h_x = h[0], w->h_y = h[1];
  w->c_x = h[1] * nn[2] - h[2] * nn[1];  // (H × N)·e_x
  w->c_y = h[2] * nn[0] - h[0] * nn[2];  // (H × N)·e_y
  w->n_x = nn[0], w->n_y = nn[1];
  w->n2 = core::Dot3(nn, nn);
  return true;
}

WardFitSummary RefineWard(const FitInputs& in, const std::vector<int>& lights, const WardFitOptions& options,
                          const WardParams& from) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  const auto start = Clock::now();
  WardFitSummary out;
  const WardObservations obs = BuildWardObservations(in, lights, options);
  out.observations = int64_t(obs.target.size());
  out.params = from;
  out.run = true;
  if (obs.target.empty()) {
    out.termination = "no observations";
    return out;
  }
  WardStart x;
  for (int c = 0; c < 3; ++c) x.kd[c] = std::max(0.0, from.kd[c]), x.ks[c] = std::max(0.0, from.ks[c]);
  x.shape[0] = core::WardParameterFromAlpha(from.alpha_x);
  x.shape[1] = core::WardParameterFromAlpha(options.anisotropic ? from.alpha_y : from.alpha_x);
  x.shape[2] = from.phi;
  out.final_cost = SolveWard(obs, options, options.anisotropic, 1, &x, &out.iterations, &out.termination);
  if (!options.anisotropic) x.shape[1] = x.shape[0];
  out.params = ToWardParams(x);
  out.seconds = Since(start);
  return out;
}

bool WardFitOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (sample_pixels < 1) return fail("ward sample_pixels must be >= 1");
  if (max_iterations < 1) return fail("ward max_iterations must be >= 1");
  if (!(function_tolerance > 0) || !(parameter_tolerance > 0)) return fail("ward tolerances must be > 0");
  if (phi_starts < 1) return fail("ward phi_starts must be >= 1");
  if (threads < 0) return fail("ward threads must be >= 0");
  return true;
}

bool MultiLobeOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (max_lobes < 1 || max_lobes > kMaxLobes)
    return fail("max_lobes = " + std::to_string(max_lobes) + ": expected 1.." + std::to_string(kMaxLobes));
  if (folds < 2) return fail("multi-lobe folds must be >= 2");
  if (!(tolerance >= 0 && tolerance <= 1)) return fail("multi-lobe tolerance must be in [0, 1]");
  if (max_pixels < 100) return fail("multi-lobe max_pixels must be >= 100");
  if (!(min_cluster_fraction >= 0 && min_cluster_fraction < 0.5))
    return fail("min_cluster_fraction must be in [0, 0.5)");
  if (lobes < 0 || lobes > kMaxLobes) return fail("lobes must be 0 (choose) or 1.." + std::to_string(kMaxLobes));
  return true;
}

std::string WardFitSummary::BriefReport() const {
  if (!run) return "ward lobe: not run";
  std::ostringstream s;
  s << "ward lobe: alpha_x " << params.alpha_x << ", alpha_y " << params.alpha_y << ", phi " << params.phi * 180.0 / kPi
    << " deg, ks " << params.ks[0] << "/" << params.ks[1] << "/" << params.ks[2] << "; cost " << initial_cost << " -> "
    << final_cost << " in " << iterations << " iterations";
  return s.str();
}

nlohmann::json ExtendedFitSummary::ToJson() const {
  nlohmann::json j;
  if (ward.run)
    j["ward"] = {{"params", ward.params.ToJson()["ward"]},
                 {"observations", ward.observations},
                 {"iterations", ward.iterations},
                 {"initial_cost", ward.initial_cost},
                 {"final_cost", ward.final_cost},
                 {"termination", ward.termination},
                 {"seconds", ward.seconds}};
  if (lobes > 0) j["multi"] = {{"lobes", lobes}, {"cv_rmse8", cv_rmse8}, {"why", why}};
  j["seconds"] = seconds;
  return j;
}

WardFitSummary FitWard(const FitInputs& in, const std::vector<int>& lights, const WardFitOptions& options,
                       const BlinnPhongParams& init) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  const auto start = Clock::now();
  WardFitSummary out;
  const WardObservations obs = BuildWardObservations(in, lights, options);
  out.observations = int64_t(obs.target.size());
  if (obs.target.empty()) {
    out.run = true;
    out.termination = "no observations";
    return out;
  }
  // Isotropic start from the Blinn-Phong lobe: cos^n θ ≈ exp(−n θ²/2) ≈ exp(−tan²θ / α²), α² = 2/n.
  WardStart iso;
  const double alpha0 = std::sqrt(2.0 / std::max(1.0, init.n[1]));
  for (int c = 0; c < 3; ++c) iso.kd[c] = std::max(0.0, init.kd[c]), iso.ks[c] = std::max(1e-4, init.ks[c]);
  iso.shape[0] = iso.shape[1] = core::WardParameterFromAlpha(alpha0);
  iso.shape[2] = 0;
  const int threads = 1;
  {
    // Cost of the start, for the report.
    WardStart probe = iso;
    const WardObservations& o = obs;
    double cost = 0;
    for (std::size_t i = 0; i < o.target.size(); ++i) {
      const WardCost f = MakeWardCost(o, i, false);
      double r[3];
      f(probe.kd, probe.ks, probe.shape, r);
      cost += 0.5 * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    }
    out.initial_cost = cost;
  }
  double best_cost = SolveWard(obs, options, false, threads, &iso, &out.iterations, &out.termination);
  iso.shape[1] = iso.shape[0];
  WardStart best = iso;
  if (options.anisotropic) {
    const double a = core::WardAlphaFromParameter(iso.shape[0]);
    std::vector<WardStart> x(options.phi_starts, iso);
    std::vector<double> cost(options.phi_starts);
    std::vector<int> iterations(options.phi_starts, 0);
    std::vector<std::string> term(options.phi_starts);
    ParallelFor(options.phi_starts, options.threads, [&](int s, int) {
      x[s].shape[0] = core::WardParameterFromAlpha(a * 1.5);
      x[s].shape[1] = core::WardParameterFromAlpha(a / 1.5);
      x[s].shape[2] = kPi * s / options.phi_starts;
      cost[s] = SolveWard(obs, options, true, threads, &x[s], &iterations[s], &term[s]);
    });
    for (int s = 0; s < options.phi_starts; ++s) {  // in order: the serial loop's choice on ties
      out.iterations += iterations[s];
      if (cost[s] < best_cost) best_cost = cost[s], best = x[s], out.termination = term[s];
    }
  }
  out.params = ToWardParams(best);
  out.final_cost = best_cost;
  out.run = true;
  out.seconds = Since(start);
  return out;
}

std::vector<float> PixelFeatures(const FitInputs& in, const std::vector<int>& lights) {
  std::vector<float> f(std::size_t(in.pixels()) * 4, 0.0f);
  const int rows = in.row_end - in.row_begin;
  ParallelFor(rows, 0, [&](int r, int) {
    const int y = in.row_begin + r;
    for (int x = 0; x < in.width; ++x) {
      const int64_t p = int64_t(y) * in.width + x;
      if (!in.mask[p]) continue;
      double sum[3] = {0, 0, 0}, peak = 0;
      int count = 0;
      for (int k : lights) {
        float s[3];
        for (int c = 0; c < 3; ++c) s[c] = in.Stored(k, p, c);
        if (in.validity.Saturated(s)) {
          peak = std::max(peak, 3.0);  // a saturated highlight: strongly specular
          continue;
        }
        double lum = 0;
        for (int c = 0; c < 3; ++c) sum[c] += s[c] * in.gain[k][c], lum += s[c] * in.gain[k][c];
        peak = std::max(peak, lum / 3.0);
        ++count;
      }
      const double total = sum[0] + sum[1] + sum[2];
      const double mean = count > 0 ? total / (3.0 * count) : 0.0;
      float* o = &f[std::size_t(p) * 4];
      o[0] = total > 0 ? float(sum[0] / total) : 1.0f / 3;
      o[1] = total > 0 ? float(sum[1] / total) : 1.0f / 3;
      o[2] = float(std::log10(mean + 1e-4));
      o[3] = float(std::log10((peak + 1e-4) / (mean + 1e-4)));
    }
  });
  return f;
}

std::vector<uint8_t> ClusterPixels(const FitInputs& in, const std::vector<float>& features, int k,
                                   const MultiLobeOptions& options) {
  PHOTORIG_CHECK(k >= 1 && k <= kMaxLobes);
  std::vector<uint8_t> labels(std::size_t(in.pixels()), 0);
  if (k == 1 || in.mask_pixels == 0) return labels;
  const std::vector<int64_t> sample = EvenMaskedPixels(in, options.max_pixels);
  // Standardise each feature over the sample.
  double mean[4] = {0, 0, 0, 0}, sd[4] = {0, 0, 0, 0};
  for (int64_t p : sample)
    for (int d = 0; d < 4; ++d) mean[d] += features[std::size_t(p) * 4 + d] / double(sample.size());
  for (int64_t p : sample)
    for (int d = 0; d < 4; ++d) {
      const double e = features[std::size_t(p) * 4 + d] - mean[d];
      sd[d] += e * e / double(sample.size());
    }
  for (double& s : sd) s = s > 1e-12 ? 1.0 / std::sqrt(s) : 0.0;
  auto z = [&](int64_t p, int d) { return (features[std::size_t(p) * 4 + d] - mean[d]) * sd[d]; };
  auto dist = [&](int64_t p, const std::array<double, 4>& c) {
    double s = 0;
    for (int d = 0; d < 4; ++d) s += (z(p, d) - c[d]) * (z(p, d) - c[d]);
    return s;
  };
  // k-means++ start with a fixed seed (deterministic): farthest-in-expectation by a fixed LCG.
  std::vector<std::array<double, 4>> centre;
  auto at = [&](int64_t p) { return std::array<double, 4>{z(p, 0), z(p, 1), z(p, 2), z(p, 3)}; };
  centre.push_back(at(sample[sample.size() / 2]));
  std::vector<double> d2(sample.size());
  uint64_t state = 0x9E3779B97F4A7C15ull;
  while (int(centre.size()) < k) {
    double total = 0;
    for (std::size_t i = 0; i < sample.size(); ++i) {
      double best = std::numeric_limits<double>::max();
      for (const auto& c : centre) best = std::min(best, dist(sample[i], c));
      d2[i] = best, total += best;
    }
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    double pick = double(state >> 11) / double(1ull << 53) * total;
    std::size_t i = 0;
    while (i + 1 < sample.size() && pick > d2[i]) pick -= d2[i++];
    centre.push_back(at(sample[i]));
  }
  std::vector<int> assign(sample.size(), 0);
  for (int round = 0; round < 30; ++round) {
    bool changed = false;
    for (std::size_t i = 0; i < sample.size(); ++i) {
      int best = 0;
      for (int c = 1; c < k; ++c)
        if (dist(sample[i], centre[c]) < dist(sample[i], centre[best])) best = c;
      changed |= best != assign[i];
      assign[i] = best;
    }
    std::vector<std::array<double, 4>> sum(k, {0, 0, 0, 0});
    std::vector<int> count(k, 0);
    for (std::size_t i = 0; i < sample.size(); ++i) {
      for (int d = 0; d < 4; ++d) sum[assign[i]][d] += z(sample[i], d);
      ++count[assign[i]];
    }
    for (int c = 0; c < k; ++c)
      if (count[c] > 0)
        for (int d = 0; d < 4; ++d) centre[c][d] = sum[c][d] / count[c];
    if (!changed && round > 0) break;
  }
  // Label every masked pixel by its nearest centre; order clusters by size.
  std::vector<int64_t> size(k, 0);
  std::vector<uint8_t> raw(labels.size(), 0);
  for (int64_t p = 0; p < in.pixels(); ++p) {
    if (!in.mask[p]) continue;
    int best = 0;
    for (int c = 1; c < k; ++c)
      if (dist(p, centre[c]) < dist(p, centre[best])) best = c;
    raw[p] = uint8_t(best);
    ++size[best];
  }
  std::vector<int> order(k);
  for (int c = 0; c < k; ++c) order[c] = c;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return size[a] > size[b]; });
  std::vector<uint8_t> rank(k);
  for (int r = 0; r < k; ++r) rank[order[r]] = uint8_t(r);
  for (int64_t p = 0; p < in.pixels(); ++p)
    if (in.mask[p]) labels[p] = rank[raw[p]];
  return labels;
}

LinearFitSummary FitSrfOverLobe(const FitInputs& in, const std::vector<int>& lights, const PixelLobe& lobe,
                                const LinearFitOptions& options, core::Material* material) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  const auto start = Clock::now();
  const int first = material->RequireChannel("s.R.x");
  int ch[9];
  for (int c = 0; c < 3; ++c)
    for (int a = 0; a < 3; ++a) ch[3 * c + a] = material->RequireChannel(std::string("s.") + "RGB"[c] + "." + "xyz"[a]);
  (void)first;
  const int nch = material->channels();
  constexpr int kStride = 6 + 9 + 1;
  const int rows = in.row_end - in.row_begin;
  const int bands = rows <= 0 ? 0 : (rows + options.band_rows - 1) / options.band_rows;
  std::vector<LinearFitSummary> per_worker(ResolveThreads(options.threads));
  ParallelFor(bands, options.threads, [&](int band, int worker) {
    const int y0 = in.row_begin + band * options.band_rows;
    const int y1 = std::min(in.row_end, y0 + options.band_rows);
    std::vector<int64_t> pix;
    for (int y = y0; y < y1; ++y)
      for (int x = 0; x < in.width; ++x)
        if (in.mask[int64_t(y) * in.width + x]) pix.push_back(int64_t(y) * in.width + x);
    if (pix.empty()) return;
    std::vector<double> acc(pix.size() * kStride, 0.0);
    for (int k : lights)
      for (std::size_t i = 0; i < pix.size(); ++i) {
        const int64_t p = pix[i];
        float s[3];
        for (int c = 0; c < 3; ++c) s[c] = in.Stored(k, p, c);
        const float mx = std::max(s[0], std::max(s[1], s[2]));
        if (mx >= in.validity.saturation || mx <= in.validity.black) continue;
        float l[3], v[3], h[3], f[3];
        in.LightAt(k, p, l);
        in.ViewAt(p, v);
        const float* n = in.NormalAt(p);
        if (!(core::Dot3(n, l) > 0.0f)) continue;
        core::HalfVector(l, v, h);
        lobe(p, n, l, v, f);
        double* a = &acc[i * kStride];
        a[0] += h[0] * h[0], a[1] += h[0] * h[1], a[2] += h[0] * h[2];
        a[3] += h[1] * h[1], a[4] += h[1] * h[2], a[5] += h[2] * h[2];
        for (int c = 0; c < 3; ++c) {
          const double d = double(s[c]) * in.gain[k][c] - f[c];
          for (int r = 0; r < 3; ++r) a[6 + 3 * c + r] += h[r] * d;
        }
        a[kStride - 1] += 1;
      }
    LinearFitSummary& st = per_worker[worker];
    st.samples += int64_t(pix.size()) * int64_t(lights.size());
    for (std::size_t i = 0; i < pix.size(); ++i) {
      const double* a = &acc[i * kStride];
      float* out = material->data() + std::size_t(pix[i]) * nch;
      ++st.pixels;
      st.weighted_samples += int64_t(a[kStride - 1]);
      if (a[kStride - 1] == 0) {
        ++st.no_data_pixels;
        continue;
      }
      Eigen::Matrix3d A;
      A << a[0], a[1], a[2], a[1], a[3], a[4], a[2], a[4], a[5];
      const double trace = A.trace();
      A.diagonal().array() += options.lambda * trace / 3 + 1e-12 * std::max(trace, 1.0);
      Eigen::LLT<Eigen::Matrix3d> llt(A);
      if (llt.info() != Eigen::Success) {
        ++st.no_data_pixels;
        continue;
      }
      for (int c = 0; c < 3; ++c) {
        const Eigen::Vector3d x = llt.solve(Eigen::Vector3d(a[6 + 3 * c], a[7 + 3 * c], a[8 + 3 * c]));
        for (int r = 0; r < 3; ++r) out[ch[3 * c + r]] = std::isfinite(x(r)) ? float(x(r)) : 0.0f;
      }
    }
  });
  LinearFitSummary summary;
  summary.run = true;
  for (const auto& s : per_worker) {
    summary.pixels += s.pixels, summary.samples += s.samples;
    summary.weighted_samples += s.weighted_samples, summary.no_data_pixels += s.no_data_pixels;
  }
  summary.seconds = Since(start);
  return summary;
}

ExtendedFitSummary FitExtendedModel(const FitInputs& in, const std::vector<int>& lights,
                                    const ExtendedFitOptions& options, core::Material* material) {
  const auto start = Clock::now();
  const auto kind = ParseModelName(material->model);
  PHOTORIG_CHECK(kind.has_value() && IsExtendedModel(*kind));
  std::string why;
  PHOTORIG_CHECK(options.ward.IsValid(&why));
  PHOTORIG_CHECK(options.multi.IsValid(&why));
  ExtendedFitSummary out;
  LobeFitOptions lobe = options.lobe;
  lobe.threads = std::max(1, lobe.threads);
  LinearFitOptions linear = options.linear;
  if (linear.threads == 0) linear.threads = options.threads;

  if (core::ModelInfo(*kind).lobe == core::LobeKind::kWard) {
    WardFitOptions ward = options.ward;
    if (ward.mode == LobeFitOptions::Mode::kAuto) ward.mode = options.lobe.mode;  // --lobe paper|pooled
    if (options.ward_start) {
      out.ward = RefineWard(in, lights, ward, *options.ward_start);
    } else {
      const BlinnPhongParams init = options.phong_start ? *options.phong_start : FitLobe(in, lights, lobe).params;
      out.ward = FitWard(in, lights, ward, init);
    }
    const WardParams w = out.ward.params;
    material->params.update(w.ToJson());
    const PixelLobe fn = [w](int64_t, const float* n, const float* l, const float* v, float* rgb) {
      WardLobe(w, n, l, v, rgb);
    };
    out.residual = FitSrfOverLobe(in, lights, fn, linear, material);
  } else {
    const MultiLobeOptions& mo = options.multi;
    const std::vector<float> features = PixelFeatures(in, lights);
    int chosen = mo.lobes;
    out.cv_rmse8.assign(mo.max_lobes, 0.0);
    if (chosen == 0) {
      // Choose k on a pixel subsample by interleaved folds over the lights.
      const std::vector<int64_t> px = EvenMaskedPixels(in, mo.max_pixels);
      std::vector<uint8_t> keep(std::size_t(in.pixels()), 0);
      for (int64_t p : px) keep[p] = 1;
      const FitInputs sub = WithMask(in, keep);
      const int n = int(lights.size());
      const int folds = std::clamp(mo.folds, 2, std::max(2, n));
      LobeFitOptions inner = lobe;
      inner.sample_pixels = std::min(inner.sample_pixels, 512);
      double best = std::numeric_limits<double>::max();
      std::vector<double> err(mo.max_lobes, std::numeric_limits<double>::infinity());
      for (int k = 1; k <= mo.max_lobes; ++k) {
        const std::vector<uint8_t> labels = ClusterPixels(in, features, k, mo);
        std::vector<int64_t> size(k, 0);
        for (int64_t p : px) ++size[labels[p]];
        if (k > 1 && *std::min_element(size.begin(), size.end()) < mo.min_cluster_fraction * double(px.size()))
          continue;  // a cluster too small for its own lobe
        ErrorStats total;
        for (int f = 0; f < folds; ++f) {
          std::vector<int> train, val;
          for (int i = 0; i < n; ++i) (i % folds == f ? val : train).push_back(lights[i]);
          if (train.empty() || val.empty()) continue;
          core::Material mat = NewMaterial(ModelKind::kMultiPhongSrf, sub);
          const auto lobes = FitClusterLobes(sub, train, labels, k, inner);
          FillMulti(sub, train, labels, lobes, linear, &mat);
          const Reconstructor recon(mat);
          total.Add(Combine(ScoreLights(recon, sub, val, options.threads, 1)));
        }
        err[k - 1] = total.Rmse8();
        out.cv_rmse8[k - 1] = err[k - 1];
        best = std::min(best, err[k - 1]);
      }
      chosen = 1;
      for (int k = 1; k <= mo.max_lobes; ++k)
        if (err[k - 1] <= best * (1 + mo.tolerance)) {
          chosen = k;
          break;
        }
      std::ostringstream w;
      w << "k = " << chosen << ": the fewest lobes within " << 100 * mo.tolerance << "% of the best " << folds
        << "-fold CV RMSE8 (" << best << ")";
      out.why = w.str();
    } else {
      out.why = "k fixed by options";
    }
    out.lobes = chosen;
    const std::vector<uint8_t> labels = ClusterPixels(in, features, chosen, mo);
    const auto lobes = FitClusterLobes(in, lights, labels, chosen, lobe);
    out.residual = FillMulti(in, lights, labels, lobes, linear, material);
    material->params["lobe_count"] = chosen;
  }
  out.run = true;
  out.seconds = Since(start);
  return out;
}

}  // namespace photorig::fit
