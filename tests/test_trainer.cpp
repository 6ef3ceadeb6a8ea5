#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "error_matchers.hpp"
#include "param_names.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/core/error.hpp"
#include "posa/env/quadratic.hpp"
#include "posa/estimator/surrogate.hpp"
#include "posa/io/checkpoint.hpp"
#include "run_signature.hpp"
#include "small_spec.hpp"

namespace posa::algo {
namespace {

using testing::expect_continues;
using testing::expect_same;
using testing::resumed_after;
using testing::run_to_end;
using testing::signature;

RunSpec small_config(const std::string& env, int iterations) {
  RunSpec c = testing::small_spec(env, "ppo", iterations);
  c.threads = 2;
  c.seed = 7;
  return c;
}

struct ResumeCase {
  const char* env;
  const char* estimator;
  const char* subspaces;
  const char* units = "raw";  // critic_action_units
};

class ResumeTest : public ::testing::TestWithParam<ResumeCase> {};

TEST_P(ResumeTest, ResumedRunMatchesAnUninterruptedOne) {
  RunSpec c = small_config(GetParam().env, 6);
  algo::set_setting(c, "estimator", GetParam().estimator);
  algo::set_setting(c, "subspaces", GetParam().subspaces);
  algo::set_setting(c, "critic_action_units", GetParam().units);
  // A learned partition that changes before the interruption.
  c.partition_warmup = 1;
  c.partition_patience = 1;
  Trainer straight(c);
  const auto rows = run_to_end(straight);

  auto resumed = resumed_after(c, 3);
  EXPECT_EQ(resumed->iteration(), 3);
  expect_continues(*resumed, rows, 3);
  EXPECT_TRUE(resumed->policy().params() == straight.policy().params());
  EXPECT_EQ(resumed->policy().partition(), straight.policy().partition());
  EXPECT_TRUE(resumed->done());
}

TEST(Trainer, AFinishedRunWhoseStepsEndMidIterationLoadsAsDone) {
  // 256 steps per iteration: 1000 steps are four iterations, 1024 steps.
  RunSpec c = small_config("Quadratic-m4-k2", 4);
  c.steps = 1000;
  Trainer t(c);
  while (!t.done()) (void)t.iterate();
  ASSERT_EQ(t.total_steps(), 1024);
  const auto loaded = Trainer::from_checkpoint(t.checkpoint());
  EXPECT_EQ(loaded->iteration(), 4);
  EXPECT_TRUE(loaded->done());
  // Fewer steps than it has done in whole iterations is still refused.
  posa::testing::expect_error(
      [&] {
        Trainer::from_checkpoint(t.checkpoint(), nullptr, nullptr,
                                 [](RunSpec& s) { s.steps = 768; });
      },
      {"steps (768) is fewer than the 1024 steps the run has done"});
}

INSTANTIATE_TEST_SUITE_P(
    Trainer, ResumeTest,
    ::testing::Values(ResumeCase{"Hopper-v4", "ppo", ""},
                      ResumeCase{"Quadratic-m4-k2:horizon=50", "ppo", ""},
                      ResumeCase{"2x-Ant-v4", "ppo", ""},
                      ResumeCase{"Quadratic-m6-k2:horizon=50", "asdg", "2"},
                      ResumeCase{"Hopper-v4", "gadb", ""}, ResumeCase{"Hopper-v4", "adfb", ""},
                      ResumeCase{"Quadratic-m6-k2:horizon=50", "asdg", "auto", "policy"},
                      ResumeCase{"Hopper-v4", "gadb", "", "policy"}),
    [](const auto& info) {
      std::string name = testing::env_estimator_name(info.param.env, info.param.estimator);
      if (std::string(info.param.units) == "policy") name.append("_policy");
      return name;
    });

TEST(Trainer, PresetsSetUpTheirPartitionBaselineAndCovariance) {
  RunSpec c = small_config("Quadratic-m6-k2:horizon=50", 4);
  algo::set_setting(c, "estimator", "asdg");
  algo::set_setting(c, "subspaces", "2");
  c.partition_warmup = 1;
  c.partition_patience = 1;
  Trainer asdg(c);
  // The resolved choices are written back, so config.json says what ran.
  EXPECT_EQ(asdg.spec().baseline, estimator::Baseline::kRb);
  EXPECT_EQ(asdg.spec().covariance, policy::Covariance::kBlock);
  EXPECT_EQ(asdg.policy().partition().num_blocks(), 1);  // warm-up
  ASSERT_NE(asdg.partition_learner(), nullptr);
  IterationStats s = asdg.iterate();
  EXPECT_TRUE(std::isfinite(s.critic_loss));
  EXPECT_TRUE(std::isfinite(s.critic_explained_variance));
  s = asdg.iterate();
  EXPECT_EQ(s.subspaces, 2);
  EXPECT_EQ(asdg.policy().partition().num_blocks(), 2);
  EXPECT_EQ(s.partition, asdg.policy().partition().to_string());

  c = small_config("Quadratic-m6-k2:horizon=50", 2);
  algo::set_setting(c, "estimator", "adfb");
  Trainer adfb(c);
  EXPECT_EQ(adfb.policy().partition(), Partition::singletons(6));
  EXPECT_EQ(adfb.partition_learner(), nullptr);
  EXPECT_EQ(adfb.iterate().subspaces, 6);

  algo::set_setting(c, "estimator", "ppo");
  algo::set_setting(c, "subspaces", "true");
  Trainer oracle(c);
  const env::QuadraticTask task(env::parse_quadratic("Quadratic-m6-k2:horizon=50", {}));
  EXPECT_EQ(oracle.policy().partition(), task.partition());
  const IterationStats p = oracle.iterate();
  EXPECT_TRUE(std::isnan(p.critic_loss));  // ppo has no critic

  algo::set_setting(c, "estimator", "gadb");
  c.subspaces.reset();
  Trainer gadb(c);
  EXPECT_EQ(gadb.spec().baseline, estimator::Baseline::kStein);
  EXPECT_EQ(gadb.policy().partition().num_blocks(), 1);
  EXPECT_TRUE(std::isfinite(gadb.iterate().policy_loss));

  c = small_config("Hopper-v4", 2);
  algo::set_setting(c, "subspaces", "true");
  EXPECT_THROW(Trainer{c}, Error);  // Hopper has no known partition
}

// The update's two parts (policy, value network) run on two threads, or in
// turn on one; with three, either worker may take the second part. On
// Hopper-v4 the networks are alike and the policy is all part 0's; with 40
// action dimensions part 1 takes a share of the policy's columns as well.
class SameRunOnAnyThreadCount : public ::testing::TestWithParam<const char*> {};

TEST_P(SameRunOnAnyThreadCount, OneTwoOrThreeThreads) {
  RunSpec a = small_config(GetParam(), 2), b = a, c = a;
  algo::set_setting(a, "estimator", "asdg");
  b = c = a;
  b.threads = 1;
  c.threads = 3;
  Trainer ta(a), tb(b), tc(c);
  const Index mb = a.minibatch_size();
  const Index first = policy_share_columns(mb, ta.policy().num_params(), ta.value_params().size());
  if (std::string(GetParam()) == "Hopper-v4") {
    EXPECT_EQ(first, mb);
  } else {
    EXPECT_LT(first, mb);
  }
  for (int i = 0; i < 2; ++i) {
    const auto sa = signature(ta.iterate());
    expect_same(sa, signature(tb.iterate()));
    expect_same(sa, signature(tc.iterate()));
  }
  EXPECT_EQ(ta.policy().params(), tb.policy().params());
  EXPECT_EQ(ta.policy().params(), tc.policy().params());
  EXPECT_EQ(ta.value_params(), tc.value_params());
}

INSTANTIATE_TEST_SUITE_P(Trainer, SameRunOnAnyThreadCount,
                         ::testing::Values("Hopper-v4", "Quadratic-m40-k8"), [](const auto& info) {
                           return testing::env_estimator_name(info.param, "asdg");
                         });

// The policy's share 0: the whole minibatch for alike networks, an even
// split (in blocks of 16 columns) as the policy's work grows without bound,
// and the balance p c = p (mb - c) + v mb between.
TEST(Update, PolicySharesBalanceTheTwoThreads) {
  EXPECT_EQ(policy_share_columns(64, 5138, 4993), 64);
  EXPECT_EQ(policy_share_columns(64, 1000, 4000), 64);  // the value network is the larger
  EXPECT_EQ(policy_share_columns(64, 1000000, 1), 32);
  EXPECT_EQ(policy_share_columns(256, 3000, 1000), 176);  // 256 * 4/6 = 170.7: 11 blocks of 16
  EXPECT_EQ(policy_share_columns(7, 1000000, 1), 4);      // at least half
  EXPECT_EQ(policy_share_columns(1, 1000000, 1), 1);
}

TEST(Trainer, CorruptedOrMismatchedCheckpointsAreRejected) {
  Trainer t(small_config("Hopper-v4", 2));
  t.iterate();
  auto bytes = t.checkpoint().encode();
  bytes[bytes.size() / 2] ^= 0x40;
  EXPECT_THROW(io::Checkpoint::decode(bytes, "ck"), Error);
  // A checkpoint whose policy section belongs to another task.
  Trainer other(small_config("Walker2d-v4", 2));
  io::Checkpoint mixed = t.checkpoint();
  mixed.set("policy", other.checkpoint().get("policy"));
  EXPECT_THROW(Trainer::from_checkpoint(mixed), Error);
  io::Checkpoint missing = t.checkpoint();
  io::Checkpoint partial;
  partial.set("config", missing.get("config"));
  EXPECT_THROW(Trainer::from_checkpoint(partial), Error);
}

TEST(Trainer, BadSettingsAreRejected) {
  RunSpec c = small_config("Hopper-v4", 2);
  c.minibatches = 1000;
  EXPECT_THROW(Trainer{c}, Error);
  c = small_config("Hopper-v4", 2);
  EXPECT_THROW(algo::set_setting(c, "estimator", "reinforce"), Error);
  c = small_config("Nowhere-v0", 2);
  EXPECT_THROW(Trainer{c}, Error);
  c = small_config("Hopper-v4", 2);
  c.gamma = 1.5;
  EXPECT_THROW(Trainer{c}, Error);
}

// policy_factored: the weights across the task's blocks start at zero and
// stay zero through training, while the others learn; a task without
// observation blocks is refused by name.
TEST(Trainer, FactoredPolicyKeepsItsBlocksApartThroughTraining) {
  RunSpec c = small_config("PointMass-n3", 3);
  c.policy_factored = true;
  Trainer t(c);
  const VectorD start = t.policy().params().cast<double>();
  while (!t.done()) (void)t.iterate();
  const auto& mask = t.policy().mean_mask();
  const Index net = t.policy().mean_network().num_params();
  ASSERT_EQ(mask.size(), net);
  const VectorD end = t.policy().params().cast<double>();
  int kept = 0, moved = 0;
  for (Index i = 0; i < net; ++i) {
    if (mask[i] == 0) {
      EXPECT_EQ(end[i], 0.0) << i;
    } else {
      ++kept;
      moved += end[i] != start[i] ? 1 : 0;
    }
  }
  EXPECT_LT(kept, net / 2);  // three blocks keep about a third of the weights
  EXPECT_GT(moved, kept * 9 / 10);
  c = small_config("Hopper-v4", 1);
  c.policy_factored = true;
  testing::expect_error([&] { Trainer{c}; },
                        {"policy_factored needs a task that knows its blocks' observations; "
                         "Hopper-v4 does not"});
}

// A factored policy of 50 agents with a hidden unit each keeps 2% of its
// weights in every layer, so each layer is sparse and the update walks the
// live parameters alone (nn/param_spans.hpp): the cut weights stay zero,
// the kept ones move, and one thread gives the same run as two.
TEST(Trainer, SparseFactoredPolicyUpdatesItsLiveParametersAlone) {
  RunSpec c = small_config("PointMass-n50", 2);
  c.policy_factored = true;
  c.policy_hidden = {50, 50};
  RunSpec one = c;
  one.threads = 1;
  Trainer two_threads(c), one_thread(one);
  const auto& net = two_threads.policy().mean_network();
  for (Index l = 0; l < net.num_layers(); ++l) ASSERT_TRUE(net.sparse(l)) << l;
  const VectorD start = two_threads.policy().params().cast<double>();
  while (!two_threads.done())
    expect_same(signature(two_threads.iterate()), signature(one_thread.iterate()));
  EXPECT_EQ(two_threads.policy().params(), one_thread.policy().params());
  const auto& mask = two_threads.policy().mean_mask();
  const VectorD end = two_threads.policy().params().cast<double>();
  int kept = 0, moved = 0;
  for (Index i = 0; i < net.num_params(); ++i) {
    if (mask[i] == 0) {
      EXPECT_EQ(end[i], 0.0) << i;
    } else {
      ++kept;
      moved += end[i] != start[i] ? 1 : 0;
    }
  }
  EXPECT_LT(kept, net.num_params() / 20);
  EXPECT_GT(moved, kept * 9 / 10);
  const Index np = two_threads.policy().num_params();
  EXPECT_NE(end.tail(np - net.num_params()), start.tail(np - net.num_params()));  // log std
}

// The critic's fit stops on its held-out samples: never more epochs than
// --critic-epochs; with no held-out share it runs them all. A configuration
// written before the setting existed (no key) means no held-out share.
TEST(Trainer, CriticFitStopsEarlyOnItsHeldOutSamples) {
  RunSpec c = small_config("Quadratic-m6-k2:horizon=50", 6);
  algo::set_setting(c, "estimator", "asdg");
  c.critic_epochs = 4;
  EXPECT_EQ(c.critic_holdout_size(), 26);  // 10% of 256
  Trainer early(c);
  std::vector<int> epochs;
  while (!early.done()) epochs.push_back(early.iterate().critic_epochs);
  for (int e : epochs) {
    EXPECT_GE(e, 0);
    EXPECT_LE(e, 4);
  }
  c.critic_holdout = 0.0;
  Trainer all(c);
  while (!all.done()) EXPECT_EQ(all.iterate().critic_epochs, 4);

  nlohmann::json j = c;
  j.erase("critic_holdout");
  j.erase("format");  // a configuration of format 1
  RunSpec old = small_config("Hopper-v4", 1);
  from_json(j, old);
  EXPECT_EQ(old.critic_holdout, 0.0);
  j["critic_holdout"] = 0.25;
  from_json(j, old);
  EXPECT_EQ(old.critic_holdout, 0.25);

  for (double bad : {0.6, -0.1, 0.001}) {
    c.critic_holdout = bad;
    EXPECT_THROW(Trainer{c}, Error) << bad;
  }
}

// The baselines come from c Q with c fitted on the previous batch: 0 in the
// first iteration, so that iteration's policy update is the one without a
// baseline, bit for bit (every baseline, and stein's dQ/da, is scaled);
// later c lies in [0, 1]. Without shrinking c is 1. A configuration
// without the key means no shrinking.
TEST(Trainer, BaselinesShrinkByThePreviousBatchsFit) {
  for (const char* preset : {"asdg", "gadb"}) {
    RunSpec c = small_config("Quadratic-m6-k2:horizon=50", 6);
    algo::set_setting(c, "estimator", preset);
    algo::set_setting(c, "subspaces", std::string(preset) == "asdg" ? "2" : "");
    RunSpec none = c;
    algo::set_setting(none, "baseline", "none");
    Trainer shrunk(c), plain(none);
    EXPECT_EQ(shrunk.iterate().baseline_scale, 0.0) << preset;
    plain.iterate();
    EXPECT_EQ(shrunk.policy().params(), plain.policy().params()) << preset;
    std::vector<double> scales;
    while (!shrunk.done()) scales.push_back(shrunk.iterate().baseline_scale);
    for (double s : scales) {
      EXPECT_GE(s, 0.0) << preset;
      EXPECT_LE(s, 1.0) << preset;
    }
    EXPECT_GT(*std::max_element(scales.begin(), scales.end()), 0.0) << preset;

    c.critic_shrink = false;
    Trainer full(c);
    EXPECT_EQ(full.iterate().baseline_scale, 1.0) << preset;
    EXPECT_NE(full.policy().params(), plain.policy().params()) << preset;
  }
  nlohmann::json j = small_config("Hopper-v4", 1);
  j.erase("critic_shrink");
  j.erase("format");  // a configuration of format 1
  RunSpec old = small_config("Hopper-v4", 1);
  from_json(j, old);
  EXPECT_FALSE(old.critic_shrink);
}

// A critic in policy units is another critic: its parameters leave the
// raw one's after the first fit. The first iteration's policy update is
// the same (the shrunk baselines are zero), later ones are not. A
// configuration without the key is a run from before policy units: raw.
TEST(Trainer, CriticInPolicyUnitsIsAnotherCritic) {
  RunSpec c = small_config("Quadratic-m6-k2:horizon=50", 3);
  algo::set_setting(c, "estimator", "asdg");
  algo::set_setting(c, "critic_action_units", "raw");
  RunSpec p = c;
  algo::set_setting(p, "critic_action_units", "policy");
  Trainer raw(c), units(p);
  EXPECT_TRUE(raw.critic_params() == units.critic_params());
  raw.iterate();
  units.iterate();
  EXPECT_TRUE(raw.policy().params() == units.policy().params());
  EXPECT_FALSE(raw.critic_params() == units.critic_params());
  while (!raw.done()) raw.iterate();
  while (!units.done()) units.iterate();
  EXPECT_FALSE(raw.policy().params() == units.policy().params());

  nlohmann::json j = p;
  j.erase("critic_action_units");
  RunSpec old = small_config("Hopper-v4", 1);
  old.critic_action_units = estimator::ActionUnits::kPolicy;
  from_json(j, old);
  EXPECT_EQ(old.critic_action_units, estimator::ActionUnits::kRaw);
}

// Without --gamma the run takes the task's discount: 0 for the quadratic
// tasks (an action changes only its own reward), also inside composites,
// 0.99 for locomotion; a given value always wins. The resolved value is in
// the config that config.json and the checkpoint record.
TEST(Trainer, DiscountDefaultsToTheTasks) {
  const std::vector<std::pair<std::string, double>> cases = {
      {"Hopper-v4", 0.99}, {"Quadratic-m6-k2", 0.0}, {"2x-Quadratic-m4-k2", 0.0}};
  for (const auto& [env, expected] : cases) {
    RunSpec c = small_config(env, 1);
    c.gamma.reset();
    EXPECT_EQ(Trainer(c).spec().gamma, expected) << env;
    c.gamma = 0.5;
    EXPECT_EQ(Trainer(c).spec().gamma, 0.5) << env;
  }
  RunSpec c = small_config("Hopper-v4", 1);
  c.gamma = -0.5;
  EXPECT_THROW(Trainer{c}, Error);
}

TEST(Trainer, NonFiniteUpdatesStopWithAMessage) {
  RunSpec c = small_config("Hopper-v4", 20);
  c.learning_rate = 1e30;
  c.anneal_lr = false;
  Trainer t(c);
  try {
    while (!t.done()) t.iterate();
    FAIL() << "a learning rate of 1e30 never produced a non-finite value";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not finite"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("iteration"), std::string::npos) << e.what();
  }
}

TEST(Trainer, ShortRunOnTheQuadraticTaskImproves) {
  // Measured with this seed: the episodes of the first iterations return
  // about -186 (200 steps each), those of iteration 25 about -79. The
  // assertion asks for half of that gain: the last return must exceed the
  // first by at least half its magnitude.
  RunSpec c;
  c.env = "Quadratic-m4-k2";
  c.envs = 4;
  c.steps_per_iteration = 1024;
  c.minibatches = 8;
  c.steps = 1024L * 25;
  c.seed = 3;
  Trainer t(c);
  double first = std::nan(""), last = std::nan("");
  while (!t.done()) {
    const IterationStats s = t.iterate();
    if (std::isnan(first) && !std::isnan(s.episode_return_mean)) first = s.episode_return_mean;
    if (!std::isnan(s.episode_return_mean)) last = s.episode_return_mean;
  }
  ASSERT_FALSE(std::isnan(first));
  EXPECT_GT(last, first + 0.5 * std::abs(first)) << "first " << first << " last " << last;
}

// At theta = theta_old every ratio is 1 and nothing is clipped, so the
// surrogate's gradient is the vanilla policy gradient
// -mean(grad log pi(a|s) * Ahat), checked here by finite differences of
// mean(log pi * Ahat) over policy parameters.
TEST(Surrogate, GradientAtThetaOldIsTheVanillaPolicyGradient) {
  policy::GaussianPolicyConfig pc;
  pc.obs_dim = 5;
  pc.act_dim = 3;
  pc.hidden = {8};
  policy::GaussianPolicy pi(pc, Partition::single_block(3));
  Rng rng(2);
  pi.init(rng);
  pi.log_std() << -0.3f, 0.2f, 0.1f;
  const Index batch = 16;
  Matrix obs(5, batch), act, xi, logp_old, logp_new, grad_logp;
  for (Index i = 0; i < obs.size(); ++i) obs.data()[i] = static_cast<Scalar>(rng.normal());
  policy::GaussianPolicy::Workspace ws;
  pi.sample(obs, rng, act, xi, ws);
  Matrix adv(1, batch);
  for (Index b = 0; b < batch; ++b) adv(0, b) = static_cast<Scalar>(rng.normal());
  pi.log_prob_blocks(obs, act, logp_old, ws);
  logp_new = logp_old;
  const auto stats = estimator::clipped_surrogate(logp_new, logp_old, adv, 0.2, grad_logp);
  EXPECT_EQ(stats.clip_frac, 0.0);
  EXPECT_NEAR(stats.loss, -adv.cast<double>().mean(), 1e-6);
  Vector grad = Vector::Zero(pi.num_params());
  pi.backward(obs, ws, {.log_prob = &grad_logp}, grad.data());

  auto objective = [&](const policy::GaussianPolicy& p) {
    Matrix lp;
    policy::GaussianPolicy::Workspace w;
    p.log_prob_blocks(obs, act, lp, w);
    return (lp.cast<double>().array() * adv.cast<double>().array()).mean();
  };
  // Float parameters: h = 1e-2 keeps the rounding error (~1e-7 / h) and the
  // truncation error (~h^2) of the central difference near 1e-4.
  const double h = 1e-2;
  double max_err = 0.0, max_ref = 0.0;
  for (Index i = 0; i < pi.num_params(); i += 3) {
    policy::GaussianPolicy plus = pi, minus = pi;
    plus.params()[i] += static_cast<Scalar>(h);
    minus.params()[i] -= static_cast<Scalar>(h);
    const double fd = (objective(plus) - objective(minus)) / (2 * h);
    max_err = std::max(max_err, std::abs(-fd - static_cast<double>(grad[i])));
    max_ref = std::max(max_ref, std::abs(fd));
  }
  EXPECT_GT(max_ref, 1e-2);
  EXPECT_LT(max_err, 2e-3 * std::max(1.0, max_ref)) << "max |fd| " << max_ref;
}

TEST(Surrogate, ClippingZeroesTheGradientOutsideTheTrustRegion) {
  Matrix lp_old = Matrix::Zero(2, 4), lp_new(2, 4), adv(2, 4), grad;
  // ratios: e^0.5 (above 1 + eps) and e^-0.5 (below 1 - eps), each with both advantage signs.
  lp_new << 0.5f, 0.5f, -0.5f, -0.5f, 0.0f, 0.1f, 0.0f, -0.1f;
  adv << 1.0f, -1.0f, 1.0f, -1.0f, 2.0f, 2.0f, -2.0f, -2.0f;
  const auto s = estimator::clipped_surrogate(lp_new, lp_old, adv, 0.2, grad);
  EXPECT_EQ(grad(0, 0), 0.0f);                             // rho high, A > 0: clipped
  EXPECT_NEAR(grad(0, 1), std::exp(0.5f) / 4.0f, 1e-6);    // rho high, A < 0: -rho A / B
  EXPECT_NEAR(grad(0, 2), -std::exp(-0.5f) / 4.0f, 1e-6);  // rho low, A > 0: unclipped
  EXPECT_EQ(grad(0, 3), 0.0f);                             // rho low, A < 0: clipped
  EXPECT_NEAR(grad(1, 0), -2.0f / 4.0f, 1e-6);             // inside the region
  EXPECT_NEAR(s.clip_frac, 4.0 / 8.0, 1e-12);
  EXPECT_GT(s.approx_kl, 0.0);
}

}  // namespace
}  // namespace posa::algo
