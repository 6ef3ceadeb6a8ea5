#pragma once
// The training loop: PPO with GAE on the unified per-block surrogate
// (ESTIMATORS.md). Rollouts come from a VecEnv with batched policy
// inference; every buffer is sized once, so neither the step loop nor the
// minibatch loop allocates.

#include <array>
#include <atomic>
#include <filesystem>
#include <functional>
#include <memory>

#include "posa/algo/spec.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/dist/communicator.hpp"
#include "posa/dist/stats_sync.hpp"
#include "posa/env/normalize.hpp"
#include "posa/env/vec_env.hpp"
#include "posa/estimator/action_value.hpp"
#include "posa/estimator/baselines.hpp"
#include "posa/estimator/preset.hpp"
#include "posa/estimator/surrogate.hpp"
#include "posa/nn/adam.hpp"
#include "posa/partition/learner.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace posa::io {
class Checkpoint;
}

namespace posa::algo {

// Wall-clock seconds of one iteration's phases (for `posa bench` and
// profiling; they sum to a little less than the iteration).
struct PhaseTimes {
  double inference = 0.0;   // policy sampling and value prediction in the rollout
  double env_step = 0.0;    // VecEnv steps, observation and reward normalisation
  double advantages = 0.0;  // GAE and the critic's baselines
  double update = 0.0;      // wall-clock time of the epochs of minibatch steps (2 threads)
  // Thread time within the update, summed over its threads: gather,
  // log-probabilities, surrogate and backward (policy), forward and
  // backward (value); the gradient sums, clip and Adam steps count to the
  // policy.
  double policy_update = 0.0;
  double value_update = 0.0;
  double critic_fit = 0.0;
  double partition = 0.0;  // Hessian statistic and partition learner
  // Time inside collectives with the other ranks of a distributed run,
  // waiting included (part of the phases above; 0 for one process).
  double communication = 0.0;
};

struct IterationStats {
  long iteration = 0;
  long total_steps = 0;
  double wall_s = 0.0;               // training time so far, over all sessions of the run
  double sps = 0.0;                  // environment steps per second in this iteration (all ranks)
  double episode_return_mean = 0.0;  // raw returns of the episodes that ended in this iteration
  long episodes = 0;
  // In a distributed run, episodes are those of all ranks; the losses, KL,
  // clip fraction and explained variances are means over the ranks.
  double policy_loss = 0.0, value_loss = 0.0, entropy = 0.0, approx_kl = 0.0, clip_frac = 0.0;
  double explained_variance = 0.0, learning_rate = 0.0, grad_norm = 0.0;
  // The advantage critic (NaN for presets without one): its MSE on the
  // batch after fitting, and how much of Ahat's variance it explained
  // before it saw the batch (a held-out figure).
  double critic_loss = 0.0, critic_explained_variance = 0.0;
  int critic_epochs = 0;        // epochs the critic's fit kept (early stopping)
  double baseline_scale = 1.0;  // c of the baselines c Q (RunSpec::critic_shrink)
  int subspaces = 1;
  std::string partition;
  PhaseTimes times;
};

// In a distributed run every rank constructs a Trainer with the same
// configuration and the same communicator and calls iterate() and
// checkpoint() in step (both are collectives). Each rank steps its own
// environments (streams rank * num_envs onwards) and samples its own
// actions; every minibatch gradient (policy, value, critic) and the
// partition's Hessian statistic are averaged over the ranks, and the
// normalisers' statistics are merged exactly once per iteration, so that
// all ranks hold identical parameters, normalisers and partitions.
class Trainer {
 public:
  // comm: the ranks of a distributed run (null: this process alone). The
  // specification's `ranks` becomes comm's size; its unset settings are
  // resolved (the preset's and the task's choices).
  explicit Trainer(RunSpec spec, dist::Communicator* comm = nullptr);
  // The pool jobs hold `this`.
  Trainer(const Trainer&) = delete;
  Trainer& operator=(const Trainer&) = delete;
  // Continues the run saved in `checkpoint`, on as many ranks as wrote it
  // (an Error otherwise); every rank passes the same checkpoint.
  static std::unique_ptr<Trainer> from_checkpoint(const io::Checkpoint& checkpoint,
                                                  dist::Communicator* comm = nullptr);

  [[nodiscard]] const RunSpec& spec() const { return config_; }
  [[nodiscard]] long iteration() const { return iteration_; }
  [[nodiscard]] long total_steps() const { return total_steps_; }
  [[nodiscard]] bool done() const { return iteration_ >= config_.num_iterations(); }

  // One iteration: rollout, advantages, update. Errors if a loss or a
  // parameter becomes non-finite (naming the iteration and the quantity).
  IterationStats iterate();

  // The run's state. In a distributed run a collective whose result is
  // complete on rank 0 only (every rank's environments, random streams and
  // critic replay go into rank 0's checkpoint); the other ranks get a
  // partial one, not to be written.
  [[nodiscard]] io::Checkpoint checkpoint() const;

  [[nodiscard]] const policy::GaussianPolicy& policy() const { return policy_; }
  [[nodiscard]] const env::ObsNormalizer& obs_normalizer() const { return obs_norm_; }
  [[nodiscard]] const env::RewardScaler& reward_scaler() const { return reward_scaler_; }
  [[nodiscard]] const Vector& value_params() const { return value_params_; }
  // The advantage critic's parameters (empty for presets without one).
  [[nodiscard]] const Vector& critic_params() const { return critic_params_; }
  // The current normalised observations of this rank's environments.
  [[nodiscard]] const Matrix& current_obs() const { return obs_now_; }
  [[nodiscard]] dist::Communicator& communicator() const { return *comm_; }
  [[nodiscard]] const estimator::EstimatorSpec& estimator() const { return spec_; }
  // The partition learner (null unless the partition is learned).
  [[nodiscard]] const partition::PartitionLearner* partition_learner() const {
    return learner_.get();
  }

 private:
  void collect_rollout(IterationStats& stats);
  void compute_advantages();
  void update(IterationStats& stats);
  void compute_baselines(IterationStats& stats);
  void update_critic_and_partition(IterationStats& stats);
  void resize_block_buffers();
  void normalize_current_obs();
  void check_finite(const char* what, double value) const;
  // Gathers half h of the current minibatch and computes its policy and
  // value gradients.
  void minibatch_half(int h);
  // This rank's part of a checkpoint that differs between ranks.
  [[nodiscard]] std::vector<std::uint8_t> local_state() const;
  void load_local_state(const std::vector<std::uint8_t>& bytes, const std::string& what);
  // Distributed runs: the normalisers' merge and the logged statistics.
  void synchronize(IterationStats& stats, double episode_return_sum);

  // spec: validated, with its ranks set.
  Trainer(RunSpec&& spec, dist::Communicator* comm, int);

  dist::Communicator* comm_;
  env::VecEnv venv_;
  const RunSpec config_;  // resolved
  estimator::EstimatorSpec spec_;
  policy::GaussianPolicy policy_;
  nn::Mlp value_net_;
  Vector value_params_;
  nn::Adam policy_adam_, value_adam_;
  env::ObsNormalizer obs_norm_;
  env::RewardScaler reward_scaler_;
  // The advantage critic and the partition learner, when the preset uses them.
  std::unique_ptr<critic::WideDeepCritic> critic_;
  Vector critic_params_;
  std::unique_ptr<nn::Adam> critic_adam_;
  std::unique_ptr<critic::CriticFitter> critic_fitter_;
  std::unique_ptr<estimator::CriticActionValue> action_value_;  // the critic as Q(s, a)
  std::unique_ptr<partition::PartitionLearner> learner_;
  Rng rng_;
  long iteration_ = 0;
  long total_steps_ = 0;
  double wall_s_ = 0.0;
  bool started_ = false;

  // Rollout storage, sized once. Sample index = t * N + env.
  Matrix obs_now_;  // normalised current observations, obs_dim x N
  Matrix obs_buf_, act_buf_, xi_buf_, logp_buf_, mean_buf_;
  Matrix base_buf_, qgrad_buf_;
  // The critic's data: the last critic_replay batches, a ring of slots (the
  // latest batch is fitted only after its baselines). Each batch's held-out
  // samples go to the ring's last critic_replay * holdout columns, the rest
  // to its first ones, so that both sets are contiguous.
  Matrix replay_obs_, replay_act_;
  Vector replay_adv_;
  long replay_filled_ = 0;
  double baseline_scale_ = 0.0;  // for this iteration's baselines (critic_shrink)  // per-block
                                 // baselines (K x batch) and dQ/da (stein)
  estimator::BaselineWorkspace base_ws_;
  estimator::RowVector q_row_;
  MatrixD hessian_;
  MatrixD rewards_, values_, final_values_, advantages_, returns_;
  MatrixT<std::uint8_t> terminated_, truncated_;
  VectorD last_values_, scaled_rewards_;
  std::vector<std::uint8_t> dones_;
  Matrix act_step_, xi_step_, logp_step_, final_obs_f_;
  policy::GaussianPolicy::Workspace roll_ws_, mb_ws_;
  nn::Mlp::Cache value_cache_, final_value_cache_;
  Vector adv_flat_, ret_flat_, val_flat_;
  std::vector<Index> perm_;
  // A minibatch is cut into two fixed halves, each gathered and
  // differentiated (policy and value) on its own thread; the halves'
  // gradients are summed in a fixed order, so the result does not depend
  // on the thread count.
  struct MinibatchHalf {
    Index begin = 0;  // first column within the minibatch
    Matrix obs, act, logp_old, logp_new, adv, grad_logp, xi, qgrad, f, grad_f, factor, grad_v;
    Vector ret, val_old;
    policy::GaussianPolicy::Workspace ws;
    nn::Mlp::Cache value_cache;
    Vector policy_grad, value_grad;
    estimator::SurrogateStats surrogate;  // weighted by the half's share of the minibatch
    double value_loss = 0.0;              // sum over the half's samples of 0.5 (v - R)^2
    double policy_seconds = 0.0, value_seconds = 0.0;
  };
  std::array<MinibatchHalf, 2> halves_;
  int current_minibatch_ = 0;
  double mb_lr_ = 0.0;
  Vector policy_grad_, value_grad_;
  std::function<void(int)> minibatch_job_, adam_job_;
  // Distributed runs only: the normalisers' shared statistics, the buffer
  // the policy and value gradients are averaged in, and the averaging of
  // the partition's Hessian statistic (empty for one process).
  dist::StatsSync obs_sync_, return_sync_;
  Vector grad_reduce_;
  std::function<void(MatrixD&)> average_hessian_;
  std::vector<double> episode_returns_;
};

}  // namespace posa::algo
