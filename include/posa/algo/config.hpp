#pragma once
// Every setting of a training run. Defaults are the well-known PPO MuJoCo
// settings (Schulman et al. 2017; CleanRL's ppo_continuous_action).

#include <cmath>
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "posa/partition/learner.hpp"

namespace posa::algo {

struct TrainConfig {
  // task and run
  std::string env = "Hopper-v4";
  std::vector<std::string> env_args;  // key=value task options
  std::string estimator = "ppo";
  std::uint64_t seed = 1;
  long total_steps = 1000000;
  int num_envs = 4;
  int threads = 2;
  int checkpoint_every = 1;  // iterations
  // Processes of a distributed run (mpirun -np), set by the trainer: the
  // rollout of an iteration, steps_per_iteration, is shared among them.
  int ranks = 1;

  // PPO
  int steps_per_iteration = 2048;  // over all environments (of all ranks)
  int epochs = 10;
  int minibatches = 32;
  double learning_rate = 3e-4;
  bool anneal_lr = true;
  double gamma = -1.0;  // < 0: the task's default discount (0.99; 0 for bandit tasks)
  double gae_lambda = 0.95;
  double clip = 0.2;
  bool clip_value = true;
  double value_coef = 0.5;
  double entropy_coef = 0.0;
  double max_grad_norm = 0.5;
  double adam_epsilon = 1e-5;
  bool normalize_obs = true;
  bool scale_reward = true;
  double obs_clip = 10.0;
  double reward_clip = 10.0;

  // networks
  std::vector<long> policy_hidden{64, 64};
  std::vector<long> value_hidden{64, 64};
  std::string activation = "tanh";
  double init_log_std = 0.0;

  // estimator (ESTIMATORS.md); empty = the preset's choice. A run's
  // config.json holds the resolved values.
  std::string subspaces;   // K, "auto" or "true"
  std::string baseline;    // none, rb or stein
  std::string covariance;  // diag or block

  // wide & deep advantage critic (presets with a baseline or a learned partition)
  std::vector<long> critic_hidden{64, 64};  // state network and deep network
  long critic_fm = 8;                       // factorization-machine latent size n_fm
  int critic_epochs = 5;
  int critic_minibatches = 32;
  double critic_lr = 1e-3;
  double critic_weight_decay = 1e-4;  // L2
  int critic_replay = 4;              // the critic fits on the last N batches
  // Share of every batch the critic does not fit on: its error there stops
  // the fit early (at most critic_epochs). 0: every epoch, no held-out set.
  double critic_holdout = 0.1;
  // Baselines from c Q instead of Q, with c the regression coefficient of
  // the advantages on the critic's predictions in the previous batch,
  // clipped to [0, 1] (0 in the first iteration): a critic that predicts
  // nothing gets no say. c is fixed before the batch is drawn, so the
  // estimators stay unbiased.
  bool critic_shrink = true;

  // partition learning (learned partitions)
  std::string partition_method = partition::split_method_name(partition::LearnerConfig{}.method);
  std::string partition_auto_rule =
      partition::auto_k_rule_name(partition::LearnerConfig{}.auto_rule);
  double partition_tau = partition::LearnerConfig{}.tau;
  double partition_smoothing = partition::LearnerConfig{}.smoothing;
  int partition_warmup = partition::LearnerConfig{}.warmup;
  int partition_patience = partition::LearnerConfig{}.patience;
  std::string partition_statistic = "abs-of-mean";  // how V(s) V(s)^T is averaged over the batch

  [[nodiscard]] int steps_per_env() const { return steps_per_iteration / (num_envs * ranks); }
  // One rank's rollout, and that of all ranks together (the steps an
  // iteration adds). A minibatch is 1/minibatches of either: each rank
  // contributes its share of every minibatch.
  [[nodiscard]] int batch_size() const { return steps_per_env() * num_envs; }
  [[nodiscard]] long global_batch_size() const { return static_cast<long>(batch_size()) * ranks; }
  [[nodiscard]] int minibatch_size() const { return batch_size() / minibatches; }
  // Samples of each (per-rank) batch held out of the critic's fit.
  [[nodiscard]] int critic_holdout_size() const {
    return static_cast<int>(std::lround(critic_holdout * batch_size()));
  }
  [[nodiscard]] long num_iterations() const;

  // Errors naming the first inconsistent setting.
  void validate() const;
};

void to_json(nlohmann::json& j, const TrainConfig& c);
// Reads every key of a config.json written by to_json; unknown keys are errors.
void from_json(const nlohmann::json& j, TrainConfig& c);

}  // namespace posa::algo
