#include "posa/algo/training_alarms.hpp"

#include <cmath>
#include <cstdio>

namespace posa::algo {

namespace {

template <class... Args>
std::string printed(const char* format, Args... args) {
  char line[512];
  std::snprintf(line, sizeof line, format, args...);
  return line;
}

}  // namespace

std::string critic_rank_warning(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                                const std::optional<Partition>& true_partition) {
  if (estimator.source != estimator::PartitionSource::kLearned) return "";
  int wanted = estimator.fixed_k;
  const char* what = "the number of blocks asked for (--subspaces)";
  if (wanted == 0) {
    if (!true_partition) return "";
    for (const auto& block : true_partition->blocks()) wanted += block.size() >= 2 ? 1 : 0;
    what = "the task's true partition has that many blocks of two or more dims";
  }
  if (wanted <= spec.critic_fm) return "";
  return printed(
      "posa train: warning: the partition is learned from a critic with critic_fm = %ld, whose "
      "action Hessian can show at most %ld interacting blocks at one state, and %d are wanted "
      "(%s): try --critic-fm %d (at 200 dims with 40 blocks, 8 reached ARI 0.53 in 300k steps "
      "and 48 reached 0.90)",
      spec.critic_fm, spec.critic_fm, wanted, what, wanted);
}

TrainingAlarms::TrainingAlarms(const RunSpec& spec) : spec_(spec) {}

std::vector<std::string> TrainingAlarms::after_iteration(const IterationStats& s) {
  std::vector<std::string> raised;
  high_kl_run_ = s.approx_kl > kKlLimit ? high_kl_run_ + 1 : 0;
  if (!kl_raised_ && high_kl_run_ >= kKlIterations) {
    kl_raised_ = true;
    raised.push_back(kl_alarm(s));
  }
  // NaN critic_loss: a preset without a critic. No held-out share: every
  // epoch is kept, so there is nothing to count.
  if (!std::isnan(s.critic_loss) && spec_.critic_holdout > 0) {
    unfitted_run_ = s.critic_epochs == 0 ? unfitted_run_ + 1 : 0;
    if (!critic_raised_ && unfitted_run_ >= kCriticIterations) {
      critic_raised_ = true;
      raised.push_back(critic_alarm());
    }
  }
  return raised;
}

std::string TrainingAlarms::kl_alarm(const IterationStats& s) const {
  const char* what = spec_.kl_target
                         ? "the KL rule divides the rate by 1.5 an iteration: start it lower "
                           "(--learning-rate)"
                         : "try --kl-target 0.02 --anneal-lr false, or a smaller --learning-rate";
  return printed(
      "posa train: warning: the policy's updates have an approx KL of %.3g (clip fraction "
      "%.2f) at learning rate %.3g, far beyond PPO's trust region (about 0.01-0.05): %s",
      s.approx_kl, s.clip_frac, s.learning_rate, what);
}

std::string TrainingAlarms::critic_alarm() const {
  return printed(
      "posa train: warning: the critic's fit kept none of its epochs in %d iterations in a "
      "row (its held-out error never improved), so its baselines and partition come from "
      "untrained parameters: try a smaller --critic-lr than %.3g (1e-5 trains it at 1,000 "
      "action dims)",
      kCriticIterations, spec_.critic_lr);
}

}  // namespace posa::algo
