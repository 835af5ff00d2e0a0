// The Blinn-Phong header (core/blinn_phong.h): physics, guards and derivatives; the Ceres
// lobe functor against numeric differentiation (GradientChecker).
#include "core/blinn_phong.h"

#include <ceres/ceres.h>
#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <cmath>

#include "fit/lobe_fit.h"

namespace photorig::core {
namespace {

constexpr double kTight = 1e-12;

TEST(BlinnPhongTest, MatchesTheFormulaAtAnOrdinaryPoint) {
  const double n[3] = {0, 0, 1}, l[3] = {0, 0.6, 0.8}, v[3] = {0, 0, 1};
  // H = normalize(0, 0.6, 1.8); N·H = 1.8 / |(0,0.6,1.8)|.
  const double nh = 1.8 / std::sqrt(0.36 + 3.24);
  const double expected = 0.5 * 0.8 + 0.3 * std::pow(nh, 20.0);
  EXPECT_NEAR(BlinnPhong(n, l, v, 0.5, 0.3, 20.0), expected, kTight);
}

TEST(BlinnPhongTest, BelowHorizonLightGivesZero) {
  const double n[3] = {0, 0, 1}, l[3] = {0.8, 0, -0.6}, v[3] = {0, 0, 1};
  EXPECT_EQ(BlinnPhong(n, l, v, 0.5, 0.7, 5.0), 0.0) << "N.L < 0: no diffuse, no specular";
}

TEST(BlinnPhongTest, GrazingLightIsFiniteAndSmall) {
  const double el = 1e-6;
  const double n[3] = {0, 0, 1}, l[3] = {std::cos(el), 0, std::sin(el)}, v[3] = {0, 0, 1};
  const double f = BlinnPhong(n, l, v, 0.5, 0.3, 1.0);
  EXPECT_TRUE(std::isfinite(f));
  EXPECT_GT(f, 0.0);
  double h[3];
  HalfVector(l, v, h);
  EXPECT_NEAR(f, 0.5 * std::sin(el) + 0.3 * h[2], 1e-12);
}

TEST(BlinnPhongTest, ClampedPowHasNoZeroTimesLogZero) {
  EXPECT_EQ(ClampedPow(0.0, 1e4), 0.0);
  EXPECT_EQ(ClampedPow(-0.5, 3.0), 0.0);
  EXPECT_NEAR(ClampedPow(1.0, 1e4), 1.0, kTight);
  // Derivatives by Jets at the boundary are finite (0), not NaN.
  using Jet = ceres::Jet<double, 2>;
  const Jet c(0.0, 0), e(50.0, 1);
  const Jet r = ClampedPow(c, e);
  EXPECT_TRUE(std::isfinite(r.a) && std::isfinite(r.v[0]) && std::isfinite(r.v[1]));
  const Jet c2(0.5, 0), e2(3.0, 1);
  const Jet r2 = ClampedPow(c2, e2);
  EXPECT_NEAR(r2.a, 0.125, kTight);
  EXPECT_NEAR(r2.v[0], 3.0 * 0.25, kTight);             // d/dc c^n = n c^(n-1)
  EXPECT_NEAR(r2.v[1], 0.125 * std::log(0.5), kTight);  // d/dn c^n = c^n log c
}

TEST(BlinnPhongTest, DegenerateHalfVectorIsZero) {
  const double l[3] = {0, 0, 1}, v[3] = {0, 0, -1};
  double h[3] = {9, 9, 9};
  EXPECT_FALSE(HalfVector(l, v, h));
  EXPECT_EQ(h[0], 0.0);
  EXPECT_EQ(h[1], 0.0);
  EXPECT_EQ(h[2], 0.0);
}

TEST(BlinnPhongTest, HalfVectorIsSymmetricAndUnit) {
  const double l[3] = {0.3, -0.2, 0.932737905}, v[3] = {-0.1, 0.05, 0.993730}, h1[3] = {}, h2[3] = {};
  double a[3], b[3];
  HalfVector(l, v, a);
  HalfVector(v, l, b);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(a[i], b[i], kTight);
  EXPECT_NEAR(Dot3(a, a), 1.0, 1e-12);
  (void)h1, (void)h2;
}

TEST(BlinnPhongTest, ExponentReparametrisationStaysInRangeAndInverts) {
  for (double u : {-1e3, -30.0, -1.0, 0.0, 1.0, 30.0, 1e3}) {
    const double n = ExponentFromParameter(u);
    EXPECT_GE(n, kMinExponent) << "u = " << u;
    EXPECT_LE(n, kMaxExponent * (1 + 1e-12)) << "u = " << u;
  }
  for (double n : {1.5, 10.0, 100.0, 5000.0}) EXPECT_NEAR(ExponentFromParameter(ParameterFromExponent(n)), n, 1e-6 * n);
  EXPECT_EQ(ClampExponent(0.1), kMinExponent);
  EXPECT_EQ(ClampExponent(1e9), kMaxExponent);
  EXPECT_EQ(ClampExponent(std::nan("")), kMinExponent);
}

TEST(BlinnPhongTest, JetAndDoubleAgree) {
  using Jet = ceres::Jet<double, 3>;
  const double n[3] = {0.1, 0.2, 0.974679434}, l[3] = {0.5, 0.1, 0.860232527}, v[3] = {0, 0, 1};
  const double f = BlinnPhong(n, l, v, 0.4, 0.2, 30.0);
  const Jet nj[3] = {Jet(n[0]), Jet(n[1]), Jet(n[2])}, lj[3] = {Jet(l[0]), Jet(l[1]), Jet(l[2])},
            vj[3] = {Jet(v[0]), Jet(v[1]), Jet(v[2])};
  const Jet fj = BlinnPhong(nj, lj, vj, Jet(0.4, 0), Jet(0.2, 1), Jet(30.0, 2));
  EXPECT_NEAR(fj.a, f, kTight);
  EXPECT_NEAR(fj.v[0], Dot3(n, l), kTight);  // df/dkd = N.L
}

TEST(LobeCostTest, GradientCheckerAgreesWithNumericDerivatives) {
  const float nl[4] = {0.9f, 0.5f, 0.2f, -0.1f};
  const float nh[4] = {0.99f, 0.95f, 0.7f, 0.4f};
  for (int shared = 0; shared < 2; ++shared) {
    double kd[3] = {0.4, 0.3, 0.2}, ks[3] = {0.2, 0.25, 0.3}, u[3] = {0.3, -0.2, 0.5};
    std::vector<double*> params = {kd, ks, u};
    std::unique_ptr<ceres::CostFunction> cost;
    if (shared) {
      auto* f = new fit::LobeCost<1>{nl, nh, 4, {0.3, 0.2, 0.1}};
      cost.reset(new ceres::AutoDiffCostFunction<fit::LobeCost<1>, 3, 3, 3, 1>(f));
    } else {
      auto* f = new fit::LobeCost<3>{nl, nh, 4, {0.3, 0.2, 0.1}};
      cost.reset(new ceres::AutoDiffCostFunction<fit::LobeCost<3>, 3, 3, 3, 3>(f));
    }
    ceres::NumericDiffOptions numeric;
    ceres::GradientChecker checker(cost.get(), static_cast<const std::vector<const ceres::Manifold*>*>(nullptr),
                                   numeric);
    ceres::GradientChecker::ProbeResults results;
    EXPECT_TRUE(checker.Probe(params.data(), 1e-7, &results)) << results.error_log;
    EXPECT_LT(results.maximum_relative_error, 1e-7);
  }
}

// The pooled mode's batched analytic cost is the per-sample autodiff LobeCost, values and
// Jacobians, over lit, unlit, below-the-cut and near-mirror samples, shared and per-channel n.
template <int kN>
void ExpectBatchMatchesLobeCost(const double* u) {
  const float nl[6] = {0.9f, 0.5f, 0.2f, -0.1f, 0.7f, 0.3f};
  const float nh[6] = {0.999f, 0.95f, 0.7f, 0.4f, 0.05f, 0.99999f};
  const double targets[18] = {0.3, 0.2, 0.1, 0.5, 0.4, 0.3, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0, 0.2, 0.3, 0.4, 0.9, 0.8, 0.7};
  double kd[3] = {0.4, 0.3, 0.2}, ks[3] = {0.2, 0.25, 0.3}, uu[3] = {u[0], u[1], u[2]};
  const fit::PooledLobeBatch<kN> batch{nl, nh, targets, 6};
  double r[18], jkd[18 * 3], jks[18 * 3], ju[18 * kN];
  batch.Evaluate(kd, ks, uu, r, jkd, jks, ju);
  for (int i = 0; i < 6; ++i) {
    auto* f = new fit::LobeCost<kN>{&nl[i], &nh[i], 1, {targets[3 * i], targets[3 * i + 1], targets[3 * i + 2]}};
    ceres::AutoDiffCostFunction<fit::LobeCost<kN>, 3, 3, 3, kN> cost(f);
    const double* params[3] = {kd, ks, uu};
    double r1[3], a[9], b[9], c[3 * kN];
    double* jac[3] = {a, b, c};
    ASSERT_TRUE(cost.Evaluate(params, r1, jac));
    for (int row = 0; row < 3; ++row) {
      EXPECT_NEAR(r[3 * i + row], r1[row], kTight) << "sample " << i;
      for (int j = 0; j < 3; ++j) {
        EXPECT_NEAR(jkd[(3 * i + row) * 3 + j], a[row * 3 + j], kTight) << "sample " << i;
        EXPECT_NEAR(jks[(3 * i + row) * 3 + j], b[row * 3 + j], kTight) << "sample " << i;
      }
      for (int j = 0; j < kN; ++j)
        EXPECT_NEAR(ju[(3 * i + row) * kN + j], c[row * kN + j], 1e-9 * (1 + std::abs(c[row * kN + j])))
            << "sample " << i;
    }
  }
}

TEST(LobeCostTest, PooledBatchMatchesTheAutodiffCost) {
  for (double u0 : {-3.0, 0.3, 2.5}) {  // n ≈ 1.6, 170, 5900
    const double u[3] = {u0, u0 - 0.5, u0 + 0.4};
    ExpectBatchMatchesLobeCost<1>(u);
    ExpectBatchMatchesLobeCost<3>(u);
  }
}

// LobeCost::Evaluate (the solver's cost of an observation, a mean over pixels) is the autodiff
// LobeCost, value and Jacobian, over lit, unlit, below-the-cut and near-mirror samples.
template <int kN>
void ExpectWrittenOutMatchesAutodiff(const double* u) {
  const float nl[6] = {0.9f, 0.5f, 0.2f, -0.1f, 0.7f, 0.3f};
  const float nh[6] = {0.999f, 0.95f, 0.7f, 0.4f, 0.05f, 0.99999f};
  double kd[3] = {0.4, 0.3, 0.2}, ks[3] = {0.2, 0.25, 0.3}, uu[3] = {u[0], u[1], u[2]};
  const fit::LobeCost<kN> f{nl, nh, 6, {0.3, 0.2, 0.1}};
  double r[3], jkd[9], jks[9], ju[3 * kN];
  f.Evaluate(kd, ks, uu, r, jkd, jks, ju);
  ceres::AutoDiffCostFunction<fit::LobeCost<kN>, 3, 3, 3, kN> cost(new fit::LobeCost<kN>(f));
  const double* params[3] = {kd, ks, uu};
  double r1[3], a[9], b[9], c[3 * kN];
  double* jac[3] = {a, b, c};
  ASSERT_TRUE(cost.Evaluate(params, r1, jac));
  for (int row = 0; row < 3; ++row) {
    EXPECT_NEAR(r[row], r1[row], kTight);
    for (int j = 0; j < 3; ++j) {
      EXPECT_NEAR(jkd[row * 3 + j], a[row * 3 + j], kTight);
      EXPECT_NEAR(jks[row * 3 + j], b[row * 3 + j], kTight);
    }
    for (int j = 0; j < kN; ++j) EXPECT_NEAR(ju[row * kN + j], c[row * kN + j], 1e-9 * (1 + std::abs(c[row * kN + j])));
  }
}

TEST(LobeCostTest, WrittenOutJacobianMatchesTheAutodiffCost) {
  for (double u0 : {-3.0, 0.3, 2.5}) {  // n ≈ 1.6, 170, 5900
    const double u[3] = {u0, u0 - 0.5, u0 + 0.4};
    ExpectWrittenOutMatchesAutodiff<1>(u);
    ExpectWrittenOutMatchesAutodiff<3>(u);
  }
}

}  // namespace
}  // namespace photorig::core
