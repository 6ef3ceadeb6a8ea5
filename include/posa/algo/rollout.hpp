#pragma once
// Scratch buffers of one iteration, never saved: the rollout of one rank
// and what the stages compute from it. Every buffer is sized once (the
// K-row ones again on a partition change), so neither the step loop nor
// the minibatch loop allocates. Samples are indexed t * envs + e (step t,
// environment e); "batch" is the rank's batch, RunSpec::batch_size().

#include <cstdint>
#include <vector>

#include "posa/algo/spec.hpp"
#include "posa/core/types.hpp"
#include "posa/estimator/action_value.hpp"
#include "posa/nn/mlp.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace posa::algo {

struct RolloutBuffer {
  // Written by collect(), per sample:
  Matrix obs;   // obs_dim x batch: the normalised observations the policy saw
  Matrix act;   // act_dim x batch: the actions taken
  Matrix xi;    // act_dim x batch: their normal draws, act = mu(s) + L xi
  Matrix logp;  // K x batch: per-block log-probabilities under the partition drawn with
  Matrix mean;  // act_dim x batch: mu(s)
  // RunSpec::time_input only (0 rows otherwise): the time left in the
  // episode at each observation, (T - t) / T, and the value network's and
  // the critic's input, the observation with it appended (not normalised).
  Matrix tau;        // 1 x batch
  Matrix value_obs;  // (obs_dim + 1) x batch: [obs; tau]
  // Written by collect(), per environment and step (envs x steps_per_env):
  MatrixD rewards;       // rewards, scaled when RunSpec::scale_reward
  MatrixD values;        // V(s_t)
  MatrixD final_values;  // V of a truncated episode's last observation (only there; 0 with
                         // time_input, where no time is left: docs/ESTIMATORS.md)
  MatrixT<std::uint8_t> terminated, truncated;
  VectorD last_values;                  // envs: V of the observations after the last step
  std::vector<double> episode_returns;  // raw returns of this rank's episodes that ended

  // Written by compute_advantages():
  MatrixD advantages, returns;  // envs x steps_per_env: GAE and its value targets
  Vector adv;                   // batch: the advantages, normalised over all ranks' batches
  Vector ret;                   // batch: the value targets
  Vector val;                   // batch: V(s) at collection, for value clipping

  // Written by compute_baselines():
  Matrix baselines;        // K x batch: b_k(s, a); zero without a critic
  Matrix qgrad;            // act_dim x batch: dQ/da at the actions (stein baseline only)
  estimator::RowVector q;  // 1 x batch: the critic's Q before it saw the batch

  // collect()'s per-step scratch.
  Matrix act_step, xi_step, logp_step;  // act_dim (K) x envs
  Matrix final_obs;                     // obs_dim x 1
  Matrix value_step;                    // (obs_dim + 1) x envs: [obs; tau] (time_input)
  VectorD scaled_rewards;               // envs
  std::vector<std::uint8_t> dones;      // envs
  policy::GaussianPolicy::Workspace policy_ws;
  nn::Mlp::Cache value_cache, final_value_cache;
};

// The value network's and the critic's input for the batch: value_obs
// with time_input, obs otherwise.
inline const Matrix& value_input(const RunSpec& spec, const RolloutBuffer& b) {
  return spec.time_input ? b.value_obs : b.obs;
}

// Buffers for a (resolved) specification's batch with K blocks.
RolloutBuffer make_rollout_buffer(const RunSpec& spec, Index obs_dim, Index act_dim, Index k);
// Resizes the K-row buffers after a partition change (no-op otherwise).
void fit_blocks(RolloutBuffer& buffer, Index k);

}  // namespace posa::algo
