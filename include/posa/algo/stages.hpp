#pragma once
// The stages of one training iteration, as functions of the specification
// (read only), the state (state.hpp) and the scratch buffers (rollout.hpp),
// in the order Trainer::iterate() calls them:
//
//   collect              rollout of steps_per_env steps on every environment
//   compute_advantages   GAE, value targets, advantages normalised over all ranks
//   compute_baselines    the critic's per-block baselines (and dQ/da for stein)
//   update_policy_value  PPO epochs of minibatch steps (update.hpp)
//   fit_critic           the batch into the critic's replay, then its fit
//   update_partition     the critic's Hessian statistic into the partition learner
//   synchronize          distributed runs: the normalisers' merge, logged means
//
// In a distributed run every stage that needs the other ranks is a
// collective, called by every rank in step.

#include "posa/algo/rollout.hpp"
#include "posa/algo/spec.hpp"
#include "posa/algo/state.hpp"
#include "posa/algo/stats.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/dist/communicator.hpp"
#include "posa/dist/stats_sync.hpp"
#include "posa/env/vec_env.hpp"
#include "posa/estimator/action_value.hpp"
#include "posa/estimator/baselines.hpp"

namespace posa::algo {

// What the stages run on besides the specification, state and buffers.
struct Workers {
  env::VecEnv& envs;         // this rank's environments and its thread pool
  dist::Communicator& comm;  // the ranks of the run (one process: itself)
  // Distributed runs only: the normalisers' data not yet merged.
  dist::StatsSync& obs_sync;
  dist::StatsSync& return_sync;
};

// The critic's working objects, for estimators with a critic; they refer to
// the state's critic, which must outlive them.
//
// In policy units (RunSpec::critic_action_units) the network's action
// input is z = (a - mu(s)) / sigma: `units` wraps it as Q(s, a) for a
// batch of the policy that drew it, and the fit re-expresses every
// replayed action in the units of the current policy (replay_z), so that
// the critic models A(s, mu(s) + sigma z) around the policy that draws the
// next batch, the one whose baselines it makes. Replayed actions are kept
// raw; z is recomputed from them, the policy and the replay's
// observations, all in the checkpoint, so it is scratch.
struct CriticWork {
  critic::CriticFitter fitter;
  estimator::CriticActionValue q;           // the critic network on its own inputs
  estimator::PolicyUnitsActionValue units;  // q in raw units, from policy units
  bool policy_units = false;
  bool time_input = false;  // the critic's state is [s; tau] (RunSpec::time_input)
  estimator::BaselineWorkspace baselines;
  MatrixD hessian;          // the partition's statistic, act_dim x act_dim
  std::vector<Index> draw;  // a permutation of the batch (held-out draw)
  Matrix factor;            // the policy's L, act_dim x act_dim
  Vector std;               // its per-dim standard deviation, act_dim
  // mu(s) of the replay under the current policy, act_dim x replay
  // columns, computed in chunks (and a last, narrower one).
  policy::GaussianPolicy::Workspace policy_ws, policy_tail_ws;
  Matrix replay_mean;
  Matrix replay_z;  // the replay's actions in policy units, act_dim x replay columns
  // The shrink coefficients' regression sums, 5 x act_dim (a column per
  // block; the first for the one c of critic_shrink), and one c per block
  // (act_dim, the first K used).
  MatrixD shrink_sums;
  VectorD block_scale;
  CriticWork(const RunSpec& spec, const CriticState& critic, Workers& workers);
};

// Normalises the environments' current observations into state.obs (and
// records them for the distributed merge).
void observe(const RunSpec& spec, TrainState& state, Workers& workers);

void collect(const RunSpec& spec, TrainState& state, RolloutBuffer& buffer, Workers& workers,
             PhaseTimes& times);
// Returns the value network's explained variance on the batch, 1 - Var[R - V] / Var[R].
double compute_advantages(const RunSpec& spec, RolloutBuffer& buffer, dist::Communicator& comm);
// Sets critic_loss and critic_explained_variance to NaN without a critic.
void compute_baselines(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                       TrainState& state, RolloutBuffer& buffer, CriticWork* critic,
                       dist::Communicator& comm, IterationStats& stats);
void fit_critic(const RunSpec& spec, TrainState& state, const RolloutBuffer& buffer,
                CriticWork& critic, IterationStats& stats);
void update_partition(TrainState& state, const RolloutBuffer& buffer, CriticWork& critic,
                      dist::Communicator& comm);
void synchronize(const RunSpec& spec, TrainState& state, const RolloutBuffer& buffer,
                 Workers& workers, IterationStats& stats);

// An Error naming the iteration and the quantity when `value` is not
// finite (the last good checkpoint is kept).
void check_finite(long iteration, const char* what, double value);

}  // namespace posa::algo
