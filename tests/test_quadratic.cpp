// Tests for the synthetic quadratic task (docs/ENVIRONMENTS.md, "Synthetic
// quadratic task"): id and option parsing, the drawn task, the closed-form
// expected reward and its gradients (against Monte Carlo and finite
// differences), the true policy gradient through a Gaussian policy, and the
// environment's episode mechanics.

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "error_matchers.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/env/quadratic.hpp"
#include "posa/estimator/true_gradient.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace {

using posa::Index;
using posa::MatrixD;
using posa::Partition;
using posa::Rng;
using posa::VectorD;
using posa::env::EnvArgs;
using posa::env::parse_quadratic;
using posa::env::QuadraticEnv;
using posa::env::QuadraticSpec;
using posa::env::QuadraticTask;
using Policy = posa::policy::GaussianPolicyT<double>;

// Runs `fn`, expects a posa::Error and returns its message ("" and a test
// failure if nothing or something else was thrown).
using posa::testing::error_message;
using posa::testing::expect_error;

QuadraticSpec spec_of(const std::string& id, const EnvArgs& args = {}) {
  return parse_quadratic(id, args);
}

bool is_contiguous(const Partition& p) {
  for (const auto& block : p.blocks())
    for (size_t i = 1; i < block.size(); ++i)
      if (block[i] != block[i - 1] + 1) return false;
  return true;
}

VectorD normal_vector(Index n, Rng& rng) {
  VectorD v(n);
  for (Index i = 0; i < n; ++i) v(i) = rng.normal();
  return v;
}

// A random lower-triangular factor with diagonal in [lo, lo + 0.1) and
// off-diagonal entries in [-off, off).
MatrixD random_factor(Index m, double lo, double off, Rng& rng) {
  MatrixD l = MatrixD::Zero(m, m);
  for (Index j = 0; j < m; ++j) {
    l(j, j) = rng.uniform(lo, lo + 0.1);
    for (Index i = j + 1; i < m; ++i) l(i, j) = rng.uniform(-off, off);
  }
  return l;
}

// ---------------------------------------------------------------------------
// The "true gradient" machinery (reused by the estimator tests): the policy
// objective J(theta) = mean over fixed states of E[r | s] under
// pi_theta = N(mu_theta(s), L_theta L_theta^T), and its exact gradient over
// the policy's flat parameters.

// Thin wrappers over the library's reference (the state is what the policy sees).
double policy_objective(const QuadraticTask& task, const Policy& policy, const MatrixD& states) {
  return posa::estimator::quadratic_objective(task, policy, states, states);
}

VectorD policy_objective_grad(const QuadraticTask& task, const Policy& policy,
                              const MatrixD& states) {
  return posa::estimator::quadratic_objective_grad(task, policy, states, states);
}

// ---------------------------------------------------------------------------
// Parsing

TEST(QuadraticParse, GoodIds) {
  const QuadraticSpec s = spec_of("Quadratic-m4-k2");
  EXPECT_EQ(s.m, 4);
  EXPECT_EQ(s.k, 2);
  EXPECT_EQ(s.task_seed, 0u);
  EXPECT_EQ(s.coupling, 0.0);
  EXPECT_FALSE(s.zero_state);
  EXPECT_EQ(s.horizon, 200);
  EXPECT_EQ(s.bound, 5.0);

  EXPECT_EQ(spec_of("Quadratic-m40-k8").m, 40);
  EXPECT_EQ(spec_of("Quadratic-m40-k8").k, 8);
  EXPECT_EQ(spec_of("Quadratic-m7-k1").k, 1);
  EXPECT_EQ(spec_of("Quadratic-m10-k5").k, 5);  // M = 2K exactly

  const QuadraticSpec o = spec_of("Quadratic-m6-k2", {{"seed", "3"},
                                                      {"coupling", "0.05"},
                                                      {"state", "zero"},
                                                      {"horizon", "50"},
                                                      {"bound", "2.5"}});
  EXPECT_EQ(o.task_seed, 3u);
  EXPECT_EQ(o.coupling, 0.05);
  EXPECT_TRUE(o.zero_state);
  EXPECT_EQ(o.horizon, 50);
  EXPECT_EQ(o.bound, 2.5);
  EXPECT_FALSE(spec_of("Quadratic-m6-k2", {{"state", "normal"}}).zero_state);

  // Options after a colon; args override them.
  const QuadraticSpec c = spec_of("Quadratic-m6-k2:state=zero,seed=3", {{"seed", "4"}});
  EXPECT_TRUE(c.zero_state);
  EXPECT_EQ(c.task_seed, 4u);
  EXPECT_EQ(c.m, 6);
}

TEST(QuadraticParse, BadIds) {
  expect_error([] { spec_of("Quadratic-m3-k2"); },
               {"Quadratic-m3-k2", "M must be at least 2K", "M=3", "K=2"});
  expect_error([] { spec_of("Quadratic-mx-k2"); }, {"Quadratic-mx-k2", "Quadratic-m<M>-k<K>"});
  expect_error([] { spec_of("Quadratic-m4"); }, {"Quadratic-m4", "Quadratic-m<M>-k<K>"});
  expect_error([] { spec_of("Quadratic-m4-k0"); }, {"Quadratic-m4-k0", "K must be at least 1"});
  expect_error([] { spec_of("Quadratic-m4-k2x"); }, {"Quadratic-m<M>-k<K>"});
  expect_error([] { spec_of("Quadratic-m-4-k2"); }, {"Quadratic-m<M>-k<K>"});
  expect_error([] { spec_of("quadratic-m4-k2"); }, {"Quadratic-m<M>-k<K>"});
  expect_error([] { spec_of("Quadratic-m99999999999-k2"); }, {"M is too large"});
  expect_error([] { spec_of("Quadratic-m100000-k2"); }, {"M must be at most"});
  expect_error([] { spec_of("Quadratic-m4-k2:seed"); }, {"'seed'", "key=value"});
}

TEST(QuadraticParse, BadOptionValues) {
  const std::string id = "Quadratic-m4-k2";
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"seed", "-1"},       {"seed", "abc"},     {"seed", ""},        {"seed", "1.5"},
      {"coupling", "-0.1"}, {"coupling", "nan"}, {"coupling", "inf"}, {"coupling", "x"},
      {"state", "foo"},     {"state", ""},       {"horizon", "0"},    {"horizon", "-3"},
      {"horizon", "1.5"},   {"bound", "0"},      {"bound", "-1"},     {"bound", "inf"},
      {"bound", "5x"}};
  for (const auto& [key, value] : bad) {
    SCOPED_TRACE(key + "=" + value);
    expect_error([&] { spec_of(id, {{key, value}}); }, {id, key, "'" + value + "'", "invalid"});
  }
  expect_error([&] { spec_of(id + ":bound=-2"); }, {"bound", "'-2'"});
}

TEST(QuadraticParse, UnknownOptionListsKnownOnes) {
  expect_error(
      [] {
        spec_of("Quadratic-m4-k2", {{"foo", "1"}});
      },
      {"Quadratic-m4-k2", "unknown option 'foo'", "seed", "coupling", "state", "horizon", "bound"});
  expect_error([] { spec_of("Quadratic-m4-k2:sed=1"); }, {"unknown option 'sed'"});
}

TEST(QuadraticParse, OptionsHelpIsOneLineNamingEveryOption) {
  const std::string help = posa::env::quadratic_options_help();
  EXPECT_EQ(help.find('\n'), std::string::npos);
  for (const char* key : {"seed=", "coupling=", "state=", "horizon=", "bound="})
    EXPECT_NE(help.find(key), std::string::npos) << key;
}

TEST(QuadraticParse, TaskConstructorValidatesTheSpec) {
  QuadraticSpec s;
  s.m = 3;
  s.k = 2;
  expect_error([&] { QuadraticTask t(s); }, {"M must be at least 2K"});
  s = QuadraticSpec{};
  s.horizon = 0;
  expect_error([&] { QuadraticEnv e(s); }, {"horizon"});
  s = QuadraticSpec{};
  s.coupling = -1.0;
  expect_error([&] { QuadraticTask t(s); }, {"coupling"});
}

// ---------------------------------------------------------------------------
// The task

TEST(QuadraticTask, RequiredSizesHaveValidBlocksAndSpdHessian) {
  for (const char* id : {"Quadratic-m4-k2", "Quadratic-m10-k2", "Quadratic-m20-k4",
                         "Quadratic-m40-k8", "Quadratic-m6-k3", "Quadratic-m9-k1"}) {
    SCOPED_TRACE(id);
    const QuadraticTask task(spec_of(id));
    const int m = task.m();
    const Partition& p = task.partition();
    ASSERT_EQ(p.num_dims(), m);
    EXPECT_EQ(p.num_blocks(), task.spec().k);
    int total = 0;
    for (const auto& block : p.blocks()) {
      EXPECT_GE(block.size(), 2u);
      total += static_cast<int>(block.size());
    }
    EXPECT_EQ(total, m);

    const MatrixD& h = task.hessian();
    ASSERT_EQ(h.rows(), m);
    ASSERT_EQ(h.cols(), m);
    EXPECT_EQ(h, h.transpose());
    EXPECT_EQ(Eigen::LLT<MatrixD>(h).info(), Eigen::Success);
    const Eigen::SelfAdjointEigenSolver<MatrixD> eig(h);
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0.05);  // H_k >= 0.1 I
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < m; ++j) {
        if (p.same_block(i, j)) {
          EXPECT_GT(h(i, j), 0.0) << i << "," << j;  // A A^T with positive A
        } else {
          EXPECT_EQ(h(i, j), 0.0) << i << "," << j;
        }
      }

    const MatrixD& w = task.target_map();
    ASSERT_EQ(w.rows(), m);
    ASSERT_EQ(w.cols(), m);
    // Entries N(0, 1) / sqrt(M): mean square about 1 / M.
    const double mean_square = w.squaredNorm() / (m * m);
    EXPECT_GT(mean_square, 0.2 / m);
    EXPECT_LT(mean_square, 3.0 / m);
  }
}

TEST(QuadraticTask, BlockSizesVaryAcrossSeeds) {
  // Sizes are random, not all equal: over a few seeds of m10-k2 (sizes 2..8)
  // more than one split appears.
  std::vector<size_t> first_sizes;
  for (std::uint64_t seed = 0; seed < 10; ++seed) {
    const QuadraticTask task(spec_of("Quadratic-m10-k2", {{"seed", std::to_string(seed)}}));
    first_sizes.push_back(
        std::min(task.partition().block(0).size(), task.partition().block(1).size()));
  }
  EXPECT_NE(*std::min_element(first_sizes.begin(), first_sizes.end()),
            *std::max_element(first_sizes.begin(), first_sizes.end()));
}

TEST(QuadraticTask, BlocksAreNotContiguous) {
  // The default seed and every other: never the contiguous partition (for
  // m4-k2 a uniform permutation alone would give it one time in three).
  for (const char* id :
       {"Quadratic-m4-k2", "Quadratic-m10-k2", "Quadratic-m6-k3", "Quadratic-m20-k4"})
    for (std::uint64_t seed = 0; seed < 20; ++seed) {
      const QuadraticTask task(spec_of(id, {{"seed", std::to_string(seed)}}));
      EXPECT_FALSE(is_contiguous(task.partition())) << id << " seed " << seed;
    }
  // K = 1 has only the one block.
  EXPECT_EQ(QuadraticTask(spec_of("Quadratic-m5-k1")).partition(), Partition::single_block(5));
}

TEST(QuadraticTask, SameSeedSameTaskOtherSeedOtherTask) {
  const QuadraticTask a(spec_of("Quadratic-m20-k4"));
  const QuadraticTask b(spec_of("Quadratic-m20-k4", {{"seed", "0"}}));
  const QuadraticTask c(spec_of("Quadratic-m20-k4", {{"seed", "1"}}));
  EXPECT_EQ(a.hessian(), b.hessian());
  EXPECT_EQ(a.target_map(), b.target_map());
  EXPECT_EQ(a.partition(), b.partition());
  EXPECT_NE(a.hessian(), c.hessian());
  EXPECT_NE(a.target_map(), c.target_map());
  EXPECT_NE(a.partition(), c.partition());
}

TEST(QuadraticTask, CouplingFillsCrossBlockEntriesOnly) {
  const double eps = 0.02;
  const QuadraticTask plain(spec_of("Quadratic-m10-k2"));
  const QuadraticTask coupled(spec_of("Quadratic-m10-k2", {{"coupling", "0.02"}}));
  ASSERT_EQ(plain.partition(), coupled.partition());
  const MatrixD& h = coupled.hessian();
  EXPECT_EQ(h, h.transpose());
  EXPECT_EQ(Eigen::LLT<MatrixD>(h).info(), Eigen::Success);
  EXPECT_EQ(coupled.target_map(), plain.target_map());
  const Partition& p = coupled.partition();
  double cross_sum = 0.0;
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 10; ++j) {
      if (p.same_block(i, j)) {
        EXPECT_EQ(h(i, j), plain.hessian()(i, j));
      } else {
        EXPECT_GT(h(i, j), 0.0) << i << "," << j;
        EXPECT_LT(h(i, j), eps) << i << "," << j;
        cross_sum += h(i, j);
      }
    }
  EXPECT_GT(cross_sum, 0.0);
}

TEST(QuadraticTask, TooLargeCouplingIsAnError) {
  expect_error(
      [] {
        QuadraticTask t(spec_of("Quadratic-m10-k2", {{"coupling", "1000"}}));
      },
      {"Quadratic-m10-k2", "coupling", "too large", "positive definite"});
}

TEST(QuadraticTask, ZeroStateVariant) {
  for (const char* id : {"Quadratic-m4-k2", "Quadratic-m10-k2", "Quadratic-m40-k8"}) {
    SCOPED_TRACE(id);
    const QuadraticTask task(spec_of(id, {{"state", "zero"}}));
    const Partition& p = task.partition();
    EXPECT_TRUE(is_contiguous(p));
    EXPECT_EQ(p.num_blocks(), task.spec().k);
    for (const auto& block : p.blocks()) EXPECT_GE(block.size(), 2u);
    EXPECT_TRUE(task.target_map().isZero(0.0));
    const MatrixD& h = task.hessian();
    EXPECT_EQ(h, h.transpose());
    EXPECT_EQ(Eigen::LLT<MatrixD>(h).info(), Eigen::Success);
    for (int i = 0; i < task.m(); ++i)
      for (int j = 0; j < task.m(); ++j)
        if (!p.same_block(i, j)) {
          EXPECT_EQ(h(i, j), 0.0);
        }
    // H_k = 100 A A^T without the 1/d_k and 0.1 I: the diagonal entries
    // (100 sum of d_k squared uniforms) are much larger than the normal
    // variant's (at most 1.1).
    EXPECT_GT(h.diagonal().mean(), 10.0);
  }
  EXPECT_LT(QuadraticTask(spec_of("Quadratic-m10-k2")).hessian().diagonal().maxCoeff(), 1.1);
}

TEST(QuadraticTask, RewardIsTheScaledQuadraticForm) {
  const QuadraticTask task(spec_of("Quadratic-m6-k2", {{"coupling", "0.01"}}));
  Rng rng(7);
  const VectorD s = normal_vector(6, rng);
  const VectorD a = normal_vector(6, rng);
  const VectorD target = task.target_map() * s;
  double expected = 0.0;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      expected -= (a(i) - target(i)) * task.hessian()(i, j) * (a(j) - target(j));
  expected /= 6.0;
  EXPECT_NEAR(task.reward(s, a), expected, 1e-12);
  EXPECT_LT(task.reward(s, a), 0.0);
  EXPECT_NEAR(task.reward(s, target), 0.0, 1e-14);
}

TEST(QuadraticTask, BlockwiseRewardIsTheDenseQuadraticForm) {
  // Without coupling the reward runs over H's blocks; it must equal the
  // dense form with the whole H, for the normal and the zero-state task.
  for (const char* state : {"normal", "zero"}) {
    SCOPED_TRACE(state);
    const QuadraticTask task(spec_of("Quadratic-m40-k8", {{"state", state}}));
    Rng rng(8);
    const VectorD s = task.spec().zero_state ? VectorD::Zero(40) : normal_vector(40, rng);
    const VectorD a = normal_vector(40, rng);
    const VectorD diff = a - task.target_map() * s;
    const double expected = -diff.dot(task.hessian() * diff) / 40.0;
    EXPECT_NEAR(task.reward(s, a), expected, 1e-12 * std::abs(expected));
  }
}

TEST(QuadraticTask, EnvironmentsOfOneSpecShareOneTask) {
  const QuadraticEnv a(spec_of("Quadratic-m20-k4"));
  const QuadraticEnv b(spec_of("Quadratic-m20-k4"));
  const QuadraticEnv other_seed(spec_of("Quadratic-m20-k4", {{"seed", "1"}}));
  const QuadraticEnv other_horizon(spec_of("Quadratic-m20-k4", {{"horizon", "7"}}));
  EXPECT_EQ(&a.task(), &b.task());
  EXPECT_NE(&a.task(), &other_seed.task());
  EXPECT_NE(&a.task(), &other_horizon.task());
  EXPECT_EQ(other_horizon.horizon(), 7);
  EXPECT_EQ(a.task().hessian(), other_horizon.task().hessian());
  // Once no environment holds it, the next one draws the same task anew.
  const MatrixD w = a.task().target_map();
  const auto* before = &a.task();
  {
    const QuadraticEnv c(spec_of("Quadratic-m30-k3"));
    EXPECT_NE(&c.task(), before);
  }
  EXPECT_EQ(QuadraticEnv(spec_of("Quadratic-m20-k4")).task().target_map(), w);
}

// ---------------------------------------------------------------------------
// Closed form

TEST(QuadraticClosedForm, ExpectedRewardMatchesMonteCarlo) {
  const QuadraticTask task(spec_of("Quadratic-m10-k2", {{"coupling", "0.01"}}));
  const Index m = task.m();
  const double bound = task.spec().bound;
  Rng rng(11);
  const VectorD s = normal_vector(m, rng);
  VectorD mu = task.target_map() * s;
  for (Index i = 0; i < m; ++i) mu(i) = std::clamp(mu(i) + rng.uniform(-0.5, 0.5), -2.0, 2.0);
  const MatrixD l = random_factor(m, 0.3, 0.1, rng);  // std < 0.6: clipping at 5 is negligible

  const int n = 200000;
  double sum = 0.0;
  double sum_sq = 0.0;
  int clipped = 0;
  VectorD xi(m);
  VectorD a(m);
  for (int t = 0; t < n; ++t) {
    for (Index i = 0; i < m; ++i) xi(i) = rng.normal();
    a.noalias() = mu + l * xi;
    for (Index i = 0; i < m; ++i) {
      if (std::abs(a(i)) > bound) ++clipped;
      a(i) = std::clamp(a(i), -bound, bound);
    }
    const double r = task.reward(s, a);
    sum += r;
    sum_sq += r * r;
  }
  EXPECT_EQ(clipped, 0);
  const double mean = sum / n;
  const double var = (sum_sq - n * mean * mean) / (n - 1);
  const double se = std::sqrt(var / n);
  const double exact = task.expected_reward(s, mu, l);
  EXPECT_LT(std::abs(mean - exact), 4.0 * se)
      << "mean " << mean << " exact " << exact << " se " << se;
  // The check is sensitive: the covariance term is many standard errors.
  const double trace_term = (task.hessian() * l * l.transpose()).trace() / static_cast<double>(m);
  EXPECT_GT(trace_term, 20.0 * se);
}

TEST(QuadraticClosedForm, GradientsMatchFiniteDifferences) {
  for (const char* id : {"Quadratic-m6-k2", "Quadratic-m10-k2:coupling=0.02"}) {
    SCOPED_TRACE(id);
    const QuadraticTask task(spec_of(id));
    const Index m = task.m();
    Rng rng(5);
    const VectorD s = normal_vector(m, rng);
    const VectorD mu = normal_vector(m, rng);
    const MatrixD l = random_factor(m, 0.5, 0.3, rng);
    VectorD d_mu;
    MatrixD d_l;
    task.expected_reward_grad(s, mu, l, d_mu, d_l);
    ASSERT_EQ(d_mu.size(), m);
    ASSERT_EQ(d_l.rows(), m);
    ASSERT_EQ(d_l.cols(), m);
    const double h = 1e-5;
    for (Index i = 0; i < m; ++i) {
      VectorD plus = mu, minus = mu;
      plus(i) += h;
      minus(i) -= h;
      const double fd =
          (task.expected_reward(s, plus, l) - task.expected_reward(s, minus, l)) / (2 * h);
      EXPECT_NEAR(d_mu(i), fd, 1e-7 * (1.0 + std::abs(fd))) << "mu " << i;
    }
    for (Index j = 0; j < m; ++j)
      for (Index i = 0; i < m; ++i) {
        MatrixD plus = l, minus = l;
        plus(i, j) += h;
        minus(i, j) -= h;
        const double fd =
            (task.expected_reward(s, mu, plus) - task.expected_reward(s, mu, minus)) / (2 * h);
        EXPECT_NEAR(d_l(i, j), fd, 1e-7 * (1.0 + std::abs(fd))) << "L " << i << "," << j;
      }
    EXPECT_GT(d_mu.norm(), 1e-3);
    EXPECT_GT(d_l.norm(), 1e-3);
  }
}

TEST(QuadraticClosedForm, PolicyGradientMatchesFiniteDifferences) {
  const QuadraticTask task(spec_of("Quadratic-m6-k2", {{"coupling", "0.01"}}));
  const Index m = task.m();
  posa::policy::GaussianPolicyConfig config;
  config.obs_dim = m;
  config.act_dim = m;
  config.hidden = {8};
  config.covariance = posa::policy::Covariance::kBlock;
  config.init_log_std = -0.7;
  config.output_gain = 1.0;
  Policy policy(config, task.partition());
  Rng rng(21);
  policy.init(rng);
  // Non-trivial covariance: random log-stds and free off-diagonals.
  MatrixD c = policy.cov_matrix();
  for (Index j = 0; j < m; ++j)
    for (Index i = 0; i < m; ++i) {
      if (i == j) c(i, i) = rng.uniform(-1.0, -0.3);
      if (policy.is_free(i, j)) c(i, j) = rng.uniform(-0.3, 0.3);
    }
  policy.set_cov_matrix(c);
  MatrixD states(m, 8);
  for (Index b = 0; b < states.cols(); ++b) states.col(b) = normal_vector(m, rng);

  const VectorD grad = policy_objective_grad(task, policy, states);
  ASSERT_EQ(grad.size(), policy.num_params());
  const Index net_params = policy.mean_network().num_params();
  std::vector<Index> coords;
  for (int t = 0; t < 12; ++t)
    coords.push_back(static_cast<Index>(rng.below(static_cast<std::uint64_t>(net_params))));
  coords.push_back(net_params - 1);  // the last output bias
  for (Index i = net_params; i < policy.num_params(); ++i) coords.push_back(i);  // all of C

  const double h = 1e-6;
  double checked_norm = 0.0;
  for (Index idx : coords) {
    Policy probe = policy;
    const double x = probe.params()(idx);
    probe.params()(idx) = x + h;
    const double up = policy_objective(task, probe, states);
    probe.params()(idx) = x - h;
    const double down = policy_objective(task, probe, states);
    const double fd = (up - down) / (2 * h);
    EXPECT_NEAR(grad(idx), fd, 1e-6 * (1.0 + std::abs(fd))) << "param " << idx;
    checked_norm += grad(idx) * grad(idx);
  }
  EXPECT_GT(std::sqrt(checked_norm), 1e-2);
}

// ---------------------------------------------------------------------------
// The environment

std::vector<double> reset_env(QuadraticEnv& env, std::uint64_t seed) {
  std::vector<double> obs(static_cast<size_t>(env.obs_dim()));
  env.reset(seed, obs);
  return obs;
}

TEST(QuadraticEnv, SizesBoundsAndId) {
  const QuadraticEnv env(spec_of("Quadratic-m10-k2"));
  EXPECT_EQ(env.obs_dim(), 10);
  EXPECT_EQ(env.act_dim(), 10);
  EXPECT_EQ(env.horizon(), 200);
  EXPECT_EQ(env.action_low(), VectorD::Constant(10, -5.0));
  EXPECT_EQ(env.action_high(), VectorD::Constant(10, 5.0));
  ASSERT_TRUE(env.true_partition().has_value());
  EXPECT_EQ(*env.true_partition(), env.task().partition());
  EXPECT_EQ(env.id(), "Quadratic-m10-k2");
  EXPECT_TRUE(env.model_xml().empty());

  const QuadraticEnv zero(spec_of("Quadratic-m6-k2", {{"state", "zero"}}));
  EXPECT_EQ(zero.id(), "Quadratic-m6-k2:state=zero");
  const QuadraticEnv many(
      spec_of("Quadratic-m6-k2",
              {{"bound", "2.5"}, {"seed", "3"}, {"coupling", "0.05"}, {"horizon", "50"}}));
  EXPECT_EQ(many.id(), "Quadratic-m6-k2:seed=3,coupling=0.05,horizon=50,bound=2.5");
  EXPECT_EQ(many.action_high(), VectorD::Constant(6, 2.5));
  EXPECT_EQ(many.horizon(), 50);
  // The id reads back as the same task.
  const QuadraticSpec back = spec_of(many.id());
  EXPECT_EQ(back.task_seed, 3u);
  EXPECT_EQ(back.coupling, 0.05);
  EXPECT_EQ(back.horizon, 50);
  EXPECT_EQ(back.bound, 2.5);
  EXPECT_EQ(QuadraticTask(back).hessian(), many.task().hessian());
}

TEST(QuadraticEnv, ResetAndStepWriteTheState) {
  QuadraticEnv env(spec_of("Quadratic-m4-k2"));
  const std::vector<double> obs0 = reset_env(env, 1);
  EXPECT_EQ(env.elapsed_steps(), 0);
  ASSERT_EQ(obs0.size(), 4u);
  for (Index i = 0; i < 4; ++i) EXPECT_EQ(obs0[static_cast<size_t>(i)], env.state()(i));
  EXPECT_GT(VectorD(env.state()).norm(), 0.0);
  std::vector<double> obs(4);
  const std::vector<double> action(4, 0.5);
  env.step(action, obs);
  EXPECT_EQ(env.elapsed_steps(), 1);
  for (Index i = 0; i < 4; ++i) EXPECT_EQ(obs[static_cast<size_t>(i)], env.state()(i));
  EXPECT_NE(obs, obs0);  // a fresh state each step

  std::vector<double> small(3);
  expect_error([&] { env.reset(1, small); }, {"observation", "3", "expected 4"});
  expect_error([&] { env.step(action, small); }, {"observation", "3", "expected 4"});
}

TEST(QuadraticEnv, StatesAreStandardNormal) {
  QuadraticEnv env(spec_of("Quadratic-m4-k2", {{"horizon", "100000"}}));
  reset_env(env, 3);
  std::vector<double> obs(4);
  const std::vector<double> action(4, 0.0);
  double sum = 0.0, sum_sq = 0.0;
  const int n = 5000;
  for (int t = 0; t < n; ++t) {
    env.step(action, obs);
    for (double v : obs) {
      sum += v;
      sum_sq += v * v;
    }
  }
  const double count = 4.0 * n;
  EXPECT_NEAR(sum / count, 0.0, 0.05);
  EXPECT_NEAR(sum_sq / count, 1.0, 0.05);
}

TEST(QuadraticEnv, SameSeedBitIdenticalOtherSeedDifferent) {
  const QuadraticSpec spec = spec_of("Quadratic-m10-k2");
  const auto run = [&](std::uint64_t seed) {
    QuadraticEnv env(spec);
    std::vector<double> trace = reset_env(env, seed);
    std::vector<double> obs(10), action(10);
    for (int t = 0; t < 20; ++t) {
      for (size_t i = 0; i < action.size(); ++i)
        action[i] = std::sin(0.3 * t + static_cast<double>(i));
      const auto result = env.step(action, obs);
      trace.push_back(result.reward);
      trace.insert(trace.end(), obs.begin(), obs.end());
    }
    return trace;
  };
  const std::vector<double> a = run(42);
  const std::vector<double> b = run(42);
  const std::vector<double> c = run(43);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)), 0);
  EXPECT_NE(a, c);
  EXPECT_NE(std::vector<double>(a.begin(), a.begin() + 10),
            std::vector<double>(c.begin(), c.begin() + 10));

  // Resetting the same env with the same seed replays the episode.
  QuadraticEnv env(spec);
  reset_env(env, 42);
  std::vector<double> obs(10);
  env.step(std::vector<double>(10, 1.0), obs);
  EXPECT_EQ(reset_env(env, 42), std::vector<double>(a.begin(), a.begin() + 10));
}

TEST(QuadraticEnv, TruncatesExactlyAtTheHorizonAndNeverTerminates) {
  QuadraticEnv env(spec_of("Quadratic-m4-k2"));
  std::vector<double> obs(4);
  const std::vector<double> action(4, 0.1);
  for (int episode = 0; episode < 2; ++episode) {
    reset_env(env, static_cast<std::uint64_t>(episode));
    for (int t = 1; t <= 200; ++t) {
      const auto result = env.step(action, obs);
      EXPECT_FALSE(result.terminated) << t;
      EXPECT_EQ(result.truncated, t == 200) << t;
      EXPECT_EQ(env.elapsed_steps(), t);
    }
    expect_error([&] { env.step(action, obs); }, {"Quadratic-m4-k2", "reset"});
  }
  QuadraticEnv short_env(spec_of("Quadratic-m4-k2", {{"horizon", "3"}}));
  reset_env(short_env, 0);
  EXPECT_FALSE(short_env.step(action, obs).truncated);
  EXPECT_FALSE(short_env.step(action, obs).truncated);
  EXPECT_TRUE(short_env.step(action, obs).truncated);
}

TEST(QuadraticEnv, StepBeforeResetIsAnError) {
  QuadraticEnv env(spec_of("Quadratic-m4-k2"));
  std::vector<double> obs(4);
  expect_error([&] { env.step(std::vector<double>(4, 0.0), obs); }, {"Quadratic-m4-k2", "reset"});
}

TEST(QuadraticEnv, RewardUsesTheClippedAction) {
  QuadraticEnv env(spec_of("Quadratic-m4-k2"));
  reset_env(env, 9);
  std::vector<double> obs(4);
  std::vector<double> action = {7.0, -0.3, 0.2, -9.0};
  const VectorD s = env.state();
  VectorD clipped(4);
  clipped << 5.0, -0.3, 0.2, -5.0;
  VectorD raw(4);
  raw << 7.0, -0.3, 0.2, -9.0;
  const double reward = env.step(action, obs).reward;
  EXPECT_EQ(reward, env.task().reward(s, clipped));
  EXPECT_NE(reward, env.task().reward(s, raw));

  // Zero-state variant: s = 0 and a* = 0, so a = 0 is optimal.
  QuadraticEnv zero(spec_of("Quadratic-m4-k2", {{"state", "zero"}}));
  EXPECT_EQ(reset_env(zero, 1), std::vector<double>(4, 0.0));
  EXPECT_EQ(zero.step(std::vector<double>(4, 0.0), obs).reward, 0.0);
  EXPECT_EQ(obs, std::vector<double>(4, 0.0));
  EXPECT_LT(zero.step(std::vector<double>(4, 0.5), obs).reward, 0.0);
}

TEST(QuadraticEnv, BadActionsAreErrors) {
  QuadraticEnv env(spec_of("Quadratic-m4-k2"));
  reset_env(env, 0);
  std::vector<double> obs(4);
  expect_error([&] { env.step(std::vector<double>(3, 0.0), obs); },
               {"Quadratic-m4-k2", "action has 3 values, expected 4"});
  expect_error([&] { env.step(std::vector<double>(5, 0.0), obs); },
               {"Quadratic-m4-k2", "action has 5 values, expected 4"});
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  expect_error(
      [&] {
        env.step(std::vector<double>{0.0, 0.0, nan, 0.0}, obs);
      },
      {"Quadratic-m4-k2", "action[2]", "not finite", "nan"});
  expect_error(
      [&] {
        env.step(std::vector<double>{inf, 0.0, 0.0, 0.0}, obs);
      },
      {"Quadratic-m4-k2", "action[0]", "not finite", "inf"});
  expect_error(
      [&] {
        env.step(std::vector<double>{0.0, 0.0, 0.0, -inf}, obs);
      },
      {"action[3]", "not finite", "inf"});
  // A rejected action does not advance the episode.
  EXPECT_EQ(env.elapsed_steps(), 0);
  env.step(std::vector<double>(4, 0.0), obs);
  EXPECT_EQ(env.elapsed_steps(), 1);
}

}  // namespace
