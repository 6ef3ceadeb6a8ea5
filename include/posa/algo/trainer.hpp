#pragma once
// The training loop of one run: PPO with GAE on the unified per-block
// surrogate (docs/ESTIMATORS.md), as the stages of stages.hpp and update.hpp on
// the run's specification, state and scratch buffers. Rollouts come from a
// VecEnv with batched policy inference; every buffer is sized once, so
// neither the step loop nor the minibatch loop allocates.

#include <functional>
#include <memory>

#include "posa/algo/rollout.hpp"
#include "posa/algo/spec.hpp"
#include "posa/algo/stages.hpp"
#include "posa/algo/state.hpp"
#include "posa/algo/stats.hpp"
#include "posa/algo/update.hpp"
#include "posa/dist/communicator.hpp"
#include "posa/dist/stats_sync.hpp"
#include "posa/env/registry.hpp"
#include "posa/env/vec_env.hpp"
#include "posa/estimator/preset.hpp"

namespace posa::io {
class Checkpoint;
}

namespace posa::algo {

// The memory a run of the (resolved) specification `spec` needs on a task
// of these dimensions, roughly: its rollout buffers, its networks with
// gradients and Adam moments, its minibatch activations and the critic's
// replay. In doubles, so that no product of sizes overflows. A Trainer
// refuses a specification needing more than the machine's physical
// memory, naming the estimate, before it allocates any of it.
struct MemoryEstimate {
  double rollout = 0, networks = 0, activations = 0, replay = 0;  // bytes
  [[nodiscard]] double total() const { return rollout + networks + activations + replay; }
};
MemoryEstimate estimate_memory(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                               Index obs_dim, Index act_dim);

// In a distributed run every rank constructs a Trainer with the same
// specification and the same communicator and calls iterate() and
// checkpoint() in step (both are collectives). Each rank steps its own
// environments (streams rank * envs onwards) and samples its own actions;
// every minibatch gradient (policy, value, critic) and the partition's
// Hessian statistic are averaged over the ranks, and the normalisers'
// statistics are merged exactly once per iteration, so that all ranks hold
// identical parameters, normalisers and partitions.
class Trainer {
 public:
  // comm: the ranks of a distributed run (null: this process alone). The
  // specification's `ranks` becomes comm's size; its unset settings are
  // resolved (the preset's and the task's choices).
  explicit Trainer(RunSpec spec, dist::Communicator* comm = nullptr);
  // The same with the environments made by `make_env` (one call per
  // environment) instead of the registry's spec.env, which then only names
  // the task in config.json and the logs: any Env trains, registered or not.
  Trainer(RunSpec spec, env::EnvFactory make_env, dist::Communicator* comm = nullptr);
  // The stages' workers hold references into this object.
  Trainer(const Trainer&) = delete;
  Trainer& operator=(const Trainer&) = delete;
  // Continues the run saved in `checkpoint`, on as many ranks as wrote it
  // (an Error otherwise); every rank passes the same checkpoint.
  // With `make_env`, the environments are made by it (as the run was).
  // `amend`, when given, changes the run's specification first; only the
  // settings that may_change_on_resume may differ (an Error naming another
  // one), and steps may not fall below the steps already done.
  static std::unique_ptr<Trainer> from_checkpoint(
      const io::Checkpoint& checkpoint, dist::Communicator* comm = nullptr,
      env::EnvFactory make_env = nullptr, const std::function<void(RunSpec&)>& amend = nullptr);

  [[nodiscard]] const RunSpec& spec() const { return spec_; }
  [[nodiscard]] const estimator::EstimatorSpec& estimator() const { return estimator_; }
  [[nodiscard]] const TrainState& state() const { return state_; }
  [[nodiscard]] long iteration() const { return state_.iteration; }
  [[nodiscard]] long total_steps() const { return state_.total_steps; }
  [[nodiscard]] bool done() const { return state_.iteration >= spec_.num_iterations(); }

  // One iteration: rollout, advantages, baselines, update, critic and
  // partition. Errors if a loss or a parameter becomes non-finite (naming
  // the iteration and the quantity).
  IterationStats iterate();

  // The run's state. In a distributed run a collective whose result is
  // complete on rank 0 only (every rank's environments, random streams and
  // critic replay go into rank 0's checkpoint); the other ranks get a
  // partial one, not to be written.
  [[nodiscard]] io::Checkpoint checkpoint() const;
  // The same into `ck`, whose sections' memory is reused: at m = 1000 a
  // checkpoint is about 150 MB, and copied into fresh memory each time
  // its sections cost most of a second in page faults. On PointMass-n500
  // a checkpoint took 1.2-1.3 s before this and the checksum on its own
  // thread, 0.3-0.45 s after (docs/RESULTS.md).
  void checkpoint(io::Checkpoint& ck) const;

  [[nodiscard]] const policy::GaussianPolicy& policy() const { return state_.policy; }
  [[nodiscard]] const env::ObsNormalizer& obs_normalizer() const { return state_.obs_norm; }
  [[nodiscard]] const env::RewardScaler& reward_scaler() const { return state_.reward_scaler; }
  [[nodiscard]] const Vector& value_params() const { return state_.value.params; }
  // The advantage critic's parameters (empty for presets without one).
  [[nodiscard]] const Vector& critic_params() const;
  // The current normalised observations of this rank's environments.
  [[nodiscard]] const Matrix& current_obs() const { return state_.obs; }
  [[nodiscard]] dist::Communicator& communicator() const { return *comm_; }
  // The thread pool the environments step on, lent to work between
  // iterations (evaluation during training).
  ThreadPool& pool() { return envs_.pool(); }
  // This rank's environments (their task's true partition, if it has one).
  [[nodiscard]] const env::VecEnv& envs() const { return envs_; }
  // The partition learner (null unless the partition is learned).
  [[nodiscard]] const partition::PartitionLearner* partition_learner() const {
    return state_.learner ? &*state_.learner : nullptr;
  }

 private:
  // spec: validated, with its ranks set.
  Trainer(RunSpec&& spec, env::EnvFactory&& make_env, dist::Communicator* comm, int);
  void load(const io::Checkpoint& checkpoint);

  dist::Communicator* comm_;
  env::VecEnv envs_;
  const RunSpec spec_;  // resolved
  const estimator::EstimatorSpec estimator_;
  TrainState state_;
  RolloutBuffer buffer_;
  UpdateWorkspace update_;
  // Distributed runs: the normalisers' statistics not yet merged.
  dist::StatsSync obs_sync_, return_sync_;
  Workers workers_;
  std::unique_ptr<CriticWork> critic_;  // estimators with a critic
};

}  // namespace posa::algo
