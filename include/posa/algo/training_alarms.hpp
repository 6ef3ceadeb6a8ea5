#pragma once
// Signs, read from the iterations' statistics, that a run's settings do not
// suit its task: each is raised once per training session, as one line that
// says what was measured and which setting to change. Both were measured at
// 1,000 action dims (PointMass-n500, Quadratic-m1000-k200; docs/RESULTS.md,
// "Learning at a thousand action dims"):
//
// - the policy's steps: approx_kl above kKlLimit in kKlIterations
//   iterations in a row. PPO's trust region is a KL of about 0.01-0.05; the
//   default rate 3e-4 gives 2,000 there (clip fraction 0.9), 1e-5 gives 0.02.
// - the critic's fit: early stopping kept none of its epochs (the held-out
//   error never improved) in kCriticIterations fitted iterations in a row,
//   so its baselines and the learned partition come from parameters it was
//   never trained to. With the default critic_lr 1e-3 that held for all 489
//   iterations of a 1M-step run; 1e-5 trains it (1-4 epochs kept).

#include <string>
#include <vector>

#include "posa/algo/spec.hpp"
#include "posa/algo/stats.hpp"

namespace posa::algo {

class TrainingAlarms {
 public:
  static constexpr double kKlLimit = 1.0;
  static constexpr int kKlIterations = 3;
  // 20 in a row: where the critic does learn (Quadratic-m40-k8, 100k
  // steps) 31-43% of its fits keep no epoch, in runs of at most 3; 20 in
  // a row at 43% have a probability of 5e-8.
  static constexpr int kCriticIterations = 20;

  explicit TrainingAlarms(const RunSpec& spec);

  // The alarms that iteration `s` raises (none, or lines not raised before).
  std::vector<std::string> after_iteration(const IterationStats& s);

 private:
  std::string kl_alarm(const IterationStats& s) const;
  std::string critic_alarm() const;

  const RunSpec& spec_;
  int high_kl_run_ = 0, unfitted_run_ = 0;
  bool kl_raised_ = false, critic_raised_ = false;
};

}  // namespace posa::algo
