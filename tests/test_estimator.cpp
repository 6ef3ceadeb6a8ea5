// Tests of posa/estimator: the presets, the unified surrogate with its
// control variate, the baselines, and the unbiasedness theorem of
// docs/ESTIMATORS.md measured against the closed-form gradient of the quadratic
// task with an oracle and with a wrong critic, and the critic read in
// policy units (its chain rule, and its equivalence to a raw critic).

#include <gtest/gtest.h>

#include <cmath>

#include "error_matchers.hpp"
#include "posa/core/rng.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/estimator/baselines.hpp"
#include "posa/estimator/preset.hpp"
#include "posa/estimator/surrogate.hpp"
#include "posa/estimator/variance.hpp"

namespace posa::estimator {
namespace {

using posa::testing::expect_error;

Matrix random_matrix(Index rows, Index cols, Rng& rng, double scale = 1.0) {
  Matrix m(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) m(i, j) = static_cast<Scalar>(scale * rng.normal());
  return m;
}

// ---------------------------------------------------------------------------
// Presets

// resolve_estimator with its choices as text ("" for the preset's).
EstimatorSpec resolve(const std::string& preset, const std::string& k, const std::string& baseline,
                      const std::string& covariance, int act_dim) {
  return resolve_estimator(
      parse_preset(preset), k.empty() ? std::nullopt : std::optional(parse_subspaces(k)),
      baseline.empty() ? std::nullopt : std::optional(parse_baseline(baseline)),
      covariance.empty() ? std::nullopt : std::optional(policy::parse_covariance(covariance)),
      act_dim);
}

TEST(EstimatorPresets, MatchTheTableOfEstimatorsMd) {
  const EstimatorSpec ppo = resolve("ppo", "", "", "", 6);
  EXPECT_EQ(ppo.source, PartitionSource::kFixed);
  EXPECT_EQ(ppo.fixed_k, 1);
  EXPECT_EQ(ppo.baseline, Baseline::kNone);
  EXPECT_EQ(ppo.covariance, policy::Covariance::kDiag);
  EXPECT_FALSE(ppo.needs_critic());

  const EstimatorSpec gadb = resolve("gadb", "", "", "", 6);
  EXPECT_EQ(gadb.fixed_k, 1);
  EXPECT_EQ(gadb.baseline, Baseline::kStein);
  EXPECT_EQ(gadb.covariance, policy::Covariance::kBlock);
  EXPECT_TRUE(gadb.needs_critic());

  const EstimatorSpec adfb = resolve("adfb", "", "", "", 6);
  EXPECT_EQ(adfb.source, PartitionSource::kFixed);
  EXPECT_EQ(adfb.fixed_k, 6);
  EXPECT_EQ(to_string(adfb.subspaces), "6");
  EXPECT_EQ(adfb.baseline, Baseline::kRb);
  EXPECT_EQ(adfb.covariance, policy::Covariance::kDiag);

  const EstimatorSpec asdg = resolve("asdg", "", "", "", 6);
  EXPECT_EQ(asdg.source, PartitionSource::kLearned);
  EXPECT_EQ(asdg.fixed_k, 0);
  EXPECT_EQ(to_string(asdg.subspaces), "auto");
  EXPECT_EQ(asdg.baseline, Baseline::kRb);
  EXPECT_EQ(asdg.covariance, policy::Covariance::kBlock);
}

TEST(EstimatorPresets, OverridesApply) {
  const EstimatorSpec a = resolve("asdg", "3", "stein", "diag", 6);
  EXPECT_EQ(a.source, PartitionSource::kLearned);
  EXPECT_EQ(a.fixed_k, 3);
  EXPECT_EQ(a.baseline, Baseline::kStein);
  EXPECT_EQ(a.covariance, policy::Covariance::kDiag);
  // K = 1 and K = m are fixed partitions whatever the preset.
  EXPECT_EQ(resolve("asdg", "1", "", "", 6).source, PartitionSource::kFixed);
  EXPECT_EQ(resolve("asdg", "6", "", "", 6).source, PartitionSource::kFixed);
  EXPECT_EQ(resolve("ppo", "true", "", "", 6).source, PartitionSource::kTrue);
  EXPECT_EQ(resolve("ppo", "auto", "", "", 6).source, PartitionSource::kLearned);
}

TEST(EstimatorPresets, BadValuesNameTheProblem) {
  expect_error([] { resolve("reinforce", "", "", "", 6); }, {"reinforce", "ppo, gadb, adfb, asdg"});
  expect_error([] { resolve("asdg", "7", "", "", 6); }, {"subspaces 7", "1..6"});
  expect_error([] { resolve("asdg", "0", "", "", 6); }, {"subspaces '0'"});
  expect_error([] { resolve("asdg", "two", "", "", 6); }, {"'two'", "auto"});
  expect_error([] { resolve("asdg", "", "cv", "", 6); }, {"'cv'", "none, rb, stein"});
  expect_error([] { resolve("asdg", "", "", "full", 6); }, {"full"});
}

// ---------------------------------------------------------------------------
// The unified surrogate

// The loss recomputed from its definition in double.
double reference_loss(const Matrix& lp_new, const Matrix& lp_old, const Matrix& adv, double clip,
                      const Partition* part, const Matrix* g, const Matrix* f) {
  double total = 0.0;
  for (Index b = 0; b < lp_new.cols(); ++b)
    for (Index k = 0; k < lp_new.rows(); ++k) {
      const double rho = std::exp(double(lp_new(k, b)) - double(lp_old(k, b)));
      const double a = adv(k, b);
      total += std::min(rho * a, std::clamp(rho, 1 - clip, 1 + clip) * a);
      if (g != nullptr && rho > 1 - clip && rho < 1 + clip)
        for (int d : part->block(static_cast<int>(k)))
          total += double((*g)(d, b)) * double((*f)(d, b));
    }
  return -total / static_cast<double>(lp_new.cols());
}

TEST(UnifiedSurrogate, ValueAndGradientsMatchTheDefinition) {
  Rng rng(5);
  const Partition part = Partition::parse(5, "0,3|1|2,4");
  const Index k = 3, m = 5, b = 40;
  const Matrix lp_old = random_matrix(k, b, rng);
  // Ratios spread over both sides of the trust region.
  const Matrix lp_new = lp_old + random_matrix(k, b, rng, 0.2);
  const Matrix adv = random_matrix(k, b, rng);
  const Matrix g = random_matrix(m, b, rng);
  const Matrix f = random_matrix(m, b, rng);
  Matrix grad_logp, grad_f;
  const ControlVariate cv{.partition = &part, .action_grad = &g, .reparam_point = &f};
  const SurrogateStats s = unified_surrogate(lp_new, lp_old, adv, 0.2, cv, grad_logp, &grad_f);
  EXPECT_NEAR(s.loss, reference_loss(lp_new, lp_old, adv, 0.2, &part, &g, &f), 1e-5);
  EXPECT_GT(s.clip_frac, 0.1);
  EXPECT_LT(s.clip_frac, 0.9);
  const double h = 1e-3;
  for (Index j = 0; j < b; ++j) {
    for (Index r = 0; r < k; ++r) {
      Matrix up = lp_new, down = lp_new;
      up(r, j) += static_cast<Scalar>(h);
      down(r, j) -= static_cast<Scalar>(h);
      const double fd = (reference_loss(up, lp_old, adv, 0.2, &part, &g, &f) -
                         reference_loss(down, lp_old, adv, 0.2, &part, &g, &f)) /
                        (2 * h);
      // Away from the clip boundaries the loss is smooth in logp.
      const double rho = std::exp(double(lp_new(r, j)) - double(lp_old(r, j)));
      if (std::abs(rho - 0.8) > 0.01 && std::abs(rho - 1.2) > 0.01) {
        EXPECT_NEAR(grad_logp(r, j), fd, 2e-3) << r << "," << j;
      }
    }
    for (Index d = 0; d < m; ++d) {
      Matrix up = f, down = f;
      up(d, j) += static_cast<Scalar>(h);
      down(d, j) -= static_cast<Scalar>(h);
      const double fd = (reference_loss(lp_new, lp_old, adv, 0.2, &part, &g, &up) -
                         reference_loss(lp_new, lp_old, adv, 0.2, &part, &g, &down)) /
                        (2 * h);
      EXPECT_NEAR(grad_f(d, j), fd, 1e-4) << d << "," << j;
    }
  }
  // Without the control variate the same call is the clipped surrogate.
  Matrix plain;
  const SurrogateStats p = clipped_surrogate(lp_new, lp_old, adv, 0.2, plain);
  EXPECT_NEAR(p.loss, reference_loss(lp_new, lp_old, adv, 0.2, nullptr, nullptr, nullptr), 1e-5);
  EXPECT_EQ(p.cv_term, 0.0);
  EXPECT_NEAR(s.loss - p.loss, -s.cv_term, 1e-5);
}

TEST(UnifiedSurrogate, ManyBlocksMatchTheDefinition) {
  // 150 blocks: the ratios are exponentiated 64 blocks at a time, and the
  // last chunk is partial. Every gradient entry, the clip fraction and the
  // approx KL against their definitions with std::exp.
  Rng rng(6);
  const Index k = 150, b = 7;
  const Matrix lp_old = random_matrix(k, b, rng);
  const Matrix lp_new = lp_old + random_matrix(k, b, rng, 0.2);
  const Matrix adv = random_matrix(k, b, rng);
  Matrix grad;
  const SurrogateStats s = clipped_surrogate(lp_new, lp_old, adv, 0.2, grad);
  EXPECT_NEAR(s.loss, reference_loss(lp_new, lp_old, adv, 0.2, nullptr, nullptr, nullptr), 1e-9);
  long clipped = 0;
  double kl = 0.0;
  for (Index j = 0; j < b; ++j) {
    double joint = 0.0;
    for (Index r = 0; r < k; ++r) {
      const double log_ratio = double(lp_new(r, j)) - double(lp_old(r, j));
      const double rho = std::exp(log_ratio), a = adv(r, j);
      const bool unclipped = rho * a <= std::clamp(rho, 0.8, 1.2) * a;
      const double expected = unclipped ? -rho * a / static_cast<double>(b) : 0.0;
      EXPECT_NEAR(grad(r, j), expected, 1e-6 * (1.0 + std::abs(expected))) << r << "," << j;
      if (!(rho > 0.8 && rho < 1.2)) ++clipped;
      joint += log_ratio;
    }
    kl += std::expm1(joint) - joint;
  }
  EXPECT_NEAR(s.clip_frac, static_cast<double>(clipped) / static_cast<double>(k * b), 1e-12);
  EXPECT_NEAR(s.approx_kl, kl / static_cast<double>(b), 1e-9 * (1.0 + kl));
}

TEST(UnifiedSurrogate, RejectsInconsistentControlVariates) {
  const Partition part = Partition::parse(3, "0,1|2");
  const Matrix lp = Matrix::Zero(2, 4), g = Matrix::Zero(3, 4), wrong = Matrix::Zero(2, 4);
  Matrix grad, grad_f;
  expect_error(
      [&] {
        unified_surrogate(lp, lp, lp, 0.2, {&part, &wrong, &wrong}, grad, &grad_f);
      },
      {"act_dim x B"});
  expect_error(
      [&] {
        unified_surrogate(lp, lp, lp, 0.2, {&part, &g, &g}, grad, nullptr);
      },
      {"control variate"});
  const Partition three = Partition::singletons(3);
  expect_error(
      [&] {
        unified_surrogate(lp, lp, lp, 0.2, {&three, &g, &g}, grad, &grad_f);
      },
      {"K blocks"});
}

// ---------------------------------------------------------------------------
// Baselines

// Q(s, a) = sum_ij C_ij a_i a_j + s . a, with its gradient in closed form.
class ToyCritic final : public ActionValue {
 public:
  explicit ToyCritic(Matrix c) : c_(std::move(c)) {}
  [[nodiscard]] Index act_dim() const override { return c_.rows(); }
  void value(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
             RowVector& q) override {
    q.resize(act.cols());
    for (Index b = 0; b < act.cols(); ++b)
      q(b) = act.col(b).dot(c_ * act.col(b)) + obs.col(b).dot(act.col(b));
  }
  void action_gradient(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                       Matrix& grad) override {
    grad = (c_ + c_.transpose()) * act + obs;
  }
  void hessian_statistic(const Eigen::Ref<const Matrix>&, const Eigen::Ref<const Matrix>&,
                         MatrixD& h) override {
    h = (c_ + c_.transpose()).cast<double>().cwiseAbs();
    h.diagonal().setZero();
  }

 private:
  Matrix c_;
};

TEST(Baselines, EachKindIsWhatEstimatorsMdDefines) {
  Rng rng(9);
  const Index m = 4, b = 6;
  ToyCritic q(random_matrix(m, m, rng));
  const Matrix obs = random_matrix(m, b, rng), act = random_matrix(m, b, rng),
               mean = random_matrix(m, b, rng);
  const Partition part = Partition::parse(4, "0,2|1|3");
  BaselineWorkspace ws;
  Matrix base, grad;
  compute_baselines(q, Baseline::kNone, part, obs, act, mean, base, nullptr, ws);
  EXPECT_EQ(base, Matrix::Zero(3, b));

  compute_baselines(q, Baseline::kRb, part, obs, act, mean, base, nullptr, ws);
  ASSERT_EQ(base.rows(), 3);
  for (int k = 0; k < 3; ++k) {
    Matrix swapped = act;
    for (int d : part.block(k)) swapped.row(d) = mean.row(d);
    RowVector expect;
    q.value(obs, swapped, expect);
    for (Index j = 0; j < b; ++j) EXPECT_FLOAT_EQ(base(k, j), expect(j)) << k << "," << j;
  }
  // Block k's baseline does not move with block k's own action.
  Matrix moved = act;
  moved.row(0).array() += 3.0f;
  moved.row(2).array() -= 1.0f;
  Matrix base_moved;
  compute_baselines(q, Baseline::kRb, part, obs, moved, mean, base_moved, nullptr, ws);
  for (Index j = 0; j < b; ++j) EXPECT_FLOAT_EQ(base_moved(0, j), base(0, j));
  EXPECT_GT((base_moved.row(1) - base.row(1)).norm(), 1e-3);

  compute_baselines(q, Baseline::kStein, part, obs, act, mean, base, &grad, ws);
  RowVector full;
  q.value(obs, act, full);
  for (int k = 0; k < 3; ++k)
    for (Index j = 0; j < b; ++j) EXPECT_FLOAT_EQ(base(k, j), full(j));
  Matrix expect_grad;
  q.action_gradient(obs, act, expect_grad);
  EXPECT_TRUE(grad.isApprox(expect_grad));
  expect_error(
      [&] { compute_baselines(q, Baseline::kStein, part, obs, act, mean, base, nullptr, ws); },
      {"stein", "action gradient"});
}

// ---------------------------------------------------------------------------
// The unbiasedness theorem, measured (docs/ESTIMATORS.md, "Verification")

VarianceReport measure(const std::string& id, CriticKind critic, int repeats,
                       bool omit_correction = false, ActionUnits units = ActionUnits::kRaw,
                       const policy::GaussianPolicy* pol = nullptr) {
  const env::QuadraticTask task(env::parse_quadratic(id, {}));
  VarianceConfig c;
  c.critic = critic;
  c.action_units = units;
  c.policy = pol;
  c.repeats = repeats;
  c.batch = 32;
  c.seed = 11;
  c.omit_stein_correction = omit_correction;
  return measure_variance(id, task, c);
}

class Unbiasedness : public ::testing::TestWithParam<CriticKind> {};

TEST_P(Unbiasedness, EveryPresetIsWithinFourStandardErrorsOfTheTrueGradient) {
  const VarianceReport r = measure("Quadratic-m12-k3", GetParam(), 600);
  ASSERT_EQ(r.estimators.size(), 4u);
  for (const auto& e : r.estimators) {
    EXPECT_GT(e.bias_se, 0.0) << e.name;
    EXPECT_LT(e.bias_rel, 4.0 * e.bias_se) << e.name << " (" << r.critic << ")";
    EXPECT_TRUE(std::isfinite(e.var_rel)) << e.name;
  }
}

INSTANTIATE_TEST_SUITE_P(Estimators, Unbiasedness,
                         ::testing::Values(CriticKind::kOracle, CriticKind::kWrong),
                         [](const auto& info) {
                           return std::string(critic_kind_name(info.param));
                         });

// Critics read in policy units: rb's baselines through z_k = 0, stein's
// dQ/da through the chain rule. The fitted critic's variance is small
// enough to see a wrong dQ/da: with dQ_z/dz multiplied by sigma instead of
// divided, gadb's bias is 0.84 against a standard error of 0.004. The
// policy's standard deviations differ from 1 (a fresh policy's are 1,
// where z = a - mu and a missing 1 / sigma would not show) and from each
// other: exp of -1.2 .. -0.45.
// Under the sanitizers half the repeats: the slowest test there (66 s
// with 600), and the 4-standard-error check is calibrated at any count.
#ifdef POSA_TESTS_SANITIZED
constexpr int kPolicyUnitsRepeats = 300;
#else
constexpr int kPolicyUnitsRepeats = 600;
#endif

TEST(Unbiasedness, CriticsInPolicyUnitsKeepEveryPresetUnbiased) {
  const Index m = 12;
  policy::GaussianPolicyConfig pc;
  pc.obs_dim = m;
  pc.act_dim = m;
  policy::GaussianPolicy pol(pc, Partition::single_block(static_cast<int>(m)));
  Rng init(3);
  pol.init(init);
  for (Index i = 0; i < m; ++i)
    pol.log_std()(i) = static_cast<Scalar>(-1.2 + 0.15 * static_cast<double>(i % 6));
  for (const CriticKind kind : {CriticKind::kFitted, CriticKind::kWrong}) {
    const VarianceReport r =
        measure("Quadratic-m12-k3", kind, kPolicyUnitsRepeats, false, ActionUnits::kPolicy, &pol);
    EXPECT_EQ(r.critic, std::string(critic_kind_name(kind)) + ", policy units");
    for (const auto& e : r.estimators) {
      EXPECT_LT(e.bias_rel, 4.0 * e.bias_se) << e.name << " (" << r.critic << ")";
    }
  }
}

TEST(Unbiasedness, TheInstrumentDetectsABiasedEstimator) {
  // The stein baseline without its L_cv correction is biased: the check
  // above would catch an estimator that forgot it.
  const VarianceReport r = measure("Quadratic-m12-k3", CriticKind::kOracle, 600, true);
  for (const auto& e : r.estimators) {
    if (e.baseline == "stein") {
      EXPECT_GT(e.bias_rel, 8.0 * e.bias_se) << e.name;
    } else {
      EXPECT_LT(e.bias_rel, 4.0 * e.bias_se) << e.name;
    }
  }
}

// ---------------------------------------------------------------------------
// The critic in policy units

// A wide & deep critic Q_z with random parameters whose d and V heads do
// not depend on the state (their rows of the state network's last layer
// are zero; their biases are random): then for a constant mean mu and
// standard deviation sigma the raw critic Q_a(s, a) = Q_z(s, (a - mu) / sigma)
// is again a wide & deep critic, with parameters changed by an affine map
// (c = 1 / sigma, M = V V^T, M' = diag(c) M diag(c)):
//   d'  = c^2 d,   V' = diag(c) V,   w1' = c w1 - c^2 d mu - offdiag(M') mu,
//   w0' = w0 - (c mu) . w1 + 1/2 sum_i d'_i mu_i^2 + sum_{i<j} M'_ij mu_i mu_j,
// and the deep network's first layer W [s; z] + b = W' [s; a] + b' with
// W'_a = W_a diag(c), b' = b - W_a (c mu). This computes Q_a's parameters
// from Q_z's by that map, independently of PolicyUnitsActionValue.
struct AffinePair {
  critic::WideDeepCritic net;
  Vector z_params, raw_params;
};

AffinePair affine_pair(Index obs_dim, Index m, Index n_fm, const VectorD& mu, const VectorD& sigma,
                       Rng& rng) {
  critic::WideDeepConfig cfg;
  cfg.obs_dim = obs_dim;
  cfg.act_dim = m;
  cfg.state_hidden = {8};
  cfg.deep_hidden = {8};
  cfg.n_fm = n_fm;
  AffinePair p{critic::WideDeepCritic(cfg), {}, {}};
  const Index n = p.net.num_params();
  p.z_params = random_matrix(n, 1, rng, 0.5);
  p.z_params[n - 2] = -0.8f;  // beta_1
  p.z_params[n - 1] = 0.6f;   // beta_2
  const nn::Mlp& sn = p.net.state_network();
  const Index last = sn.num_layers() - 1;
  sn.weight(p.z_params.data(), last).bottomRows(m + m * n_fm).setZero();
  p.raw_params = p.z_params;

  const MatrixD w = sn.weight(p.z_params.data(), last).cast<double>();
  const VectorD b = sn.bias(p.z_params.data(), last).cast<double>();
  const VectorD c = sigma.cwiseInverse();
  const VectorD cmu = c.cwiseProduct(mu);
  const VectorD d = b.segment(1 + m, m);
  MatrixD v(m, n_fm);
  for (Index f = 0; f < n_fm; ++f) v.col(f) = b.segment(1 + 2 * m + f * m, m);
  MatrixD mc = c.asDiagonal() * (v * v.transpose()) * c.asDiagonal();
  mc.diagonal().setZero();
  const VectorD dc = d.cwiseProduct(c).cwiseProduct(c);
  MatrixD w2 = w;
  VectorD b2 = b;
  w2.row(0) = w.row(0) - cmu.transpose() * w.middleRows(1, m);
  b2(0) =
      b(0) - cmu.dot(b.segment(1, m)) + 0.5 * dc.dot(mu.cwiseProduct(mu)) + 0.5 * mu.dot(mc * mu);
  w2.middleRows(1, m) = c.asDiagonal() * w.middleRows(1, m);
  b2.segment(1, m) = c.cwiseProduct(b.segment(1, m)) - dc.cwiseProduct(mu) - mc * mu;
  b2.segment(1 + m, m) = dc;
  for (Index f = 0; f < n_fm; ++f) b2.segment(1 + 2 * m + f * m, m) = c.cwiseProduct(v.col(f));
  sn.weight(p.raw_params.data(), last) = w2.cast<Scalar>();
  sn.bias(p.raw_params.data(), last) = b2.cast<Scalar>();

  const nn::Mlp& dn = p.net.deep_network();
  Scalar* deep = p.raw_params.data() + sn.num_params();
  const MatrixD wa = dn.weight(deep, 0).rightCols(m).cast<double>();
  dn.bias(deep, 0) -= (wa * cmu).cast<Scalar>();
  dn.weight(deep, 0).rightCols(m) = (wa * c.asDiagonal()).cast<Scalar>();
  return p;
}

void expect_close(const Matrix& a, const Matrix& b, double tol, const char* what) {
  ASSERT_EQ(a.rows(), b.rows()) << what;
  ASSERT_EQ(a.cols(), b.cols()) << what;
  const double scale = 1.0 + b.cwiseAbs().maxCoeff();
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), tol * scale) << what;
}

TEST(PolicyUnits, BaselinesAreThoseOfTheRawCriticUnderTheEquivalentAffineMap) {
  Rng rng(21);
  const Index obs_dim = 3, m = 5, n_fm = 3, batch = 7;
  VectorD mu(m), sigma(m);
  for (Index i = 0; i < m; ++i) {
    mu(i) = rng.normal();
    sigma(i) = 0.2 + 1.5 * rng.uniform();
  }
  const AffinePair p = affine_pair(obs_dim, m, n_fm, mu, sigma, rng);
  const Matrix obs = random_matrix(obs_dim, batch, rng);
  const Matrix mean = mu.cast<Scalar>().replicate(1, batch);
  const Matrix act =
      mean + (sigma.asDiagonal() * random_matrix(m, batch, rng).cast<double>()).cast<Scalar>();
  CriticActionValue in_z(p.net, p.z_params), in_a(p.net, p.raw_params);
  PolicyUnitsActionValue units(in_z);
  units.set_policy(mean, sigma.cast<Scalar>());

  RowVector qu, qa;
  units.value(obs, act, qu);
  in_a.value(obs, act, qa);
  ASSERT_GT(qa.cwiseAbs().maxCoeff(), 0.1);  // not trivially zero
  expect_close(qu, qa, 1e-5, "Q");

  const Partition part = Partition::parse(5, "0,2|1,4|3");
  BaselineWorkspace ws_u, ws_a;
  Matrix base_u, base_a, grad_u, grad_a;
  compute_baselines(units, Baseline::kRb, part, obs, act, mean, base_u, nullptr, ws_u);
  compute_baselines(in_a, Baseline::kRb, part, obs, act, mean, base_a, nullptr, ws_a);
  expect_close(base_u, base_a, 1e-5, "rb baselines");
  compute_baselines(units, Baseline::kStein, part, obs, act, mean, base_u, &grad_u, ws_u);
  compute_baselines(in_a, Baseline::kStein, part, obs, act, mean, base_a, &grad_a, ws_a);
  expect_close(base_u, base_a, 1e-5, "stein baselines");
  expect_close(grad_u, grad_a, 1e-5, "dQ/da");

  // The statistic is the Hessian in z; the raw critic's is diag(c) H_z diag(c).
  MatrixD hu, ha;
  units.hessian_statistic(obs, act, hu);
  in_a.hessian_statistic(obs, act, ha);
  const VectorD c = sigma.cwiseInverse();
  const MatrixD expect_a = c.asDiagonal() * hu * c.asDiagonal();
  ASSERT_GT(hu.maxCoeff(), 0.01);
  EXPECT_LT((ha - expect_a).cwiseAbs().maxCoeff(), 1e-5 * (1.0 + expect_a.maxCoeff()));
}

// dQ/da of the policy-units critic against central differences of its
// Q(s, a), with a state-dependent mean: for a quadratic Q_z (exact up to
// rounding) and for a wide & deep one.
void q_with_bad_std(ActionValue& inner, const Matrix& mean) {
  PolicyUnitsActionValue q(inner);
  Vector std = Vector::Ones(mean.rows());
  std(0) = 0;
  q.set_policy(mean, std);
}

TEST(PolicyUnits, ActionGradientIsTheChainRuleOfQ) {
  Rng rng(5);
  const Index m = 4, batch = 5;
  const Matrix obs = random_matrix(m, batch, rng);
  const Matrix mean = random_matrix(m, batch, rng);
  Vector std(m);
  for (Index i = 0; i < m; ++i) std(i) = static_cast<Scalar>(0.3 + rng.uniform());
  const Matrix act = mean + random_matrix(m, batch, rng);
  ToyCritic toy(random_matrix(m, m, rng));
  critic::WideDeepConfig cfg;
  cfg.obs_dim = m;
  cfg.act_dim = m;
  cfg.state_hidden = {16};
  cfg.deep_hidden = {16};
  const critic::WideDeepCritic net(cfg);
  Vector params = random_matrix(net.num_params(), 1, rng, 0.4);
  CriticActionValue wide(net, params);
  struct Case {
    ActionValue* inner;
    double tol;
  };
  for (const Case& c : {Case{&toy, 2e-4}, Case{&wide, 2e-3}}) {
    PolicyUnitsActionValue q(*c.inner);
    q.set_policy(mean, std);
    Matrix grad;
    q.action_gradient(obs, act, grad);
    const Scalar h = 1e-2f;
    RowVector qp, qm;
    for (Index i = 0; i < m; ++i) {
      Matrix ap = act, am = act;
      ap.row(i).array() += h;
      am.row(i).array() -= h;
      q.value(obs, ap, qp);
      q.value(obs, am, qm);
      const RowVector numeric = (qp - qm) / (2 * h);
      for (Index b = 0; b < batch; ++b)
        EXPECT_NEAR(grad(i, b), numeric(b), c.tol * (1.0 + std::abs(numeric(b))))
            << "dim " << i << ", sample " << b;
    }
  }
  // Block k at its old mean is z_k = 0 exactly, whatever sigma.
  Matrix at_mean = act;
  at_mean.row(1) = mean.row(1);
  Matrix z;
  to_policy_units(at_mean, mean, std, z);
  EXPECT_TRUE((z.row(1).array() == 0).all());
  expect_error([&] { q_with_bad_std(toy, mean); }, {"standard deviation"});
}

TEST(Variance, AnOracleCriticReducesTheVarianceOfEveryActionBaseline) {
  const VarianceReport r = measure("Quadratic-m12-k3", CriticKind::kOracle, 300);
  ASSERT_EQ(r.estimators.front().name, "ppo");
  EXPECT_DOUBLE_EQ(r.estimators.front().var_ratio_to_ppo, 1.0);
  for (size_t i = 1; i < r.estimators.size(); ++i) {
    EXPECT_LT(r.estimators[i].var_ratio_to_ppo, 0.9) << r.estimators[i].name;
  }
  // asdg learns the oracle's partition: the true one.
  const env::QuadraticTask task(env::parse_quadratic("Quadratic-m12-k3", {}));
  EXPECT_EQ(r.estimators.back().name, "asdg");
  EXPECT_EQ(r.estimators.back().partition, task.partition().to_string());
}

TEST(Variance, RejectsWhatItCannotMeasure) {
  const env::QuadraticTask task(env::parse_quadratic("Quadratic-m4-k2", {}));
  VarianceConfig c;
  c.repeats = 1;
  expect_error([&] { measure_variance("Quadratic-m4-k2", task, c); }, {"repeats"});
  c.repeats = 10;
  c.estimators.clear();
  expect_error([&] { measure_variance("Quadratic-m4-k2", task, c); }, {"estimators"});
}

}  // namespace
}  // namespace posa::estimator
