// The stages of a training iteration (see stages.hpp for the order and contracts).
#include "posa/algo/stages.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "posa/algo/gae.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/estimator/shrink.hpp"

namespace posa::algo {
namespace {

// 1 - Var[target - prediction] / Var[target] over two array expressions of
// the same shape, without temporaries (it runs every iteration).
template <class Target, class Prediction>
double explained_variance(const Target& target, const Prediction& prediction) {
  const double var_target = (target - target.mean()).square().mean();
  const double mean_resid = (target - prediction).mean();
  const double var_resid = ((target - prediction) - mean_resid).square().mean();
  return var_target > 0 ? 1.0 - var_resid / var_target : 0.0;
}

// V(s) of one truncated episode's last observation, normalised with the
// statistics as they stand (not updated by it).
double final_value(const RunSpec& spec, TrainState& state, RolloutBuffer& b,
                   const env::VecEnv& envs, Index e) {
  if (spec.normalize_obs) {
    state.obs_norm.normalize(envs.final_obs().col(e), b.final_obs, false);
  } else {
    b.final_obs = envs.final_obs().col(e).cast<Scalar>();
  }
  return state.value.net.forward(state.value.params.data(), b.final_obs, b.final_value_cache)(0, 0);
}

// The value network's input for the environments' current observations:
// state.obs, or with time_input [state.obs; tau] in b.value_step.
const Matrix& current_value_input(const RunSpec& spec, const TrainState& state, RolloutBuffer& b,
                                  const env::VecEnv& envs) {
  if (!spec.time_input) return state.obs;
  const Index d = state.obs.rows();
  b.value_step.topRows(d) = state.obs;
  for (Index e = 0; e < spec.envs; ++e)
    b.value_step(d, e) = time_left(envs.env(static_cast<int>(e)));
  return b.value_step;
}

// The step's flags and rewards into column t of the buffer.
void record_step(const RunSpec& spec, TrainState& state, RolloutBuffer& b, Workers& w, Index t) {
  const env::VecEnv& envs = w.envs;
  for (Index e = 0; e < spec.envs; ++e) {
    const auto ee = static_cast<size_t>(e);
    b.terminated(e, t) = envs.terminated()[ee];
    b.truncated(e, t) = envs.truncated()[ee];
    b.dones[ee] = (envs.terminated()[ee] || envs.truncated()[ee]) ? 1 : 0;
    // With the time input the episode's last observation has no time left:
    // its value is 0 exactly, and the limit is the end of the task.
    if (envs.truncated()[ee])
      b.final_values(e, t) = spec.time_input ? 0.0 : final_value(spec, state, b, envs, e);
  }
  if (spec.scale_reward) {
    state.reward_scaler.scale(envs.rewards(), b.dones, b.scaled_rewards, true,
                              w.comm.size() > 1 ? &w.return_sync.pending() : nullptr);
    b.rewards.col(t) = b.scaled_rewards;
  } else {
    b.rewards.col(t) = envs.rewards();
  }
  for (const auto& ep : envs.finished()) b.episode_returns.push_back(ep.episode_return);
}

}  // namespace

CriticWork::CriticWork(const RunSpec& spec, const CriticState& critic, Workers& workers)
    : fitter(critic.model.net, {.epochs = spec.critic_epochs,
                                .minibatches = spec.critic_minibatches,
                                .learning_rate = spec.critic_lr}),
      q(critic.model.net, critic.model.params, spec.partition_statistic),
      units(q),
      policy_units(spec.critic_action_units == estimator::ActionUnits::kPolicy),
      time_input(spec.time_input),
      draw(static_cast<size_t>(spec.batch_size())),
      shrink_sums(MatrixD::Zero(5, critic.model.net.act_dim())),
      block_scale(VectorD::Zero(critic.model.net.act_dim())) {
  fitter.use_pool(&workers.envs.pool());
  fitter.use_communicator(&workers.comm);
  q.use_pool(&workers.envs.pool());
}

void check_finite(long iteration, const char* what, double value) {
  POSA_REQUIRE(std::isfinite(value), "iteration " + std::to_string(iteration + 1) + ": " + what +
                                         " is not finite (" + std::to_string(value) +
                                         "); the last good checkpoint is kept");
}

void observe(const RunSpec& spec, TrainState& state, Workers& w) {
  if (spec.normalize_obs) {
    state.obs_norm.normalize(w.envs.obs(), state.obs, true);
    if (w.comm.size() > 1) w.obs_sync.pending().update(w.envs.obs());
  } else {
    state.obs = w.envs.obs().cast<Scalar>();
  }
}

void collect(const RunSpec& spec, TrainState& state, RolloutBuffer& b, Workers& w,
             PhaseTimes& times) {
  if (!state.started) {
    w.envs.reset();
    observe(spec, state, w);
    state.started = true;
  }
  const Index n = spec.envs;
  const policy::GaussianPolicy& pi = state.policy;
  const ValueModel& v = state.value;
  b.episode_returns.clear();
  Lap lap;
  for (Index t = 0; t < spec.steps_per_env(); ++t) {
    b.obs.middleCols(t * n, n) = state.obs;
    pi.sample(state.obs, state.rng, b.act_step, b.xi_step, b.logp_step, b.policy_ws);
    b.mean.middleCols(t * n, n) = b.policy_ws.mean;
    b.act.middleCols(t * n, n) = b.act_step;
    b.xi.middleCols(t * n, n) = b.xi_step;
    b.logp.middleCols(t * n, n) = b.logp_step;
    const Matrix& value_in = current_value_input(spec, state, b, w.envs);
    if (spec.time_input) {
      b.value_obs.middleCols(t * n, n) = value_in;
      b.tau.middleCols(t * n, n) = value_in.bottomRows(1);
    }
    b.values.col(t) =
        v.net.forward(v.params.data(), value_in, b.value_cache).transpose().cast<double>();
    lap.to(times.inference);
    w.envs.step(b.act_step);
    record_step(spec, state, b, w, t);
    observe(spec, state, w);
    lap.to(times.env_step);
  }
  b.last_values =
      v.net.forward(v.params.data(), current_value_input(spec, state, b, w.envs), b.value_cache)
          .transpose()
          .cast<double>();
}

double compute_advantages(const RunSpec& spec, RolloutBuffer& b, dist::Communicator& comm) {
  compute_gae({&b.rewards, &b.values, &b.final_values, &b.terminated, &b.truncated, &b.last_values},
              *spec.gamma, spec.gae_lambda, b.advantages, b.returns);
  const Index n = spec.envs;
  for (Index t = 0; t < b.advantages.cols(); ++t)
    for (Index e = 0; e < n; ++e) {
      b.adv[t * n + e] = static_cast<Scalar>(b.advantages(e, t));
      b.ret[t * n + e] = static_cast<Scalar>(b.returns(e, t));
      b.val[t * n + e] = static_cast<Scalar>(b.values(e, t));
    }
  // Advantages normalised over the batch of all ranks (docs/ESTIMATORS.md: mean
  // 0, std 1); two passes, as over one batch.
  double sums[2] = {b.adv.cast<double>().sum(), static_cast<double>(b.adv.size())};
  comm.sum(sums, 2);
  const double mean = sums[0] / sums[1];
  double sq = (b.adv.cast<double>().array() - mean).square().sum();
  comm.sum(&sq, 1);
  const double var = sq / sums[1];
  b.adv = ((b.adv.cast<double>().array() - mean) / (std::sqrt(var) + 1e-8)).cast<Scalar>().matrix();
  return explained_variance(b.returns.array(), b.values.array());
}

namespace {

// The next batch's c: least squares of Ahat on this batch's predictions,
// made before the critic saw it, over all ranks, clipped to [0, 1].
double regression_coefficient(const RolloutBuffer& b, CriticWork& critic,
                              dist::Communicator& comm) {
  auto sums = critic.shrink_sums.leftCols(1);
  estimator::regression_sums(b.adv, Eigen::Map<const Matrix>(b.q.data(), 1, b.q.size()),
                             critic.shrink_sums);
  comm.sum(sums.data(), 5);
  return estimator::shrink_coefficient(sums);
}

// One c per block (critic_shrink_blocks): this batch's baselines scaled by
// the c that each block's dims carry from the batches before, then every
// block's c refitted on this batch's unscaled baselines, for the next one.
void shrink_per_block(const Partition& partition, RolloutBuffer& b, bool stein, CriticWork& critic,
                      CriticState& cs, dist::Communicator& comm, IterationStats& stats) {
  const int k = partition.num_blocks();
  estimator::regression_sums(b.adv, b.baselines, critic.shrink_sums);
  comm.sum(critic.shrink_sums.data(), 5 * static_cast<Index>(k));
  estimator::block_scales(partition, cs.dim_scale, critic.block_scale);
  estimator::scale_baselines(partition, critic.block_scale, b.baselines,
                             stein ? &b.qgrad : nullptr);
  stats.baseline_scale = cs.dim_scale.mean();  // over the dims, as used (a block's c on its dims)
  for (int j = 0; j < k; ++j)
    critic.block_scale[j] = estimator::shrink_coefficient(critic.shrink_sums.col(j));
  estimator::spread_to_dims(partition, critic.block_scale, cs.dim_scale);
}

// sigma of the policy as it stands, into critic.std.
void current_std(const TrainState& state, CriticWork& critic) {
  state.policy.factor(critic.factor);
  estimator::policy_std(critic.factor, critic.std);
}

// The critic as Q(s, a) for the batch in b, drawn by the policy as it
// stands (its means in b.mean).
estimator::ActionValue& batch_critic(const TrainState& state, const RolloutBuffer& b,
                                     CriticWork& critic) {
  if (!critic.policy_units) return critic.q;
  current_std(state, critic);
  critic.units.set_policy(b.mean, critic.std);
  return critic.units;
}

}  // namespace

void compute_baselines(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                       TrainState& state, RolloutBuffer& b, CriticWork* critic,
                       dist::Communicator& comm, IterationStats& stats) {
  stats.critic_loss = std::nan("");
  stats.critic_explained_variance = std::nan("");
  if (critic == nullptr) return;
  // The critic as it stood before it saw this batch (docs/ESTIMATORS.md: no
  // sample's baseline may depend on its own action through the fit).
  estimator::ActionValue& q = batch_critic(state, b, *critic);
  const Matrix& obs = value_input(spec, b);  // the critic's state, [s; tau] with time_input
  q.value(obs, b.act, b.q);
  stats.critic_explained_variance =
      explained_variance(b.adv.cast<double>().array(), b.q.transpose().cast<double>().array());
  const bool stein = estimator.baseline == estimator::Baseline::kStein;
  estimator::compute_baselines(q, estimator.baseline, state.policy.partition(), obs, b.act, b.mean,
                               b.baselines, stein ? &b.qgrad : nullptr, critic->baselines);
  stats.baseline_scale = 1.0;
  if (!spec.critic_shrink) return;
  // Every baseline is linear in Q, so scaling the baselines (and dQ/da)
  // by c is fitting them with the critic c Q (estimator/shrink.hpp).
  CriticState& cs = *state.critic;
  if (spec.critic_shrink_blocks) {
    shrink_per_block(state.policy.partition(), b, stein, *critic, cs, comm, stats);
    return;
  }
  const auto c = static_cast<Scalar>(cs.baseline_scale);
  b.baselines *= c;
  if (stein) b.qgrad *= c;
  stats.baseline_scale = cs.baseline_scale;
  cs.baseline_scale = regression_coefficient(b, *critic, comm);
}

namespace {

// The batch into the replay ring's slot of this iteration: a random
// held-out subset (not a stretch of time steps: neighbouring samples of one
// environment are correlated) to its held-out columns.
void store_batch(const RunSpec& spec, TrainState& state, const RolloutBuffer& b,
                 CriticWork& critic) {
  CriticReplay& r = state.critic->replay;
  const Index batch = spec.batch_size();
  const Index held = spec.critic_holdout_size(), fitted = batch - held;
  const Index ring = state.iteration % spec.critic_replay;
  const Index slot = ring * fitted;
  const Matrix& obs = value_input(spec, b);
  if (held == 0) {
    r.obs.middleCols(slot, batch) = obs;
    r.act.middleCols(slot, batch) = b.act;
    r.adv.segment(slot, batch) = b.adv;
  } else {
    for (Index i = 0; i < batch; ++i) critic.draw[static_cast<size_t>(i)] = i;
    shuffle(critic.draw, state.rng);
    const Index held_slot = spec.critic_replay * fitted + ring * held;
    for (Index j = 0; j < batch; ++j) {
      const Index src = critic.draw[static_cast<size_t>(j)];
      const Index dst = j < held ? held_slot + j : slot + j - held;
      r.obs.col(dst) = obs.col(src);
      r.act.col(dst) = b.act.col(src);
      r.adv[dst] = b.adv[src];
    }
  }
  r.filled = std::min<long>(r.filled + 1, spec.critic_replay);
}

// mu(s) of every replayed observation (obs: the policy's rows of the
// replay) into critic.replay_mean, in chunks
// of a fixed width: one forward pass over the whole replay (8192 columns
// by default) makes Eigen's matrix products take their scratch from the
// heap, every iteration; 256 columns stay on the stack.
void replay_means(const policy::GaussianPolicy& policy, const Eigen::Ref<const Matrix>& obs,
                  CriticWork& critic) {
  constexpr Index kChunk = 256;
  const Index cols = obs.cols();
  critic.replay_mean.resize(policy.act_dim(), cols);
  for (Index j = 0; j < cols; j += kChunk) {
    const Index w = std::min(kChunk, cols - j);
    auto& ws = w == kChunk ? critic.policy_ws : critic.policy_tail_ws;
    critic.replay_mean.middleCols(j, w) = policy.mean(obs.middleCols(j, w), ws);
  }
}

// The critic's action inputs for the replay: its raw actions, or in policy
// units those actions re-expressed under the policy as it stands (after
// this iteration's update: the policy that draws the next batch).
const Matrix& replay_inputs(const TrainState& state, CriticWork& critic) {
  const CriticReplay& r = state.critic->replay;
  if (!critic.policy_units) return r.act;
  current_std(state, critic);
  // The policy does not read the time input: the replay's first obs_dim rows.
  replay_means(state.policy, r.obs.topRows(state.policy.obs_dim()), critic);
  estimator::to_policy_units(r.act, critic.replay_mean, critic.std, critic.replay_z);
  return critic.replay_z;
}

}  // namespace

void fit_critic(const RunSpec& spec, TrainState& state, const RolloutBuffer& b, CriticWork& critic,
                IterationStats& stats) {
  // Several batches regularise the fit: one batch of a few thousand noisy
  // advantages is easily memorised by the critic.
  store_batch(spec, state, b, critic);
  CriticState& cs = *state.critic;
  CriticReplay& r = cs.replay;
  const Index held = spec.critic_holdout_size(), fitted = spec.batch_size() - held;
  const Index n = r.filled * fitted;
  const Matrix& act = replay_inputs(state, critic);
  if (held == 0) {
    stats.critic_loss = critic.fitter.fit(cs.model.params, cs.adam, r.obs.leftCols(n),
                                          act.leftCols(n), r.adv.head(n), state.rng);
    stats.critic_epochs = spec.critic_epochs;
  } else {
    const Index h0 = spec.critic_replay * fitted, nh = r.filled * held;
    const critic::CriticFitResult fit = critic.fitter.fit_early_stopping(
        cs.model.params, cs.adam, r.obs.leftCols(n), act.leftCols(n), r.adv.head(n),
        r.obs.middleCols(h0, nh), act.middleCols(h0, nh), r.adv.segment(h0, nh), state.rng);
    stats.critic_loss = fit.loss;
    stats.critic_epochs = fit.epochs;
  }
  check_finite(state.iteration, "critic loss", stats.critic_loss);
  POSA_REQUIRE(cs.model.params.allFinite(),
               "iteration " + std::to_string(state.iteration + 1) +
                   ": critic parameters are not finite; the last good checkpoint is kept");
}

void update_partition(TrainState& state, const RolloutBuffer& b, CriticWork& critic,
                      dist::Communicator& comm) {
  const auto average = [&comm](MatrixD& h) {
    comm.sum(h.data(), h.size());
    h /= static_cast<double>(comm.size());
  };
  // The statistic reads V(s), a function of the state alone, so the
  // action input (raw here, even in policy units) does not change it; in
  // policy units V V^T is the Hessian in z.
  critic.q.hessian_statistic(critic.time_input ? b.value_obs : b.obs, b.act, critic.hessian,
                             comm.size() > 1 ? std::function<void(MatrixD&)>(average) : nullptr);
  const Partition& next = state.learner->update(critic.hessian);
  // The next rollout samples under the new partition, so its old
  // log-probabilities are those of the partition it was drawn under.
  if (next == state.policy.partition()) return;
  // The covariance's parameters move with the blocks, and their Adam
  // moments with them (a newly free entry starts from zero moments).
  std::vector<Index> moved;
  state.policy.set_partition(next, &moved);
  state.policy_adam.remap(moved);
}

void synchronize(const RunSpec& spec, TrainState& state, const RolloutBuffer& b, Workers& w,
                 IterationStats& stats) {
  // The normalisers: every rank's new data merged onto the agreed
  // statistics; the current observations are then normalised with them.
  if (spec.normalize_obs) {
    w.obs_sync.synchronize(w.comm, state.obs_norm.stats());
    state.obs_norm.normalize(w.envs.obs(), state.obs, false);
  }
  if (spec.scale_reward) w.return_sync.synchronize(w.comm, state.reward_scaler.stats());
  double return_sum = 0.0;
  for (double r : b.episode_returns) return_sum += r;
  double v[9] = {return_sum,
                 static_cast<double>(stats.episodes),
                 stats.policy_loss,
                 stats.value_loss,
                 stats.approx_kl,
                 stats.clip_frac,
                 stats.explained_variance,
                 stats.critic_loss,
                 stats.critic_explained_variance};
  w.comm.sum(v, 9);
  const double ranks = w.comm.size();
  stats.episodes = static_cast<long>(v[1]);
  stats.episode_return_mean = stats.episodes > 0 ? v[0] / v[1] : std::nan("");
  stats.policy_loss = v[2] / ranks;
  stats.value_loss = v[3] / ranks;
  stats.approx_kl = v[4] / ranks;
  stats.clip_frac = v[5] / ranks;
  stats.explained_variance = v[6] / ranks;
  stats.critic_loss = v[7] / ranks;
  stats.critic_explained_variance = v[8] / ranks;
}

RolloutBuffer make_rollout_buffer(const RunSpec& spec, Index obs_dim, Index act_dim, Index k) {
  const Index n = spec.envs, steps = spec.steps_per_env(), batch = spec.batch_size();
  RolloutBuffer b;
  b.obs.setZero(obs_dim, batch);
  b.act.setZero(act_dim, batch);
  b.xi.setZero(act_dim, batch);
  b.mean.setZero(act_dim, batch);
  b.rewards.setZero(n, steps);
  b.values.setZero(n, steps);
  b.final_values.setZero(n, steps);
  b.terminated.setZero(n, steps);
  b.truncated.setZero(n, steps);
  b.last_values.setZero(n);
  b.episode_returns.reserve(static_cast<size_t>(batch));
  b.adv.setZero(batch);
  b.ret.setZero(batch);
  b.val.setZero(batch);
  b.scaled_rewards.setZero(n);
  b.dones.assign(static_cast<size_t>(n), 0);
  b.final_obs.setZero(obs_dim, 1);
  if (spec.time_input) {
    b.tau.setZero(1, batch);
    b.value_obs.setZero(obs_dim + 1, batch);
    b.value_step.setZero(obs_dim + 1, n);
  }
  fit_blocks(b, k);
  return b;
}

void fit_blocks(RolloutBuffer& b, Index k) {
  const Index batch = b.obs.cols();
  if (b.logp.rows() != k || b.logp.cols() != batch) b.logp.setZero(k, batch);
  if (b.baselines.rows() != k || b.baselines.cols() != batch) b.baselines.setZero(k, batch);
}

}  // namespace posa::algo
