#include "posa/algo/update.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <thread>

#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/nn/adam.hpp"

namespace posa::algo {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// What a part reads: the run, the rollout and this epoch's order.
struct Epoch {
  const RunSpec& spec;
  TrainState& state;
  const RolloutBuffer& buffer;
  UpdateWorkspace& ws;
  dist::Communicator& comm;
  bool stein;
  double lr;
};

// Rollout column of the minibatch's j-th sample.
Index sample(const Epoch& e, int index, Index j) {
  return e.ws.perm[static_cast<size_t>(index * e.spec.minibatch_size() + j)];
}

void gather_policy(const Epoch& e, int index, PolicyPart& part) {
  const RolloutBuffer& b = e.buffer;
  for (Index j = 0; j < part.obs.cols(); ++j) {
    const Index s = sample(e, index, j);
    part.obs.col(j) = b.obs.col(s);
    part.act.col(j) = b.act.col(s);
    part.logp_old.col(j) = b.logp.col(s);
    // Per-block advantages A_k = Ahat - b_k (b = 0 without a baseline).
    part.adv.col(j) = b.baselines.col(s).unaryExpr([&](Scalar x) { return b.adv[s] - x; });
    if (e.stein) {
      part.xi.col(j) = b.xi.col(s);
      part.qgrad.col(j) = b.qgrad.col(s);
    }
  }
}

void gather_value(const Epoch& e, int index, ValuePart& part) {
  const RolloutBuffer& b = e.buffer;
  const Matrix& in = e.spec.time_input ? b.value_obs : b.obs;
  for (Index j = 0; j < part.obs.cols(); ++j) {
    const Index s = sample(e, index, j);
    part.obs.col(j) = in.col(s);
    part.ret[j] = b.ret[s];
    part.val_old[j] = b.val[s];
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

// The policy's gradient over the minibatch (the surrogate's mean, and the
// entropy bonus) into part.grad; returns the surrogate's statistics.
estimator::SurrogateStats policy_gradient(const Epoch& e, int index, PolicyPart& part) {
  gather_policy(e, index, part);
  part.grad.setZero();
  return estimator::policy_gradient(
      e.state.policy,
      {.obs = &part.obs,
       .act = &part.act,
       .logp_old = &part.logp_old,
       .adv = &part.adv,
       .xi = e.stein ? &part.xi : nullptr,
       .qgrad = e.stein ? &part.qgrad : nullptr},
      e.spec.clip, Scalar(1), -static_cast<Scalar>(e.spec.entropy_coef), part.pg, part.grad.data());
}

// The value network's gradient of value_coef times the minibatch mean of
// the value loss into part.grad; returns the loss's sum over the samples.
double value_gradient(const Epoch& e, int index, ValuePart& part) {
  gather_value(e, index, part);
  part.grad.setZero();
  const ValueModel& vm = e.state.value;
  const auto& v = vm.net.forward(vm.params.data(), part.obs, part.cache);
  const auto clip = static_cast<Scalar>(e.spec.clip);
  const auto scale = static_cast<Scalar>(e.spec.value_coef / e.spec.minibatch_size());
  double total = 0.0;
  for (Index j = 0; j < part.obs.cols(); ++j) {
    const ValueLoss l = value_loss(v(0, j), part.ret[j], part.val_old[j], clip, e.spec.clip_value);
    total += static_cast<double>(l.loss);
    part.grad_v(0, j) = scale * l.grad;
  }
  vm.net.backward(vm.params.data(), part.obs, part.cache, part.grad_v, part.grad.data());
  return total;
}

// A distributed run's minibatch gradients averaged over the ranks (every
// rank's minibatch is the same size: the mean of their gradients is the
// gradient of the union), both in one message.
void average_over_ranks(UpdateWorkspace& ws, dist::Communicator& comm) {
  const Index np = ws.policy.grad.size(), nv = ws.value.grad.size();
  ws.grad_reduce.head(np) = ws.policy.grad;
  ws.grad_reduce.tail(nv) = ws.value.grad;
  comm.sum(ws.grad_reduce.data(), ws.grad_reduce.size());
  const auto inv = static_cast<Scalar>(1.0 / comm.size());
  ws.policy.grad = ws.grad_reduce.head(np) * inv;
  ws.value.grad = ws.grad_reduce.tail(nv) * inv;
}

Vector& part_gradient(UpdateWorkspace& ws, int part) {
  return part == 0 ? ws.policy.grad : ws.value.grad;
}

// The two parts' meeting point, once per minibatch: a spin handshake
// (a minibatch's work is tens of microseconds, shorter than a sleep and a
// wake-up). With one thread the parts run in turn and never wait.
class Handshake {
 public:
  // Returns when the other part has made as many calls; false when it
  // failed (its error is the pool's to report).
  bool meet(long& calls) {
    ++calls;
    arrivals_.fetch_add(1, std::memory_order_acq_rel);
    for (int spins = 0; arrivals_.load(std::memory_order_acquire) < 2 * calls; ++spins) {
      if (failed_.load(std::memory_order_acquire)) return false;
      if (spins >= 4096) std::this_thread::yield();
    }
    return true;
  }
  void fail() { failed_.store(true, std::memory_order_release); }

 private:
  std::atomic<long> arrivals_{0};
  std::atomic<bool> failed_{false};
};

// The joint norm of both parts' gradients of minibatch `index` (the norm
// nn::global_norm computes) for the global-norm clip. With a handshake
// (one rank, the parts on two threads) each part adds its own squared
// norm and waits for the other's; false when the other failed. Without
// (both gradients complete, on the calling thread) a distributed run
// first averages them over the ranks.
bool joint_norm(const Epoch& e, int part, int index, Handshake* shake, long& calls, double& norm) {
  UpdateWorkspace& ws = e.ws;
  if (!shake) {
    if (e.comm.size() > 1) average_over_ranks(ws, e.comm);
    norm = nn::global_norm({&ws.policy.grad, &ws.value.grad});
    return true;
  }
  double(&squared)[2] = ws.squared_norm[index % 2];
  squared[part] = part_gradient(ws, part).template cast<double>().squaredNorm();
  if (!shake->meet(calls)) return false;
  norm = std::sqrt(0.0 + squared[0] + squared[1]);
  return true;
}

// Sums of the minibatch statistics over an iteration, each written by one
// part only (on its own cache line: the parts run on two cores).
struct alignas(64) PolicyTotals {
  double loss = 0, kl = 0, clip_frac = 0, grad_norm = 0, seconds = 0;
  long count = 0;
};
struct alignas(64) ValueTotals {
  double loss = 0, seconds = 0;
};
struct UpdateTotals {
  PolicyTotals policy;
  ValueTotals value;
};

void finish_stats(const TrainState& state, const UpdateTotals& t, double lr,
                  IterationStats& stats) {
  const auto n = static_cast<double>(t.policy.count);
  stats.policy_loss = t.policy.loss / n;
  stats.value_loss = t.value.loss / n;
  stats.approx_kl = t.policy.kl / n;
  stats.clip_frac = t.policy.clip_frac / n;
  stats.grad_norm = t.policy.grad_norm / n;
  stats.times.policy_update += t.policy.seconds;
  stats.times.value_update += t.value.seconds;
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

void fit_blocks(UpdateWorkspace& ws, const TrainState& state) {
  const Index k = state.policy.partition().num_blocks();
  PolicyPart& part = ws.policy;
  const Index cols = part.obs.cols();
  if (part.logp_old.rows() != k) part.logp_old.setZero(k, cols);
  if (part.adv.rows() != k) part.adv.setZero(k, cols);
}

// What a part's gradient of one minibatch gives its step.
struct PartGradient {
  estimator::SurrogateStats surrogate;  // the policy's
  double value_loss = 0.0;              // the value network's, summed over the samples
  double seconds = 0.0;
};

// Part 0's (the policy's) or part 1's (the value network's) gradient of
// minibatch `index`.
PartGradient gradient(const Epoch& e, int part, int index) {
  const auto start = Clock::now();
  PartGradient g;
  if (part == 0) {
    g.surrogate = policy_gradient(e, index, e.ws.policy);
  } else {
    g.value_loss = value_gradient(e, index, e.ws.value);
  }
  g.seconds = seconds_since(start);
  return g;
}

// The part's clipped Adam step and its statistics, given the joint norm.
void step(const Epoch& e, int part, double norm, const PartGradient& g, UpdateTotals& totals) {
  const auto start = Clock::now();
  Vector& grad = part_gradient(e.ws, part);
  grad *= nn::clip_factor(norm, e.spec.max_grad_norm);
  if (part == 0) {
    e.state.policy_adam.step(e.state.policy.params(), grad, e.lr);
    PolicyTotals& t = totals.policy;
    t.loss += g.surrogate.loss;
    t.kl += g.surrogate.approx_kl;
    t.clip_frac += g.surrogate.clip_frac;
    t.grad_norm += norm;
    ++t.count;
    t.seconds += g.seconds + seconds_since(start);
  } else {
    e.state.value_adam.step(e.state.value.params, grad, e.lr);
    ValueTotals& t = totals.value;
    t.loss += g.value_loss / static_cast<double>(e.spec.minibatch_size());
    t.seconds += g.seconds + seconds_since(start);
  }
}

// One part's minibatches of an epoch, on its own thread.
void part_epoch(const Epoch& e, int part, Handshake& shake, UpdateTotals& totals) {
  long calls = 0;
  try {
    for (int index = 0; index < e.spec.minibatches; ++index) {
      const PartGradient g = gradient(e, part, index);
      double norm = 0.0;
      if (!joint_norm(e, part, index, &shake, calls, norm)) return;
      step(e, part, norm, g, totals);
    }
  } catch (...) {
    shake.fail();
    throw;
  }
}

// Both parts' minibatches of an epoch in turn, on the calling thread: the
// same arithmetic in the same order.
void serial_epoch(const Epoch& e, UpdateTotals& totals) {
  long calls = 0;
  for (int index = 0; index < e.spec.minibatches; ++index) {
    const PartGradient g0 = gradient(e, 0, index), g1 = gradient(e, 1, index);
    double norm = 0.0;
    joint_norm(e, 0, index, nullptr, calls, norm);
    step(e, 0, norm, g0, totals);
    step(e, 1, norm, g1, totals);
  }
}

// A distributed run's epoch: the parts side by side on the pool, the
// average over the ranks between them on the calling thread (MPI is
// called from the main thread only).
void distributed_epoch(const Epoch& e, ThreadPool& pool, UpdateTotals& totals) {
  long calls = 0;
  std::array<PartGradient, 2> g;
  double norm = 0.0;
  struct Phase {
    const Epoch& e;
    std::array<PartGradient, 2>& g;
    double& norm;
    UpdateTotals& totals;
    int index;
  };
  for (int index = 0; index < e.spec.minibatches; ++index) {
    const Phase ph{e, g, norm, totals, index};
    const std::function<void(int)> differentiate = [&ph](int part) {
      ph.g[static_cast<size_t>(part)] = gradient(ph.e, part, ph.index);
    };
    const std::function<void(int)> steps = [&ph](int part) {
      step(ph.e, part, ph.norm, ph.g[static_cast<size_t>(part)], ph.totals);
    };
    pool.run(2, differentiate);
    joint_norm(e, 0, index, nullptr, calls, norm);
    pool.run(2, steps);
  }
}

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
  ws.perm.resize(static_cast<size_t>(spec.batch_size()));
  PolicyPart& p = ws.policy;
  p.obs.setZero(obs_dim, mb);
  p.act.setZero(act_dim, mb);
  p.xi.setZero(act_dim, mb);
  p.qgrad.setZero(act_dim, mb);
  p.grad.setZero(state.policy.num_params());
  ValuePart& v = ws.value;
  v.obs.setZero(spec.time_input ? obs_dim + 1 : obs_dim, mb);
  v.ret.setZero(mb);
  v.val_old.setZero(mb);
  v.grad_v.setZero(1, mb);
  v.grad.setZero(state.value.params.size());
  fit_blocks(ws, state);
  if (ranks > 1) ws.grad_reduce.setZero(p.grad.size() + v.grad.size());
  return ws;
}

void update_policy_value(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                         TrainState& state, const RolloutBuffer& buffer, UpdateWorkspace& ws,
                         Workers& workers, IterationStats& stats) {
  const double lr = iteration_learning_rate(spec, state);
  fit_blocks(ws, state);
  const Epoch e{
      spec, state, buffer, ws, workers.comm, estimator.baseline == estimator::Baseline::kStein, lr};
  ThreadPool& pool = workers.envs.pool();
  UpdateTotals totals;
  for (Index i = 0; i < spec.batch_size(); ++i) ws.perm[static_cast<size_t>(i)] = i;
  for (int epoch = 0; epoch < spec.epochs; ++epoch) {
    shuffle(ws.perm, state.rng);
    if (pool.num_threads() == 1) {
      serial_epoch(e, totals);
      continue;
    }
    if (workers.comm.size() > 1) {
      distributed_epoch(e, pool, totals);
      continue;
    }
    Handshake shake;
    // One reference captured, so that std::function keeps it inline.
    struct Parts {
      const Epoch& e;
      Handshake& shake;
      UpdateTotals& totals;
    } parts{e, shake, totals};
    const std::function<void(int)> job = [&parts](int part) {
      part_epoch(parts.e, part, parts.shake, parts.totals);
    };
    pool.run(2, job);
  }
  finish_stats(state, totals, lr, stats);
}

}  // namespace posa::algo
