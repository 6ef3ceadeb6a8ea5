#include "posa/algo/partition_report.hpp"

#include <cmath>

#include "posa/core/error.hpp"
#include "posa/estimator/preset.hpp"
#include "posa/partition/split.hpp"

namespace posa::algo {

double inside_over_across(const MatrixD& w, const Partition& p) {
  POSA_REQUIRE(w.rows() == p.num_dims() && w.cols() == p.num_dims(),
               "inside_over_across: the matrix and the partition disagree in size");
  double inside = 0, across = 0;
  long n_inside = 0, n_across = 0;
  for (Index i = 0; i < w.rows(); ++i)
    for (Index j = 0; j < i; ++j) {
      const bool same = p.same_block(static_cast<int>(i), static_cast<int>(j));
      (same ? inside : across) += w(i, j);
      ++(same ? n_inside : n_across);
    }
  if (n_inside == 0 || n_across == 0 || across == 0) return std::nan("");
  return (inside / static_cast<double>(n_inside)) / (across / static_cast<double>(n_across));
}

PartitionReport partition_report(const Trainer& trainer) {
  const partition::PartitionLearner* learner = trainer.partition_learner();
  POSA_REQUIRE(learner != nullptr,
               "the run (estimator " +
                   std::string(estimator::preset_name(trainer.spec().estimator)) +
                   ") learns no partition: it has no Hessian statistic");
  PartitionReport r{.iteration = trainer.iteration(),
                    .smoothed = learner->smoothed(),
                    .current = learner->current(),
                    .candidate = learner->candidate(),
                    .truth = trainer.envs().env(0).true_partition()};
  if (!r.truth) {
    r.inside_over_across = r.ari_current = r.ari_candidate = r.ari_at_true_k = std::nan("");
    return r;
  }
  r.inside_over_across = inside_over_across(r.smoothed, *r.truth);
  r.ari_current = partition::adjusted_rand_index(r.current, *r.truth);
  r.ari_candidate = partition::adjusted_rand_index(r.candidate, *r.truth);
  r.ari_at_true_k = partition::adjusted_rand_index(
      partition::split(r.smoothed, r.truth->num_blocks(), partition::SplitMethod::kAverageLinkage),
      *r.truth);
  return r;
}

}  // namespace posa::algo
