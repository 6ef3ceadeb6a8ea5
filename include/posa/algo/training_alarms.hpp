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

#include <optional>
#include <string>
#include <vector>

#include "posa/algo/spec.hpp"
#include "posa/algo/stats.hpp"
#include "posa/estimator/preset.hpp"
#include "posa/partition/partition.hpp"

namespace posa::algo {

// A setting checked before the first iteration: the critic's latent size
// against the blocks it is asked to show. At one state the critic's action
// Hessian is diag(d) + V V^T with V of m x critic_fm; for its off-diagonal
// part to be block-diagonal with K blocks that interact inside, the rows
// of V in different blocks must be orthogonal, so K <= critic_fm
// (partition/factor_fit.hpp). Only the average over states can show more,
// and measured it shows them late (Quadratic-m200-k40, 300k steps: ARI
// 0.53 with critic_fm 8, 0.90 with 48). Returns the warning's line when the
// estimator learns its partition from the critic and wants more blocks
// than critic_fm: a fixed K, or with auto K the task's true partition's
// blocks of two or more dims; "" otherwise (also when nothing says how
// many blocks there are).
std::string critic_rank_warning(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                                const std::optional<Partition>& true_partition);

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
