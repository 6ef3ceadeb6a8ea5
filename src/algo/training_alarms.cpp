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
