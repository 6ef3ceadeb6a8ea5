#pragma once
// The specification of a training run: every setting, each declared once
// below with its name, type, default, unit, check and documentation. The
// name is the C++ field, the key of config files and config.json, the
// command-line flag (with '-' for '_': --learning-rate) and the word error
// messages use. Defaults are the well-known PPO MuJoCo settings (Schulman
// et al. 2017; CleanRL's ppo_continuous_action).
//
// A few settings may be left unset, to be chosen when the run starts by
// the estimator preset (subspaces, baseline, covariance) or by the task
// (gamma); a running trainer's specification has them all set, so its
// config.json says exactly what ran. A specification does not change once
// its run has started.

#include <cmath>
#include <cstdint>
#include <functional>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "posa/estimator/action_value.hpp"
#include "posa/estimator/preset.hpp"
#include "posa/nn/mlp.hpp"
#include "posa/partition/learner.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace posa::algo {

using Sizes = std::vector<long>;  // hidden layer sizes, written 64,64
using Strings = std::vector<std::string>;

// clang-format off
// X(name, type, default, unit, check, documentation)
#define POSA_RUN_SETTINGS(X)                                                                       \
  /* the task and the run */                                                                       \
  X(env, std::string, "Hopper-v4", "", any(), "environment id (see posa envs)")                   \
  X(env_arg, Strings, {}, "", any(), "task option key=value (repeatable)")                         \
  X(env_plugin, Strings, {}, "", any(),                                                            \
    "shared library adding tasks (repeatable); recorded, so eval, resume and compare load it "     \
    "again")                                                                                       \
  X(estimator, estimator::Preset, estimator::Preset::kPpo, "", any(),                              \
    "estimator preset: ppo, gadb, adfb or asdg")                                                   \
  X(seed, std::uint64_t, 1, "", any(), "random seed")                                              \
  X(steps, long, 1000000, "", at_least(1), "environment steps in total")          \
  X(envs, int, 4, "", range(1, 4096), "parallel environments of each process")                     \
  X(threads, int, 2, "", range(1, 256), "threads stepping the environments and running updates")   \
  X(checkpoint_every, int, 1, "iterations", at_least(1), "checkpoint interval")                    \
  X(checkpoint_seconds, double, 60, "seconds", at_least(0),                                        \
    "a checkpoint also waits for this much wall clock since the last one (0: every "              \
    "checkpoint_every iterations); the last iteration, a stop and a snapshot always save")         \
  X(snapshot_every, long, 0, "environment steps", at_least(0),                                   \
    "also keep the checkpoint each time the run passes a multiple of N steps, as "                 \
    "DIR/snapshots/steps_NNNNNNNNN.posa (0: never)")                                               \
  X(tensorboard, bool, false, "", any(),                                                          \
    "also log to TensorBoard (DIR/tb): every numeric progress and evaluation column, the config")  \
  X(eval_every, int, 0, "iterations", at_least(0),                                                \
    "evaluate the policy every N iterations into eval.csv, its best in best.posa (0: never)")      \
  X(eval_episodes, int, 10, "", range(1, 100000), "episodes of each evaluation")                   \
  X(eval_stochastic, bool, false, "", any(), "evaluate with sampled actions, not the mean")        \
  X(stop_at_return, std::optional<double>, std::nullopt, "", any(),                                \
    "stop after an evaluation whose mean return reaches this")                                     \
  X(video_every, int, 0, "iterations", at_least(0),                                               \
    "record a deterministic episode every N iterations into DIR/videos (0: never)")               \
  X(video_size, std::string, "480x360", "", any(), "frame size of those videos, WIDTHxHEIGHT")     \
  /* PPO */                                                                                        \
  X(steps_per_iteration, int, 2048, "environment steps", at_least(1),                              \
    "rollout of one iteration, over all environments (of all processes)")                          \
  X(epochs, int, 10, "", at_least(1), "update epochs per iteration")                               \
  X(minibatches, int, 32, "", at_least(1), "minibatches per epoch")                                \
  X(learning_rate, double, 3e-4, "", positive(), "Adam learning rate of the policy and value")     \
  X(value_lr, std::optional<double>, std::nullopt, "", positive(),                                 \
    "Adam learning rate of the value network alone, annealed with anneal_lr and never adapted "    \
    "by kl_target (unset: learning_rate, as the policy's is each iteration)")                      \
  X(anneal_lr, bool, true, "", any(), "anneal the learning rate linearly to 0")                    \
  X(kl_target, std::optional<double>, std::nullopt, "", positive(),                                \
    "adapt the learning rate to this approximate KL of an iteration's update: the next "          \
    "iteration's rate is divided by 1.5 above twice it and multiplied by 1.5 below half of it, "   \
    "within [lr_min, lr_max]; needs anneal_lr false (unset: off)")                                 \
  X(kl_stop, std::optional<double>, std::nullopt, "", positive(),                                  \
    "end an iteration's update at the first minibatch after its first whose approximate KL, "      \
    "before its step, exceeds 1.5 times this (Stable-Baselines3's target_kl; unset: off)")        \
  X(lr_min, double, 1e-6, "", positive(), "with kl_target, the lowest learning rate")             \
  X(lr_max, double, 1e-2, "", positive(), "with kl_target, the highest learning rate")            \
  X(gamma, std::optional<double>, std::nullopt, "", range(0, 1),                                   \
    "discount; default the task's: 0.99, and 0 for the quadratic tasks, where an action "          \
    "affects only its own step's reward")                                                          \
  X(gae_lambda, double, 0.95, "", range(0, 1), "GAE lambda")                                       \
  X(clip, double, 0.2, "", open_range(0, 1), "surrogate clip epsilon")                             \
  X(clip_value, bool, true, "", any(), "clip the value loss around the rollout's values")          \
  X(value_coef, double, 0.5, "", non_negative(), "value loss coefficient")                         \
  X(entropy_coef, double, 0.0, "", non_negative(), "entropy bonus coefficient")                    \
  X(max_grad_norm, double, 0.5, "", positive(), "global gradient-norm clip")                       \
  X(adam_epsilon, double, 1e-5, "", positive(), "Adam epsilon")                                    \
  X(normalize_obs, bool, true, "", any(), "running observation normalisation")                     \
  X(scale_reward, bool, true, "", any(), "reward scaling by the running std of the return")        \
  X(obs_clip, double, 10.0, "", positive(), "clip of normalised observations")                     \
  X(reward_clip, double, 10.0, "", positive(), "clip of scaled rewards")                           \
  /* networks */                                                                                   \
  X(policy_hidden, Sizes, (Sizes{64, 64}), "", positive(), "policy hidden layer sizes")            \
  X(value_hidden, Sizes, (Sizes{64, 64}), "", positive(), "value hidden layer sizes")              \
  X(activation, nn::Activation, nn::Activation::kTanh, "", any(), "hidden activation: tanh or relu") \
  X(init_log_std, double, 0.0, "", any(), "initial log standard deviation of the policy")         \
  X(policy_factored, bool, false, "", any(),                                                       \
    "oracle ablation: each of the task's true action blocks gets a mean that sees only its own "   \
    "observation dims (tasks that know them: PointMass, composites), the hidden units split "      \
    "evenly among the blocks")                                                                     \
  X(time_input, bool, false, "", any(),                                                            \
    "the value network and the critic also read the time left in the episode, (T - t) / T, T the " \
    "task's episode limit and t its elapsed steps (the policy does not); the end of a truncated "  \
    "episode is then terminal (docs/ESTIMATORS.md)")                                               \
  /* the estimator (docs/ESTIMATORS.md); unset: the preset's choice */                             \
  X(subspaces, std::optional<estimator::Subspaces>, std::nullopt, "", any(),                       \
    "action blocks K: a number, auto (learned K) or true (the task's known partition); "           \
    "default the preset's")                                                                        \
  X(baseline, std::optional<estimator::Baseline>, std::nullopt, "", any(),                         \
    "per-block baseline: none, rb or stein; default the preset's")                                 \
  X(covariance, std::optional<policy::Covariance>, std::nullopt, "", any(),                        \
    "covariance factor: diag or block; default the preset's")                                      \
  /* the wide & deep advantage critic (presets with a baseline or a learned partition) */          \
  X(critic_hidden, Sizes, (Sizes{64, 64}), "", positive(),                                         \
    "critic hidden layer sizes (its state network and its deep network)")                          \
  X(critic_fm, long, 8, "", at_least(1), "critic factorization-machine latent size")               \
  X(critic_epochs, int, 5, "", at_least(1), "most critic epochs per iteration")                    \
  X(critic_minibatches, int, 32, "", at_least(1), "critic minibatches per epoch")                  \
  X(critic_lr, double, 1e-3, "", positive(), "critic Adam learning rate")                          \
  X(critic_weight_decay, double, 1e-4, "", non_negative(), "critic L2 weight decay")               \
  X(critic_replay, int, 4, "batches", range(1, 64),                                                \
    "batches the critic fits on (the latest and those before it)")                                 \
  X(critic_holdout, double, 0.1, "", range(0, 0.5),                                                \
    "share of each batch held out of the critic's fit, whose error there stops the fit early "     \
    "(0: every epoch on every sample)")                                                            \
  X(critic_shrink, bool, true, "", any(),                                                          \
    "baselines from c Q, c the previous batch's regression coefficient of the advantages on the "  \
    "critic, clipped to [0, 1] (0 in the first iteration); fixed before the batch is drawn, so "   \
    "the estimators stay unbiased")                                                                \
  X(critic_shrink_blocks, bool, false, "", any(),                                                  \
    "with critic_shrink, one c per block: block k's baselines from c_k Q, c_k the previous "       \
    "batch's regression coefficient of the advantages on b_k, clipped to [0, 1], kept per "       \
    "action dim across partition changes")                                                         \
  X(critic_action_units, estimator::ActionUnits, estimator::ActionUnits::kPolicy, "", any(),       \
    "the critic's action input: raw (a) or policy (z = (a - mu(s)) / sigma, per dim, under the "   \
    "policy that drew the batch; the replay re-expressed under the current policy each "           \
    "iteration)")                                                                                  \
  /* partition learning (learned partitions) */                                                    \
  X(partition_method, partition::SplitMethod, partition::LearnerConfig{}.method, "", any(),        \
    "K-way split of the Hessian graph")                                                            \
  X(partition_auto_rule, partition::AutoKRule, partition::LearnerConfig{}.auto_rule, "", any(),    \
    "auto K rule")                                                                                 \
  X(partition_tau, double, 3.0, "", positive(),                                                    \
    "auto K threshold, relative to the median edge (3 with the critic in policy units; "           \
    "docs/RESULTS.md)")                                                                            \
  X(partition_smoothing, double, partition::LearnerConfig{}.smoothing, "", range_below(0, 1),      \
    "smoothing alpha of the Hessian statistic over iterations")                                    \
  X(partition_warmup, int, partition::LearnerConfig{}.warmup, "iterations", at_least(0),           \
    "iterations with K = 1 before the first learned partition")                                    \
  X(partition_patience, int, partition::LearnerConfig{}.patience, "updates", at_least(1),          \
    "updates a new split must persist before it is adopted")                                       \
  X(partition_statistic, estimator::HessianStatistic, estimator::HessianStatistic::kAbsOfMean, "", \
    any(), "batch average of V(s) V(s)^T: abs-of-mean or mean-of-abs")
// clang-format on

struct RunSpec {
#define POSA_RUN_SPEC_FIELD(name, type, default_value, unit, check, doc) type name = default_value;
  POSA_RUN_SETTINGS(POSA_RUN_SPEC_FIELD)
#undef POSA_RUN_SPEC_FIELD
  // Not a setting: the processes of a distributed run (mpirun -np), set by
  // the trainer; the rollout of an iteration, steps_per_iteration, is
  // shared among them.
  int ranks = 1;

  [[nodiscard]] int steps_per_env() const {
    return steps_per_iteration / (envs * ranks);
  }
  // One rank's rollout, and that of all ranks together (the steps an
  // iteration adds). A minibatch is 1/minibatches of either: each rank
  // contributes its share of every minibatch.
  [[nodiscard]] int batch_size() const {
    return steps_per_env() * envs;
  }
  [[nodiscard]] long global_batch_size() const {
    return static_cast<long>(batch_size()) * ranks;
  }
  [[nodiscard]] int minibatch_size() const {
    return batch_size() / minibatches;
  }
  // Samples of each (per-rank) batch held out of the critic's fit.
  [[nodiscard]] int critic_holdout_size() const {
    return static_cast<int>(std::lround(critic_holdout * batch_size()));
  }
  [[nodiscard]] long num_iterations() const;

  // Errors naming the first setting outside its range, or the first
  // inconsistent pair.
  void validate() const;
};

// One setting of the table above, for the command line, config files,
// config.json and comparisons of runs.
struct Setting {
  std::string_view name;  // snake_case
  std::string_view type;  // "integer", "number", "true/false", "list of integers", "ppo|gadb|..."
  std::string_view unit;  // empty when it has none
  std::string_view doc;
  bool repeatable = false;  // each occurrence on a command line adds items (env_arg)
  // The value as text ("" when unset), as it would be written on a command line.
  std::function<std::string(const RunSpec&)> text;
  // Parses and checks `text` into the setting ("" unsets an optional one);
  // an Error names the setting.
  std::function<void(RunSpec&, std::string_view text)> set;
  std::function<void(const RunSpec&, nlohmann::json&)> to_json;    // adds the key
  std::function<void(RunSpec&, const nlohmann::json&)> from_json;  // reads the key's value
  std::function<bool(const RunSpec&)> is_set;                      // false for an unset optional
  std::function<void(const RunSpec&)> check;                       // its range, an Error naming it

  [[nodiscard]] std::string flag() const;  // --name-with-dashes
};

// Every setting, in the order of the table.
const std::vector<Setting>& settings();
// The setting called `name` (dashes or underscores); null if there is none.
const Setting* find_setting(std::string_view name);
// Sets `name` from text; an Error for an unknown name or a bad value.
void set_setting(RunSpec& spec, std::string_view name, std::string_view text);

// Whether a setting may differ when a run is resumed: how long it runs
// (steps, to extend it or end it sooner), how fast (threads) and how often
// it saves (checkpoint_every, checkpoint_seconds). Every other setting is the run's: its
// checkpoint holds state shaped by them, and its logs were made under
// them.
bool may_change_on_resume(std::string_view name);

// The config.json of a run: every setting, ranks, "format" (2) and the
// posa version. from_json reads it back, and also the configurations of
// format 1 (before this table: total_steps, num_envs, env_args, "" for
// unset); unknown keys are errors naming them.
constexpr int kRunSpecFormat = 2;
void to_json(nlohmann::json& j, const RunSpec& spec);
void from_json(const nlohmann::json& j, RunSpec& spec);

}  // namespace posa::algo
