// The variance decomposition (algo/variance_decomposition.hpp) against
// independent computations: on a quadratic task (gamma 0) the closed-form
// per-state gradient and a direct Monte-Carlo variance of single samples;
// on Hopper-v4 its invariants (the trajectory term shared by the presets,
// reproducibility, state save and load).
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <utility>
#include <vector>

#include "cli_runner.hpp"
#include "error_matchers.hpp"
#include "posa/algo/variance_decomposition.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/env/quadratic.hpp"
#include "posa/env/registry.hpp"
#include "posa/estimator/policy_gradient.hpp"
#include "posa/estimator/true_gradient.hpp"
#include "posa/io/bytes.hpp"
#include "posa/io/checkpoint.hpp"
#include "small_spec.hpp"

namespace posa {
namespace {

using algo::DecomposedEstimator;
using algo::DecompositionConfig;
using algo::DecompositionReport;
using estimator::Preset;

// Short episodes: the states' burn-in is short.
const char* const kQuadratic = "Quadratic-m6-k2:horizon=20";

// A fresh policy on the quadratic task, observations and rewards as they
// are (so the closed form sees what the policy sees).
algo::DecompositionSubject quadratic_subject() {
  algo::RunSpec spec;
  spec.env = kQuadratic;
  spec.normalize_obs = false;
  spec.scale_reward = false;
  spec.seed = 3;
  // Small networks: the many-state measurements stay fast.
  spec.policy_hidden = {16};
  spec.value_hidden = {16};
  return algo::fresh_subject(spec);
}

DecompositionConfig quadratic_config() {
  DecompositionConfig c;
  c.estimators = {Preset::kPpo};
  c.states = 600;
  c.actions = 2;  // few actions: the within-state noise correction matters
  c.continuations = 2;
  c.bootstrap = 300;
  c.reference_steps = 4096;
  c.threads = 2;
  c.seed = 5;
  return c;
}

double standard_error(const algo::Interval& v) {
  return (v.hi - v.lo) / (2 * 1.96);
}

// tr Var_s of the exact per-state gradient E[g | s] = grad E[r | s] / std(A)
// (gamma 0: A = r - V(s); the advantage's mean and V(s) do not depend on
// the action, so their scores average out), over fresh states of the task.
double closed_form_state_term(const algo::DecompositionSubject& subject, double adv_std,
                              int states) {
  const env::QuadraticTask task(env::parse_quadratic(kQuadratic, {}));
  const estimator::PolicyD pol = estimator::to_double(subject.trainer->policy());
  Rng rng(11, 1);
  VectorD sum = VectorD::Zero(pol.num_params());
  double sum_sq = 0.0;
  MatrixD s(task.m(), 1);
  for (int i = 0; i < states; ++i) {
    for (Index d = 0; d < task.m(); ++d) s(d, 0) = rng.normal();
    const VectorD g = estimator::quadratic_objective_grad(task, pol, s, s) / (adv_std + 1e-8);
    sum += g;
    sum_sq += g.squaredNorm();
  }
  const double n = states;
  return (sum_sq - sum.squaredNorm() / n) / (n - 1.0);
}

TEST(VarianceDecomposition, QuadraticStateTermMatchesTheClosedForm) {
  const auto subject = quadratic_subject();
  // The state term is small beside the action term: many actions per
  // state keep the noise of its correction small.
  DecompositionConfig config = quadratic_config();
  config.states = 1000;
  config.actions = 16;
  const DecompositionReport r = algo::decompose_variance(subject, config);
  ASSERT_EQ(r.horizon, 1);  // gamma 0
  const DecomposedEstimator& ppo = r.estimators[0];
  const double truth = closed_form_state_term(subject, r.adv_std, 20000);
  const double se = standard_error(ppo.state);
  ASSERT_GT(se, 0.0);
  EXPECT_LT(std::abs(ppo.state.value - truth), 4 * se + 0.02 * truth)
      << "state " << ppo.state.value << " closed form " << truth << " se " << se;
  // The uncorrected estimate (the between-state spread of the state
  // means, which carries 1/A of the action variance) must be seen to be wrong.
  DecompositionConfig wrong = config;
  wrong.skip_noise_correction = true;
  const DecompositionReport w = algo::decompose_variance(subject, wrong);
  EXPECT_GT(std::abs(w.estimators[0].state.value - truth), 4 * se + 0.02 * truth)
      << "uncorrected state " << w.estimators[0].state.value << " closed form " << truth;
}

TEST(VarianceDecomposition, QuadraticTrajectoryTermIsZero) {
  const auto subject = quadratic_subject();
  DecompositionConfig c = quadratic_config();
  c.states = 50;
  c.estimators = {Preset::kPpo, Preset::kAdfb};
  c.reference_steps = 1024;
  c.fit_epochs = 3;
  const DecompositionReport r = algo::decompose_variance(subject, c);
  for (const auto& e : r.estimators) {
    EXPECT_LE(std::abs(e.trajectory.value), 1e-12 * e.total.value) << e.name;
    EXPECT_GT(e.action.value, 0.0) << e.name;
  }
}

// tr Var of single-sample ppo gradients drawn directly (a state, an action,
// its reward), each the surrogate's gradient as training computes it.
struct DirectVariance {
  double value = 0.0, se = 0.0;
};

// The mean of |g_1 - g_2|^2 / 2 over pairs of independent samples, and its
// standard error.
DirectVariance from_halves(const std::vector<double>& halves) {
  const Eigen::Map<const VectorD> h(halves.data(), static_cast<Index>(halves.size()));
  const double n = static_cast<double>(h.size());
  const double sd = std::sqrt((h.array() - h.mean()).square().sum() / (n - 1.0));
  return {h.mean(), sd / std::sqrt(n)};
}

// With `oracle_v`, each sample's advantage has the exact E[Ahat | s]
// subtracted (gamma 0: (E[r | s] - V(s) - mean) / std, E[r | s] in closed
// form), the oracle state baseline computed independently.
DirectVariance direct_variance(const algo::DecompositionSubject& subject, double adv_mean,
                               double adv_std, int samples, bool oracle_v = false) {
  const env::QuadraticTask task(env::parse_quadratic(kQuadratic, {}));
  const algo::TrainState& st = subject.trainer->state();
  const policy::GaussianPolicy& pi = st.policy;
  const estimator::PolicyD pol = estimator::to_double(pi);
  Rng rng(21, 2);
  const Index m = task.m();
  Matrix obs(m, 1), act, xi, logp, adv(1, 1);
  VectorD s(m), a(m);
  policy::GaussianPolicy::Workspace ws;
  estimator::PolicyGradientWorkspace pws;
  nn::Mlp::Cache vc;
  Vector grad(pi.num_params());
  // Pairs of independent samples: |g_1 - g_2|^2 / 2 estimates tr Var[g]
  // without storing the samples.
  VectorD g(pi.num_params()), previous(pi.num_params());
  std::vector<double> halves;
  for (int n = 0; n < samples; ++n) {
    for (Index d = 0; d < m; ++d) s(d) = rng.normal();
    obs = s.cast<Scalar>();
    pi.sample(obs, rng, act, xi, ws);
    a = act.col(0).cast<double>().cwiseMax(-task.spec().bound).cwiseMin(task.spec().bound);
    const double v = st.value.net.forward(st.value.params.data(), obs, vc)(0, 0);
    double baseline = 0.0;
    if (oracle_v) {
      const MatrixD state = s;
      baseline = (estimator::quadratic_objective(task, pol, state, state) - v - adv_mean) /
                 (adv_std + 1e-8);
    }
    adv(0, 0) =
        static_cast<Scalar>((task.reward(s, a) - v - adv_mean) / (adv_std + 1e-8) - baseline);
    pi.log_prob_blocks(obs, act, logp, ws);
    grad.setZero();
    estimator::policy_gradient(pi, {.obs = &obs, .act = &act, .logp_old = &logp, .adv = &adv}, 0.2,
                               Scalar(1), Scalar(0), pws, grad.data());
    g = -grad.cast<double>();
    if (n % 2 == 1) halves.push_back((g - previous).squaredNorm() / 2);
    std::swap(g, previous);
  }
  return from_halves(halves);
}

TEST(VarianceDecomposition, QuadraticTermsAddUpToTheDirectVariance) {
  const auto subject = quadratic_subject();
  // The per-state variance has heavy tails over states (it grows with
  // |W s|^4), so this needs many states.
  DecompositionConfig config = quadratic_config();
  config.states = 10000;
  const DecompositionReport r = algo::decompose_variance(subject, config);
  const DecomposedEstimator& ppo = r.estimators[0];
  const DirectVariance direct = direct_variance(subject, r.adv_mean, r.adv_std, 100000);
  const double se = std::hypot(standard_error(ppo.total), direct.se);
  EXPECT_NEAR(ppo.state.value + ppo.action.value + ppo.trajectory.value, ppo.total.value,
              1e-9 * ppo.total.value);
  EXPECT_LT(std::abs(ppo.total.value - direct.value), 4 * se)
      << "decomposed " << ppo.total.value << " direct " << direct.value << " se " << se;
  DecompositionConfig wrong = config;
  wrong.skip_noise_correction = true;
  const DecompositionReport w = algo::decompose_variance(subject, wrong);
  EXPECT_GT(std::abs(w.estimators[0].total.value - direct.value), 4 * se)
      << "uncorrected " << w.estimators[0].total.value << " direct " << direct.value;
}

// The oracle state baseline's terms, from the nested samples' U-statistics,
// against single samples whose advantage has the exact E[Ahat | s] taken
// off: the same total within the intervals, and less than ppo's own.
TEST(VarianceDecomposition, QuadraticOracleStateBaselineMatchesTheDirectVariance) {
  const auto subject = quadratic_subject();
  DecompositionConfig config = quadratic_config();
  config.states = 4000;
  config.actions = 4;
  const DecompositionReport r = algo::decompose_variance(subject, config);
  const DecomposedEstimator& ppo = r.estimators[0];
  const DirectVariance direct = direct_variance(subject, r.adv_mean, r.adv_std, 100000, true);
  const double se = std::hypot(standard_error(ppo.oracle_v_total), direct.se);
  EXPECT_LT(std::abs(ppo.oracle_v_total.value - direct.value), 4 * se)
      << "decomposed " << ppo.oracle_v_total.value << " direct " << direct.value << " se " << se;
  EXPECT_NEAR(ppo.oracle_v_total.value,
              ppo.state.value + ppo.oracle_v_action.value + ppo.trajectory.value,
              1e-9 * ppo.total.value);
  EXPECT_LT(ppo.oracle_v_total.value, ppo.total.value);
  EXPECT_GT(ppo.oracle_v_removed_share.value, 0.0);
  // The direct variance with the baseline is below the one without: the
  // check can tell them apart.
  const DirectVariance plain = direct_variance(subject, r.adv_mean, r.adv_std, 100000);
  EXPECT_GT(plain.value - direct.value, 4 * std::hypot(plain.se, direct.se));
  // Two actions per state cannot make it: NaN, said so.
  config.actions = 2;
  config.states = 50;
  EXPECT_TRUE(
      std::isnan(algo::decompose_variance(subject, config).estimators[0].oracle_v_action.value));
}

// tr Var of single samples of the oracle per-block estimator drawn directly:
// sum_k u_k (Ahat - b_k) under partition `part`, with b_k = E_{a_k}[Ahat]
// in closed form at discount 0 (block k of the action at its mean, and
// -tr(H_kk Sigma_kk) / m for its spread).
DirectVariance direct_block_variance(const algo::DecompositionSubject& subject, double adv_mean,
                                     double adv_std, int samples, const Partition& part) {
  const env::QuadraticTask task(env::parse_quadratic(kQuadratic, {}));
  const algo::TrainState& st = subject.trainer->state();
  policy::GaussianPolicy pi = st.policy;
  pi.set_partition(part);
  const MatrixD l = estimator::to_double(pi).factor();
  const MatrixD sigma = l * l.transpose();
  const Index m = task.m(), k_blocks = part.num_blocks();
  Rng rng(31, 3);
  Matrix obs(m, 1), act, xi, logp, adv(k_blocks, 1);
  VectorD s(m), a(m), centred(m);
  policy::GaussianPolicy::Workspace ws;
  estimator::PolicyGradientWorkspace pws;
  nn::Mlp::Cache vc;
  Vector grad(pi.num_params());
  VectorD g(pi.num_params()), previous(pi.num_params());
  std::vector<double> halves;
  const auto scaled = [&](double r, double v) { return (r - v - adv_mean) / (adv_std + 1e-8); };
  for (int n = 0; n < samples; ++n) {
    for (Index d = 0; d < m; ++d) s(d) = rng.normal();
    obs = s.cast<Scalar>();
    pi.sample(obs, rng, act, xi, ws);
    const VectorD mu = ws.mean.col(0).cast<double>();
    a = act.col(0).cast<double>().cwiseMax(-task.spec().bound).cwiseMin(task.spec().bound);
    const double v = st.value.net.forward(st.value.params.data(), obs, vc)(0, 0);
    const double ahat = scaled(task.reward(s, a), v);
    for (Index k = 0; k < k_blocks; ++k) {
      centred = a;
      double spread = 0.0;
      for (const int d : part.blocks()[static_cast<size_t>(k)]) {
        centred(d) = mu(d);
        for (const int e : part.blocks()[static_cast<size_t>(k)])
          spread += task.hessian()(d, e) * sigma(e, d);
      }
      const double b = scaled(task.reward(s, centred) - spread / static_cast<double>(m), v);
      adv(k, 0) = static_cast<Scalar>(ahat - b);
    }
    pi.log_prob_blocks(obs, act, logp, ws);
    grad.setZero();
    estimator::policy_gradient(pi, {.obs = &obs, .act = &act, .logp_old = &logp, .adv = &adv}, 0.2,
                               Scalar(1), Scalar(0), pws, grad.data());
    g = -grad.cast<double>();
    if (n % 2 == 1) halves.push_back((g - previous).squaredNorm() / 2);
    std::swap(g, previous);
  }
  return from_halves(halves);
}

// The oracle per-block baselines from continuations that redraw one
// block, against single samples with b_k in closed form: the true
// partition, K = m with every block redrawn and with 2 of the 6 sampled,
// and K = 1, which is the oracle state baseline again.
TEST(VarianceDecomposition, QuadraticOraclePerBlockBaselinesMatchTheDirectVariance) {
  const auto subject = quadratic_subject();
  DecompositionConfig config = quadratic_config();
  config.estimators = {Preset::kPpo, Preset::kAdfb};
  config.states = 3000;
  config.actions = 4;
  config.oracle_blocks = 6;
  const DecompositionReport r = algo::decompose_variance(subject, config);
  ASSERT_EQ(r.oracle_blocks.size(), 3u);  // K = 1 (ppo), K = m (adfb), true
  const Partition truth = env::make_env(kQuadratic)->true_partition().value();
  const auto check = [&](const algo::OracleBlockBaseline& b, const Partition& part,
                         const std::string& what) {
    EXPECT_EQ(b.partition, part.to_string()) << what;
    const DirectVariance direct =
        direct_block_variance(subject, r.adv_mean, r.adv_std, 60000, part);
    const double se = std::hypot(standard_error(b.total), direct.se);
    EXPECT_LT(std::abs(b.total.value - direct.value), 4 * se)
        << what << ": decomposed " << b.total.value << " direct " << direct.value << " se " << se;
    return direct.value;
  };
  const double one = check(r.oracle_blocks[0], Partition::single_block(6), "K=1");
  const double dims = check(r.oracle_blocks[1], Partition::singletons(6), "K=m");
  check(r.oracle_blocks[2], truth, "true");
  EXPECT_EQ(r.oracle_blocks[2].name, "true");
  // K = 1 is the oracle state baseline, estimated two ways.
  const DecomposedEstimator& ppo = r.estimators[0];
  EXPECT_LT(
      std::abs(r.oracle_blocks[0].total.value - ppo.oracle_v_total.value),
      4 * std::hypot(standard_error(r.oracle_blocks[0].total), standard_error(ppo.oracle_v_total)));
  // The check tells the partitions apart, and adfb reaches a share of its own.
  EXPECT_GT(one - dims, 0.2 * one);
  EXPECT_EQ(r.estimators[1].oracle, 1);
  EXPECT_GT(r.estimators[1].ceiling_reached.value, 0.0);
  // Sampled blocks: 2 of 6 per action, weighted 3: unbiased still.
  config.oracle_blocks = 2;
  config.estimators = {Preset::kPpo, Preset::kAdfb};
  const DecompositionReport sampled = algo::decompose_variance(subject, config);
  EXPECT_EQ(sampled.oracle_blocks[1].sampled, 2);
  check(sampled.oracle_blocks[1], Partition::singletons(6), "K=m, 2 of 6 sampled");
  // None asked for: none measured, and no steps spent on them.
  config.oracle_blocks = 0;
  config.states = 20;
  const DecompositionReport none = algo::decompose_variance(subject, config);
  EXPECT_TRUE(none.oracle_blocks.empty());
  EXPECT_EQ(none.oracle_env_steps, 0);
  EXPECT_EQ(none.estimators[1].oracle, -1);
}

// ---- Hopper-v4 --------------------------------------------------------------

DecompositionConfig hopper_config(int threads) {
  DecompositionConfig c;
  c.states = 6;
  c.actions = 2;
  c.continuations = 2;
  c.horizon = 8;
  c.bootstrap = 50;
  c.reference_steps = 256;
  c.fit_epochs = 2;
  c.threads = threads;
  c.seed = 9;
  return c;
}

algo::DecompositionSubject hopper_subject() {
  algo::RunSpec spec;
  spec.env = "Hopper-v4";
  spec.seed = 2;
  spec.envs = 2;
  spec.steps_per_iteration = 256;  // the fresh normalisers' warm-up batch
  return algo::fresh_subject(spec);
}

void expect_same_interval(const algo::Interval& a, const algo::Interval& b,
                          const std::string& what) {
  EXPECT_EQ(a.value, b.value) << what;
  EXPECT_EQ(a.lo, b.lo) << what;
  EXPECT_EQ(a.hi, b.hi) << what;
}

void expect_same_report(const DecompositionReport& a, const DecompositionReport& b) {
  EXPECT_EQ(a.adv_mean, b.adv_mean);
  EXPECT_EQ(a.adv_std, b.adv_std);
  EXPECT_EQ(a.baseline_scale, b.baseline_scale);
  EXPECT_EQ(a.env_steps, b.env_steps);
  ASSERT_EQ(a.estimators.size(), b.estimators.size());
  for (size_t p = 0; p < a.estimators.size(); ++p) {
    const auto &x = a.estimators[p], &y = b.estimators[p];
    EXPECT_EQ(x.partition, y.partition) << x.name;
    expect_same_interval(x.total, y.total, x.name + " total");
    expect_same_interval(x.state, y.state, x.name + " state");
    expect_same_interval(x.action, y.action, x.name + " action");
    expect_same_interval(x.trajectory, y.trajectory, x.name + " trajectory");
    expect_same_interval(x.total_ratio_to_ppo, y.total_ratio_to_ppo, x.name + " ratio");
  }
}

TEST(VarianceDecomposition, HopperTrajectoryTermIsTheSameForEveryPreset) {
  const auto subject = hopper_subject();
  const DecompositionReport r = algo::decompose_variance(subject, hopper_config(2));
  ASSERT_EQ(r.estimators.size(), 4u);
  EXPECT_EQ(r.critic, "fitted");
  EXPECT_GT(r.estimators[0].trajectory.value, 0.0);
  for (const auto& e : r.estimators) {
    expect_same_interval(e.trajectory, r.estimators[0].trajectory, e.name);
    EXPECT_TRUE(std::isfinite(e.total.value)) << e.name;
  }
  EXPECT_EQ(r.estimators[0].total_ratio_to_ppo.value, 1.0);
  EXPECT_EQ(r.estimators[2].subspaces, 3);  // adfb: one block per dim (diag covariance)
}

TEST(VarianceDecomposition, HopperIsReproducibleForTheSameSeedAndThreads) {
  const auto subject = hopper_subject();
  const DecompositionReport a = algo::decompose_variance(subject, hopper_config(2));
  const DecompositionReport b = algo::decompose_variance(subject, hopper_config(2));
  expect_same_report(a, b);
  // Every draw has its own stream, so the thread count does not matter either.
  const DecompositionReport c = algo::decompose_variance(subject, hopper_config(1));
  expect_same_report(a, c);
  DecompositionConfig other = hopper_config(2);
  other.seed = 10;
  const DecompositionReport d = algo::decompose_variance(subject, other);
  EXPECT_NE(a.estimators[0].total.value, d.estimators[0].total.value);
}

TEST(VarianceDecomposition, HopperLoadStateAndStepReproduceTheTransition) {
  for (const char* id : {"Hopper-v4", "2x-Hopper-v4"}) {
    auto walker = env::make_env(id);
    auto copy = env::make_env(id);
    const auto n = static_cast<size_t>(walker->obs_dim());
    std::vector<double> obs(n), obs_a(n), obs_b(n), act(static_cast<size_t>(walker->act_dim()));
    walker->reset(7, obs);
    Rng rng(3, 4);
    for (int t = 0; t < 20; ++t) {
      for (auto& x : act) x = rng.uniform(-1, 1);
      walker->step(act, obs);
    }
    io::ByteWriter saved;
    walker->save_state(saved);
    for (auto& x : act) x = rng.uniform(-1, 1);
    const env::StepResult ra = walker->step(act, obs_a);
    io::ByteReader in(saved.bytes(), "saved state");
    copy->load_state(in);
    const env::StepResult rb = copy->step(act, obs_b);
    EXPECT_EQ(obs_a, obs_b) << id;
    EXPECT_EQ(ra.reward, rb.reward) << id;
    EXPECT_EQ(ra.terminated, rb.terminated) << id;
    EXPECT_EQ(copy->elapsed_steps(), walker->elapsed_steps()) << id;
  }
}

TEST(VarianceDecomposition, UsesTheRunsCriticAndPartition) {
  algo::RunSpec spec = testing::small_spec("Hopper-v4", "asdg", 1);
  spec.steps = 200;  // the one batch overshoots the run's steps: still readable
  algo::Trainer trainer(spec);
  trainer.iterate();
  const auto subject = algo::checkpoint_subject(trainer.checkpoint(), "a test run");
  DecompositionConfig c = hopper_config(2);
  c.estimators = {Preset::kPpo, Preset::kAsdg};
  const DecompositionReport r = algo::decompose_variance(subject, c);
  EXPECT_EQ(r.critic, "run");
  EXPECT_EQ(r.iteration, 1);
  EXPECT_EQ(r.estimators[1].partition_source, "run");
  EXPECT_EQ(r.estimators[1].partition, trainer.policy().partition().to_string());
  expect_same_interval(r.estimators[0].trajectory, r.estimators[1].trajectory, "asdg");
}

// One c per block: gadb's one block has stein's baseline Q, so its c is
// the one c of the fitted critic; adfb's blocks each get theirs, in
// [0, 1]; ppo has none. Without the option no preset has block scales.
TEST(VarianceDecomposition, PerBlockShrinkFitsACoefficientPerBlock) {
  const auto subject = quadratic_subject();
  DecompositionConfig c = quadratic_config();
  c.estimators = {Preset::kPpo, Preset::kGadb, Preset::kAdfb};
  c.states = 64;
  c.shrink_blocks = true;
  const DecompositionReport r = algo::decompose_variance(subject, c);
  EXPECT_EQ(r.critic, "fitted");
  EXPECT_TRUE(r.estimators[0].block_scales.empty());
  ASSERT_EQ(r.estimators[1].block_scales.size(), 1u);
  EXPECT_NEAR(r.estimators[1].block_scales[0], r.baseline_scale, 1e-6);
  ASSERT_EQ(r.estimators[2].block_scales.size(), 6u);
  for (double v : r.estimators[2].block_scales) {
    EXPECT_GE(v, 0.0);
    EXPECT_LE(v, 1.0);
  }
  c.shrink_blocks = false;
  const DecompositionReport one = algo::decompose_variance(subject, c);
  for (const auto& e : one.estimators) EXPECT_TRUE(e.block_scales.empty()) << e.name;
  expect_same_interval(r.estimators[0].total, one.estimators[0].total, "ppo");
}

// A run with one c per block: the decomposition uses the run's c, the
// mean over each block's dims.
TEST(VarianceDecomposition, PerBlockShrinkUsesTheRunsCoefficients) {
  algo::RunSpec spec = testing::small_spec("Quadratic-m6-k2:horizon=20", "asdg", 3);
  algo::set_setting(spec, "subspaces", "true");
  spec.critic_shrink_blocks = true;
  algo::Trainer trainer(spec);
  while (!trainer.done()) trainer.iterate();
  const VectorD& dims = trainer.state().critic->dim_scale;
  ASSERT_GT(dims.maxCoeff(), 0.0);
  const auto subject = algo::checkpoint_subject(trainer.checkpoint(), "a test run");
  DecompositionConfig c = quadratic_config();
  c.estimators = {Preset::kAsdg};
  c.subspaces = estimator::parse_subspaces("true");  // the run's blocks
  c.states = 32;
  const DecompositionReport r = algo::decompose_variance(subject, c);
  EXPECT_EQ(r.critic, "run");
  const Partition& part = trainer.policy().partition();
  ASSERT_EQ(r.estimators[0].block_scales.size(), static_cast<size_t>(part.num_blocks()));
  for (int k = 0; k < part.num_blocks(); ++k) {
    for (int d : part.block(k)) EXPECT_EQ(dims[d], dims[part.block(k)[0]]);  // one c per block
    EXPECT_DOUBLE_EQ(r.estimators[0].block_scales[static_cast<size_t>(k)], dims[part.block(k)[0]]);
  }
}

TEST(VarianceDecomposition, RejectsBadSizes) {
  const auto subject = hopper_subject();
  DecompositionConfig c = hopper_config(1);
  c.actions = 1;
  EXPECT_THROW(algo::decompose_variance(subject, c), Error);
  c.actions = 4000;  // refused before anything is drawn
  c.oracle_blocks = 10;
  testing::expect_error([&] { (void)algo::decompose_variance(subject, c); },
                        {"actions x oracle blocks must be below 32768 (4000 x 10)"});
  c.actions = 2;
  c.oracle_blocks = -1;
  testing::expect_error([&] { (void)algo::decompose_variance(subject, c); },
                        {"oracle blocks must be at least 0"});
  EXPECT_EQ(algo::default_decomposition_horizon(0.99, 0.95), 76);
  EXPECT_EQ(algo::default_decomposition_horizon(0.0, 0.95), 1);
}

TEST(CliVarianceDecompose, PrintsJsonAndRefusesFlagsOfTheOtherMode) {
  const auto r = testing::run_cli(
      "variance --decompose --env Quadratic-m4-k2 --estimators ppo,adfb --states 4 --actions 2 "
      "--continuations 2 --fit-samples 256 --fit-epochs 1 --bootstrap 20 --threads 1 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["env"], "Quadratic-m4-k2");
  EXPECT_EQ(j["policy"], "fresh");
  EXPECT_EQ(j["horizon"], 1);
  ASSERT_EQ(j["estimators"].size(), 2u);
  for (const char* key : {"total", "state", "action", "trajectory", "action_share",
                          "total_ratio_to_ppo", "partition", "partition_source", "batch_total"})
    EXPECT_TRUE(j["estimators"][1].contains(key)) << key;
  const auto mixed = testing::run_cli("variance --decompose --repeats 5");
  EXPECT_NE(mixed.exit_code, 0);
  EXPECT_NE(mixed.output.find("--repeats"), std::string::npos) << mixed.output;
  const auto lone = testing::run_cli("variance --states 5");
  EXPECT_NE(lone.exit_code, 0);
  EXPECT_NE(lone.output.find("--decompose"), std::string::npos) << lone.output;
  const auto missing = testing::run_cli("variance --decompose --checkpoint /nonexistent.posa");
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.output.find("no such file"), std::string::npos) << missing.output;
}

}  // namespace
}  // namespace posa
