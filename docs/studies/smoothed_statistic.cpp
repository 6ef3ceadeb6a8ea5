// Study behind "How many blocks a rank-n_fm critic can show" (docs/RESULTS.md):
// does a run's smoothed Hessian statistic hold the task's blocks even where
// the learned partition does not? Loads the run's checkpoint and reports,
// for the partition learner's smoothed matrix, the mean weight inside the
// true blocks over the mean weight across them, and the ARI of the split
// training uses (average linkage) at the true K, beside the learned
// partition's ARI. Not part of the build; compile against a release build
// of the library (same -march as the library; drop the mpicxx part when it
// was built without MPI):
//   g++ -std=c++20 -O2 -march=native -Iinclude -Ibuild/generated -I/usr/include/eigen3 \
//     docs/studies/smoothed_statistic.cpp build/src/libposa.a $(mpicxx --showme:link) \
//     -lmujoco -lpthread -o smoothed_statistic
//   ./smoothed_statistic RUN_DIR
#include <cstdio>

#include "posa/algo/run_dir.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/dist/communicator.hpp"
#include "posa/partition/split.hpp"
using namespace posa;
int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: smoothed_statistic RUN_DIR\n");
    return 2;
  }
  const auto trainer = algo::resume_trainer(argv[1], dist::world(), nullptr, {});
  const auto* learner = trainer->partition_learner();
  const auto truth = trainer->envs().env(0).true_partition();
  if (learner == nullptr || !truth) {
    std::fprintf(stderr, "the run learns no partition, or its task has no true one\n");
    return 2;
  }
  const MatrixD& h = learner->smoothed();
  double inside = 0, across = 0;
  long n_inside = 0, n_across = 0;
  for (Index i = 0; i < h.rows(); ++i)
    for (Index j = 0; j < i; ++j) {
      if (truth->same_block(static_cast<int>(i), static_cast<int>(j))) {
        inside += h(i, j);
        ++n_inside;
      } else {
        across += h(i, j);
        ++n_across;
      }
    }
  const double ratio = (inside / n_inside) / (across / n_across);
  const Partition at_k =
      partition::split(h, truth->num_blocks(), partition::SplitMethod::kAverageLinkage);
  std::printf(
      "iteration %ld: inside/across mean weight %.3f, ARI at the true K %.3f, learned "
      "partition K %d ARI %.3f\n",
      trainer->iteration(), ratio, partition::adjusted_rand_index(at_k, *truth),
      learner->current().num_blocks(), partition::adjusted_rand_index(learner->current(), *truth));
  return 0;
}
