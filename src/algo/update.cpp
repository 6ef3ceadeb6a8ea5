#include "posa/algo/update.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>

#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/nn/adam.hpp"

namespace posa::algo {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// The arguments of one minibatch's two halves.
struct Minibatch {
  const RunSpec& spec;
  const TrainState& state;
  const RolloutBuffer& buffer;
  UpdateWorkspace& ws;
  bool stein;
  int index;  // within the epoch
};

void gather(const Minibatch& m, MinibatchHalf& half) {
  const RolloutBuffer& b = m.buffer;
  const Index offset = m.index * m.spec.minibatch_size() + half.begin;
  for (Index j = 0; j < half.obs.cols(); ++j) {
    const Index s = m.ws.perm[static_cast<size_t>(offset + j)];
    half.obs.col(j) = b.obs.col(s);
    if (m.spec.time_input) half.value_obs.col(j) = b.value_obs.col(s);
    half.act.col(j) = b.act.col(s);
    half.logp_old.col(j) = b.logp.col(s);
    // Per-block advantages A_k = Ahat - b_k (b = 0 without a baseline).
    half.adv.col(j) = b.baselines.col(s).unaryExpr([&](Scalar x) { return b.adv[s] - x; });
    if (m.stein) {
      half.xi.col(j) = b.xi.col(s);
      half.qgrad.col(j) = b.qgrad.col(s);
    }
    half.ret[j] = b.ret[s];
    half.val_old[j] = b.val[s];
  }
}

// The value loss of one sample, 0.5 (v - R)^2, and its derivative in v.
// With clipping as in the PPO reference code: the larger of the clipped and
// unclipped errors, the clipped value staying within `clip` of the value at
// collection.
struct ValueLoss {
  Scalar loss, grad;
};
ValueLoss value_loss(Scalar v, Scalar ret, Scalar v_old, Scalar clip, bool clip_value) {
  const Scalar diff = v - ret;
  ValueLoss out{diff * diff, diff};
  if (clip_value) {
    const Scalar vc = v_old + std::clamp(v - v_old, -clip, clip);
    const Scalar dc = vc - ret;
    if (dc * dc > out.loss) out = {dc * dc, std::abs(v - v_old) < clip ? dc : Scalar(0)};
  }
  out.loss *= Scalar(0.5);
  return out;
}

// The value network's loss over the half (value_coef / minibatch times the
// sum: its share of the minibatch mean) and its gradient.
void value_half(const Minibatch& m, MinibatchHalf& half) {
  const ValueModel& vm = m.state.value;
  const Matrix& in = m.spec.time_input ? half.value_obs : half.obs;
  const auto& v = vm.net.forward(vm.params.data(), in, half.value_cache);
  const auto clip = static_cast<Scalar>(m.spec.clip);
  const auto scale = static_cast<Scalar>(m.spec.value_coef / m.spec.minibatch_size());
  double total = 0.0;
  for (Index j = 0; j < half.obs.cols(); ++j) {
    const ValueLoss l = value_loss(v(0, j), half.ret[j], half.val_old[j], clip, m.spec.clip_value);
    total += static_cast<double>(l.loss);
    half.grad_v(0, j) = scale * l.grad;
  }
  vm.net.backward(vm.params.data(), in, half.value_cache, half.grad_v, half.value_grad.data());
  half.value_loss = total;
}

void run_half(const Minibatch& m, int h) {
  MinibatchHalf& half = m.ws.halves[static_cast<size_t>(h)];
  const auto start = Clock::now();
  half.policy_grad.setZero();
  half.value_grad.setZero();
  half.surrogate = {};
  half.value_loss = 0.0;
  half.policy_seconds = half.value_seconds = 0.0;
  const Index cols = half.obs.cols();
  if (cols == 0) return;  // a minibatch of one sample
  gather(m, half);
  // The surrogate is a mean over the half; its share of the minibatch mean
  // is cols / mb. The entropy bonus does not depend on the samples: added
  // once, by half 0.
  const auto share = static_cast<Scalar>(static_cast<double>(cols) / m.spec.minibatch_size());
  const Scalar entropy = h == 0 ? -static_cast<Scalar>(m.spec.entropy_coef) : Scalar(0);
  half.surrogate =
      estimator::policy_gradient(m.state.policy,
                                 {.obs = &half.obs,
                                  .act = &half.act,
                                  .logp_old = &half.logp_old,
                                  .adv = &half.adv,
                                  .xi = m.stein ? &half.xi : nullptr,
                                  .qgrad = m.stein ? &half.qgrad : nullptr},
                                 m.spec.clip, share, entropy, half.pg, half.policy_grad.data());
  half.policy_seconds = seconds_since(start);
  const auto value_start = Clock::now();
  value_half(m, half);
  half.value_seconds = seconds_since(value_start);
}

// The minibatch's gradients, the halves' summed in a fixed order, and in a
// distributed run averaged over the ranks (every rank's minibatch is the
// same size: the mean of their gradients is the gradient of the union).
void combine_halves(UpdateWorkspace& ws, dist::Communicator& comm) {
  ws.policy_grad = ws.halves[0].policy_grad;
  ws.policy_grad += ws.halves[1].policy_grad;
  ws.value_grad = ws.halves[0].value_grad;
  ws.value_grad += ws.halves[1].value_grad;
  if (comm.size() == 1) return;
  const Index np = ws.policy_grad.size(), nv = ws.value_grad.size();
  ws.grad_reduce.head(np) = ws.policy_grad;
  ws.grad_reduce.tail(nv) = ws.value_grad;
  comm.sum(ws.grad_reduce.data(), ws.grad_reduce.size());
  const auto inv = static_cast<Scalar>(1.0 / comm.size());
  ws.policy_grad = ws.grad_reduce.head(np) * inv;
  ws.value_grad = ws.grad_reduce.tail(nv) * inv;
}

// Sums of the minibatch statistics over an iteration.
struct UpdateTotals {
  double policy_loss = 0, value_loss = 0, kl = 0, clip_frac = 0, grad_norm = 0;
  long count = 0;
};

void add_minibatch(const UpdateWorkspace& ws, double grad_norm, Index mb, UpdateTotals& totals,
                   PhaseTimes& times) {
  // The minibatch's sums first, then the iteration's (an order the golden
  // runs fix).
  estimator::SurrogateStats ss;
  double value_loss = 0.0;
  for (const auto& half : ws.halves) {
    times.policy_update += half.policy_seconds;
    times.value_update += half.value_seconds;
    ss.loss += half.surrogate.loss;
    ss.approx_kl += half.surrogate.approx_kl;
    ss.clip_frac += half.surrogate.clip_frac;
    value_loss += half.value_loss;
  }
  totals.policy_loss += ss.loss;
  totals.value_loss += value_loss / static_cast<double>(mb);
  totals.kl += ss.approx_kl;
  totals.clip_frac += ss.clip_frac;
  totals.grad_norm += grad_norm;
  ++totals.count;
}

void finish_stats(const TrainState& state, const UpdateTotals& t, double lr,
                  IterationStats& stats) {
  const auto n = static_cast<double>(t.count);
  stats.policy_loss = t.policy_loss / n;
  stats.value_loss = t.value_loss / n;
  stats.approx_kl = t.kl / n;
  stats.clip_frac = t.clip_frac / n;
  stats.grad_norm = t.grad_norm / n;
  stats.learning_rate = lr;
  stats.entropy = state.policy.entropy();
  check_finite(state.iteration, "policy loss", stats.policy_loss);
  check_finite(state.iteration, "value loss", stats.value_loss);
  check_finite(state.iteration, "gradient norm", stats.grad_norm);
  const std::string it = "iteration " + std::to_string(state.iteration + 1);
  POSA_REQUIRE(state.policy.params().allFinite(),
               it + ": policy parameters are not finite; the last good checkpoint is kept");
  POSA_REQUIRE(state.value.params.allFinite(),
               it + ": value parameters are not finite; the last good checkpoint is kept");
}

void fit_halves(UpdateWorkspace& ws, const TrainState& state) {
  const Index k = state.policy.partition().num_blocks();
  for (auto& half : ws.halves) {
    const Index cols = half.obs.cols();
    if (half.logp_old.rows() != k) half.logp_old.setZero(k, cols);
    if (half.adv.rows() != k) half.adv.setZero(k, cols);
  }
}

// The policy's (part 0) and the value network's (part 1) Adam steps.
struct AdamStep {
  TrainState& state;
  UpdateWorkspace& ws;
  double lr;
  void operator()(int part) const {
    if (part == 0) {
      state.policy_adam.step(state.policy.params(), ws.policy_grad, lr);
    } else {
      state.value_adam.step(state.value.params, ws.value_grad, lr);
    }
  }
};

}  // namespace

double iteration_learning_rate(const RunSpec& spec, const TrainState& state) {
  if (spec.kl_target) return state.learning_rate;
  const double frac =
      spec.anneal_lr ? 1.0 - static_cast<double>(state.iteration) / spec.num_iterations() : 1.0;
  return spec.learning_rate * frac;
}

double kl_adapted_learning_rate(double lr, double kl, double target, double lr_min, double lr_max) {
  constexpr double kFactor = 1.5;
  if (kl > 2.0 * target) {
    lr /= kFactor;
  } else if (kl < 0.5 * target) {
    lr *= kFactor;
  }
  return std::clamp(lr, lr_min, lr_max);
}

void adapt_learning_rate(const RunSpec& spec, TrainState& state, double approx_kl) {
  if (!spec.kl_target) return;
  state.learning_rate = kl_adapted_learning_rate(state.learning_rate, approx_kl, *spec.kl_target,
                                                 spec.lr_min, spec.lr_max);
}

UpdateWorkspace make_update_workspace(const RunSpec& spec, const TrainState& state, int ranks) {
  UpdateWorkspace ws;
  const Index obs_dim = state.policy.obs_dim(), act_dim = state.policy.act_dim();
  const Index mb = spec.minibatch_size();
  const Index np = state.policy.num_params(), nv = state.value.params.size();
  ws.perm.resize(static_cast<size_t>(spec.batch_size()));
  for (int h = 0; h < 2; ++h) {
    MinibatchHalf& half = ws.halves[static_cast<size_t>(h)];
    half.begin = mb * h / 2;
    const Index cols = mb * (h + 1) / 2 - half.begin;
    half.obs.setZero(obs_dim, cols);
    if (spec.time_input) half.value_obs.setZero(obs_dim + 1, cols);
    half.act.setZero(act_dim, cols);
    half.xi.setZero(act_dim, cols);
    half.qgrad.setZero(act_dim, cols);
    half.grad_v.setZero(1, cols);
    half.ret.setZero(cols);
    half.val_old.setZero(cols);
    half.policy_grad.setZero(np);
    half.value_grad.setZero(nv);
  }
  fit_halves(ws, state);
  ws.policy_grad.setZero(np);
  ws.value_grad.setZero(nv);
  if (ranks > 1) ws.grad_reduce.setZero(np + nv);
  return ws;
}

void update_policy_value(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                         TrainState& state, const RolloutBuffer& buffer, UpdateWorkspace& ws,
                         Workers& workers, IterationStats& stats) {
  const double lr = iteration_learning_rate(spec, state);
  const bool stein = estimator.baseline == estimator::Baseline::kStein;
  fit_halves(ws, state);
  // The pool's jobs capture one reference each, so that std::function
  // keeps them inline instead of allocating.
  const AdamStep step{state, ws, lr};
  const std::function<void(int)> adam = [&step](int part) { step(part); };
  UpdateTotals totals;
  for (Index i = 0; i < spec.batch_size(); ++i) ws.perm[static_cast<size_t>(i)] = i;
  for (int epoch = 0; epoch < spec.epochs; ++epoch) {
    shuffle(ws.perm, state.rng);
    for (int index = 0; index < spec.minibatches; ++index) {
      const Minibatch m{spec, state, buffer, ws, stein, index};
      const std::function<void(int)> halves = [&m](int h) { run_half(m, h); };
      workers.envs.pool().run(2, halves);
      const auto start = Clock::now();
      combine_halves(ws, workers.comm);
      const double norm =
          nn::clip_global_norm({&ws.policy_grad, &ws.value_grad}, spec.max_grad_norm);
      workers.envs.pool().run(2, adam);
      stats.times.policy_update += seconds_since(start);
      add_minibatch(ws, norm, spec.minibatch_size(), totals, stats.times);
    }
  }
  finish_stats(state, totals, lr, stats);
}

}  // namespace posa::algo
