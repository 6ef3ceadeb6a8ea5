#pragma once
// A trained policy read from a checkpoint without building the run around
// it (no environments, value network, critic or replay): for evaluation,
// comparisons, the variance instrument and export.

#include <filesystem>

#include "posa/algo/spec.hpp"
#include "posa/env/normalize.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace posa::io {
class Checkpoint;
}

namespace posa::algo {

struct SavedPolicy {
  RunSpec spec;  // resolved, as the run was trained
  policy::GaussianPolicy policy;
  env::ObsNormalizer obs_norm;  // the statistics at the checkpoint, frozen
  long iteration = 0;           // iterations trained
  long total_steps = 0;         // environment steps trained (all ranks)

  // Raw observations (obs_dim x n) as the policy sees them: normalised with
  // the frozen statistics when the run normalised them.
  void observe(const Eigen::Ref<const MatrixD>& raw, Matrix& out);
};

// The run specification stored in a checkpoint (an Error naming what is
// wrong with it).
RunSpec read_spec(const io::Checkpoint& checkpoint);
SavedPolicy read_policy(const io::Checkpoint& checkpoint);
// DIR/checkpoint.posa of a run directory; an Error when there is none.
SavedPolicy read_policy(const std::filesystem::path& run_dir);
// DIR/best.posa, the best evaluated policy of a run trained with
// eval_every; an Error when there is none.
SavedPolicy read_best_policy(const std::filesystem::path& run_dir);

}  // namespace posa::algo
