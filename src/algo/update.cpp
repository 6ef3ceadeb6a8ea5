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
  double lr, value_lr;  // the policy's and the value network's rates
};

// Rollout column of the minibatch's j-th sample.
Index sample(const Epoch& e, int index, Index j) {
  return e.ws.perm[static_cast<size_t>(index * e.spec.minibatch_size() + j)];
}

void gather_policy(const Epoch& e, int index, PolicyShare& share) {
  const RolloutBuffer& b = e.buffer;
  for (Index j = 0; j < share.obs.cols(); ++j) {
    const Index s = sample(e, index, share.begin + j);
    share.obs.col(j) = b.obs.col(s);
    share.act.col(j) = b.act.col(s);
    share.logp_old.col(j) = b.logp.col(s);
    // Per-block advantages A_k = Ahat - b_k (b = 0 without a baseline).
    share.adv.col(j) = b.baselines.col(s).unaryExpr([&](Scalar x) { return b.adv[s] - x; });
    if (e.stein) {
      share.xi.col(j) = b.xi.col(s);
      share.qgrad.col(j) = b.qgrad.col(s);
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

// The gradient of the policy's share of the minibatch (the surrogate's
// mean times the share's part of it; the entropy bonus in share 0) into
// share.grad, and the surrogate's statistics into share.surrogate.
void policy_gradient(const Epoch& e, int index, int which, PolicyShare& share) {
  const Index cols = share.obs.cols();
  nn::zero(e.ws.policy_live, share.grad);
  share.surrogate = {};
  if (cols == 0) return;
  gather_policy(e, index, share);
  const auto weight = static_cast<Scalar>(static_cast<double>(cols) / e.spec.minibatch_size());
  const Scalar entropy = which == 0 ? -static_cast<Scalar>(e.spec.entropy_coef) : Scalar(0);
  share.surrogate =
      estimator::policy_gradient(e.state.policy,
                                 {.obs = &share.obs,
                                  .act = &share.act,
                                  .logp_old = &share.logp_old,
                                  .adv = &share.adv,
                                  .xi = e.stein ? &share.xi : nullptr,
                                  .qgrad = e.stein ? &share.qgrad : nullptr},
                                 e.spec.clip, weight, entropy, share.pg, share.grad.data());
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
  Vector& policy = ws.policy[0].grad;
  const Index np = policy.size(), nv = ws.value.grad.size();
  ws.grad_reduce.head(np) = policy;
  ws.grad_reduce.tail(nv) = ws.value.grad;
  comm.sum(ws.grad_reduce.data(), ws.grad_reduce.size());
  const auto inv = static_cast<Scalar>(1.0 / comm.size());
  policy = ws.grad_reduce.head(np) * inv;
  ws.value.grad = ws.grad_reduce.tail(nv) * inv;
}

// The minibatch's policy gradient and statistics: share 1's added to
// share 0's (when share 1 has columns).
void add_policy_shares(UpdateWorkspace& ws) {
  PolicyShare &first = ws.policy[0], &second = ws.policy[1];
  if (second.obs.cols() == 0) return;
  nn::add(ws.policy_live, first.grad, second.grad);
  first.surrogate.loss += second.surrogate.loss;
  first.surrogate.approx_kl += second.surrogate.approx_kl;
  first.surrogate.clip_frac += second.surrogate.clip_frac;
}

Vector& part_gradient(UpdateWorkspace& ws, int part) {
  return part == 0 ? ws.policy[0].grad : ws.value.grad;
}

// The squared norm of a part's gradient (the policy's over its live
// parameters), in double.
double squared_gradient_norm(UpdateWorkspace& ws, int part) {
  return part == 0 ? nn::squared_norm(ws.policy_live, ws.policy[0].grad)
                   : ws.value.grad.cast<double>().squaredNorm();
}

// Where the parts of a threaded epoch wait for each other, by spinning: a
// minibatch's work is tens of microseconds, shorter than a sleep and a
// wake-up. Each counter has its own cache line. Every wait returns false
// instead when the other part has failed (its error is the pool's to
// report).
class PartSync {
 public:
  // Part 1's share of the policy in minibatch i is complete.
  void post_share() { shares_.fetch_add(1, std::memory_order_release); }
  bool wait_share(long i) { return wait_until(shares_, i + 1); }
  // Part 0 has stepped the policy of minibatch i (part 1's next share
  // reads it).
  void post_step() { steps_.fetch_add(1, std::memory_order_release); }
  bool wait_steps(long count) { return wait_until(steps_, count); }
  // Both parts have reached minibatch i's joint norm.
  bool meet(long i) {
    arrivals_.fetch_add(1, std::memory_order_acq_rel);
    return wait_until(arrivals_, 2 * (i + 1));
  }
  void fail() { failed_.store(true, std::memory_order_release); }
  // Part 0 found the minibatch's KL above kl_stop, before the meet of
  // that minibatch: after it both parts end the update.
  void stop() { stop_.store(true, std::memory_order_release); }
  [[nodiscard]] bool stopped() const { return stop_.load(std::memory_order_acquire); }

 private:
  bool wait_until(const std::atomic<long>& counter, long count) {
    for (int spins = 0; counter.load(std::memory_order_acquire) < count; ++spins) {
      if (failed_.load(std::memory_order_acquire)) return false;
      if (spins >= 4096) std::this_thread::yield();
    }
    return true;
  }
  alignas(64) std::atomic<long> shares_{0};
  alignas(64) std::atomic<long> steps_{0};
  alignas(64) std::atomic<long> arrivals_{0};
  alignas(64) std::atomic<bool> failed_{false};
  alignas(64) std::atomic<bool> stop_{false};
};

// The joint norm of both parts' complete gradients (the global-norm clip's),
// a distributed run's first averaged over the ranks.
double joint_norm(const Epoch& e) {
  UpdateWorkspace& ws = e.ws;
  if (e.comm.size() > 1) average_over_ranks(ws, e.comm);
  return std::sqrt(0.0 + squared_gradient_norm(ws, 0) + squared_gradient_norm(ws, 1));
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
  for (PolicyShare& share : ws.policy) {
    const Index cols = share.obs.cols();
    if (share.logp_old.rows() != k) share.logp_old.setZero(k, cols);
    if (share.adv.rows() != k) share.adv.setZero(k, cols);
  }
}

// What a part's gradients of one minibatch give its step.
struct PartGradient {
  double value_loss = 0.0;  // the value network's, summed over the samples
  double seconds = 0.0;
};

// Share `which` of the policy's gradient of minibatch `index`, timed.
void timed_policy_share(const Epoch& e, int index, int which, PartGradient& g) {
  const auto start = Clock::now();
  policy_gradient(e, index, which, e.ws.policy[static_cast<size_t>(which)]);
  g.seconds += seconds_since(start);
}

void timed_value(const Epoch& e, int index, PartGradient& g) {
  const auto start = Clock::now();
  g.value_loss = value_gradient(e, index, e.ws.value);
  g.seconds += seconds_since(start);
}

// Part 0's gradient of minibatch `index` (the policy's share 0), or part
// 1's (the policy's share 1, then the value network), without waiting.
PartGradient gradient(const Epoch& e, int part, int index) {
  PartGradient g;
  timed_policy_share(e, index, part, g);
  if (part == 1) timed_value(e, index, g);
  return g;
}

// With kl_stop, whether the minibatch's approx KL, measured by its
// gradient pass (under the policy the last step left), ends the update
// before this minibatch steps. The iteration's first minibatch sees the
// policy that collected the batch, and always steps.
bool kl_exceeded(const Epoch& e, const UpdateTotals& totals) {
  return e.spec.kl_stop && totals.policy.count > 0 &&
         static_cast<double>(e.ws.policy[0].surrogate.approx_kl) > 1.5 * *e.spec.kl_stop;
}

// The part's clipped Adam step and its statistics, given the joint norm.
void step(const Epoch& e, int part, double norm, const PartGradient& g, UpdateTotals& totals) {
  const auto start = Clock::now();
  Vector& grad = part_gradient(e.ws, part);
  const Scalar clip = nn::clip_factor(norm, e.spec.max_grad_norm);
  if (part == 0) {
    nn::scale(e.ws.policy_live, grad, clip);
    e.state.policy_adam.step(e.state.policy.params(), grad, e.lr, e.ws.policy_live);
    const estimator::SurrogateStats& ss = e.ws.policy[0].surrogate;
    PolicyTotals& t = totals.policy;
    t.loss += ss.loss;
    t.kl += ss.approx_kl;
    t.clip_frac += ss.clip_frac;
    t.grad_norm += norm;
    ++t.count;
    t.seconds += g.seconds + seconds_since(start);
  } else {
    grad *= clip;
    e.state.value_adam.step(e.state.value.params, grad, e.value_lr);
    ValueTotals& t = totals.value;
    t.loss += g.value_loss / static_cast<double>(e.spec.minibatch_size());
    t.seconds += g.seconds + seconds_since(start);
  }
}

// Part 0's gradient of minibatch `index` on its own thread: share 0, then
// share 1's added once part 1 has posted it. False when part 1 failed.
bool threaded_policy_gradient(const Epoch& e, int index, bool shared, PartSync& sync,
                              PartGradient& g) {
  timed_policy_share(e, index, 0, g);
  if (!shared) return true;
  if (!sync.wait_share(index)) return false;
  add_policy_shares(e.ws);
  return true;
}

// Part 1's: its share of the policy, once part 0 has stepped the policy of
// the minibatch before (and posted at once, so that part 0 need not wait
// for the value network too), then the value network.
bool threaded_value_gradient(const Epoch& e, int index, bool shared, PartSync& sync,
                             PartGradient& g) {
  if (shared) {
    if (!sync.wait_steps(index)) return false;
    timed_policy_share(e, index, 1, g);
    sync.post_share();
  }
  timed_value(e, index, g);
  return true;
}

// One part's minibatches of an epoch, on its own thread (one rank). The
// parts exchange their squared gradient norms for the joint one: the sum
// joint_norm forms on one thread, in its order (policy first).
void part_epoch(const Epoch& e, int part, PartSync& sync, UpdateTotals& totals) {
  UpdateWorkspace& ws = e.ws;
  const bool shared = ws.policy[1].obs.cols() > 0;
  try {
    for (int index = 0; index < e.spec.minibatches; ++index) {
      PartGradient g;
      const bool ok = part == 0 ? threaded_policy_gradient(e, index, shared, sync, g)
                                : threaded_value_gradient(e, index, shared, sync, g);
      if (!ok) return;
      if (part == 0 && kl_exceeded(e, totals)) sync.stop();
      double(&squared)[2] = ws.squared_norm[index % 2];
      squared[part] = squared_gradient_norm(ws, part);
      if (!sync.meet(index) || sync.stopped()) return;
      step(e, part, std::sqrt(0.0 + squared[0] + squared[1]), g, totals);
      if (part == 0 && shared) sync.post_step();
    }
  } catch (...) {
    sync.fail();
    throw;
  }
}

// Both parts' minibatches of an epoch in turn, on the calling thread: the
// same arithmetic in the same order. False when kl_stop ended the update.
bool serial_epoch(const Epoch& e, UpdateTotals& totals) {
  for (int index = 0; index < e.spec.minibatches; ++index) {
    const PartGradient g0 = gradient(e, 0, index), g1 = gradient(e, 1, index);
    add_policy_shares(e.ws);
    if (kl_exceeded(e, totals)) return false;
    const double norm = joint_norm(e);
    step(e, 0, norm, g0, totals);
    step(e, 1, norm, g1, totals);
  }
  return true;
}

// A distributed run's epoch: the parts side by side on the pool, the
// average over the ranks between them on the calling thread (MPI is
// called from the main thread only).
void distributed_epoch(const Epoch& e, ThreadPool& pool, UpdateTotals& totals) {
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
    add_policy_shares(e.ws);
    norm = joint_norm(e);
    pool.run(2, steps);
  }
}

}  // namespace

namespace {

// The share of a rate left in the state's next iteration (anneal_lr).
double anneal_fraction(const RunSpec& spec, const TrainState& state) {
  return spec.anneal_lr ? 1.0 - static_cast<double>(state.iteration) / spec.num_iterations() : 1.0;
}

}  // namespace

double iteration_learning_rate(const RunSpec& spec, const TrainState& state) {
  if (spec.kl_target) return state.learning_rate;
  return spec.learning_rate * anneal_fraction(spec, state);
}

double iteration_value_learning_rate(const RunSpec& spec, const TrainState& state,
                                     double policy_lr) {
  if (!spec.value_lr) return policy_lr;
  return *spec.value_lr * anneal_fraction(spec, state);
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

Index policy_share_columns(Index mb, Index policy_params, Index value_params) {
  constexpr Index kBlock = 16;
  const double p = static_cast<double>(policy_params), v = static_cast<double>(value_params);
  const double balanced = static_cast<double>(mb) * (p + v) / (2.0 * p);
  const Index cols = std::lround(balanced / kBlock) * kBlock;
  return std::clamp(cols, (mb + 1) / 2, mb);
}

UpdateWorkspace make_update_workspace(const RunSpec& spec, const TrainState& state, int ranks) {
  UpdateWorkspace ws;
  const Index obs_dim = state.policy.obs_dim(), act_dim = state.policy.act_dim();
  const Index mb = spec.minibatch_size();
  const Index np = state.policy.num_params(), nv = state.value.params.size();
  ws.perm.resize(static_cast<size_t>(spec.batch_size()));
  const Index first = policy_share_columns(mb, np, nv);
  for (int h = 0; h < 2; ++h) {
    PolicyShare& share = ws.policy[static_cast<size_t>(h)];
    share.begin = h == 0 ? 0 : first;
    const Index cols = h == 0 ? first : mb - first;
    share.obs.setZero(obs_dim, cols);
    share.act.setZero(act_dim, cols);
    share.xi.setZero(act_dim, cols);
    share.qgrad.setZero(act_dim, cols);
    share.grad.setZero(np);
  }
  ValuePart& v = ws.value;
  v.obs.setZero(spec.time_input ? obs_dim + 1 : obs_dim, mb);
  v.ret.setZero(mb);
  v.val_old.setZero(mb);
  v.grad_v.setZero(1, mb);
  v.grad.setZero(nv);
  ws.policy_live = state.policy.live_spans();
  fit_blocks(ws, state);
  if (ranks > 1) ws.grad_reduce.setZero(np + nv);
  return ws;
}

void update_policy_value(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                         TrainState& state, const RolloutBuffer& buffer, UpdateWorkspace& ws,
                         Workers& workers, IterationStats& stats) {
  const double lr = iteration_learning_rate(spec, state);
  // A partition change resizes the policy's parameters (its covariance
  // holds only the free entries), and with them the gradients and the
  // two threads' balance.
  if (ws.policy[0].grad.size() != state.policy.num_params())
    ws = make_update_workspace(spec, state, workers.comm.size());
  fit_blocks(ws, state);
  const Epoch e{spec,         state,
                buffer,       ws,
                workers.comm, estimator.baseline == estimator::Baseline::kStein,
                lr,           iteration_value_learning_rate(spec, state, lr)};
  ThreadPool& pool = workers.envs.pool();
  UpdateTotals totals;
  for (Index i = 0; i < spec.batch_size(); ++i) ws.perm[static_cast<size_t>(i)] = i;
  for (int epoch = 0; epoch < spec.epochs; ++epoch) {
    shuffle(ws.perm, state.rng);
    if (pool.num_threads() == 1) {
      if (!serial_epoch(e, totals)) break;
      continue;
    }
    if (workers.comm.size() > 1) {
      distributed_epoch(e, pool, totals);
      continue;
    }
    PartSync sync;
    // One reference captured, so that std::function keeps it inline.
    struct Parts {
      const Epoch& e;
      PartSync& sync;
      UpdateTotals& totals;
    } parts{e, sync, totals};
    const std::function<void(int)> job = [&parts](int part) {
      part_epoch(parts.e, part, parts.sync, parts.totals);
    };
    pool.run(2, job);
    if (sync.stopped()) break;
  }
  finish_stats(state, totals, lr, stats);
}

}  // namespace posa::algo
