// algo::TrainingAlarms: a policy step far beyond the trust region and a
// critic whose fit never keeps an epoch are each raised once, after as
// many iterations in a row as the header says and not before; the critic's
// latent size is checked against the blocks it is asked to show; and posa
// train prints them on runs that show them, and on no other.

#include <gtest/gtest.h>

#include <cmath>

#include "cli_runner.hpp"
#include "posa/algo/training_alarms.hpp"
#include "small_spec.hpp"

namespace posa {
namespace {

using algo::IterationStats;
using algo::TrainingAlarms;

IterationStats row(double approx_kl, int critic_epochs, bool has_critic = true) {
  IterationStats s;
  s.approx_kl = approx_kl;
  s.clip_frac = 0.9;
  s.learning_rate = 3e-4;
  s.critic_loss = has_critic ? 1.0 : std::nan("");
  s.critic_epochs = critic_epochs;
  return s;
}

TEST(TrainingAlarms, ALargeKlIsRaisedOnceAfterItsIterationsInARow) {
  const algo::RunSpec spec = testing::small_spec("Quadratic-m4-k2", "ppo", 10);
  TrainingAlarms alarms(spec);
  // Broken runs start the count again.
  for (int i = 0; i < 3 * TrainingAlarms::kKlIterations; ++i) {
    const bool high = i % TrainingAlarms::kKlIterations != 0;
    EXPECT_TRUE(alarms.after_iteration(row(high ? 2117.0 : 0.01, 1)).empty()) << i;
  }
  EXPECT_TRUE(alarms.after_iteration(row(0.01, 1)).empty());
  for (int i = 1; i < TrainingAlarms::kKlIterations; ++i)
    EXPECT_TRUE(alarms.after_iteration(row(2117.0, 1)).empty());
  const auto raised = alarms.after_iteration(row(2117.0, 1));
  ASSERT_EQ(raised.size(), 1u);
  EXPECT_EQ(raised[0],
            "posa train: warning: the policy's updates have an approx KL of 2.12e+03 (clip "
            "fraction 0.90) at learning rate 0.0003, far beyond PPO's trust region (about "
            "0.01-0.05): try --kl-target 0.02 --anneal-lr false, or a smaller --learning-rate");
  EXPECT_TRUE(alarms.after_iteration(row(2117.0, 1)).empty());  // once
  EXPECT_TRUE(alarms.after_iteration(row(TrainingAlarms::kKlLimit, 1)).empty());
}

TEST(TrainingAlarms, WithAKlTargetItSaysToStartLower) {
  algo::RunSpec spec = testing::small_spec("Quadratic-m4-k2", "ppo", 10);
  spec.kl_target = 0.02;
  TrainingAlarms alarms(spec);
  std::vector<std::string> raised;
  for (int i = 0; i < TrainingAlarms::kKlIterations; ++i)
    raised = alarms.after_iteration(row(5, 1));
  ASSERT_EQ(raised.size(), 1u);
  EXPECT_NE(raised[0].find("start it lower (--learning-rate)"), std::string::npos) << raised[0];
}

TEST(TrainingAlarms, ACriticThatKeepsNoEpochIsRaisedOnce) {
  algo::RunSpec spec = testing::small_spec("Quadratic-m4-k2", "asdg", 10);
  TrainingAlarms alarms(spec);
  for (int i = 1; i < TrainingAlarms::kCriticIterations; ++i)
    EXPECT_TRUE(alarms.after_iteration(row(0.01, 0)).empty()) << i;
  EXPECT_TRUE(alarms.after_iteration(row(0.01, 1)).empty());  // one kept epoch: again from 0
  for (int i = 1; i < TrainingAlarms::kCriticIterations; ++i)
    EXPECT_TRUE(alarms.after_iteration(row(0.01, 0)).empty()) << i;
  const auto raised = alarms.after_iteration(row(0.01, 0));
  ASSERT_EQ(raised.size(), 1u);
  EXPECT_EQ(raised[0],
            "posa train: warning: the critic's fit kept none of its epochs in 20 iterations in a "
            "row (its held-out error never improved), so its baselines and partition come from "
            "untrained parameters: try a smaller --critic-lr than 0.001 (1e-5 trains it at "
            "1,000 action dims)");
  for (int i = 0; i < 2 * TrainingAlarms::kCriticIterations; ++i)
    EXPECT_TRUE(alarms.after_iteration(row(0.01, 0)).empty());
}

TEST(TrainingAlarms, NoCriticOrNoHeldOutShareNoCriticAlarm) {
  algo::RunSpec spec = testing::small_spec("Quadratic-m4-k2", "ppo", 10);
  TrainingAlarms without_critic(spec);
  spec.critic_holdout = 0;
  TrainingAlarms without_holdout(spec);
  for (int i = 0; i < 3 * TrainingAlarms::kCriticIterations; ++i) {
    EXPECT_TRUE(without_critic.after_iteration(row(0.01, 0, false)).empty());
    EXPECT_TRUE(without_holdout.after_iteration(row(0.01, 0)).empty());
  }
}

// End to end: a critic learning rate of 10 never improves the held-out
// error, and a policy rate of 0.05 moves Quadratic-m4-k2's policy far out
// of the trust region; the defaults on the same run raise neither.
estimator::EstimatorSpec resolved(const std::string& preset, const std::string& subspaces, int m) {
  return estimator::resolve_estimator(
      estimator::parse_preset(preset),
      subspaces.empty() ? std::nullopt : std::optional(estimator::parse_subspaces(subspaces)),
      std::nullopt, std::nullopt, m);
}

TEST(CriticRankWarning, CountsTheInteractingBlocksAgainstCriticFm) {
  algo::RunSpec spec = testing::small_spec("Quadratic-m8-k3", "asdg", 2);
  spec.critic_fm = 2;
  // Three blocks of two or more dims and two singletons.
  const Partition truth(9, {{0, 1}, {2, 3, 4}, {5}, {6, 7}, {8}});
  const std::string line = algo::critic_rank_warning(spec, resolved("asdg", "", 9), truth);
  EXPECT_EQ(line,
            "posa train: warning: the partition is learned from a critic with critic_fm = 2, "
            "whose action Hessian can show at most 2 interacting blocks at one state, and 3 are "
            "wanted (the task's true partition has that many blocks of two or more dims): try "
            "--critic-fm 3 (at 200 dims with 40 blocks, 8 reached ARI 0.53 in 300k steps and 48 "
            "reached 0.90)");
  spec.critic_fm = 3;
  EXPECT_EQ(algo::critic_rank_warning(spec, resolved("asdg", "", 9), truth), "");
}

TEST(CriticRankWarning, AFixedLearnedKIsWhatIsWanted) {
  algo::RunSpec spec = testing::small_spec("Quadratic-m8-k3", "asdg", 2);
  spec.critic_fm = 4;
  const std::string line = algo::critic_rank_warning(spec, resolved("asdg", "5", 9), std::nullopt);
  EXPECT_NE(line.find("and 5 are wanted (the number of blocks asked for (--subspaces))"),
            std::string::npos)
      << line;
  EXPECT_EQ(algo::critic_rank_warning(spec, resolved("asdg", "4", 9), std::nullopt), "");
}

TEST(CriticRankWarning, SilentWhenThePartitionIsNotLearnedOrItsSizeUnknown) {
  algo::RunSpec spec = testing::small_spec("Quadratic-m8-k3", "asdg", 2);
  spec.critic_fm = 1;
  const Partition truth(6, {{0, 1}, {2, 3}, {4, 5}});
  for (const char* preset : {"ppo", "gadb", "adfb"})
    EXPECT_EQ(algo::critic_rank_warning(spec, resolved(preset, "", 6), truth), "") << preset;
  EXPECT_EQ(algo::critic_rank_warning(spec, resolved("asdg", "true", 6), truth), "");
  EXPECT_EQ(algo::critic_rank_warning(spec, resolved("asdg", "", 6), std::nullopt), "");
}

TEST(TrainingAlarms, PosaTrainPrintsWhatTheRunShows) {
  const std::string run =
      " --env Quadratic-m4-k2 --estimator asdg --envs 2 --steps-per-iteration "
      "128 --minibatches 4 --epochs 2 --steps 3200 --overwrite --out " +
      testing::fresh_dir("alarms").string();
  const auto bad = testing::run_cli("train" + run + " --critic-lr 10 --learning-rate 0.05");
  ASSERT_EQ(bad.exit_code, 0) << bad.output;
  EXPECT_NE(bad.output.find("warning: the critic's fit kept none of its epochs"), std::string::npos)
      << bad.output;
  EXPECT_NE(bad.output.find("warning: the policy's updates have an approx KL"), std::string::npos)
      << bad.output;
  const auto good = testing::run_cli("train" + run);
  ASSERT_EQ(good.exit_code, 0) << good.output;
  EXPECT_EQ(good.output.find("warning"), std::string::npos) << good.output;
  // Quadratic-m4-k2 has two blocks: one latent dim is too few.
  const auto narrow = testing::run_cli("train" + run + " --critic-fm 1 --steps 256");
  ASSERT_EQ(narrow.exit_code, 0) << narrow.output;
  EXPECT_NE(narrow.output.find("warning: the partition is learned from a critic with critic_fm = "
                               "1, whose action Hessian can show at most 1 interacting blocks at "
                               "one state, and 2 are wanted"),
            std::string::npos)
      << narrow.output;
}

}  // namespace
}  // namespace posa
