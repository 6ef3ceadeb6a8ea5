// Tests for posa::policy::GaussianPolicyT: densities against brute-force
// multivariate normals, the factor's block structure, sampling statistics,
// entropy and KL in closed form, every gradient path against central finite
// differences, partition changes and checkpoints.
//
// Numerics run in double; one test compares float with double.

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <string>
#include <vector>

#include "error_matchers.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/io/bytes.hpp"
#include "posa/nn/mlp.hpp"
#include "posa/partition/partition.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace {

using posa::Index;
using posa::MatrixD;
using posa::Partition;
using posa::Rng;
using posa::VectorD;
using posa::policy::Covariance;
using posa::policy::GaussianPolicyConfig;
using Policy = posa::policy::GaussianPolicyT<double>;
using PolicyF = posa::policy::GaussianPolicyT<float>;
using RowVecD = Policy::RowVec;

constexpr double kPi = std::numbers::pi;

using posa::testing::error_message;
using posa::testing::expect_error;

GaussianPolicyConfig make_config(Index obs_dim, Index act_dim, Covariance cov) {
  GaussianPolicyConfig cfg;
  cfg.obs_dim = obs_dim;
  cfg.act_dim = act_dim;
  cfg.hidden = {6, 5};
  cfg.activation = posa::nn::Activation::kTanh;
  cfg.covariance = cov;
  cfg.init_log_std = -0.3;
  return cfg;
}

MatrixD random_matrix(Index rows, Index cols, Rng& rng, double scale = 1.0) {
  MatrixD m(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) m(i, j) = scale * rng.normal();
  return m;
}

// Non-trivial parameters: perturbed mean network, random log-stds on the
// diagonal and random free off-diagonal entries. Non-free entries stay zero.
void randomize(Policy& p, Rng& rng) {
  const Index net = p.mean_network().num_params();
  for (Index i = 0; i < net; ++i) p.params()[i] += 0.4 * rng.normal();
  MatrixD c = p.cov_matrix();
  const Index m = p.act_dim();
  for (Index j = 0; j < m; ++j)
    for (Index i = 0; i < m; ++i) {
      if (i == j) {
        c(i, i) = rng.uniform(-0.8, 0.5);
      } else if (p.is_free(i, j)) {
        c(i, j) = 0.6 * rng.normal();
      }
    }
  p.set_cov_matrix(c);
}

Policy make_policy(Index obs_dim, Index act_dim, Covariance cov, const std::string& partition,
                   std::uint64_t seed) {
  Policy p(make_config(obs_dim, act_dim, cov),
           Partition::parse(static_cast<int>(act_dim), partition));
  Rng rng(seed);
  p.init(rng);
  randomize(p, rng);
  return p;
}

// log N(r; 0, sigma), brute force with an explicit inverse and determinant.
double mvn_log_density(const VectorD& r, const MatrixD& sigma) {
  const auto n = static_cast<double>(r.size());
  const MatrixD inv = sigma.inverse();
  const double det = sigma.determinant();
  EXPECT_GT(det, 0.0);
  return -0.5 * r.dot(inv * r) - 0.5 * std::log(det) - 0.5 * n * std::log(2.0 * kPi);
}

std::vector<Index> to_index(const std::vector<int>& dims) {
  return std::vector<Index>(dims.begin(), dims.end());
}

// Independent forward pass of the mean network through its weight/bias views.
MatrixD manual_mean(const Policy& p, const MatrixD& obs) {
  const auto& net = p.mean_network();
  MatrixD h = obs;
  for (Index l = 0; l < net.num_layers(); ++l) {
    MatrixD next = net.weight(p.params().data(), l) * h;
    next.colwise() += net.bias(p.params().data(), l);
    if (l + 1 < net.num_layers()) next = next.array().tanh().matrix();
    h = next;
  }
  return h;
}

struct Case {
  Covariance cov;
  int m;
  std::string partition;
};

const std::vector<Case>& density_cases() {
  static const std::vector<Case> cases = {
      {Covariance::kDiag, 7, "0,5,6|1,3|2,4"},
      {Covariance::kBlock, 7, "0,5,6|1,3|2,4"},
      {Covariance::kBlock, 7, "0,6|1,5|2,4|3"},
      {Covariance::kBlock, 5, "0,1,2,3,4"},
      {Covariance::kBlock, 4, "0|1|2|3"},
      {Covariance::kDiag, 4, "0,1,2,3"},
      {Covariance::kBlock, 6, "0,2,4|1,3,5"},
      // A block of 17 dims, past the size up to which the triangular
      // solves are the policy's own loops instead of Eigen's kernels.
      {Covariance::kBlock, 20, "0,1,2,4,5,6,7,8,9,10,11,13,14,15,16,18,19|3,12|17"},
  };
  return cases;
}

std::string describe(const Case& c) {
  return std::string(posa::policy::covariance_name(c.cov)) + " m=" + std::to_string(c.m) + " " +
         c.partition;
}

// ---------------------------------------------------------------- construction

TEST(GaussianPolicyTest, CovarianceNames) {
  EXPECT_EQ(posa::policy::parse_covariance("diag"), Covariance::kDiag);
  EXPECT_EQ(posa::policy::parse_covariance("block"), Covariance::kBlock);
  EXPECT_STREQ(posa::policy::covariance_name(Covariance::kDiag), "diag");
  EXPECT_STREQ(posa::policy::covariance_name(Covariance::kBlock), "block");
  expect_error([] { (void)posa::policy::parse_covariance("full"); },
               {"'full'", "allowed", "diag", "block"});
}

TEST(GaussianPolicyTest, RejectsPartitionOfWrongSize) {
  expect_error(
      [] { Policy p(make_config(3, 4, Covariance::kBlock), Partition::parse(3, "0,1|2")); },
      {"covers 3 dims", "action has 4"});
  expect_error([] { Policy p(make_config(3, 2, Covariance::kDiag), Partition::singletons(5)); },
               {"covers 5 dims", "action has 2"});
}

TEST(GaussianPolicyTest, InitAndLayout) {
  Policy p(make_config(3, 5, Covariance::kBlock), Partition::parse(5, "0,3|1,2,4"));
  // The mean network, 5 log-stds, and the 1 + 3 free entries of the blocks.
  const Index net = p.mean_network().num_params();
  EXPECT_EQ(p.num_params(), net + 5 + 4);
  EXPECT_EQ(p.mean_network().input_size(), 3);
  EXPECT_EQ(p.mean_network().output_size(), 5);
  Rng rng(3);
  p.init(rng);
  const MatrixD c = p.cov_matrix();
  for (Index j = 0; j < 5; ++j)
    for (Index i = 0; i < 5; ++i) EXPECT_EQ(c(i, j), i == j ? -0.3 : 0.0) << i << "," << j;
  // [net | log L_ii | block 0,3: (3,0) | block 1,2,4: (2,1), (4,1), (4,2)].
  for (Index i = 0; i < 5; ++i) EXPECT_EQ(p.param_index(i, i), net + i);
  EXPECT_EQ(p.param_index(3, 0), net + 5);
  EXPECT_EQ(p.param_index(2, 1), net + 6);
  EXPECT_EQ(p.param_index(4, 1), net + 7);
  EXPECT_EQ(p.param_index(4, 2), net + 8);
  EXPECT_EQ(p.param_index(0, 3), -1);
  EXPECT_EQ(p.param_index(1, 0), -1);
  p.params()[net + 8] = 1.25;
  EXPECT_EQ(p.cov_matrix()(4, 2), 1.25);
  EXPECT_EQ(p.factor()(4, 2), 1.25);
  expect_error([&] { (void)p.param_index(5, 0); }, {"(5, 0)", "outside 5x5"});
  // is_free: strictly below the diagonal and inside one block, block covariance only.
  const Partition& part = p.partition();
  for (Index i = 0; i < 5; ++i)
    for (Index j = 0; j < 5; ++j)
      EXPECT_EQ(p.is_free(i, j), i > j && part.same_block(static_cast<int>(i), static_cast<int>(j)))
          << i << "," << j;
  Policy d(make_config(3, 5, Covariance::kDiag), Partition::parse(5, "0,3|1,2,4"));
  for (Index i = 0; i < 5; ++i)
    for (Index j = 0; j < 5; ++j) EXPECT_FALSE(d.is_free(i, j));
}

// ---------------------------------------------------------------- factor

TEST(GaussianPolicyTest, FactorIsBlockLowerTriangular) {
  for (const Case& cs : density_cases()) {
    SCOPED_TRACE(describe(cs));
    Policy p = make_policy(3, cs.m, cs.cov, cs.partition, 11);
    // Garbage in the entries that are not free is not read.
    MatrixD garbage = p.cov_matrix();
    for (Index j = 0; j < cs.m; ++j)
      for (Index i = 0; i < cs.m; ++i)
        if (i != j && !p.is_free(i, j)) garbage(i, j) = 3.0 + static_cast<double>(i + j);
    const VectorD before = p.params();
    p.set_cov_matrix(garbage);
    EXPECT_EQ(p.params(), before);
    const MatrixD c = p.cov_matrix();
    const MatrixD l = p.factor();
    MatrixD l2;
    p.factor(l2);
    EXPECT_EQ(l, l2);
    ASSERT_EQ(l.rows(), cs.m);
    ASSERT_EQ(l.cols(), cs.m);
    int nonzero_off_diagonal = 0;
    for (Index j = 0; j < cs.m; ++j)
      for (Index i = 0; i < cs.m; ++i) {
        const bool same = p.partition().same_block(static_cast<int>(i), static_cast<int>(j));
        if (i == j) {
          EXPECT_DOUBLE_EQ(l(i, i), std::exp(c(i, i)));
        } else if (i < j || !same || cs.cov == Covariance::kDiag) {
          EXPECT_EQ(l(i, j), 0.0) << i << "," << j;
          EXPECT_FALSE(p.is_free(i, j));
        } else {
          EXPECT_TRUE(p.is_free(i, j));
          EXPECT_EQ(l(i, j), c(i, j)) << i << "," << j;
          nonzero_off_diagonal += l(i, j) != 0.0;
        }
      }
    if (cs.cov == Covariance::kBlock && cs.partition.find(',') != std::string::npos) {
      EXPECT_GT(nonzero_off_diagonal, 0);
    }
  }
}

// ---------------------------------------------------------------- densities

TEST(GaussianPolicyTest, MeanMatchesManualForward) {
  Policy p = make_policy(4, 3, Covariance::kBlock, "0,2|1", 5);
  Rng rng(6);
  const MatrixD obs = random_matrix(4, 7, rng);
  Policy::Workspace ws;
  const MatrixD mu = p.mean(obs, ws);
  const MatrixD expected = manual_mean(p, obs);
  EXPECT_LT((mu - expected).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_GT(mu.cwiseAbs().maxCoeff(), 0.05);  // the perturbation makes the mean non-trivial
  expect_error([&] { (void)p.mean(random_matrix(3, 2, rng), ws); }, {"3 rows", "expected 4"});
}

TEST(GaussianPolicyTest, BlockLogProbMatchesBruteForce) {
  for (const Case& cs : density_cases()) {
    SCOPED_TRACE(describe(cs));
    Policy p = make_policy(3, cs.m, cs.cov, cs.partition, 21);
    const MatrixD l = p.factor();
    const MatrixD sigma = l * l.transpose();
    Rng rng(22);
    Policy::Workspace ws;  // reused across batch sizes
    for (Index batch : {Index{1}, Index{6}, Index{2}}) {
      SCOPED_TRACE("batch " + std::to_string(batch));
      const MatrixD obs = random_matrix(3, batch, rng);
      const MatrixD mu = manual_mean(p, obs);
      const MatrixD act = mu + random_matrix(cs.m, batch, rng, 1.3);
      MatrixD blocks;
      p.log_prob_blocks(obs, act, blocks, ws);
      const int k_count = p.partition().num_blocks();
      ASSERT_EQ(blocks.rows(), k_count);
      ASSERT_EQ(blocks.cols(), batch);
      RowVecD joint;
      p.log_prob(obs, act, joint, ws);
      ASSERT_EQ(joint.cols(), batch);
      for (Index b = 0; b < batch; ++b) {
        const VectorD r = act.col(b) - mu.col(b);
        double sum = 0.0;
        for (int k = 0; k < k_count; ++k) {
          const auto dims = to_index(p.partition().block(k));
          const VectorD rk = r(dims);
          const MatrixD sk = sigma(dims, dims);
          const double expected = mvn_log_density(rk, sk);
          EXPECT_NEAR(blocks(k, b), expected, 1e-9 * (1.0 + std::abs(expected))) << "block " << k;
          sum += blocks(k, b);
        }
        EXPECT_NEAR(joint(0, b), sum, 1e-12 * (1.0 + std::abs(sum)));
        const double full = mvn_log_density(r, sigma);
        EXPECT_NEAR(joint(0, b), full, 1e-9 * (1.0 + std::abs(full)));
      }
    }
  }
}

TEST(GaussianPolicyTest, LogProbRejectsBadActionShape) {
  Policy p = make_policy(3, 4, Covariance::kBlock, "0,1|2,3", 1);
  Rng rng(2);
  Policy::Workspace ws;
  MatrixD out;
  expect_error(
      [&] { p.log_prob_blocks(random_matrix(3, 2, rng), random_matrix(3, 2, rng), out, ws); },
      {"3x2", "expected 4x2"});
  expect_error(
      [&] { p.log_prob_blocks(random_matrix(3, 2, rng), random_matrix(4, 5, rng), out, ws); },
      {"4x5", "expected 4x2"});
}

// ---------------------------------------------------------------- sampling

// 100k draws at one fixed state, for each covariance kind. With N draws,
// sample covariance entry S_ij has standard error
// sqrt((Sigma_ii Sigma_jj + Sigma_ij^2) / N) and sample mean i has
// sqrt(Sigma_ii / N); the test allows 5 standard errors.
TEST(GaussianPolicyTest, SampleMomentsMatch) {
  constexpr Index kDraws = 100000;
  for (Covariance cov : {Covariance::kBlock, Covariance::kDiag}) {
    SCOPED_TRACE(posa::policy::covariance_name(cov));
    Policy p = make_policy(3, 5, cov, "0,3|1,4|2", 31);
    const MatrixD l = p.factor();
    const MatrixD sigma = l * l.transpose();
    Rng rng(32);
    const VectorD state = random_matrix(3, 1, rng);
    const MatrixD obs = state.replicate(1, kDraws);
    const VectorD mu = manual_mean(p, state);
    Policy::Workspace ws;
    MatrixD action;
    MatrixD xi;
    Rng sampler(33);
    p.sample(obs, sampler, action, xi, ws);
    ASSERT_EQ(action.rows(), 5);
    ASSERT_EQ(action.cols(), kDraws);
    const VectorD mean = action.rowwise().mean();
    const MatrixD d = action.colwise() - mu;
    const MatrixD s = d * d.transpose() / static_cast<double>(kDraws);
    const auto n = static_cast<double>(kDraws);
    for (Index i = 0; i < 5; ++i) {
      EXPECT_NEAR(mean(i), mu(i), 5.0 * std::sqrt(sigma(i, i) / n)) << i;
      for (Index j = 0; j < 5; ++j) {
        const double se = std::sqrt((sigma(i, i) * sigma(j, j) + sigma(i, j) * sigma(i, j)) / n);
        EXPECT_NEAR(s(i, j), sigma(i, j), 5.0 * se) << i << "," << j;
      }
    }
    if (cov == Covariance::kBlock) {
      // The within-block correlation is clearly non-zero and reproduced.
      EXPECT_GT(std::abs(sigma(3, 0)), 0.05);
    }
  }
}

TEST(GaussianPolicyTest, SampleIsMeanPlusFactorTimesXi) {
  Policy p = make_policy(3, 7, Covariance::kBlock, "0,5,6|1,3|2,4", 41);
  Rng rng(42);
  const MatrixD obs = random_matrix(3, 9, rng);
  Policy::Workspace ws;
  MatrixD action;
  MatrixD xi;
  Rng sampler(43);
  p.sample(obs, sampler, action, xi, ws);
  ASSERT_EQ(xi.rows(), 7);
  ASSERT_EQ(xi.cols(), 9);
  const MatrixD expected = manual_mean(p, obs) + p.factor() * xi;
  EXPECT_LT((action - expected).cwiseAbs().maxCoeff(), 1e-12);
  // xi is drawn from the generator column by column.
  Rng replay(43);
  for (Index b = 0; b < 9; ++b)
    for (Index i = 0; i < 7; ++i) EXPECT_EQ(xi(i, b), replay.normal()) << i << "," << b;
  // The whitened residual of the sample is xi itself.
  MatrixD blocks;
  p.log_prob_blocks(obs, action, blocks, ws);
  EXPECT_LT((ws.z - xi).cwiseAbs().maxCoeff(), 1e-10);
}

TEST(GaussianPolicyTest, SampleGivesTheLogDensitiesOfItsDraws) {
  // The log-densities read off xi against log_prob_blocks() of the drawn
  // actions, for small blocks, a block of 17 dims and the diagonal factor;
  // the draws themselves are those of sample() without them.
  for (const Case& cs : density_cases()) {
    SCOPED_TRACE(describe(cs));
    Policy p = make_policy(3, cs.m, cs.cov, cs.partition, 46);
    Rng rng(47);
    const MatrixD obs = random_matrix(3, 5, rng);
    Policy::Workspace ws;
    MatrixD action, xi, logp, plain_action, plain_xi, expected;
    Rng a(48), b(48);
    p.sample(obs, a, action, xi, logp, ws);
    p.sample(obs, b, plain_action, plain_xi, ws);
    EXPECT_EQ(action, plain_action);
    EXPECT_EQ(xi, plain_xi);
    p.log_prob_blocks(obs, action, expected, ws);
    ASSERT_EQ(logp.rows(), p.partition().num_blocks());
    ASSERT_EQ(logp.cols(), 5);
    EXPECT_LT((logp - expected).cwiseAbs().maxCoeff(), 1e-9);
  }
}

TEST(GaussianPolicyTest, AddFactorTimesIsTheDenseFactorProduct) {
  // Non-contiguous blocks, one of 17 dims, and the diagonal factor: the
  // block-by-block product against the m x m factor times xi.
  for (const Covariance cov : {Covariance::kBlock, Covariance::kDiag}) {
    SCOPED_TRACE(posa::policy::covariance_name(cov));
    Policy p = make_policy(3, 20, cov, "0,1,2,4,5,6,7,8,9,10,11,13,14,15,16,18,19|3,12|17", 44);
    Rng rng(45);
    const MatrixD xi = random_matrix(20, 6, rng);
    const MatrixD start = random_matrix(20, 6, rng);
    MatrixD out = start;
    Policy::Workspace ws;
    p.add_factor_times(xi, out, ws);
    EXPECT_LT((out - (start + p.factor() * xi)).cwiseAbs().maxCoeff(), 1e-12);
    MatrixD wrong(19, 6);
    expect_error([&] { p.add_factor_times(xi, wrong, ws); }, {"act_dim x batch"});
  }
}

TEST(GaussianPolicyTest, SamplingIsDeterministicPerSeed) {
  Policy p = make_policy(3, 4, Covariance::kBlock, "0,2|1,3", 51);
  Rng rng(52);
  const MatrixD obs = random_matrix(3, 6, rng);
  Policy::Workspace ws;
  MatrixD a1, a2, a3, x1, x2, x3;
  Rng s1(7), s2(7), s3(8);
  p.sample(obs, s1, a1, x1, ws);
  p.sample(obs, s2, a2, x2, ws);
  p.sample(obs, s3, a3, x3, ws);
  EXPECT_EQ(a1, a2);
  EXPECT_EQ(x1, x2);
  EXPECT_GT((a1 - a3).cwiseAbs().maxCoeff(), 1e-3);
  // The generator advances: a second draw from s1 differs from the first.
  MatrixD a4, x4;
  p.sample(obs, s1, a4, x4, ws);
  EXPECT_GT((a1 - a4).cwiseAbs().maxCoeff(), 1e-3);
}

// ---------------------------------------------------------------- entropy and KL

TEST(GaussianPolicyTest, EntropyMatchesClosedForm) {
  for (const Case& cs : density_cases()) {
    SCOPED_TRACE(describe(cs));
    Policy p = make_policy(3, cs.m, cs.cov, cs.partition, 61);
    const MatrixD l = p.factor();
    const MatrixD sigma = l * l.transpose();
    const double expected = 0.5 * std::log((2.0 * kPi * std::exp(1.0) * sigma).determinant());
    EXPECT_NEAR(p.entropy(), expected, 1e-10);
  }
}

// KL(N(m0, S0) || N(m1, S1)) with full matrices.
double kl_reference(const VectorD& m0, const MatrixD& s0, const VectorD& m1, const MatrixD& s1) {
  const MatrixD inv1 = s1.inverse();
  const VectorD d = m1 - m0;
  const auto n = static_cast<double>(m0.size());
  return 0.5 * ((inv1 * s0).trace() + d.dot(inv1 * d) - n + std::log(s1.determinant()) -
                std::log(s0.determinant()));
}

TEST(GaussianPolicyTest, KlMatchesClosedForm) {
  struct Pair {
    Covariance cov;
    int m;
    std::string old_partition;
    std::string new_partition;
  };
  const std::vector<Pair> pairs = {
      {Covariance::kBlock, 7, "0,5,6|1,3|2,4", "0,5,6|1,3|2,4"},
      {Covariance::kBlock, 7, "0,5,6|1,3|2,4", "0,1|2,3,6|4,5"},
      {Covariance::kDiag, 7, "0,5,6|1,3|2,4", "0,5,6|1,3|2,4"},
      {Covariance::kBlock, 4, "0,1,2,3", "0|1|2|3"},
  };
  for (const Pair& pr : pairs) {
    SCOPED_TRACE(pr.old_partition + " -> " + pr.new_partition);
    Policy old_p = make_policy(3, pr.m, pr.cov, pr.old_partition, 71);
    Policy new_p = make_policy(3, pr.m, pr.cov, pr.new_partition, 72);
    Rng rng(73);
    const MatrixD obs = random_matrix(3, 5, rng);
    Policy::Workspace ws_old, ws_new;
    const MatrixD mu_old = old_p.mean(obs, ws_old);
    const MatrixD mu_new = new_p.mean(obs, ws_new);
    const MatrixD l_old = old_p.factor();
    const MatrixD l_new = new_p.factor();
    RowVecD kl, kl_back, kl_self;
    Policy::kl(mu_old, l_old, mu_new, l_new, kl);
    Policy::kl(mu_new, l_new, mu_old, l_old, kl_back);
    Policy::kl(mu_old, l_old, mu_old, l_old, kl_self);
    ASSERT_EQ(kl.cols(), 5);
    const MatrixD s_old = l_old * l_old.transpose();
    const MatrixD s_new = l_new * l_new.transpose();
    double asymmetry = 0.0;
    for (Index b = 0; b < 5; ++b) {
      const double expected = kl_reference(mu_old.col(b), s_old, mu_new.col(b), s_new);
      const double expected_back = kl_reference(mu_new.col(b), s_new, mu_old.col(b), s_old);
      EXPECT_NEAR(kl(0, b), expected, 1e-9 * (1.0 + expected));
      EXPECT_NEAR(kl_back(0, b), expected_back, 1e-9 * (1.0 + expected_back));
      EXPECT_GT(kl(0, b), 0.0);
      EXPECT_NEAR(kl_self(0, b), 0.0, 1e-12);
      asymmetry = std::max(asymmetry, std::abs(kl(0, b) - kl_back(0, b)));
    }
    EXPECT_GT(asymmetry, 1e-3);
  }
}

TEST(GaussianPolicyTest, KlIsNonNegativeForNearbyPolicies) {
  Rng rng(81);
  const MatrixD obs = random_matrix(3, 4, rng);
  for (int trial = 0; trial < 20; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    Policy a = make_policy(3, 5, Covariance::kBlock, "0,2,4|1,3", 100 + trial);
    Policy b = a;
    const double scale = std::pow(10.0, -(trial % 5));  // from 1 down to 1e-4
    for (Index i = 0; i < b.num_params(); ++i) b.params()[i] += scale * 0.1 * rng.normal();
    Policy::Workspace wa, wb;
    const MatrixD ma = a.mean(obs, wa);
    const MatrixD mb = b.mean(obs, wb);
    RowVecD kl;
    Policy::kl(ma, a.factor(), mb, b.factor(), kl);
    for (Index c = 0; c < kl.cols(); ++c) {
      EXPECT_GE(kl(0, c), 0.0);
      const double expected = kl_reference(ma.col(c), a.factor() * a.factor().transpose(),
                                           mb.col(c), b.factor() * b.factor().transpose());
      EXPECT_NEAR(kl(0, c), expected, 1e-9 * (1.0 + expected));
    }
  }
}

// ---------------------------------------------------------------- gradients

struct Objective {
  const MatrixD* obs = nullptr;
  const MatrixD* action = nullptr;  // for the log-prob term
  const MatrixD* g = nullptr;       // K x batch, log-prob upstream
  const MatrixD* r = nullptr;       // act_dim x batch, reparam upstream
  const MatrixD* xi = nullptr;
  double entropy = 0.0;

  // J evaluated with forward passes only.
  [[nodiscard]] double value(const Policy& p) const {
    Policy::Workspace ws;
    double j = 0.0;
    if (g != nullptr) {
      MatrixD blocks;
      p.log_prob_blocks(*obs, *action, blocks, ws);
      j += g->cwiseProduct(blocks).sum();
    }
    if (r != nullptr) {
      const MatrixD a = p.mean(*obs, ws) + p.factor() * *xi;
      j += r->cwiseProduct(a).sum();
    }
    return j + entropy * p.entropy();
  }

  // backward() added onto `grad`.
  void accumulate(const Policy& p, VectorD& grad) const {
    Policy::Workspace ws;
    if (g != nullptr) {
      MatrixD blocks;
      p.log_prob_blocks(*obs, *action, blocks, ws);
    } else {
      (void)p.mean(*obs, ws);
    }
    Policy::Upstream up;
    up.log_prob = g;
    up.reparam = r;
    up.xi = xi;
    up.entropy = entropy;
    p.backward(*obs, ws, up, grad.data());
  }
};

// An objective with every term but the entropy: the log-probabilities of
// `action` weighted by g, and the reparameterised action mu + L xi
// weighted by r.
Objective all_terms(const MatrixD& obs, const MatrixD& action, const MatrixD& g, const MatrixD& r,
                    const MatrixD& xi) {
  Objective obj;
  obj.obs = &obs;
  obj.action = &action;
  obj.g = &g;
  obj.r = &r;
  obj.xi = &xi;
  return obj;
}

VectorD finite_difference(Policy p, const Objective& obj) {
  constexpr double kStep = 1e-5;
  VectorD fd(p.num_params());
  for (Index i = 0; i < p.num_params(); ++i) {
    const double saved = p.params()[i];
    p.params()[i] = saved + kStep;
    const double plus = obj.value(p);
    p.params()[i] = saved - kStep;
    const double minus = obj.value(p);
    p.params()[i] = saved;
    fd[i] = (plus - minus) / (2.0 * kStep);
  }
  return fd;
}

// Compares backward() with finite differences over every parameter (the
// covariance's are exactly its diagonal and free entries) and checks that
// backward accumulates.
void check_gradient(const Policy& p, const Objective& obj) {
  const Index n = p.num_params();
  const Index net = p.mean_network().num_params();
  std::vector<std::string> where(static_cast<size_t>(n));
  for (Index i = 0; i < net; ++i) where[static_cast<size_t>(i)] = "net param " + std::to_string(i);
  Index cov_params = 0;
  for (Index j = 0; j < p.act_dim(); ++j)
    for (Index i = 0; i < p.act_dim(); ++i)
      if (const Index q = p.param_index(i, j); q >= 0) {
        where[static_cast<size_t>(q)] = "C(" + std::to_string(i) + "," + std::to_string(j) + ")";
        ++cov_params;
      }
  ASSERT_EQ(net + cov_params, n);
  Rng rng(999);
  const VectorD offset = random_matrix(n, 1, rng);
  VectorD grad = offset;
  obj.accumulate(p, grad);
  grad -= offset;
  const VectorD fd = finite_difference(p, obj);
  for (Index i = 0; i < n; ++i)
    EXPECT_NEAR(grad[i], fd[i], 1e-6 * (1.0 + std::abs(fd[i]))) << where[static_cast<size_t>(i)];
  // Not a vacuous comparison: both parts of the parameter vector move J.
  EXPECT_GT(grad.head(net).cwiseAbs().maxCoeff(), 1e-4);
  if (obj.g != nullptr || obj.r != nullptr || obj.entropy != 0.0) {
    EXPECT_GT(grad.tail(n - net).cwiseAbs().maxCoeff(), 1e-4);
  }
  // A second backward adds the same gradient again.
  VectorD twice = offset;
  obj.accumulate(p, twice);
  obj.accumulate(p, twice);
  EXPECT_LT(((twice - offset) - 2.0 * grad).cwiseAbs().maxCoeff(), 1e-10);
}

struct GradCase {
  Covariance cov;
  std::string partition;
  Index batch;
  Index m = 7;
};

const std::vector<GradCase>& gradient_cases() {
  static const std::vector<GradCase> cases = {
      {Covariance::kBlock, "0,5,6|1,3|2,4", 1},
      {Covariance::kBlock, "0,5,6|1,3|2,4", 5},
      {Covariance::kDiag, "0,5,6|1,3|2,4", 1},
      {Covariance::kDiag, "0,5,6|1,3|2,4", 5},
      {Covariance::kBlock, "0,1,2,3,4,5,6", 3},
      {Covariance::kBlock, "0,6|1,5|2,4|3", 4},
      // A block of 17 dims, past the size from which the factor's gradient
      // comes from one matrix product instead of row dot products.
      {Covariance::kBlock, "0,1,2,4,5,6,7,8,9,10,11,13,14,15,16,18,19|3,12|17", 3, 20},
  };
  return cases;
}

enum class Path { kLogProb, kReparam, kEntropy, kAll };

void run_gradient_cases(Path path) {
  for (const GradCase& gc : gradient_cases()) {
    SCOPED_TRACE(std::string(posa::policy::covariance_name(gc.cov)) + " " + gc.partition +
                 " batch " + std::to_string(gc.batch));
    const Policy p = make_policy(3, gc.m, gc.cov, gc.partition, 201);
    Rng rng(202);
    const MatrixD obs = random_matrix(3, gc.batch, rng);
    const MatrixD action = manual_mean(p, obs) + random_matrix(gc.m, gc.batch, rng);
    const MatrixD g = random_matrix(p.partition().num_blocks(), gc.batch, rng);
    const MatrixD r = random_matrix(gc.m, gc.batch, rng);
    const MatrixD xi = random_matrix(gc.m, gc.batch, rng);
    Objective obj;
    obj.obs = &obs;
    if (path == Path::kLogProb || path == Path::kAll) {
      obj.action = &action;
      obj.g = &g;
    }
    if (path == Path::kReparam || path == Path::kAll) {
      obj.r = &r;
      obj.xi = &xi;
    }
    if (path == Path::kEntropy || path == Path::kAll) obj.entropy = -0.7;
    if (path == Path::kEntropy) {
      // The entropy gradient is exactly the coefficient on each log L_ii and
      // nothing else; add a reparam term so the network part is not empty.
      obj.r = &r;
      obj.xi = &xi;
      Objective only_r = obj;
      only_r.entropy = 0.0;
      VectorD with_h = VectorD::Zero(p.num_params());
      VectorD without_h = VectorD::Zero(p.num_params());
      obj.accumulate(p, with_h);
      only_r.accumulate(p, without_h);
      const VectorD diff = with_h - without_h;
      const Index net = p.mean_network().num_params();
      for (Index i = 0; i < p.num_params(); ++i) {
        const bool diagonal = i >= net && i < net + gc.m;
        EXPECT_NEAR(diff[i], diagonal ? -0.7 : 0.0, 1e-12) << i;
      }
    }
    check_gradient(p, obj);
  }
}

TEST(GaussianPolicyTest, GradientLogProbPath) {
  run_gradient_cases(Path::kLogProb);
}
TEST(GaussianPolicyTest, GradientReparamPath) {
  run_gradient_cases(Path::kReparam);
}
TEST(GaussianPolicyTest, GradientEntropyCoefficient) {
  run_gradient_cases(Path::kEntropy);
}
TEST(GaussianPolicyTest, GradientAllPathsTogether) {
  run_gradient_cases(Path::kAll);
}

// ------------------------------------------------------- factored mean network

// Two factors over 6 observation dims (dim 4 in neither) and 4 action
// dims, hidden layers of 5 and 4 units (groups of 3 + 2 and 2 + 2).
GaussianPolicyConfig factored_config() {
  GaussianPolicyConfig cfg = make_config(6, 4, Covariance::kDiag);
  cfg.mean_factors = {{.obs = {0, 2, 5}, .act = {1, 3}}, {.obs = {1, 3}, .act = {0, 2}}};
  return cfg;
}

Policy factored_policy(std::uint64_t seed) {
  Policy p(factored_config(), Partition::parse(4, "1,3|0,2"));
  Rng rng(seed);
  p.init(rng);
  return p;
}

// Each factor's means move with its own observation dims and with no
// other: the change is exactly zero, not merely small.
TEST(GaussianPolicyTest, FactoredMeanSeesOnlyItsOwnObservation) {
  Policy p = factored_policy(31);
  Rng rng(32);
  randomize(p, rng);
  p.params().head(p.mean_network().num_params()).array() *= p.mean_mask().array();
  const MatrixD obs = random_matrix(6, 3, rng);
  Policy::Workspace ws;
  const MatrixD base = p.mean(obs, ws);
  const std::vector<std::vector<Index>> moves = {{1, 3}, {0, 2}, {1, 3}, {0, 2}, {}, {1, 3}};
  for (Index j = 0; j < 6; ++j) {
    MatrixD shifted = obs;
    shifted.row(j).array() += 0.5;
    const MatrixD diff = p.mean(shifted, ws) - base;
    for (Index a = 0; a < 4; ++a) {
      const auto& own = moves[static_cast<std::size_t>(j)];
      const bool sees = std::find(own.begin(), own.end(), a) != own.end();
      if (sees) {
        EXPECT_GT(diff.row(a).cwiseAbs().maxCoeff(), 1e-6) << "obs " << j << " act " << a;
      } else {
        EXPECT_EQ(diff.row(a).cwiseAbs().maxCoeff(), 0.0) << "obs " << j << " act " << a;
      }
    }
  }
}

// init() masks the dense orthogonal init and gives every row back its norm.
TEST(GaussianPolicyTest, FactoredInitIsTheMaskedDenseInitWithItsRowNorms) {
  const Policy p = factored_policy(41);
  GaussianPolicyConfig dense_cfg = factored_config();
  dense_cfg.mean_factors.clear();
  Policy dense(dense_cfg, Partition::parse(4, "1,3|0,2"));
  Rng rng(41);
  dense.init(rng);
  const auto& net = p.mean_network();
  for (Index l = 0; l < net.num_layers(); ++l) {
    const auto w = net.weight(p.params().data(), l);
    const auto d = net.weight(dense.params().data(), l);
    const auto m = net.weight(p.mean_mask().data(), l);
    EXPECT_GT((m.array() == 0.0).count(), 0) << "layer " << l;
    for (Index i = 0; i < w.rows(); ++i) {
      EXPECT_NEAR(w.row(i).norm(), d.row(i).norm(), 1e-12) << "layer " << l << " row " << i;
      for (Index j = 0; j < w.cols(); ++j) {
        if (m(i, j) == 0.0) {
          EXPECT_EQ(w(i, j), 0.0);
        } else {
          EXPECT_NEAR(w(i, j) / d(i, j), d.row(i).norm() / d.row(i).cwiseProduct(m.row(i)).norm(),
                      1e-9);
        }
      }
    }
  }
}

// The factored gradient is the dense network's gradient (central finite
// differences at the same parameters) where the mask keeps a weight, and
// exactly zero across factors.
TEST(GaussianPolicyTest, FactoredGradientIsTheDenseGradientMasked) {
  Policy p = factored_policy(51);
  Rng rng(52);
  randomize(p, rng);
  p.params().head(p.mean_network().num_params()).array() *= p.mean_mask().array();
  const MatrixD obs = random_matrix(6, 4, rng);
  const MatrixD action = manual_mean(p, obs) + random_matrix(4, 4, rng);
  const MatrixD g = random_matrix(2, 4, rng), r = random_matrix(4, 4, rng),
                xi = random_matrix(4, 4, rng);
  const Objective obj = all_terms(obs, action, g, r, xi);
  VectorD grad = VectorD::Zero(p.num_params());
  obj.accumulate(p, grad);
  const VectorD fd = finite_difference(p, obj);
  const Index net = p.mean_network().num_params();
  int kept = 0, cut = 0;
  for (Index i = 0; i < p.num_params(); ++i) {
    if (i < net && p.mean_mask()[i] == 0.0) {
      EXPECT_EQ(grad[i], 0.0) << i;
      cut += std::abs(fd[i]) > 1e-4 ? 1 : 0;  // the dense network would move them
    } else {
      EXPECT_NEAR(grad[i], fd[i], 1e-6 * (1.0 + std::abs(fd[i]))) << i;
      ++kept;
    }
  }
  EXPECT_GT(cut, 10);
  EXPECT_GT(kept, 10);
}

// 50 factors of 5 observation dims and 2 action dims, hidden layers of 50
// (one unit a factor): at most 2% of each layer's weights are kept, so
// every layer is computed from its kept weights alone (nn::MlpT::use_mask).
// The means, log-probabilities and gradients are those of the dense
// network at the same, masked, parameters.
TEST(GaussianPolicyTest, SparseFactoredLayersGiveTheDenseMaskedResults) {
  GaussianPolicyConfig cfg = make_config(250, 100, Covariance::kBlock);
  cfg.hidden = {50, 50};
  for (int i = 0; i < 50; ++i)
    cfg.mean_factors.push_back(
        {.obs = {5 * i, 5 * i + 1, 5 * i + 2, 5 * i + 3, 5 * i + 4}, .act = {2 * i, 2 * i + 1}});
  // Blocks of 2 and 3 dims across the factors, the rest single dims.
  std::vector<int> labels(100);
  for (int a = 0; a < 100; ++a) labels[static_cast<size_t>(a)] = a < 10 ? a / 2 : a;
  labels[10] = labels[11] = labels[12] = 10;
  const Partition blocks = Partition::from_labels(labels);
  Policy p(cfg, blocks);
  Rng rng(61);
  p.init(rng);
  for (Index l = 0; l < p.mean_network().num_layers(); ++l)
    ASSERT_TRUE(p.mean_network().sparse(l)) << "layer " << l;
  randomize(p, rng);
  p.params().head(p.mean_network().num_params()).array() *= p.mean_mask().array();
  GaussianPolicyConfig dense_cfg = cfg;
  dense_cfg.mean_factors.clear();
  Policy dense(dense_cfg, blocks);
  ASSERT_EQ(dense.num_params(), p.num_params());
  dense.params() = p.params();
  ASSERT_FALSE(dense.mean_network().sparse(0));

  const MatrixD obs = random_matrix(250, 7, rng);
  Policy::Workspace ws, wd;
  const MatrixD mean = p.mean(obs, ws);
  EXPECT_LT((mean - dense.mean(obs, wd)).cwiseAbs().maxCoeff(), 1e-12);
  const MatrixD action = mean + random_matrix(100, 7, rng);
  const MatrixD g = random_matrix(blocks.num_blocks(), 7, rng), r = random_matrix(100, 7, rng),
                xi = random_matrix(100, 7, rng);
  const Objective obj = all_terms(obs, action, g, r, xi);
  EXPECT_NEAR(obj.value(p), obj.value(dense), 1e-9 * (1.0 + std::abs(obj.value(dense))));
  VectorD grad = VectorD::Zero(p.num_params()), grad_dense = VectorD::Zero(p.num_params());
  obj.accumulate(p, grad);
  obj.accumulate(dense, grad_dense);
  const Index net = p.mean_network().num_params();
  grad_dense.head(net).array() *= p.mean_mask().array();
  EXPECT_LT((grad - grad_dense).cwiseAbs().maxCoeff(),
            1e-10 * (1.0 + grad_dense.cwiseAbs().maxCoeff()));
  EXPECT_GT(grad.head(net).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(GaussianPolicyTest, FactoredConfigurationErrorsNameTheProblem) {
  GaussianPolicyConfig cfg = factored_config();
  cfg.hidden = {5, 1};
  expect_error([&] { Policy p(cfg, Partition::parse(4, "1,3|0,2")); },
               {"hidden layer 2 has 1 units for 2 factors"});
  cfg = factored_config();
  cfg.mean_factors[1].act = {0};
  expect_error([&] { Policy p(cfg, Partition::parse(4, "1,3|0,2")); },
               {"action dim 2 is in no factor"});
  cfg = factored_config();
  cfg.mean_factors[1].act = {0, 2, 3};
  expect_error([&] { Policy p(cfg, Partition::parse(4, "1,3|0,2")); },
               {"action dim 3 is outside the action or in two factors"});
}

TEST(GaussianPolicyTest, GradientAllPathsIsSumOfParts) {
  const Policy p = make_policy(3, 7, Covariance::kBlock, "0,5,6|1,3|2,4", 301);
  Rng rng(302);
  const MatrixD obs = random_matrix(3, 4, rng);
  const MatrixD action = manual_mean(p, obs) + random_matrix(7, 4, rng);
  const MatrixD g = random_matrix(3, 4, rng);
  const MatrixD r = random_matrix(7, 4, rng);
  const MatrixD xi = random_matrix(7, 4, rng);
  Objective lp{&obs, &action, &g, nullptr, nullptr, 0.0};
  Objective rp{&obs, nullptr, nullptr, &r, &xi, 0.0};
  Objective en{&obs, nullptr, nullptr, nullptr, nullptr, 0.4};
  Objective all{&obs, &action, &g, &r, &xi, 0.4};
  VectorD parts = VectorD::Zero(p.num_params());
  lp.accumulate(p, parts);
  rp.accumulate(p, parts);
  en.accumulate(p, parts);
  VectorD joint = VectorD::Zero(p.num_params());
  all.accumulate(p, joint);
  EXPECT_LT((parts - joint).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_GT(joint.cwiseAbs().maxCoeff(), 1e-3);
}

TEST(GaussianPolicyTest, BackwardChecksItsInputs) {
  const Policy p = make_policy(3, 4, Covariance::kBlock, "0,1|2,3", 401);
  Rng rng(402);
  const MatrixD obs = random_matrix(3, 3, rng);
  const MatrixD g = random_matrix(2, 3, rng);
  const MatrixD bad_g = random_matrix(3, 3, rng);
  const MatrixD r = random_matrix(4, 3, rng);
  VectorD grad = VectorD::Zero(p.num_params());
  {
    Policy::Workspace ws;  // no forward pass at all
    Policy::Upstream up;
    up.entropy = 1.0;
    expect_error([&] { p.backward(obs, ws, up, grad.data()); }, {"without a matching forward"});
  }
  {
    Policy::Workspace ws;  // mean() only: the log-prob path has nothing to use
    (void)p.mean(obs, ws);
    Policy::Upstream up;
    up.log_prob = &g;
    expect_error([&] { p.backward(obs, ws, up, grad.data()); }, {"log_prob_blocks"});
  }
  {
    Policy::Workspace ws;
    MatrixD blocks;
    p.log_prob_blocks(obs, manual_mean(p, obs), blocks, ws);
    Policy::Upstream up;
    up.log_prob = &bad_g;
    expect_error([&] { p.backward(obs, ws, up, grad.data()); }, {"K x batch"});
    Policy::Upstream rp;
    rp.reparam = &r;
    expect_error([&] { p.backward(obs, ws, rp, grad.data()); }, {"needs xi"});
  }
}

TEST(GaussianPolicyTest, FloatMatchesDouble) {
  const Policy pd = make_policy(3, 7, Covariance::kBlock, "0,5,6|1,3|2,4", 501);
  PolicyF pf(pd.config(), pd.partition());
  ASSERT_EQ(pf.num_params(), pd.num_params());
  pf.params() = pd.params().cast<float>();
  Rng rng(502);
  const MatrixD obs = random_matrix(3, 4, rng);
  const MatrixD action = manual_mean(pd, obs) + random_matrix(7, 4, rng);
  const MatrixD g = random_matrix(3, 4, rng);
  const posa::Matrix obs_f = obs.cast<float>();
  const posa::Matrix action_f = action.cast<float>();
  const posa::Matrix g_f = g.cast<float>();

  Policy::Workspace wd;
  PolicyF::Workspace wf;
  MatrixD lp_d;
  posa::Matrix lp_f;
  pd.log_prob_blocks(obs, action, lp_d, wd);
  pf.log_prob_blocks(obs_f, action_f, lp_f, wf);
  EXPECT_LT((lp_f.cast<double>() - lp_d).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_NEAR(static_cast<double>(pf.entropy()), pd.entropy(), 1e-5);
  EXPECT_LT((pf.factor().cast<double>() - pd.factor()).cwiseAbs().maxCoeff(), 1e-6);

  VectorD grad_d = VectorD::Zero(pd.num_params());
  posa::Vector grad_f = posa::Vector::Zero(pf.num_params());
  Policy::Upstream ud;
  ud.log_prob = &g;
  ud.entropy = 0.3;
  PolicyF::Upstream uf;
  uf.log_prob = &g_f;
  uf.entropy = 0.3f;
  pd.backward(obs, wd, ud, grad_d.data());
  pf.backward(obs_f, wf, uf, grad_f.data());
  const double scale = grad_d.cwiseAbs().maxCoeff();
  EXPECT_GT(scale, 1e-2);
  EXPECT_LT((grad_f.cast<double>() - grad_d).cwiseAbs().maxCoeff(), 1e-4 * scale);
}

// ---------------------------------------------------------------- set_partition

TEST(GaussianPolicyTest, SetPartitionRemapsFactor) {
  Policy p = make_policy(3, 6, Covariance::kBlock, "0,1,2|3,4,5", 601);
  const MatrixD l_old = p.factor();
  ASSERT_NE(l_old(1, 0), 0.0);
  ASSERT_NE(l_old(2, 0), 0.0);
  ASSERT_NE(l_old(5, 4), 0.0);
  ASSERT_FALSE(p.is_free(3, 2));

  const Policy before = p;
  std::vector<Index> moved;
  p.set_partition(Partition::parse(6, "0,1|2,3|4,5"), &moved);
  EXPECT_EQ(p.partition().to_string(), "0,1|2,3|4,5");
  const MatrixD l_new = p.factor();
  const MatrixD c = p.cov_matrix();
  // Each parameter came from the same entry before, or is new (3, 2).
  ASSERT_EQ(static_cast<Index>(moved.size()), p.num_params());
  for (Index i = 0; i < 6; ++i)
    for (Index j = 0; j < 6; ++j) {
      const Index now = p.param_index(i, j);
      if (now >= 0) {
        EXPECT_EQ(moved[static_cast<size_t>(now)], before.param_index(i, j));
      }
    }
  EXPECT_EQ(moved[static_cast<size_t>(p.param_index(3, 2))], -1);
  for (Index q = 0; q < p.mean_network().num_params(); ++q)
    ASSERT_EQ(moved[static_cast<size_t>(q)], q);
  // Kept: diagonals and free entries that stay inside one block.
  for (Index i = 0; i < 6; ++i) EXPECT_EQ(l_new(i, i), l_old(i, i));
  EXPECT_EQ(l_new(1, 0), l_old(1, 0));
  EXPECT_EQ(l_new(5, 4), l_old(5, 4));
  EXPECT_TRUE(p.is_free(1, 0));
  EXPECT_TRUE(p.is_free(5, 4));
  // Crossing the new blocks: zeroed in C and L, and no longer free.
  for (auto [i, j] : {std::pair<Index, Index>{2, 0}, {2, 1}, {4, 3}, {5, 3}}) {
    EXPECT_EQ(c(i, j), 0.0) << i << "," << j;
    EXPECT_EQ(l_new(i, j), 0.0) << i << "," << j;
    EXPECT_FALSE(p.is_free(i, j)) << i << "," << j;
  }
  // Newly inside one block: free, starting from L's old value (zero).
  EXPECT_TRUE(p.is_free(3, 2));
  EXPECT_EQ(l_new(3, 2), 0.0);

  Rng rng(602);
  const MatrixD obs = random_matrix(3, 4, rng);
  const MatrixD act = manual_mean(p, obs) + random_matrix(6, 4, rng);
  Policy::Workspace ws;
  MatrixD blocks;
  p.log_prob_blocks(obs, act, blocks, ws);
  EXPECT_EQ(blocks.rows(), 3);
  EXPECT_EQ(blocks.cols(), 4);
  const MatrixD sigma = l_new * l_new.transpose();
  const VectorD r = act.col(0) - manual_mean(p, obs).col(0);
  for (int k = 0; k < 3; ++k) {
    const auto dims = to_index(p.partition().block(k));
    const VectorD rk = r(dims);
    const MatrixD sk = sigma(dims, dims);
    EXPECT_NEAR(blocks(k, 0), mvn_log_density(rk, sk), 1e-9);
  }

  // Merging back does not resurrect the zeroed entries.
  p.set_partition(Partition::parse(6, "0,1,2|3,4,5"));
  EXPECT_TRUE(p.is_free(2, 0));
  EXPECT_EQ(p.factor()(2, 0), 0.0);
  EXPECT_EQ(p.factor()(1, 0), l_old(1, 0));
  p.log_prob_blocks(obs, act, blocks, ws);
  EXPECT_EQ(blocks.rows(), 2);
}

// Randomly changing partitions: every step, L_new = L_old restricted to the
// new blocks, whatever stale values the non-free entries of C hold (e.g.
// optimiser momentum keeps moving an entry after a split zeroed it).
TEST(GaussianPolicyTest, SetPartitionKeepsExactlyTheEntriesOfLInsideNewBlocks) {
  Policy p = make_policy(3, 6, Covariance::kBlock, "0,1,2,3,4,5", 701);
  Rng rng(702);
  for (int step = 0; step < 30; ++step) {
    SCOPED_TRACE("step " + std::to_string(step) + " from " + p.partition().to_string());
    const MatrixD l_old = p.factor();
    const Index size_before = p.num_params();
    std::vector<int> labels(6);
    for (int& lab : labels) lab = static_cast<int>(rng.below(3));
    const Partition next = Partition::from_labels(labels);
    std::vector<Index> moved;
    p.set_partition(next, &moved);
    ASSERT_TRUE(p.partition() == next);
    Index free = 0;
    for (const auto& block : next.blocks())
      free += static_cast<Index>(block.size() * (block.size() - 1) / 2);
    ASSERT_EQ(p.num_params(), p.mean_network().num_params() + 6 + free);
    for (Index q : moved) ASSERT_LT(q, size_before);
    const MatrixD l_new = p.factor();
    for (Index j = 0; j < 6; ++j)
      for (Index i = 0; i < 6; ++i) {
        const bool keep =
            i == j || (i > j && next.same_block(static_cast<int>(i), static_cast<int>(j)));
        EXPECT_EQ(l_new(i, j), keep ? l_old(i, j) : 0.0) << i << "," << j;
        EXPECT_EQ(p.is_free(i, j), i > j && keep) << i << "," << j;
      }
    // Keep the free entries non-trivial for the next step.
    for (Index j = 0; j < 6; ++j)
      for (Index i = 0; i < 6; ++i)
        if (p.is_free(i, j) && rng.uniform() < 0.5) p.params()[p.param_index(i, j)] = rng.normal();
  }
}

TEST(GaussianPolicyTest, SetPartitionDiagonal) {
  Policy p = make_policy(3, 5, Covariance::kDiag, "0,1,2,3,4", 801);
  const MatrixD l_old = p.factor();
  p.set_partition(Partition::parse(5, "0,4|1|2,3"));
  EXPECT_EQ(p.factor(), l_old);
  EXPECT_TRUE(p.factor().isDiagonal(0.0));
  for (Index i = 0; i < 5; ++i)
    for (Index j = 0; j < 5; ++j) EXPECT_FALSE(p.is_free(i, j));
  Rng rng(802);
  const MatrixD obs = random_matrix(3, 2, rng);
  Policy::Workspace ws;
  MatrixD blocks;
  p.log_prob_blocks(obs, random_matrix(5, 2, rng), blocks, ws);
  EXPECT_EQ(blocks.rows(), 3);
}

TEST(GaussianPolicyTest, SetPartitionRejectsWrongSize) {
  Policy p = make_policy(3, 5, Covariance::kBlock, "0,1|2,3,4", 901);
  const VectorD before = p.params();
  expect_error([&] { p.set_partition(Partition::singletons(4)); },
               {"covers 4 dims", "action has 5"});
  expect_error([&] { p.set_partition(Partition::single_block(6)); },
               {"covers 6 dims", "action has 5"});
  EXPECT_EQ(p.partition().to_string(), "0,1|2,3,4");
  EXPECT_EQ(p.params(), before);
  EXPECT_TRUE(p.is_free(1, 0));
}

// ---------------------------------------------------------------- checkpoints

TEST(GaussianPolicyTest, SaveLoadRoundTrip) {
  const Policy a = make_policy(3, 7, Covariance::kBlock, "0,5,6|1,3|2,4", 1001);
  posa::io::ByteWriter w;
  a.save(w);
  Policy b = make_policy(3, 7, Covariance::kBlock, "0,1|2,3,4,5,6", 1002);
  ASSERT_NE(b.params(), a.params());
  posa::io::ByteReader r(w.bytes(), "test policy");
  b.load(r);
  EXPECT_EQ(r.remaining(), 0u);
  EXPECT_TRUE(b.partition() == a.partition());
  EXPECT_EQ(b.params(), a.params());
  EXPECT_EQ(b.factor(), a.factor());
  for (Index i = 0; i < 7; ++i)
    for (Index j = 0; j < 7; ++j) EXPECT_EQ(b.is_free(i, j), a.is_free(i, j)) << i << "," << j;
  Rng rng(1003);
  const MatrixD obs = random_matrix(3, 3, rng);
  const MatrixD act = random_matrix(7, 3, rng);
  Policy::Workspace wa, wb;
  MatrixD la, lb;
  a.log_prob_blocks(obs, act, la, wa);
  b.log_prob_blocks(obs, act, lb, wb);
  EXPECT_EQ(la, lb);
}

TEST(GaussianPolicyTest, LoadRejectsMismatch) {
  const Policy a = make_policy(3, 5, Covariance::kBlock, "0,3|1,2,4", 1101);
  posa::io::ByteWriter w;
  a.save(w);
  const auto& bytes = w.bytes();

  auto check_unchanged_after_failure = [&](Policy target, const std::vector<std::string>& msg) {
    const VectorD before = target.params();
    const std::string part = target.partition().to_string();
    posa::io::ByteReader r(bytes, "test policy");
    expect_error([&] { target.load(r); }, msg);
    EXPECT_EQ(target.params(), before);
    EXPECT_EQ(target.partition().to_string(), part);
  };
  check_unchanged_after_failure(make_policy(4, 5, Covariance::kBlock, "0,1,2,3,4", 1),
                                {"test policy", "sizes 3/5", "4/5"});
  check_unchanged_after_failure(make_policy(3, 6, Covariance::kBlock, "0,1,2,3,4,5", 1),
                                {"test policy", "sizes 3/5", "3/6"});
  check_unchanged_after_failure(make_policy(3, 5, Covariance::kDiag, "0,3|1,2,4", 1),
                                {"covariance 'block'", "'diag'"});
  // Same sizes, different hidden layers: the mean network refuses.
  {
    GaussianPolicyConfig cfg = make_config(3, 5, Covariance::kBlock);
    cfg.hidden = {7};
    Policy other(cfg, Partition::single_block(5));
    Rng rng(2);
    other.init(rng);
    const VectorD before = other.params();
    posa::io::ByteReader r(bytes, "test policy");
    EXPECT_THROW(other.load(r), posa::Error);
    EXPECT_EQ(other.params(), before);
    EXPECT_EQ(other.partition().num_blocks(), 1);
  }
  // Truncated data.
  {
    Policy target = make_policy(3, 5, Covariance::kBlock, "0,3|1,2,4", 3);
    const std::vector<std::uint8_t> cut(bytes.begin(), bytes.end() - 8);
    posa::io::ByteReader r(cut, "test policy");
    expect_error([&] { target.load(r); }, {"test policy", "truncated"});
  }
}

}  // namespace
