#include "posa/algo/config.hpp"

#include <nlohmann/json.hpp>

#include "posa/core/error.hpp"

namespace posa::algo {

// clang-format off
#define POSA_CONFIG_FIELDS(X) \
  X(env) X(env_args) X(estimator) X(seed) X(total_steps) X(num_envs) X(threads) \
  X(checkpoint_every) X(ranks) X(steps_per_iteration) X(epochs) X(minibatches) \
  X(learning_rate) X(anneal_lr) X(gamma) X(gae_lambda) X(clip) X(clip_value) X(value_coef) \
  X(entropy_coef) X(max_grad_norm) X(adam_epsilon) X(normalize_obs) X(scale_reward) \
  X(obs_clip) X(reward_clip) X(policy_hidden) X(value_hidden) X(activation) X(init_log_std) \
  X(subspaces) X(baseline) X(covariance) X(critic_hidden) X(critic_fm) X(critic_epochs) \
  X(critic_minibatches) X(critic_lr) X(critic_weight_decay) X(critic_replay) \
  X(critic_holdout) X(critic_shrink) X(partition_method) X(partition_auto_rule) \
  X(partition_tau) X(partition_smoothing) X(partition_warmup) X(partition_patience) \
  X(partition_statistic)
// clang-format on

long TrainConfig::num_iterations() const {
  const long per = global_batch_size();
  return (total_steps + per - 1) / per;
}

void TrainConfig::validate() const {
  POSA_REQUIRE(total_steps > 0, "--steps must be positive");
  POSA_REQUIRE(num_envs >= 1, "--envs must be at least 1");
  POSA_REQUIRE(threads >= 1, "--threads must be at least 1");
  POSA_REQUIRE(ranks >= 1, "the number of ranks must be at least 1");
  POSA_REQUIRE(steps_per_iteration >= num_envs * ranks,
               ranks == 1 ? "--steps-per-iteration (" + std::to_string(steps_per_iteration) +
                                ") must be at least --envs (" + std::to_string(num_envs) + ")"
                          : "--steps-per-iteration (" + std::to_string(steps_per_iteration) +
                                ") must be at least --envs times the ranks (" +
                                std::to_string(num_envs) + " x " + std::to_string(ranks) + ")");
  POSA_REQUIRE(minibatches >= 1 && minibatches <= batch_size(),
               "--minibatches must lie in 1.." + std::to_string(batch_size()));
  POSA_REQUIRE(epochs >= 1, "--epochs must be at least 1");
  POSA_REQUIRE(learning_rate > 0, "--lr must be positive");
  POSA_REQUIRE(gamma <= 1 && (gamma >= 0 || gamma == -1.0),
               "--gamma must lie in [0, 1] (or be -1: the task's default)");
  POSA_REQUIRE(gae_lambda >= 0 && gae_lambda <= 1, "--gae-lambda must lie in [0, 1]");
  POSA_REQUIRE(clip > 0 && clip < 1, "--clip must lie in (0, 1)");
  POSA_REQUIRE(max_grad_norm > 0, "--max-grad-norm must be positive");
  POSA_REQUIRE(checkpoint_every >= 1, "--checkpoint-every must be at least 1");
  POSA_REQUIRE(value_coef >= 0 && entropy_coef >= 0, "loss coefficients must be non-negative");
  for (long h : policy_hidden) POSA_REQUIRE(h > 0, "hidden layer sizes must be positive");
  for (long h : value_hidden) POSA_REQUIRE(h > 0, "hidden layer sizes must be positive");
  for (long h : critic_hidden) POSA_REQUIRE(h > 0, "hidden layer sizes must be positive");
  POSA_REQUIRE(critic_fm >= 1, "--critic-fm must be at least 1");
  POSA_REQUIRE(critic_epochs >= 1, "--critic-epochs must be at least 1");
  POSA_REQUIRE(critic_minibatches >= 1 && critic_minibatches <= batch_size(),
               "--critic-minibatches must lie in 1.." + std::to_string(batch_size()));
  POSA_REQUIRE(critic_lr > 0, "--critic-lr must be positive");
  POSA_REQUIRE(critic_weight_decay >= 0, "--critic-weight-decay must be non-negative");
  POSA_REQUIRE(critic_replay >= 1 && critic_replay <= 64, "--critic-replay must lie in 1..64");
  POSA_REQUIRE(critic_holdout >= 0 && critic_holdout <= 0.5,
               "--critic-holdout must lie in [0, 0.5]");
  POSA_REQUIRE(
      critic_holdout == 0 || (critic_holdout_size() >= 1 &&
                              batch_size() - critic_holdout_size() >= critic_minibatches),
      "--critic-holdout " + std::to_string(critic_holdout) + " leaves no held-out sample or " +
          "too few samples for --critic-minibatches in a batch of " + std::to_string(batch_size()));
  POSA_REQUIRE(partition_tau > 0, "--partition-tau must be positive");
  POSA_REQUIRE(partition_smoothing >= 0 && partition_smoothing < 1,
               "--partition-smoothing must lie in [0, 1)");
  POSA_REQUIRE(partition_warmup >= 0, "--partition-warmup must be non-negative");
  POSA_REQUIRE(partition_patience >= 1, "--partition-patience must be at least 1");
}

void to_json(nlohmann::json& j, const TrainConfig& c) {
  j = nlohmann::json::object();
#define POSA_TO_JSON(name) j[#name] = c.name;
  POSA_CONFIG_FIELDS(POSA_TO_JSON)
#undef POSA_TO_JSON
}

void from_json(const nlohmann::json& j, TrainConfig& c) {
  POSA_REQUIRE(j.is_object(), "a run configuration must be a JSON object");
  // Runs written before the held-out set existed fitted on every sample.
  if (!j.contains("critic_holdout")) c.critic_holdout = 0.0;
  if (!j.contains("critic_shrink")) c.critic_shrink = false;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    bool known = false;
#define POSA_FROM_JSON(name)                                                        \
  if (key == #name) {                                                               \
    try {                                                                           \
      it.value().get_to(c.name);                                                    \
    } catch (const nlohmann::json::exception&) {                                    \
      throw Error("configuration key '" + key + "' has a value of the wrong type"); \
    }                                                                               \
    known = true;                                                                   \
  }
    POSA_CONFIG_FIELDS(POSA_FROM_JSON)
#undef POSA_FROM_JSON
    if (key == "version") known = true;
    POSA_REQUIRE(known, "unknown configuration key '" + key + "'");
  }
}

}  // namespace posa::algo
