#include "fit/lobe_fit.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <sstream>

#include "core/blinn_phong.h"
#include "core/error.h"
#include "fit/parallel.h"

namespace photorig::fit {
namespace {

struct Observation {
  double target[3];
  int offset;
  int count;
};

struct Observations {
  std::vector<Observation> obs;
  std::vector<float> nl, nh;
  std::vector<double> log_nh;  // ln(nh) where nh > 0 (else 0): the costs' and the grid's powers

  void FillLogs() {
    log_nh.assign(nh.size(), 0.0);
    for (std::size_t i = 0; i < nh.size(); ++i)
      if (double(nh[i]) > 0) log_nh[i] = std::log(double(nh[i]));
  }
};

void Cosines(const FitInputs& in, int k, int64_t p, float* nl, float* nh) {
  float l[3], v[3], h[3];
  in.LightAt(k, p, l);
  in.ViewAt(p, v);
  core::HalfVector(l, v, h);
  const float* n = in.NormalAt(p);
  *nl = core::Dot3(n, l);
  *nh = core::Dot3(n, h);
}

Observations BuildPaper(const FitInputs& in, const std::vector<int>& lights, int sample_pixels, int threads) {
  Observations o;
  const bool uniform = in.flat_normals && in.light_model == core::LightModel::kDirectional && !in.per_pixel_view;
  std::vector<int64_t> pixels;
  if (uniform) {
    pixels = EvenMaskedPixels(in, 1);
  } else {
    pixels = EvenMaskedPixels(in, sample_pixels);
  }
  if (pixels.empty()) return o;
  const int per = static_cast<int>(pixels.size());
  o.obs.resize(lights.size());
  o.nl.resize(lights.size() * per);
  o.nh.resize(lights.size() * per);
  ParallelFor(static_cast<int>(lights.size()), threads, [&](int i, int) {
    const int k = lights[i];
    Observation& ob = o.obs[i];
    ob.offset = i * per;
    ob.count = per;
    double sum[3] = {0, 0, 0};
    int64_t n = 0;
    auto add = [&](int64_t p) {
      for (int c = 0; c < 3; ++c) sum[c] += in.Stored(k, p, c) * in.gain[k][c];
      ++n;
    };
    if (uniform) {
      // The paper: the mean intensity of the image over the sample (its BRDF sample).
      for (int64_t p = int64_t(in.row_begin) * in.width; p < int64_t(in.row_end) * in.width; ++p)
        if (in.mask[p]) add(p);
    } else {
      for (int64_t p : pixels) add(p);
    }
    for (int c = 0; c < 3; ++c) ob.target[c] = n > 0 ? sum[c] / double(n) : 0.0;
    for (int j = 0; j < per; ++j) Cosines(in, k, pixels[j], &o.nl[ob.offset + j], &o.nh[ob.offset + j]);
  });
  return o;
}

Observations BuildPooled(const FitInputs& in, const std::vector<int>& lights, int sample_pixels) {
  Observations o;
  const auto pixels = EvenMaskedPixels(in, sample_pixels);
  // With more than kPooledLights lights each light takes every stride-th sampled pixel, the
  // subset rotating with the light: every pixel is still seen under >= kPooledLights lights,
  // and the LM's Jacobian stays at ~kPooledLights × sample_pixels rows (diligent_ball, 96
  // lights: 98k -> 31k observations, lobe fit 0.27 -> 0.09 s; held-out rel MSE 1.35 -> 1.42 %,
  // inside the 1.26-1.45 % spread over sample sets and counts).
  constexpr std::size_t kPooledLights = 32;
  const std::size_t stride = std::max<std::size_t>(1, (lights.size() + kPooledLights - 1) / kPooledLights);
  for (std::size_t li = 0; li < lights.size(); ++li)
    for (std::size_t j = (stride - li % stride) % stride; j < pixels.size(); j += stride) {
      const int k = lights[li];
      const int64_t p = pixels[j];
      float mx = 0;
      for (int c = 0; c < 3; ++c) mx = std::max(mx, in.Stored(k, p, c));
      if (mx >= in.validity.saturation || mx <= in.validity.black) continue;
      Observation ob;
      for (int c = 0; c < 3; ++c) ob.target[c] = in.Stored(k, p, c) * in.gain[k][c];
      ob.offset = static_cast<int>(o.nl.size());
      ob.count = 1;
      float nl, nh;
      Cosines(in, k, p, &nl, &nh);
      o.nl.push_back(nl);
      o.nh.push_back(nh);
      o.obs.push_back(ob);
    }
  return o;
}

template <int kNParams>
class PooledLobeCostFunction final : public ceres::CostFunction {
 public:
  explicit PooledLobeCostFunction(PooledLobeBatch<kNParams> batch) : batch_(batch) {
    set_num_residuals(3 * batch.count);
    mutable_parameter_block_sizes()->assign({3, 3, kNParams});
  }
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    batch_.Evaluate(params[0], params[1], params[2], residuals, jacobians ? jacobians[0] : nullptr,
                    jacobians ? jacobians[1] : nullptr, jacobians ? jacobians[2] : nullptr);
    return true;
  }

 private:
  PooledLobeBatch<kNParams> batch_;
};

// One observation (a mean over pixels, or one sample under a robust loss): LobeCost::Evaluate.
template <int kNParams>
class LobeCostFunction final : public ceres::SizedCostFunction<3, 3, 3, kNParams> {
 public:
  explicit LobeCostFunction(const LobeCost<kNParams>& cost) : cost_(cost) {}
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    cost_.Evaluate(params[0], params[1], params[2], residuals, jacobians ? jacobians[0] : nullptr,
                   jacobians ? jacobians[1] : nullptr, jacobians ? jacobians[2] : nullptr);
    return true;
  }

 private:
  LobeCost<kNParams> cost_;
};

// Means of the diffuse and specular shapes of one observation for exponent n (the powers from
// the observations' ln(N·H), as ClampedPow computes them: the grid's 33 exponents and every
// cost evaluation share one logarithm per sample).
void Shapes(const Observations& o, const Observation& ob, double n, double* d, double* s) {
  double sd = 0, ss = 0;
  const double cut = std::exp(-20.0 / n);  // below: term < 2e-9, skipped (as LobeCost does)
  for (int j = 0; j < ob.count; ++j) {
    const double nl = o.nl[ob.offset + j], nh = o.nh[ob.offset + j];
    if (!(nl > 0)) continue;
    sd += nl;
    if (nh > cut) ss += std::exp(n * o.log_nh[ob.offset + j]);
  }
  *d = sd / ob.count;
  *s = ss / ob.count;
}

// min Σ (kd d + ks s − t)² with kd, ks >= 0, from the 2×2 normal equations.
void Nnls2(double dd, double ds, double ss, double dt, double st, double tt, double* kd, double* ks, double* cost) {
  auto eval = [&](double a, double b) {
    return a * a * dd + 2 * a * b * ds + b * b * ss - 2 * a * dt - 2 * b * st + tt;
  };
  double best = tt, ba = 0, bb = 0;  // both zero
  const double det = dd * ss - ds * ds;
  if (det > 1e-18 * std::max(1.0, dd * ss)) {
    const double a = (dt * ss - st * ds) / det, b = (st * dd - dt * ds) / det;
    if (a >= 0 && b >= 0 && eval(a, b) < best) best = eval(a, b), ba = a, bb = b;
  }
  if (dd > 0) {
    const double a = std::max(0.0, dt / dd);
    if (eval(a, 0) < best) best = eval(a, 0), ba = a, bb = 0;
  }
  if (ss > 0) {
    const double b = std::max(0.0, st / ss);
    if (eval(0, b) < best) best = eval(0, b), ba = 0, bb = b;
  }
  *kd = ba, *ks = bb, *cost = std::max(0.0, best);
}

struct ChannelSums {
  double dd = 0, ds = 0, ss = 0, dt = 0, st = 0, tt = 0;
};

}  // namespace

bool LobeFitOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(loss_scale > 0)) return fail("loss_scale = " + std::to_string(loss_scale) + ": expected > 0");
  if (sample_pixels < 1) return fail("sample_pixels = " + std::to_string(sample_pixels) + ": expected >= 1");
  if (max_iterations < 0) return fail("max_iterations = " + std::to_string(max_iterations) + ": expected >= 0");
  if (!(function_tolerance >= 0) || !(parameter_tolerance >= 0) || !(gradient_tolerance >= 0))
    return fail("tolerances must be >= 0");
  if (!(drop_cost_fraction >= 0 && drop_cost_fraction < 1))
    return fail("drop_cost_fraction = " + std::to_string(drop_cost_fraction) + ": expected in [0, 1)");
  if (threads < 1) return fail("threads = " + std::to_string(threads) + ": expected >= 1");
  return true;
}

std::string LobeFitSummary::BriefReport() const {
  if (!run) return "lobe fit: not run";
  std::ostringstream s;
  s << "lobe fit (" << mode << "): kd [" << params.kd[0] << " " << params.kd[1] << " " << params.kd[2] << "] ks ["
    << params.ks[0] << " " << params.ks[1] << " " << params.ks[2] << "] n [" << params.n[0] << " " << params.n[1] << " "
    << params.n[2] << "], " << observations << " observations, " << iterations << " iterations, cost " << initial_cost
    << " -> " << final_cost << " (" << termination << "); " << lobe_note << "; " << seconds << " s";
  return s.str();
}

LobeFitOptions::Mode ResolveLobeMode(LobeFitOptions::Mode mode, bool flat_normals) {
  if (mode != LobeFitOptions::Mode::kAuto) return mode;
  return flat_normals ? LobeFitOptions::Mode::kPaper : LobeFitOptions::Mode::kPooled;
}

nlohmann::json LobeFitSummary::ToJson() const {
  return {{"mode", mode},
          {"params", params.ToJson()},
          {"observations", observations},
          {"iterations", iterations},
          {"initial_cost", initial_cost},
          {"final_cost", final_cost},
          {"termination", termination},
          {"converged", converged},
          {"note", lobe_note}};
}

LobeFitSummary LobeFitSummary::FromJson(const nlohmann::json& j, const std::string& source) {
  LobeFitSummary s;
  try {
    s.run = true;
    s.mode = j.at("mode").get<std::string>();
    s.params = BlinnPhongParams::FromJson(j.at("params"), source);
    s.observations = j.at("observations").get<int64_t>();
    s.iterations = j.at("iterations").get<int>();
    s.initial_cost = j.at("initial_cost").get<double>();
    s.final_cost = j.at("final_cost").get<double>();
    s.termination = j.at("termination").get<std::string>();
    s.converged = j.at("converged").get<bool>();
    s.lobe_note = j.at("note").get<std::string>();
  } catch (const nlohmann::json::exception& e) {
    core::ThrowInput(source, 0, std::string("lobe: ") + e.what());
  }
  return s;
}

const char* LossName(LobeFitOptions::Loss loss) {
  switch (loss) {
    case LobeFitOptions::Loss::kHuber:
      return "huber";
    case LobeFitOptions::Loss::kCauchy:
      return "cauchy";
    case LobeFitOptions::Loss::kNone:
      break;
  }
  return "none";
}

std::optional<LobeFitOptions::Loss> ParseLoss(std::string_view name) {
  for (auto l : {LobeFitOptions::Loss::kNone, LobeFitOptions::Loss::kHuber, LobeFitOptions::Loss::kCauchy})
    if (name == LossName(l)) return l;
  return std::nullopt;
}

namespace {

// --- the stages of FitLobe ---------------------------------------------------------------------

// The diffuse-only solution (kd per channel by least squares, ks = 0) and its cost: the
// reference the lobe must beat to be kept.
void FitDiffuseOnly(const Observations& o, double kd0[3], double* cost0) {
  double dd[3] = {0, 0, 0}, dt[3] = {0, 0, 0}, tt[3] = {0, 0, 0};
  for (const auto& ob : o.obs) {
    double d, s;
    Shapes(o, ob, 1.0, &d, &s);
    for (int c = 0; c < 3; ++c) dd[c] += d * d, dt[c] += d * ob.target[c], tt[c] += ob.target[c] * ob.target[c];
  }
  *cost0 = 0;
  for (int c = 0; c < 3; ++c) {
    kd0[c] = dd[c] > 0 ? std::max(0.0, dt[c] / dd[c]) : 0.0;
    *cost0 += 0.5 * std::max(0.0, tt[c] - 2 * kd0[c] * dt[c] + kd0[c] * kd0[c] * dd[c]);
  }
}

// The LM's start: a grid over n (log-spaced, 1 .. 1e4) with kd, ks by NNLS at each n; one n for
// the three channels (shared_exponent) or one each. u = the exponent's LM parameter.
void GridStart(const Observations& o, bool shared_exponent, int threads, double kd[3], double ks[3], double u[3]) {
  double best_cost[3] = {1e300, 1e300, 1e300}, best_n[3] = {1, 1, 1}, best_kd[3] = {0, 0, 0}, best_ks[3] = {0, 0, 0};
  double best_shared = 1e300, shared_n = 1, shared_kd[3] = {0, 0, 0}, shared_ks[3] = {0, 0, 0};
  constexpr int kGrid = 33;
  // The grid's sums, one n per task (independent; reduced in order below, so the choice does
  // not depend on the thread count).
  std::vector<std::array<ChannelSums, 3>> grid_sums(kGrid);
  ParallelFor(kGrid, threads, [&](int gi, int) {
    const double n = std::pow(core::kMaxExponent, double(gi) / (kGrid - 1));
    ChannelSums* cs = grid_sums[gi].data();
    for (const auto& ob : o.obs) {
      double d, s;
      Shapes(o, ob, n, &d, &s);
      for (int c = 0; c < 3; ++c) {
        const double t = ob.target[c];
        cs[c].dd += d * d, cs[c].ds += d * s, cs[c].ss += s * s, cs[c].dt += d * t, cs[c].st += s * t,
            cs[c].tt += t * t;
      }
    }
  });
  for (int gi = 0; gi < kGrid; ++gi) {
    const double n = std::pow(core::kMaxExponent, double(gi) / (kGrid - 1));
    const ChannelSums* cs = grid_sums[gi].data();
    double total = 0, gkd[3], gks[3];
    for (int c = 0; c < 3; ++c) {
      double cost;
      Nnls2(cs[c].dd, cs[c].ds, cs[c].ss, cs[c].dt, cs[c].st, cs[c].tt, &gkd[c], &gks[c], &cost);
      total += cost;
      if (cost < best_cost[c]) best_cost[c] = cost, best_n[c] = n, best_kd[c] = gkd[c], best_ks[c] = gks[c];
    }
    if (total < best_shared) {
      best_shared = total, shared_n = n;
      for (int c = 0; c < 3; ++c) shared_kd[c] = gkd[c], shared_ks[c] = gks[c];
    }
  }
  for (int c = 0; c < 3; ++c) {
    kd[c] = shared_exponent ? shared_kd[c] : best_kd[c];
    ks[c] = shared_exponent ? shared_ks[c] : best_ks[c];
    u[c] = core::ParameterFromExponent(shared_exponent ? shared_n : best_n[c]);
  }
}

// Levenberg-Marquardt (Ceres) on kd, ks >= 0 and u from the grid's start; the solver's figures
// go into `summary`.
void SolveLobe(const Observations& o, LobeFitOptions::Mode mode, const LobeFitOptions& options, double kd[3],
               double ks[3], double u[3], LobeFitSummary* summary) {
  const int np = options.shared_exponent ? 1 : 3;
  ceres::Problem::Options problem_options;
  ceres::Problem problem(problem_options);
  // Pooled samples without a robust loss go in batches with an analytic Jacobian (a robust
  // loss acts per sample, so those keep one autodiff block each).
  std::vector<double> batch_targets;
  const bool batched = mode == LobeFitOptions::Mode::kPooled && options.loss == LobeFitOptions::Loss::kNone;
  if (batched) {
    batch_targets.reserve(3 * o.obs.size());
    for (const auto& ob : o.obs)
      for (int c = 0; c < 3; ++c) batch_targets.push_back(ob.target[c]);
    constexpr int kBatch = 256;
    for (std::size_t b = 0; b < o.obs.size(); b += kBatch) {
      const int count = static_cast<int>(std::min<std::size_t>(kBatch, o.obs.size() - b));
      const int offset = o.obs[b].offset;  // pooled samples are stored in order, one each
      if (np == 1) {
        problem.AddResidualBlock(new PooledLobeCostFunction<1>(
                                     {&o.nl[offset], &o.nh[offset], &batch_targets[3 * b], count, &o.log_nh[offset]}),
                                 nullptr, kd, ks, u);
      } else {
        problem.AddResidualBlock(new PooledLobeCostFunction<3>(
                                     {&o.nl[offset], &o.nh[offset], &batch_targets[3 * b], count, &o.log_nh[offset]}),
                                 nullptr, kd, ks, u);
      }
    }
  }
  if (!batched) {
    for (const Observation& ob : o.obs) {
      ceres::LossFunction* loss = nullptr;
      if (options.loss == LobeFitOptions::Loss::kHuber) loss = new ceres::HuberLoss(options.loss_scale);
      if (options.loss == LobeFitOptions::Loss::kCauchy) loss = new ceres::CauchyLoss(options.loss_scale);
      if (np == 1) {
        const LobeCost<1> f{&o.nl[ob.offset],
                            &o.nh[ob.offset],
                            ob.count,
                            {ob.target[0], ob.target[1], ob.target[2]},
                            &o.log_nh[ob.offset]};
        problem.AddResidualBlock(new LobeCostFunction<1>(f), loss, kd, ks, u);
      } else {
        const LobeCost<3> f{&o.nl[ob.offset],
                            &o.nh[ob.offset],
                            ob.count,
                            {ob.target[0], ob.target[1], ob.target[2]},
                            &o.log_nh[ob.offset]};
        problem.AddResidualBlock(new LobeCostFunction<3>(f), loss, kd, ks, u);
      }
    }
  }

  for (int c = 0; c < 3; ++c) {
    problem.SetParameterLowerBound(kd, c, 0.0);
    problem.SetParameterLowerBound(ks, c, 0.0);
  }
  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  // Seven parameters over up to ~10⁵ residuals: the 7×7 normal equations, not a QR of the
  // tall Jacobian (which copied and factored 14 MB per iteration for 1024 pooled pixels).
  so.linear_solver_type = batched ? ceres::DENSE_NORMAL_CHOLESKY : ceres::DENSE_QR;
  so.max_num_iterations = options.max_iterations;
  so.function_tolerance = options.function_tolerance;
  so.parameter_tolerance = options.parameter_tolerance;
  so.gradient_tolerance = options.gradient_tolerance;
  so.num_threads = options.threads;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary cs;
  ceres::Solve(so, &problem, &cs);
  summary->iterations = static_cast<int>(cs.iterations.size());
  summary->initial_cost = cs.initial_cost;
  summary->final_cost = cs.final_cost;
  summary->termination = cs.message;
  summary->converged = cs.termination_type == ceres::CONVERGENCE;
}

// Keeps the fitted lobe, or drops it (ks = 0, the diffuse-only kd0) when it is non-finite, explains
// less than drop_cost_fraction of the data energy, or (pooled) fails the information criterion;
// sets summary->params and the note saying which.
void KeepOrDropLobe(const Observations& o, LobeFitOptions::Mode mode, const LobeFitOptions& options, const double kd[3],
                    const double ks[3], const double u[3], const double kd0[3], double cost0, LobeFitSummary* summary) {
  const int np = options.shared_exponent ? 1 : 3;
  bool finite = true;
  for (int c = 0; c < 3; ++c) finite &= std::isfinite(kd[c]) && std::isfinite(ks[c]) && std::isfinite(u[c]);
  BlinnPhongParams& p = summary->params;
  // Cost comparison in plain squared error (a robust loss changes Ceres' cost scale).
  double full_cost = 0;
  if (finite) {
    for (const auto& ob : o.obs) {
      for (int c = 0; c < 3; ++c) {
        const double n = core::ExponentFromParameter(u[np == 1 ? 0 : c]);
        double d, s;
        Shapes(o, ob, n, &d, &s);
        const double r = kd[c] * d + ks[c] * s - ob.target[c];
        full_cost += 0.5 * r * r;
      }
    }
  }
  double energy = 0;  // 0.5 Σ target², the scale the lobe's contribution is judged on
  for (const auto& ob : o.obs)
    for (int c = 0; c < 3; ++c) energy += 0.5 * ob.target[c] * ob.target[c];
  const double m = 3.0 * double(o.obs.size());
  const double k = 3.0 + np;
  // m ln(C0 / C1) against k ln m; a lobe that leaves no error at all always pays.
  const bool bic_fails = options.information_criterion && mode == LobeFitOptions::Mode::kPooled && full_cost > 0 &&
                         cost0 > 0 && m * std::log(cost0 / full_cost) <= k * std::log(m);
  const bool ks_zero =
      cost0 - full_cost <= options.drop_cost_fraction * energy || std::max({ks[0], ks[1], ks[2]}) <= 1e-9;
  const bool drop = !finite || ks_zero || bic_fails;
  if (drop) {
    for (int c = 0; c < 3; ++c) p.kd[c] = kd0[c], p.ks[c] = 0.0, p.n[c] = 1.0;
    p.lobe = false;
    std::ostringstream note;
    const double gain = cost0 > 0 ? 100.0 * (cost0 - full_cost) / cost0 : 0.0;
    if (!finite) {
      note << "lobe dropped: LM returned non-finite parameters";
    } else if (ks_zero) {
      note << "lobe dropped: ks -> 0 (the lobe explains " << (energy > 0 ? 100.0 * (cost0 - full_cost) / energy : 0.0)
           << "% of the data energy < " << 100.0 * options.drop_cost_fraction << "%)";
    } else {
      note << "lobe dropped: it lowers the diffuse-only cost by only " << gain << "%, less than its " << k
           << " parameters are worth over " << m << " residuals (BIC needs "
           << 100.0 * (1.0 - std::exp(-k * std::log(m) / m)) << "%)";
    }
    note << "; ks = 0, n unidentified, fixed at 1";
    summary->lobe_note = note.str();
    summary->final_cost = cost0;
  } else {
    for (int c = 0; c < 3; ++c) {
      p.kd[c] = kd[c];
      p.ks[c] = ks[c];
      p.n[c] = core::ClampExponent(core::ExponentFromParameter(u[np == 1 ? 0 : c]));
    }
    p.lobe = true;
    std::ostringstream note;
    note << "lobe kept: explains " << (energy > 0 ? 100.0 * (cost0 - full_cost) / energy : 0.0)
         << "% of the data energy, lowers the diffuse-only cost by "
         << (cost0 > 0 ? 100.0 * (cost0 - full_cost) / cost0 : 0.0) << "%";
    summary->lobe_note = note.str();
  }
}

}  // namespace

LobeFitSummary FitLobe(const FitInputs& in, const std::vector<int>& lights, const LobeFitOptions& options) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  const auto start = std::chrono::steady_clock::now();
  LobeFitSummary summary;
  summary.run = true;
  const LobeFitOptions::Mode mode = ResolveLobeMode(options.mode, in.flat_normals);
  summary.mode = mode == LobeFitOptions::Mode::kPaper ? "paper" : "pooled";
  Observations o = mode == LobeFitOptions::Mode::kPaper ? BuildPaper(in, lights, options.sample_pixels, options.threads)
                                                        : BuildPooled(in, lights, options.sample_pixels);
  o.FillLogs();
  summary.observations = static_cast<int64_t>(o.obs.size());
  if (o.obs.empty()) {
    summary.params.lobe = false;
    summary.lobe_note = "no observations (empty mask or no valid samples): kd = ks = 0";
    summary.termination = "no data";
    return summary;
  }
  double kd0[3], cost0 = 0;
  FitDiffuseOnly(o, kd0, &cost0);
  double kd[3], ks[3], u[3];
  GridStart(o, options.shared_exponent, options.threads, kd, ks, u);
  SolveLobe(o, mode, options, kd, ks, u, &summary);
  KeepOrDropLobe(o, mode, options, kd, ks, u, kd0, cost0, &summary);
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace photorig::fit
