#pragma once
// Two valid values of every run setting, different from each other, for
// the tests that go through the whole settings table.

#include <map>
#include <string>
#include <utility>

namespace posa::testing {

// Two valid values of every setting, different from each other.
inline const std::map<std::string, std::pair<std::string, std::string>>& two_values() {
  static const std::map<std::string, std::pair<std::string, std::string>> v{
      {"env", {"Hopper-v4", "Walker2d-v4"}},
      {"env_arg", {"state=zero", "horizon=50"}},
      {"env_plugin", {"/opt/tasks/libmine.so", "/opt/tasks/libother.so"}},
      {"estimator", {"asdg", "gadb"}},
      {"seed", {"3", "18446744073709551615"}},
      {"steps", {"4096", "9223372036854775807"}},
      {"envs", {"2", "8"}},
      {"threads", {"1", "2"}},
      {"checkpoint_every", {"1", "5"}},
      {"checkpoint_seconds", {"60", "0"}},
      {"value_lr", {"0.001", "1e-05"}},
      {"snapshot_every", {"0", "100000"}},
      {"tensorboard", {"false", "true"}},
      {"eval_every", {"0", "5"}},
      {"eval_episodes", {"10", "3"}},
      {"eval_stochastic", {"false", "true"}},
      {"stop_at_return", {"100", "-5.5"}},
      {"video_every", {"0", "3"}},
      {"video_size", {"480x360", "64x48"}},
      {"steps_per_iteration", {"1024", "4096"}},
      {"epochs", {"3", "10"}},
      {"minibatches", {"4", "32"}},
      {"learning_rate", {"0.001", "3e-4"}},
      {"anneal_lr", {"true", "false"}},
      {"kl_target", {"0.01", "0.008"}},
      {"kl_stop", {"0.02", "0.05"}},
      {"lr_min", {"1e-6", "1e-5"}},
      {"lr_max", {"0.01", "0.003"}},
      {"gamma", {"0.9", "0"}},
      {"gae_lambda", {"0.9", "1"}},
      {"clip", {"0.1", "0.3"}},
      {"clip_value", {"false", "true"}},
      {"value_coef", {"0.25", "1"}},
      {"entropy_coef", {"0", "0.01"}},
      {"max_grad_norm", {"0.5", "1"}},
      {"adam_epsilon", {"1e-8", "1e-5"}},
      {"normalize_obs", {"false", "true"}},
      {"scale_reward", {"false", "true"}},
      {"obs_clip", {"5", "10"}},
      {"reward_clip", {"5", "10"}},
      {"policy_hidden", {"32", "256,256"}},
      {"value_hidden", {"32,32", "256"}},
      {"activation", {"relu", "tanh"}},
      {"init_log_std", {"-0.5", "0"}},
      {"policy_factored", {"false", "true"}},
      {"time_input", {"true", "false"}},
      {"subspaces", {"2", "auto"}},
      {"baseline", {"stein", "rb"}},
      {"covariance", {"block", "diag"}},
      {"critic_hidden", {"32", "64,64"}},
      {"critic_fm", {"4", "8"}},
      {"critic_epochs", {"2", "5"}},
      {"critic_minibatches", {"8", "32"}},
      {"critic_lr", {"3e-4", "0.001"}},
      {"critic_weight_decay", {"0", "1e-4"}},
      {"critic_replay", {"1", "4"}},
      {"critic_holdout", {"0", "0.2"}},
      {"critic_shrink", {"false", "true"}},
      {"critic_shrink_blocks", {"false", "true"}},
      {"critic_action_units", {"policy", "raw"}},
      {"partition_method", {"spectral", "greedy"}},
      {"partition_auto_rule", {"components", "linkage"}},
      {"partition_tau", {"1.5", "3"}},
      {"partition_smoothing", {"0", "0.5"}},
      {"partition_warmup", {"0", "7"}},
      {"partition_patience", {"1", "4"}},
      {"partition_statistic", {"mean-of-abs", "abs-of-mean"}},
  };
  return v;
}

}  // namespace posa::testing
