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

class Trainer;

struct SavedPolicy {
  RunSpec spec;  // resolved, as the run was trained
  policy::GaussianPolicy policy;
  env::ObsNormalizer obs_norm;  // the statistics at the checkpoint, frozen
  long iteration = 0;           // iterations trained
  long total_steps = 0;         // environment steps trained (all ranks)
  // The task's action bounds (act_dim each), for acting without the task;
  // empty for checkpoints written before they were saved.
  VectorD action_low, action_high;

  // Raw observations (obs_dim x n) as the policy sees them: normalised with
  // the frozen statistics when the run normalised them.
  void observe(const Eigen::Ref<const MatrixD>& raw, Matrix& out);
};

// The trainer's current policy as a checkpoint of it would give it back
// (a copy): for evaluation and videos during training.
SavedPolicy current_policy(const Trainer& trainer);

// The run specification stored in a checkpoint (an Error naming what is
// wrong with it).
RunSpec read_spec(const io::Checkpoint& checkpoint);
SavedPolicy read_policy(const io::Checkpoint& checkpoint);
// DIR/checkpoint.posa of a run directory; an Error when there is none,
// and when DIR/config.json describes another run (a checkpoint copied in
// from elsewhere): every setting a resume may not change must agree.
SavedPolicy read_policy(const std::filesystem::path& run_dir);
// DIR/best.posa, the best evaluated policy of a run trained with
// eval_every; an Error when there is none, and as read_policy.
SavedPolicy read_best_policy(const std::filesystem::path& run_dir);
// An Error naming the first setting in which `spec`, read from
// `checkpoint`, differs from DIR/config.json (when the run has one), of
// those a resume may not change.
void check_run_config(const std::filesystem::path& run_dir, const RunSpec& spec,
                      const std::filesystem::path& checkpoint);

}  // namespace posa::algo
