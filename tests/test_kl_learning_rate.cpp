// The KL-targeted learning rate (RunSpec::kl_target): the rule, what it
// does to a short run, its place in the checkpoint and its settings'
// errors.

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "error_matchers.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/algo/update.hpp"
#include "posa/core/error.hpp"
#include "posa/io/checkpoint.hpp"
#include "run_signature.hpp"
#include "small_spec.hpp"

namespace posa::algo {
namespace {

using testing::expect_continues;
using testing::resumed_after;
using testing::run_to_end;

using testing::expect_error;

// Values worked by hand: target 0.01, so the rate falls above 0.02 and
// rises below 0.005; bounds [1e-6, 1e-2].
TEST(KlLearningRate, RuleLowersRaisesOrKeepsTheRateWithinItsBounds) {
  const auto rule = [](double lr, double kl) {
    return kl_adapted_learning_rate(lr, kl, 0.01, 1e-6, 1e-2);
  };
  EXPECT_DOUBLE_EQ(rule(3e-4, 0.03), 2e-4);     // 3e-4 / 1.5
  EXPECT_DOUBLE_EQ(rule(3e-4, 0.0201), 2e-4);   // just above twice the target
  EXPECT_DOUBLE_EQ(rule(3e-4, 0.004), 4.5e-4);  // 3e-4 * 1.5
  EXPECT_DOUBLE_EQ(rule(3e-4, 0.0), 4.5e-4);
  // On the thresholds and in between: unchanged.
  EXPECT_EQ(rule(3e-4, 0.02), 3e-4);
  EXPECT_EQ(rule(3e-4, 0.005), 3e-4);
  EXPECT_EQ(rule(3e-4, 0.01), 3e-4);
  EXPECT_EQ(rule(3e-4, 0.015), 3e-4);
  // A KL that is not a number changes nothing.
  EXPECT_EQ(rule(3e-4, std::nan("")), 3e-4);
  // Clipped: 1.2e-6 / 1.5 = 8e-7 < 1e-6, 8e-3 * 1.5 = 1.2e-2 > 1e-2.
  EXPECT_EQ(rule(1.2e-6, 0.05), 1e-6);
  EXPECT_EQ(rule(8e-3, 0.001), 1e-2);
  EXPECT_EQ(rule(1e-6, 0.05), 1e-6);
  EXPECT_EQ(rule(1e-2, 0.001), 1e-2);
  // Another target: 0.5, thresholds 1 and 0.25.
  EXPECT_DOUBLE_EQ(kl_adapted_learning_rate(0.09, 1.5, 0.5, 1e-3, 1.0), 0.06);
  EXPECT_DOUBLE_EQ(kl_adapted_learning_rate(0.09, 0.2, 0.5, 1e-3, 1.0), 0.135);
  EXPECT_EQ(kl_adapted_learning_rate(0.09, 0.6, 0.5, 1e-3, 1.0), 0.09);
}

RunSpec kl_config(int iterations, double kl_target) {
  RunSpec c = testing::small_spec("Hopper-v4", "ppo", iterations);
  c.threads = 2;
  c.seed = 7;
  c.anneal_lr = false;
  c.learning_rate = 3e-4;
  c.kl_target = kl_target;
  return c;
}

std::vector<IterationStats> run(const RunSpec& c) {
  Trainer t(c);
  std::vector<IterationStats> rows;
  while (!t.done()) rows.push_back(t.iterate());
  return rows;
}

// A target far below any update's KL: the rate falls by 1.5 each
// iteration, 3e-4, 2e-4, 1.333e-4, then the floor 1e-4 (8.9e-5 clipped).
TEST(KlLearningRate, TinyTargetLowersTheRateToTheFloor) {
  RunSpec c = kl_config(6, 1e-8);
  c.lr_min = 1e-4;
  const auto rows = run(c);
  const std::vector<double> expected{3e-4, 2e-4, 3e-4 / 2.25, 1e-4, 1e-4, 1e-4};
  ASSERT_EQ(rows.size(), expected.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_DOUBLE_EQ(rows[i].learning_rate, expected[i]) << "iteration " << i + 1;
    EXPECT_GT(rows[i].approx_kl, 2e-8) << "iteration " << i + 1;
  }
}

// A target far above any update's KL: the rate rises by 1.5 each
// iteration, 3e-4, 4.5e-4, 6.75e-4, then the ceiling 1e-3 (1.0125e-3
// clipped).
TEST(KlLearningRate, HugeTargetRaisesTheRateToTheCeiling) {
  RunSpec c = kl_config(6, 1e3);
  c.lr_max = 1e-3;
  const auto rows = run(c);
  const std::vector<double> expected{3e-4, 4.5e-4, 6.75e-4, 1e-3, 1e-3, 1e-3};
  ASSERT_EQ(rows.size(), expected.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_DOUBLE_EQ(rows[i].learning_rate, expected[i]) << "iteration " << i + 1;
    EXPECT_LT(rows[i].approx_kl, 500.0) << "iteration " << i + 1;
  }
}

// The adapted rate is part of the run's state: a run interrupted after 3
// iterations (its rate lowered 3 times) resumes bit-identically.
TEST(KlLearningRate, ResumedRunMatchesAnUninterruptedOne) {
  RunSpec c = kl_config(6, 1e-8);
  c.lr_min = 1e-5;  // above every rate of the run: 3e-4 / 1.5^5 = 4e-5
  Trainer straight(c);
  const auto rows = run_to_end(straight);
  EXPECT_DOUBLE_EQ(rows[5][10], 3e-4 / std::pow(1.5, 5));  // entry 10: the rate

  auto resumed = resumed_after(c, 3);
  EXPECT_EQ(resumed->iteration(), 3);
  expect_continues(*resumed, rows, 3);
  EXPECT_TRUE(resumed->policy().params() == straight.policy().params());
  EXPECT_TRUE(resumed->done());
}

// Without kl_target the checkpoint holds no rate, so its progress section
// is as before the option existed; with it, one double more.
TEST(KlLearningRate, OnlyRunsWithATargetCheckpointTheRate) {
  RunSpec with = kl_config(1, 0.01);
  RunSpec without = with;
  without.kl_target.reset();
  Trainer a(with), b(without);
  EXPECT_EQ(a.checkpoint().get("progress").size(), b.checkpoint().get("progress").size() + 8);
}

TEST(KlLearningRate, SettingsErrorsNameTheSettings) {
  RunSpec spec;
  expect_error([&] { set_setting(spec, "kl_target", "0"); }, {"kl_target must be positive, got 0"});
  expect_error([&] { set_setting(spec, "lr_min", "-1"); }, {"lr_min must be positive"});
  set_setting(spec, "kl_target", "0.01");
  expect_error([&] { spec.validate(); }, {"kl_target", "anneal_lr", "set anneal_lr false"});
  spec.anneal_lr = false;
  spec.validate();
  spec.learning_rate = 0.02;
  expect_error([&] { spec.validate(); },
               {"with kl_target, learning_rate (0.02) must lie in [lr_min, lr_max] = [1e-06, "
                "0.01]"});
  spec.learning_rate = 3e-4;
  spec.lr_min = 0.1;
  expect_error([&] { spec.validate(); }, {"lr_min (0.1) must be at most lr_max (0.01)"});
  // Without kl_target the bounds do not constrain learning_rate.
  spec = RunSpec{};
  spec.learning_rate = 0.5;
  spec.validate();
  set_setting(spec, "kl_target", "");  // unset again: off
  EXPECT_FALSE(spec.kl_target.has_value());
}

// value_lr: the value network's own rate, annealed with the policy's and
// never adapted; unset, the policy's rate of the iteration.
TEST(ValueLearningRate, IsItsOwnAnnealedRateOrThePolicys) {
  RunSpec c = testing::small_spec("Quadratic-m6-k2", "ppo", 4);
  Trainer t(c);
  (void)t.iterate();  // a quarter of the run done
  const TrainState& state = t.state();
  EXPECT_EQ(iteration_value_learning_rate(c, state, 1.5e-4), 1.5e-4);
  c.value_lr = 1e-3;
  EXPECT_DOUBLE_EQ(iteration_value_learning_rate(c, state, 1.5e-4), 0.75e-3);
  c.anneal_lr = false;
  c.kl_target = 0.01;  // adapts the policy's rate only
  EXPECT_EQ(iteration_value_learning_rate(c, state, 2e-5), 1e-3);
}

// A run whose value_lr is its learning_rate is the run without it; another
// value_lr trains another value network.
TEST(ValueLearningRate, MovesTheValueNetworkAtItsOwnRate) {
  RunSpec c = testing::small_spec("Quadratic-m6-k2", "ppo", 2);
  Trainer plain(c);
  run_to_end(plain);
  c.value_lr = c.learning_rate;
  Trainer same(c);
  run_to_end(same);
  EXPECT_TRUE(same.state().value.params == plain.state().value.params);
  EXPECT_TRUE(same.policy().params() == plain.policy().params());
  c.value_lr = 10 * c.learning_rate;
  Trainer faster(c);
  run_to_end(faster);
  const double moved_plain = (plain.state().value.params - Trainer(c).state().value.params).norm();
  const double moved_faster =
      (faster.state().value.params - Trainer(c).state().value.params).norm();
  EXPECT_GT(moved_faster, 3 * moved_plain);
}

// kl_stop (Stable-Baselines3's target_kl): the update ends at the first
// minibatch after the iteration's first whose KL, before its step,
// exceeds 1.5 times it. Counted by the optimisers' steps.
RunSpec kl_stop_config(const char* estimator, int threads) {
  RunSpec c = testing::small_spec("Quadratic-m40-k8", estimator, 2);
  c.seed = 7;
  c.threads = threads;
  return c;
}

// The first iteration's approx KL without kl_stop (the mean over its
// minibatches: the KL grows through the update, so its last minibatches
// are above it).
double first_kl(const RunSpec& c) {
  Trainer t(c);
  return t.iterate().approx_kl;
}

TEST(KlStop, EndsTheUpdateAtTheFirstMinibatchAboveTheBound) {
  for (int threads : {1, 2}) {
    RunSpec c = kl_stop_config("ppo", threads);
    const long full = static_cast<long>(c.epochs) * c.minibatches * 2;  // 2 iterations
    const double kl = first_kl(c);
    ASSERT_GT(kl, 1e-4);
    Trainer off(c);
    c.kl_stop = 1e9;  // never reached: the same run as without it
    Trainer loose(c);
    c.kl_stop = 1e-12;  // every step exceeds it: one step an iteration
    Trainer tight(c);
    c.kl_stop = kl / 1.5;  // the bound is the mean KL: reached within the update
    Trainer middle(c);
    while (!off.done()) {
      const IterationStats a = off.iterate(), b = loose.iterate(), t = tight.iterate();
      testing::expect_same(testing::signature(a), testing::signature(b));
      // The reported KL is the mean over the minibatches that stepped: the
      // first one alone, under the policy that collected the batch.
      EXPECT_LT(std::abs(t.approx_kl), 1e-6) << threads;
      // From the same policy, the first iteration stops before its KL
      // reaches the full update's.
      const IterationStats m = middle.iterate();
      if (a.iteration == 1) {
        EXPECT_LT(m.approx_kl, a.approx_kl) << threads;
      }
    }
    EXPECT_EQ(off.state().policy_adam.steps(), full);
    EXPECT_EQ(loose.state().policy.params(), off.state().policy.params());
    EXPECT_EQ(tight.state().policy_adam.steps(), 2);
    EXPECT_EQ(tight.state().value_adam.steps(), 2);  // the value network stops with it
    EXPECT_GT(middle.state().policy_adam.steps(), 2) << threads;
    EXPECT_LT(middle.state().policy_adam.steps(), full) << threads;
    EXPECT_EQ(middle.state().value_adam.steps(), middle.state().policy_adam.steps());
  }
}

// One thread and two stop at the same minibatch: the same run.
TEST(KlStop, OneThreadAndTwoStopAlike) {
  RunSpec one = kl_stop_config("asdg", 1), two = kl_stop_config("asdg", 2);
  one.kl_stop = two.kl_stop = first_kl(one) / 1.5;
  Trainer a(one), b(two);
  while (!a.done())
    testing::expect_same(testing::signature(a.iterate()), testing::signature(b.iterate()));
  const long full = static_cast<long>(one.epochs) * one.minibatches * 2;
  EXPECT_LT(a.state().policy_adam.steps(), full);
  EXPECT_EQ(a.state().policy_adam.steps(), b.state().policy_adam.steps());
  EXPECT_EQ(a.state().policy.params(), b.state().policy.params());
}

TEST(KlStop, SettingsErrorsNameTheSetting) {
  RunSpec c = testing::small_spec("Hopper-v4", "ppo", 1);
  c.kl_stop = 0.0;
  expect_error([&] { c.validate(); }, {"kl_stop"});
  c.kl_stop = 0.01;
  c.ranks = 2;
  expect_error([&] { c.validate(); },
               {"kl_stop runs in one process only (each rank's minibatch has its own KL)"});
}

}  // namespace
}  // namespace posa::algo
