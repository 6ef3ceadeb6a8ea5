#pragma once
// Learning the partition of the action dims from the critic's action
// Hessian (docs/ESTIMATORS.md, "Learning the partition"): each iteration's
// statistic H_t = mean over the batch of |offdiag(V(s) V(s)^T)| is smoothed
// over iterations, and the smoothed matrix is split into blocks.
//
// The defaults below were chosen on planted partitions with noisy,
// per-iteration re-drawn statistics (bench/partition_study; the table and
// the reasons are in docs/RESULTS.md, "Partition learning").

#include <string>

#include "posa/core/types.hpp"
#include "posa/io/bytes.hpp"
#include "posa/partition/partition.hpp"
#include "posa/partition/split.hpp"

namespace posa::partition {

struct LearnerConfig {
  // Fixed number of blocks K after the warm-up; 0 chooses K each update
  // with auto_k(smoothed, tau, auto_rule).
  int subspaces = 0;
  // Average linkage recovered planted partitions best with a fixed K at
  // every noise level; single linkage (the paper's greedy) chains.
  SplitMethod method = SplitMethod::kAverageLinkage;
  // How K is chosen when subspaces == 0. On the planted-partition study's
  // synthetic noise the two rules are close (components 0.653, linkage
  // 0.625 over all noise levels); on the statistic of a real critic in
  // training (asdg on Quadratic-m40-k8) components found K = 1 or 2 (ARI
  // <= 0.14) and linkage the true blocks (peak ARI 0.92), so linkage is the
  // default (docs/RESULTS.md, "Partition learning in training").
  AutoKRule auto_rule = AutoKRule::kLinkage;
  // auto_k's threshold for auto_rule (only used when subspaces == 0);
  // default_tau(auto_rule): 2 was best of 1.5, 2, 2.5 and 3 for components.
  // Training's default (RunSpec::partition_tau) is 3: with the critic in
  // policy units the linkage rule at 2 merged true blocks late in 3 of 5
  // runs on Quadratic-m20-k4, at 3 in none of 10 (docs/RESULTS.md, "A
  // critic in policy units").
  double tau = 2.0;
  // alpha in Hbar_t = alpha Hbar_{t-1} + (1 - alpha) H_t, Hbar_0 = 0.
  // Larger alpha averages more noise away but follows a change in the
  // critic's structure more slowly; 0.9 was best on both together.
  double smoothing = 0.9;
  // Updates that keep K = 1, because a critic that has barely been fitted
  // has no structure to show. The first split is adopted at update
  // warmup + 1.
  int warmup = 5;
  // Hysteresis against flapping: after the first split, the current
  // partition is replaced (by the latest split) only once the split of the
  // smoothed matrix has differed from it for `patience` consecutive updates
  // (1 = at once); an update whose split agrees resets the count. 3 cut the
  // changes of partition by more than half without losing accuracy on a
  // fixed structure.
  int patience = 3;
};

// Checks every field (Error naming the field and its allowed range);
// num_dims bounds `subspaces`.
void check_config(const LearnerConfig& config, int num_dims);

class PartitionLearner {
 public:
  PartitionLearner(int num_dims, LearnerConfig config);

  // Takes one iteration's Hessian statistic h (m x m, non-negative,
  // symmetric up to rounding; the diagonal is ignored) and returns the
  // partition to use from now on.
  const Partition& update(const MatrixD& h);

  [[nodiscard]] const Partition& current() const { return current_; }
  // The split of the smoothed matrix at the last update (the single block
  // during the warm-up): what current() moves to once patience allows.
  [[nodiscard]] const Partition& candidate() const { return candidate_; }
  // Hbar_t (symmetrised, zero diagonal). Hbar_0 = 0 makes its scale
  // 1 - alpha^t; every split method is scale-invariant.
  [[nodiscard]] const MatrixD& smoothed() const { return smoothed_; }
  [[nodiscard]] int updates() const { return updates_; }
  [[nodiscard]] int num_dims() const { return num_dims_; }
  [[nodiscard]] const LearnerConfig& config() const { return config_; }

  // The learner's state (not its configuration: resume with the same
  // configuration to continue exactly as without the interruption).
  void save(io::ByteWriter& out) const;
  // Loads what save() wrote; the number of dims must match.
  void load(io::ByteReader& in);

 private:
  int num_dims_;
  LearnerConfig config_;
  MatrixD smoothed_;
  MatrixD symmetric_;     // scratch, m x m: (h + h^T) / 2 of the last update
  SplitScratch scratch_;  // auto_split's memory
  int updates_ = 0;
  Partition current_;
  Partition candidate_;
  int streak_ = 0;  // consecutive updates whose split differed from current_
};

}  // namespace posa::partition
