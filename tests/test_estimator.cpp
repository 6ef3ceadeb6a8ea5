// Tests of posa/estimator: the presets, the unified surrogate with its
// control variate, the baselines, and the unbiasedness theorem of
// docs/ESTIMATORS.md measured against the closed-form gradient of the quadratic
// task with an oracle and with a wrong critic.

#include <gtest/gtest.h>

#include <cmath>

#include "error_matchers.hpp"
#include "posa/core/rng.hpp"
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
                       bool omit_correction = false) {
  const env::QuadraticTask task(env::parse_quadratic(id, {}));
  VarianceConfig c;
  c.critic = critic;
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
