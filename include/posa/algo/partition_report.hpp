#pragma once
// What a run's partition learner holds, beside the task's true partition
// when the task knows it: the smoothed Hessian statistic Hbar (m x m), the
// partition in use and the split it is moving to, and how well each finds
// the true blocks. `posa partition --run DIR` prints it; it answers
// whether the statistic holds the blocks even where the learned partition
// does not (docs/RESULTS.md, "How many blocks a rank-n_fm critic can show").

#include <optional>

#include "posa/algo/trainer.hpp"
#include "posa/core/types.hpp"
#include "posa/partition/partition.hpp"

namespace posa::algo {

struct PartitionReport {
  long iteration = 0;
  MatrixD smoothed;                // Hbar, m x m, symmetric, zero diagonal
  Partition current, candidate;    // PartitionLearner::current() and candidate()
  std::optional<Partition> truth;  // the task's true partition, if it has one
  // With a truth (NaN without): the mean of Hbar over the pairs inside true
  // blocks over its mean over the pairs across them (NaN when either set
  // of pairs is empty or the second mean is 0); the ARI of current,
  // candidate and of split(Hbar, true K, average linkage).
  double inside_over_across = 0, ari_current = 0, ari_candidate = 0, ari_at_true_k = 0;
};

// Error naming the problem when the trainer learns no partition.
PartitionReport partition_report(const Trainer& trainer);

// The mean of w (off-diagonal, lower triangle) over pairs in one block of
// p over its mean over pairs in different blocks.
double inside_over_across(const MatrixD& w, const Partition& p);

}  // namespace posa::algo
