// The nested variance decomposition (variance_decomposition.hpp has the
// design and the estimators' formulas).
#include "posa/algo/variance_decomposition.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <numeric>
#include <span>
#include <utility>

#include "posa/algo/saved_policy.hpp"
#include "posa/algo/state.hpp"
#include "posa/algo/task.hpp"
#include "posa/core/error.hpp"
#include "posa/core/thread_pool.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/estimator/action_value.hpp"
#include "posa/estimator/baselines.hpp"
#include "posa/estimator/policy_gradient.hpp"
#include "posa/estimator/shrink.hpp"
#include "posa/io/bytes.hpp"
#include "posa/io/checkpoint.hpp"
#include "posa/partition/split.hpp"

namespace posa::algo {
namespace {

// Random streams: a tag in the high bits, the state's (or rollout's) index
// in the low ones, so that every draw has its own stream.
constexpr std::uint64_t kWarmupStream = 0xDC01ULL << 40;
constexpr std::uint64_t kReferenceStream = 0xDC02ULL << 40;
constexpr std::uint64_t kStateStream = 0xDC03ULL << 40;
constexpr std::uint64_t kActionStream = 0xDC04ULL << 40;
constexpr std::uint64_t kContinuationStream = 0xDC05ULL << 40;
constexpr std::uint64_t kFitStream = 0xDC06ULL << 40;
constexpr std::uint64_t kBootstrapStream = 0xDC07ULL << 40;
// The oracle per-block baselines: the redrawn blocks' actions, their
// continuations and which blocks are drawn, per state (<< 20) and oracle
// partition (<< 16).
constexpr std::uint64_t kOracleActionStream = 0xDC08ULL << 40;
constexpr std::uint64_t kOracleContinuationStream = 0xDC09ULL << 40;
constexpr std::uint64_t kOraclePickStream = 0xDC0AULL << 40;
constexpr int kMaxOraclePartitions = 16;
constexpr int kReferenceRollouts = 8;
constexpr double kAdvEpsilon = 1e-8;     // as training's advantage normalisation
constexpr double kRewardEpsilon = 1e-8;  // as env::RewardScaler's default

using Clock = std::chrono::steady_clock;

std::span<double> span_of(VectorD& v) {
  return {v.data(), static_cast<size_t>(v.size())};
}
std::span<const double> span_of(const VectorD& v) {
  return {v.data(), static_cast<size_t>(v.size())};
}

// The run's frozen observation normaliser.
struct Observer {
  bool normalize = false;
  env::ObsNormalizer norm;
  void operator()(const Eigen::Ref<const MatrixD>& raw, Matrix& out) {
    if (normalize) {
      norm.normalize(raw, out, false);
    } else {
      out = raw.cast<Scalar>();
    }
  }
};

// The run's frozen reward scaler: r / sqrt(var(return) + eps), clipped.
struct RewardScale {
  bool scale = false;
  double sd = 1.0, clip = 10.0;
  [[nodiscard]] double operator()(double r) const {
    return scale ? std::clamp(r / sd, -clip, clip) : r;
  }
};

// Everything the measurement reads, shared (read only) by the workers.
struct Setup {
  const RunSpec& spec;
  const DecompositionConfig& config;
  const env::EnvFactory& make_env;
  const policy::GaussianPolicy& policy;
  const ValueModel& value;
  Observer observer;
  RewardScale reward;
  double gamma = 0.0, lambda = 0.0;
  int horizon = 1;
  // RunSpec::time_input: the value network and the critic also read the
  // time left in the episode, and the end of a truncated one is terminal.
  bool time_input = false;
};

// One thread's environments and buffers.
struct Worker {
  std::unique_ptr<env::Env> walker;               // visitation rollouts
  std::vector<std::unique_ptr<env::Env>> copies;  // the A T continuations of a state
  Observer observe;
  policy::GaussianPolicy::Workspace pws;  // batches of one
  nn::Mlp::Cache value_cache;             // batches of one
  VectorD raw, act_d;
  Matrix obs1, act1, xi1;
  Matrix value1;  // [obs1; tau] (time_input)
  long env_steps = 0;
  long oracle_env_steps = 0;  // of those, the oracle per-block baselines'
};

Worker make_worker(const Setup& s, int copies) {
  Worker w;
  w.walker = s.make_env();
  for (int c = 0; c < copies; ++c) w.copies.push_back(s.make_env());
  w.observe = s.observer;
  w.raw.resize(w.walker->obs_dim());
  w.act_d.resize(w.walker->act_dim());
  return w;
}

// V of one observation with tau, the time left in its episode (read only
// with time_input).
double value_of(const Setup& s, Worker& w, const Matrix& obs, Scalar tau) {
  if (!s.time_input)
    return static_cast<double>(
        s.value.net.forward(s.value.params.data(), obs, w.value_cache)(0, 0));
  w.value1.resize(obs.rows() + 1, 1);
  w.value1.topRows(obs.rows()) = obs;
  w.value1(obs.rows(), 0) = tau;
  return static_cast<double>(
      s.value.net.forward(s.value.params.data(), w.value1, w.value_cache)(0, 0));
}

// Whether a step ends the episode with nothing left to bootstrap: a
// termination, and with the time input also a truncation (no time left).
bool terminal(const Setup& s, const env::StepResult& r) {
  return r.terminated || (s.time_input && r.truncated);
}

// One step of the policy from w.raw on the walker; resets after an episode end.
env::StepResult walk_step(const Setup& s, Worker& w, Rng& rng) {
  w.observe(w.raw, w.obs1);
  s.policy.sample(w.obs1, rng, w.act1, w.xi1, w.pws);
  w.act_d = w.act1.col(0).cast<double>();
  const env::StepResult r = w.walker->step(span_of(std::as_const(w.act_d)), span_of(w.raw));
  ++w.env_steps;
  return r;
}

// A rollout from a reset with a burn-in of U[0, horizon) steps: the
// walker is left at a state of the policy's visitation.
void burn_in(const Setup& s, Worker& w, Rng& rng) {
  w.walker->reset(rng.next_u64(), span_of(w.raw));
  const auto steps = static_cast<long>(rng.below(static_cast<std::uint64_t>(w.walker->horizon())));
  for (long t = 0; t < steps; ++t) {
    const env::StepResult r = walk_step(s, w, rng);
    if (r.terminated || r.truncated) w.walker->reset(rng.next_u64(), span_of(w.raw));
  }
}

// ---- the reference batch -------------------------------------------------

// Samples drawn like the states, with their raw GAE advantages: the
// advantages' scale, and the critic's data when it is fitted.
struct ReferenceBatch {
  Matrix obs, act;  // as the policy saw them
  VectorD adv;      // raw GAE advantages
  Matrix state;     // time_input: [obs; tau], the critic's state input (else empty)
  [[nodiscard]] const Matrix& critic_state() const { return state.size() > 0 ? state : obs; }
};

void reference_rollout(const Setup& s, Worker& w, int r, Index steps, Index col,
                       ReferenceBatch& out) {
  Rng rng(s.config.seed, kReferenceStream + static_cast<std::uint64_t>(r));
  burn_in(s, w, rng);
  VectorD reward(steps), v(steps), v_next(steps);
  std::vector<std::uint8_t> term(static_cast<size_t>(steps)), done(term.size());
  for (Index t = 0; t < steps; ++t) {
    w.observe(w.raw, w.obs1);
    out.obs.col(col + t) = w.obs1.col(0);
    const Scalar tau = time_left(*w.walker);
    if (s.time_input) {
      out.state.col(col + t).head(w.obs1.rows()) = w.obs1.col(0);
      out.state(w.obs1.rows(), col + t) = tau;
    }
    v(t) = value_of(s, w, w.obs1, tau);
    const env::StepResult step = walk_step(s, w, rng);
    out.act.col(col + t) = w.act1.col(0);
    reward(t) = s.reward(step.reward);
    term[static_cast<size_t>(t)] = terminal(s, step) ? 1 : 0;
    done[static_cast<size_t>(t)] = (step.terminated || step.truncated) ? 1 : 0;
    w.observe(w.raw, w.obs1);
    v_next(t) = value_of(s, w, w.obs1, time_left(*w.walker));
    if (step.terminated || step.truncated) w.walker->reset(rng.next_u64(), span_of(w.raw));
  }
  // GAE backwards, the trace cut at episode ends; the last step bootstraps.
  double next = 0.0;
  for (Index t = steps - 1; t >= 0; --t) {
    const auto tt = static_cast<size_t>(t);
    const double delta = reward(t) + s.gamma * (term[tt] != 0 ? 0.0 : v_next(t)) - v(t);
    next = delta + s.gamma * s.lambda * (done[tt] != 0 ? 0.0 : next);
    out.adv(col + t) = next;
  }
}

ReferenceBatch reference_batch(const Setup& s, std::vector<Worker>& workers, ThreadPool& pool) {
  const int rollouts = std::min(kReferenceRollouts, s.config.reference_steps);
  const Index per = s.config.reference_steps / rollouts;
  ReferenceBatch b{Matrix(s.policy.obs_dim(), per * rollouts),
                   Matrix(s.policy.act_dim(), per * rollouts), VectorD(per * rollouts),
                   Matrix(s.time_input ? s.policy.obs_dim() + 1 : 0, per * rollouts)};
  const int threads = static_cast<int>(workers.size());
  pool.run(threads, [&](int t) {
    for (int r = t; r < rollouts; r += threads)
      reference_rollout(s, workers[static_cast<size_t>(t)], r, per, r * per, b);
  });
  return b;
}

// ---- a fresh policy's normalisers ----------------------------------------

// One batch of the run's environments with the normalisers updating, as
// the first iteration of training would collect it; then they are frozen.
void warm_up_normalisers(const RunSpec& spec, const env::EnvFactory& make_env,
                         const policy::GaussianPolicy& pi, std::uint64_t seed,
                         env::ObsNormalizer& norm, env::RewardScaler& scaler, long& env_steps) {
  std::vector<std::unique_ptr<env::Env>> envs;
  for (int e = 0; e < spec.envs; ++e) envs.push_back(make_env());
  const Index obs_dim = envs[0]->obs_dim();
  Rng rng(seed, kWarmupStream);
  MatrixD raw(obs_dim, spec.envs);
  for (Index e = 0; e < spec.envs; ++e)
    envs[static_cast<size_t>(e)]->reset(rng.next_u64(),
                                        {raw.col(e).data(), static_cast<size_t>(obs_dim)});
  Matrix obs, act, xi;
  policy::GaussianPolicy::Workspace ws;
  VectorD a(envs[0]->act_dim()), rewards(spec.envs), scaled(spec.envs), o(obs_dim);
  std::vector<std::uint8_t> dones(static_cast<size_t>(spec.envs));
  for (int t = 0; t < spec.steps_per_env(); ++t) {
    if (spec.normalize_obs) {
      norm.normalize(raw, obs, true);
    } else {
      obs = raw.cast<Scalar>();
    }
    pi.sample(obs, rng, act, xi, ws);
    for (Index e = 0; e < spec.envs; ++e) {
      a = act.col(e).cast<double>();
      const env::StepResult r =
          envs[static_cast<size_t>(e)]->step(span_of(std::as_const(a)), span_of(o));
      ++env_steps;
      rewards(e) = r.reward;
      dones[static_cast<size_t>(e)] = (r.terminated || r.truncated) ? 1 : 0;
      if (dones[static_cast<size_t>(e)] != 0)
        envs[static_cast<size_t>(e)]->reset(rng.next_u64(), span_of(o));
      raw.col(e) = o;
    }
    if (spec.scale_reward) scaler.scale(rewards, dones, scaled, true);
  }
}

// ---- the critic and the presets' partitions --------------------------------

struct CriticSource {
  std::string kind = "none";  // none, run, fitted
  const critic::WideDeepCritic* net = nullptr;
  const Vector* params = nullptr;
  double scale = 1.0;  // c of c Q
  // With critic_shrink_blocks: the run's c per action dim (its checkpoint),
  // or for a fitted critic its held-out advantages (the reference batch's
  // last held_target.size() samples), on which each preset's blocks get
  // their c.
  VectorD dim_scale;
  VectorD held_target;
  // The run's critic_action_units: in policy units the critic reads
  // z = (a - mu(s)) / sigma of the measured policy (sigma its per-dim std).
  bool policy_units = false;
  Vector sigma;
  std::unique_ptr<critic::WideDeepCritic> fitted_net;
  Vector fitted_params;
};

// The actions of `ref` as the critic reads them: raw, or in policy units.
Matrix critic_input(const CriticSource& c, const policy::GaussianPolicy& pi,
                    const ReferenceBatch& ref) {
  if (!c.policy_units) return ref.act;
  policy::GaussianPolicy::Workspace ws;
  const Matrix mean = pi.mean(ref.obs, ws);
  Matrix z;
  estimator::to_policy_units(ref.act, mean, c.sigma, z);
  return z;
}

// Least squares of the targets on the critic's predictions, clipped to [0, 1].
double regression_coefficient(const VectorD& target, const estimator::RowVector& q) {
  MatrixD sums(5, 1);
  estimator::regression_sums(target.cast<Scalar>(), Eigen::Map<const Matrix>(q.data(), 1, q.size()),
                             sums);
  return estimator::shrink_coefficient(sums.col(0));
}

// Whether each block of a preset gets its own c.
bool shrink_blocks(const RunSpec& spec, const DecompositionConfig& config) {
  return config.shrink_blocks.value_or(spec.critic_shrink && spec.critic_shrink_blocks);
}

// A wide & deep critic fitted on the reference batch (never the measured
// samples), stopping early on its last critic_holdout share; c from the
// held-out samples.
void fit_critic(const RunSpec& spec, const DecompositionConfig& config, const ReferenceBatch& ref,
                const Matrix& act, const VectorD& target, ThreadPool& pool, CriticSource& c) {
  const Index n = ref.obs.cols();
  const Matrix& obs = ref.critic_state();
  c.fitted_net =
      std::make_unique<critic::WideDeepCritic>(critic_config(spec, obs.rows(), ref.act.rows()));
  c.fitted_params.setZero(c.fitted_net->num_params());
  Rng rng(config.seed, kFitStream);
  c.fitted_net->init(c.fitted_params.data(), rng);
  nn::Adam adam(c.fitted_net->num_params(),
                {.epsilon = spec.adam_epsilon, .weight_decay = spec.critic_weight_decay});
  critic::CriticFitter fitter(*c.fitted_net, {.epochs = config.fit_epochs,
                                              .minibatches = spec.critic_minibatches,
                                              .learning_rate = spec.critic_lr});
  fitter.use_pool(&pool);
  const Vector y = target.cast<Scalar>();
  const Index held =
      std::clamp<Index>(std::lround(std::max(spec.critic_holdout, 0.1) * n), 1, n / 2);
  const Index fit = n - held;
  fitter.fit_early_stopping(c.fitted_params, adam, obs.leftCols(fit), act.leftCols(fit),
                            y.head(fit), obs.rightCols(held), act.rightCols(held), y.tail(held),
                            rng);
  c.kind = "fitted";
  c.net = c.fitted_net.get();
  c.params = &c.fitted_params;
  if (spec.critic_shrink) {
    estimator::CriticActionValue q(*c.net, *c.params);
    estimator::RowVector pred;
    q.value(obs.rightCols(held), act.rightCols(held), pred);
    c.scale = regression_coefficient(target.tail(held), pred);
    if (shrink_blocks(spec, config)) c.held_target = target.tail(held);
  }
}

// A preset as measured: its estimator, its partition and the baselines' one.
struct PresetPlan {
  estimator::Preset preset;
  estimator::EstimatorSpec spec;
  Partition partition;  // the preset's
  Partition joined;     // joined with the covariance's blocks: the baselines'
  std::string source;
  std::unique_ptr<policy::GaussianPolicy> policy;  // the measured policy under `joined`
  std::vector<Index> to_measured;  // index in the measured policy of each of policy's parameters
  VectorD block_scale;             // c per block of `joined` (critic_shrink_blocks); else empty
  [[nodiscard]] bool has_baseline() const { return spec.baseline != estimator::Baseline::kNone; }
};

// Dims in one block of `part`, or linked by a free covariance entry of pi,
// in one block.
Partition join_with_covariance(const Partition& part, const policy::GaussianPolicy& pi) {
  const int m = part.num_dims();
  std::vector<int> root(static_cast<size_t>(m));
  std::iota(root.begin(), root.end(), 0);
  auto find = [&](int x) {
    while (root[static_cast<size_t>(x)] != x) x = root[static_cast<size_t>(x)];
    return x;
  };
  auto unite = [&](int a, int b) { root[static_cast<size_t>(find(a))] = find(b); };
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < i; ++j)
      if (part.same_block(i, j) || pi.is_free(i, j)) unite(i, j);
  std::vector<int> labels(static_cast<size_t>(m));
  for (int i = 0; i < m; ++i) labels[static_cast<size_t>(i)] = find(i);
  return Partition::from_labels(labels);
}

// One c per block of the plan's baseline partition (critic_shrink_blocks):
// the mean of the run's c over each block's dims, or the regression of
// reference advantages that the critic did not see (a fitted critic's
// held-out ones, or the whole batch for the run's critic) on each block's
// baseline there (never the measured samples).
VectorD block_scales_of(const PresetPlan& p, const policy::GaussianPolicy& pi,
                        const ReferenceBatch& ref, const CriticSource& c) {
  const int k = p.joined.num_blocks();
  VectorD scale = VectorD::Zero(k);
  if (c.dim_scale.size() > 0) {
    estimator::block_scales(p.joined, c.dim_scale, scale);
    return scale;
  }
  const Index held = c.held_target.size();
  const Matrix obs = ref.obs.rightCols(held), act = ref.act.rightCols(held);
  const Matrix state = ref.critic_state().rightCols(held);  // the critic's (time_input: [s; tau])
  policy::GaussianPolicy::Workspace ws;
  const Matrix mean = pi.mean(obs, ws);
  estimator::CriticActionValue raw(*c.net, *c.params);
  estimator::PolicyUnitsActionValue units(raw);
  if (c.policy_units) units.set_policy(mean, c.sigma);
  estimator::ActionValue& q = c.policy_units ? static_cast<estimator::ActionValue&>(units) : raw;
  const bool stein = p.spec.baseline == estimator::Baseline::kStein;
  Matrix baselines, qgrad;
  estimator::BaselineWorkspace bws;
  estimator::compute_baselines(q, p.spec.baseline, p.joined, state, act, mean, baselines,
                               stein ? &qgrad : nullptr, bws);
  MatrixD sums(5, k);
  estimator::regression_sums(c.held_target.cast<Scalar>(), baselines, sums);
  for (int j = 0; j < k; ++j) scale[j] = estimator::shrink_coefficient(sums.col(j));
  return scale;
}

PresetPlan plan_preset(estimator::Preset preset, const DecompositionSubject& subject,
                       const DecompositionConfig& config, const ReferenceBatch& ref,
                       CriticSource& critic, const std::optional<Partition>& true_partition) {
  const Trainer& tr = *subject.trainer;
  const int m = static_cast<int>(tr.policy().act_dim());
  PresetPlan p{
      .preset = preset,
      .spec = estimator::resolve_estimator(preset, config.subspaces, std::nullopt, std::nullopt, m),
      .partition = Partition::single_block(m),
      .joined = Partition::single_block(m),
      .source = "fixed",
      .policy = nullptr,
      .to_measured = {},
      .block_scale = {}};
  if (p.spec.source == estimator::PartitionSource::kLearned) {
    const estimator::EstimatorSpec& run = tr.estimator();
    if (!subject.fresh && run.source == estimator::PartitionSource::kLearned &&
        run.subspaces == p.spec.subspaces) {
      p.partition = tr.policy().partition();
      p.source = "run";
    } else {
      estimator::CriticActionValue q(*critic.net, *critic.params, tr.spec().partition_statistic);
      MatrixD h;
      q.hessian_statistic(ref.critic_state(), critic_input(critic, tr.policy(), ref), h);
      const int k = p.spec.fixed_k > 0 ? p.spec.fixed_k
                                       : partition::auto_k(h, tr.spec().partition_tau,
                                                           tr.spec().partition_auto_rule);
      p.partition = partition::split(h, k, tr.spec().partition_method);
      p.source = "learned";
    }
  } else {
    p.partition = estimator::initial_partition(p.spec, m, true_partition, tr.spec().env);
    if (p.spec.source == estimator::PartitionSource::kTrue) p.source = "true";
  }
  p.joined = join_with_covariance(p.partition, tr.policy());
  // `joined` only merges blocks, so every free entry of the measured policy
  // is kept; the entries it newly frees are zero, as in L.
  p.policy = std::make_unique<policy::GaussianPolicy>(tr.policy());
  p.policy->set_partition(p.joined);
  p.to_measured = p.policy->param_map_to(tr.policy());
  if (shrink_blocks(tr.spec(), config) && p.has_baseline())
    p.block_scale = block_scales_of(p, tr.policy(), ref, critic);
  return p;
}

// ---- one state -------------------------------------------------------------

// Per state and preset: the action and noise estimates, and the state's
// mean gradient (a row of the preset's matrix).
struct StateResults {
  std::vector<double> trajectory;                  // S
  std::vector<std::vector<double>> action, noise;  // preset x S
  // The action term with the oracle state baseline added (oracle_action);
  // NaN with fewer than 3 actions.
  std::vector<std::vector<double>> action_oracle_v;  // preset x S
  std::vector<MatrixD> mean_grad;                    // preset: S x P
  // The action term of the oracle per-block baseline of each oracle
  // partition (oracle_block_action).
  std::vector<std::vector<double>> action_oracle_blocks;  // oracle partition x S
};

// The buffers of one state's measurement.
struct StateScratch {
  std::vector<std::uint8_t> saved;
  MatrixD raw_batch;  // obs_dim x A T
  Matrix obs_rep, act, xi, mean, act1, obs_batch, act_batch, xi_batch, logp1, ones, adv1, xi_col,
      qgrad1, baselines, qgrad;
  // time_input: the state's time left, the critic's [obs; tau] replicated,
  // and the value network's input for the continuations.
  Scalar tau = 1;
  Matrix state_rep, value_batch;
  std::vector<Rng> noise;  // a stream per continuation
  VectorD adv, coef, v_prev, ahat;
  Matrix first;                        // first actions of a batch of continuations
  std::vector<std::uint64_t> streams;  // and their noise streams
  // The oracle per-block baselines' redrawn actions and advantages.
  Matrix oracle_act, oracle_xi;
  policy::GaussianPolicy::Workspace oracle_ws;
  VectorD oracle_adv;
  std::vector<std::uint8_t> alive, dones;
  VectorD a;
  Vector grad;
  policy::GaussianPolicy::Workspace actions_ws, batch_ws;  // A and A T columns
  nn::Mlp::Cache batch_value_cache;
  MatrixD u, w, gbar_j, e;
  VectorD gbar, tmp, h, c;  // h_j = |u_j|^2, c_j = w_j . u_j
  estimator::PolicyGradientWorkspace pg;
  estimator::BaselineWorkspace bws;
  policy::GaussianPolicy::Workspace lws;
};

// Continuations from the saved state of sc.saved: continuation c (of the
// n = first.cols() <= the worker's copies) steps first with first.col(c),
// then with the policy, its noise from stream `streams[c]`; the raw GAE
// advantage of its first step into out(c).
void continue_batch(const Setup& s, Worker& w, const Matrix& first,
                    const std::vector<std::uint64_t>& streams, StateScratch& sc,
                    Eigen::Ref<VectorD> out) {
  const auto n = static_cast<int>(first.cols());
  const Index m = s.policy.act_dim();
  sc.raw_batch.resize(s.policy.obs_dim(), n);
  sc.xi_batch.resize(m, n);
  for (int c = 0; c < n; ++c) {
    io::ByteReader in(sc.saved, "saved state");
    w.copies[static_cast<size_t>(c)]->load_state(in);
    sc.noise[static_cast<size_t>(c)] = Rng(s.config.seed, streams[static_cast<size_t>(c)]);
  }
  sc.act_batch = first;
  const double v0 = value_of(s, w, w.obs1, sc.tau);
  sc.v_prev.setConstant(n, v0);
  out.setZero();
  sc.coef.setOnes(n);
  std::fill(sc.alive.begin(), sc.alive.begin() + n, std::uint8_t{1});
  for (int t = 0; t < s.horizon; ++t) {
    for (int c = 0; c < n; ++c) {
      if (sc.alive[static_cast<size_t>(c)] == 0) continue;
      sc.a = sc.act_batch.col(c).cast<double>();
      const env::StepResult r = w.copies[static_cast<size_t>(c)]->step(
          span_of(std::as_const(sc.a)),
          {sc.raw_batch.col(c).data(), static_cast<size_t>(sc.raw_batch.rows())});
      ++w.env_steps;
      out(c) += sc.coef(c) * (s.reward(r.reward) - sc.v_prev(c));  // the rest after V(o_{t+1})
      sc.dones[static_cast<size_t>(c)] = terminal(s, r) ? 2 : (r.truncated ? 1 : 0);
    }
    w.observe(sc.raw_batch, sc.obs_batch);
    if (s.time_input) {
      sc.value_batch.resize(sc.obs_batch.rows() + 1, n);
      sc.value_batch.topRows(sc.obs_batch.rows()) = sc.obs_batch;
      for (int c = 0; c < n; ++c)
        sc.value_batch(sc.obs_batch.rows(), c) = time_left(*w.copies[static_cast<size_t>(c)]);
    }
    const Matrix& v = s.value.net.forward(
        s.value.params.data(), s.time_input ? sc.value_batch : sc.obs_batch, sc.batch_value_cache);
    for (int c = 0; c < n; ++c) {
      const auto cc = static_cast<size_t>(c);
      if (sc.alive[cc] == 0) continue;
      const double vn = v(0, c);
      if (sc.dones[cc] != 2) out(c) += sc.coef(c) * s.gamma * vn;
      sc.coef(c) *= s.gamma * s.lambda;
      sc.v_prev(c) = vn;
      if (sc.dones[cc] != 0) sc.alive[cc] = 0;
    }
    if (t + 1 == s.horizon) break;
    // The policy's next actions, continuation c's noise from its own stream.
    s.policy.mean(sc.obs_batch, sc.batch_ws);
    for (int c = 0; c < n; ++c)
      for (Index d = 0; d < m; ++d)
        sc.xi_batch(d, c) = static_cast<Scalar>(sc.noise[static_cast<size_t>(c)].normal());
    sc.act_batch = sc.batch_ws.mean;
    s.policy.add_factor_times(sc.xi_batch, sc.act_batch, sc.batch_ws);
  }
}

// The raw GAE advantage of the first step of every continuation of state
// i (column c = j T + k: action j, stream k, the stream shared by the
// actions) into sc.adv.
void continue_from_state(const Setup& s, Worker& w, int i, StateScratch& sc) {
  const int A = s.config.actions, T = s.config.continuations, n = A * T;
  sc.first.resize(s.policy.act_dim(), n);
  sc.streams.resize(static_cast<size_t>(n));
  for (int c = 0; c < n; ++c) {
    sc.first.col(c) = sc.act.col(c / T);
    sc.streams[static_cast<size_t>(c)] = kContinuationStream +
                                         (static_cast<std::uint64_t>(i) << 20) +
                                         static_cast<std::uint64_t>(c % T);
  }
  sc.adv.resize(n);
  continue_batch(s, w, sc.first, sc.streams, sc, sc.adv);
}

// -grad of the surrogate for one sample (obs1, act1) under pi with per-block
// advantages adv (K x 1) and, for stein, xi and dQ/da: the sample's
// gradient of the objective in the measured policy's parameters: pi's own
// when to_measured is null, else taken there by that map (a parameter the
// measured policy does not have is left out).
void sample_gradient(const policy::GaussianPolicy& pi, const Setup& s, StateScratch& sc,
                     const Matrix& obs1, const Matrix& act1, const Matrix& adv, const Matrix* xi,
                     const Matrix* qgrad, const std::vector<Index>* to_measured,
                     Eigen::Ref<VectorD> out) {
  pi.log_prob_blocks(obs1, act1, sc.logp1, sc.lws);
  sc.grad.setZero(pi.num_params());
  estimator::policy_gradient(
      pi,
      {.obs = &obs1, .act = &act1, .logp_old = &sc.logp1, .adv = &adv, .xi = xi, .qgrad = qgrad},
      s.spec.clip, Scalar(1), Scalar(0), sc.pg, sc.grad.data());
  if (to_measured == nullptr) {
    out = -sc.grad.cast<double>();
    return;
  }
  out.setZero();
  for (Index p = 0; p < pi.num_params(); ++p) {
    const Index q = (*to_measured)[static_cast<size_t>(p)];
    if (q >= 0) out[q] = -static_cast<double>(sc.grad[p]);
  }
}

// ---- the oracle state baseline ---------------------------------------------
//
// A preset's sample g = u Ahat + w with V(s) = E[Ahat | s] subtracted
// times the score, g - V u: the baseline of a value network that is exact
// (in the measurement's advantage units). E[u | s] = 0, so the state and
// trajectory terms do not change, and the action term becomes
//   tr Var_a(X - V u) = tr Var_a(X) - 2 V E[h Q + c] + V^2 E[h],
// X = E[g | s, a] = u Q + w, Q = E[Ahat | s, a], h = |u|^2, c = w . u.
// Every product of expectations is estimated from samples that are
// independent given s: other actions j' != j, and other continuation
// streams k' != k (streams are shared across actions), so
//   V E[h Q]  by  mean over j != j', k != k' of Ahat_j'k' h_j Ahat_jk,
//   V E[c]    by  mean over j != j' of Qbar_j' c_j,
//   V^2 E[h]  by  mean over distinct j, j', j'' and k' != k'' of
//                 Ahat_j'k' Ahat_j''k'' h_j,
// each unbiased (Tucker et al. 2018 measured this ceiling with Monte-Carlo
// estimates of V). Needs A >= 3 and T >= 2.

// The preset-independent parts for one state: V E[h Q] and V^2 E[h]
// (`ahat`: T x A, column j action j's continuations; `h`: |u_j|^2).
struct OracleStateParts {
  double v_hq = std::nan(""), v2_h = std::nan("");
};

OracleStateParts oracle_state_parts(const Eigen::Ref<const MatrixD>& ahat, const VectorD& h) {
  const Index T = ahat.rows(), A = ahat.cols();
  OracleStateParts out;
  if (A < 3 || T < 2) return out;
  const double total = ahat.sum();
  const VectorD stream_sum = ahat.rowwise().sum();  // over actions, per stream
  const VectorD action_sum = ahat.colwise().sum().transpose();
  double v_hq = 0.0;
  for (Index j = 0; j < A; ++j)
    for (Index k = 0; k < T; ++k) {
      // Ahat summed over j' != j and k' != k.
      const double others = total - action_sum[j] - stream_sum[k] + ahat(k, j);
      v_hq += h[j] * ahat(k, j) * others;
    }
  out.v_hq = v_hq / static_cast<double>(A * (A - 1) * T * (T - 1));
  double v2_h = 0.0;
  for (Index j = 0; j < A; ++j)
    for (Index j1 = 0; j1 < A; ++j1)
      for (Index j2 = 0; j2 < A; ++j2) {
        if (j1 == j || j2 == j || j1 == j2) continue;
        // sum over k1 != k2 of Ahat_j1k1 Ahat_j2k2
        const double cross = action_sum[j1] * action_sum[j2] - ahat.col(j1).dot(ahat.col(j2));
        v2_h += h[j] * cross;
      }
  out.v2_h = v2_h / static_cast<double>(A * (A - 1) * (A - 2) * T * (T - 1));
  return out;
}

// The action term with the oracle state baseline, from the preset's own
// action term `action` and c_j = w_j . u_j (`c`).
double oracle_state_action(double action, const OracleStateParts& parts,
                           const Eigen::Ref<const MatrixD>& ahat, const VectorD& c) {
  const Index A = ahat.cols();
  if (std::isnan(parts.v_hq)) return std::nan("");
  const VectorD qbar = ahat.colwise().mean().transpose();
  // mean over j != j' of Qbar_j' c_j
  const double v_c = (c.sum() * qbar.sum() - c.dot(qbar)) / static_cast<double>(A * (A - 1));
  return action - 2.0 * (parts.v_hq + v_c) + parts.v2_h;
}

// ---- the oracle per-block baseline -----------------------------------------
//
// For a partition B (joined with the covariance's blocks, so that a_k is
// independent of a_{-k}) the estimator
//   g = sum_k u_k (Ahat - b_k(s, a_{-k})),  b_k = E_{a_k' ~ pi_k}[Q(s, a_k', a_{-k})],
// u_k = grad log pi_k(a_k | s): each block's Rao-Blackwellised baseline
// with the true Q, what ASDG (adfb at K = m, gadb's at K = 1) would reach
// with a perfect critic. b_k does not depend on the continuation, so the
// state and trajectory terms are those of u Ahat; the action term
// tr Var_a(Y), Y = sum_k u_k (Q - b_k), is measured from two more
// continuations per (action j, block k), r = 1, 2, in which block k's
// action alone is redrawn (a fresh draw of pi_k(.|s), its own stream):
//   D^r_jk = Ahat_j,r - Ahat^(k,r)_j        E[D^r_jk | a_j] = Q_j - b_k(s, a_j,-k)
//   y^r_j  = sum_k u_jk D^r_jk              (the surrogate's gradient with advantages D^r_j)
//   action = mean_j y^1_j . y^2_j - (sum_j y^1_j . sum_j' y^2_j' - sum_j y^1_j . y^2_j) / (A)
// (Ahat_j,r: the first two of the T streams shared by the actions). y^1_j
// and y^2_j are independent given a_j (other streams, other redraws), so
// their product estimates |Y_j|^2 without bias, and pairs of actions give
// |E Y|^2. With more than `sampled` blocks, each y^r_j sums over `sampled`
// blocks drawn without replacement, weighted K / sampled: still unbiased,
// noisier, and the cost bounded (2 A sampled continuations per state).
struct OraclePlan {
  std::string name;  // "K=1", "K=m", "true", or the source of a preset's partition
  Partition joined;
  std::unique_ptr<policy::GaussianPolicy> policy;  // the measured policy under `joined`
  std::vector<Index> to_measured;
  int sampled = 0;  // blocks redrawn per (action, r)
};

// The plan for `part` (joined with the covariance); `sampled` 0: every block.
OraclePlan plan_oracle(const std::string& name, const Partition& part,
                       const policy::GaussianPolicy& measured, int sampled) {
  OraclePlan o{.name = name,
               .joined = join_with_covariance(part, measured),
               .policy = std::make_unique<policy::GaussianPolicy>(measured),
               .to_measured = {},
               .sampled = 0};
  o.policy->set_partition(o.joined);
  o.to_measured = o.policy->param_map_to(measured);
  const int k = o.joined.num_blocks();
  o.sampled = sampled > 0 ? std::min(sampled, k) : k;
  return o;
}

// One oracle partition per distinct partition of the presets (joined),
// and the task's true one when it is not among them.
std::vector<OraclePlan> plan_oracles(const std::vector<PresetPlan>& plans,
                                     const std::optional<Partition>& true_partition,
                                     const policy::GaussianPolicy& measured, int sampled) {
  std::vector<OraclePlan> out;
  if (sampled <= 0) return out;
  const int m = static_cast<int>(measured.act_dim());
  std::optional<Partition> joined_true;
  if (true_partition) joined_true = join_with_covariance(*true_partition, measured);
  const auto add = [&](const Partition& part, const std::string& source) {
    const Partition joined = join_with_covariance(part, measured);
    for (const auto& o : out)
      if (o.joined == joined) return;
    const int k = joined.num_blocks();
    const std::string name = k == 1                                  ? "K=1"
                             : k == m                                ? "K=m"
                             : joined_true && joined == *joined_true ? "true"
                                                                     : source;
    out.push_back(plan_oracle(name, joined, measured, sampled));
  };
  for (const auto& p : plans) add(p.joined, p.source);
  if (true_partition) add(*true_partition, "true");
  POSA_REQUIRE(out.size() <= kMaxOraclePartitions,
               "at most " + std::to_string(kMaxOraclePartitions) + " oracle partitions");
  return out;
}

struct Measured {
  const std::vector<PresetPlan>& plans;
  const CriticSource& critic;
  double adv_mean = 0.0, adv_std = 1.0;
  const std::vector<OraclePlan>& oracles;
};

// The baselines' part w_j of each action's gradient for `plan` (zero
// without baselines) into sc.w (P x A): -grad of sum_k log pi_k b_k with
// b = c Q of the critic, and the control variate's gradient for stein.
void baseline_gradients(const Setup& s, const Measured& ms, const PresetPlan& plan, Worker& w,
                        StateScratch& sc, estimator::ActionValue* q,
                        estimator::PolicyUnitsActionValue* units) {
  const int A = s.config.actions;
  sc.w.setZero(s.policy.num_params(), A);
  if (!plan.has_baseline()) return;
  const bool stein = plan.spec.baseline == estimator::Baseline::kStein;
  if (units != nullptr) units->set_policy(sc.mean, ms.critic.sigma);
  estimator::compute_baselines(*q, plan.spec.baseline, plan.joined,
                               s.time_input ? sc.state_rep : sc.obs_rep, sc.act, sc.mean,
                               sc.baselines, stein ? &sc.qgrad : nullptr, sc.bws);
  // One c for every block, or each block its own (then applied here).
  auto c = static_cast<Scalar>(ms.critic.scale);
  if (plan.block_scale.size() > 0) {
    estimator::scale_baselines(plan.joined, plan.block_scale, sc.baselines,
                               stein ? &sc.qgrad : nullptr);
    c = 1;
  }
  for (int j = 0; j < A; ++j) {
    sc.act1 = sc.act.col(j);
    sc.adv1 = -c * sc.baselines.col(j);
    if (stein) {
      sc.xi_col = sc.xi.col(j);
      sc.qgrad1 = c * sc.qgrad.col(j);
    }
    sample_gradient(*plan.policy, s, sc, w.obs1, sc.act1, sc.adv1, stein ? &sc.xi_col : nullptr,
                    stein ? &sc.qgrad1 : nullptr, &plan.to_measured, sc.w.col(j));
  }
}

// The two-way estimates of state i for every preset.
void state_estimates(const Setup& s, const Measured& ms, Worker& w, int i, StateScratch& sc,
                     estimator::ActionValue* q, estimator::PolicyUnitsActionValue* units,
                     StateResults& out) {
  const int A = s.config.actions, T = s.config.continuations;
  const double dA = A, dT = T;
  const Index P = s.policy.num_params();
  // Ahat (A x T) and its deviations from each action's mean.
  sc.ahat = (sc.adv.array() - ms.adv_mean) / (ms.adv_std + kAdvEpsilon);
  const Eigen::Map<const MatrixD> ahat(sc.ahat.data(), T, A);  // column j: action j's T values
  sc.u.resize(P, A);
  sc.ones.setOnes(s.policy.partition().num_blocks(), 1);
  for (int j = 0; j < A; ++j) {
    sc.act1 = sc.act.col(j);
    sample_gradient(s.policy, s, sc, w.obs1, sc.act1, sc.ones, nullptr, nullptr, nullptr,
                    sc.u.col(j));
  }
  double traj = 0.0;
  sc.e.setZero(P, T);
  for (int j = 0; j < A; ++j) {
    const double mean_j = ahat.col(j).mean();
    double ss = 0.0;
    for (int k = 0; k < T; ++k) {
      const double d = ahat(k, j) - mean_j;
      ss += d * d;
      sc.e.col(k) += (d / dA) * sc.u.col(j);
    }
    traj += sc.u.col(j).squaredNorm() * ss;
  }
  traj /= dA * (dT - 1.0);
  double q_ab = 0.0;
  for (int j = 0; j < A; ++j) {
    const double mean_j = ahat.col(j).mean();
    for (int k = 0; k < T; ++k)
      q_ab += ((ahat(k, j) - mean_j) * sc.u.col(j) - sc.e.col(k)).squaredNorm();
  }
  const double ms_b = dA / (dT - 1.0) * sc.e.colwise().squaredNorm().sum();
  const double ms_ab = q_ab / ((dA - 1.0) * (dT - 1.0));
  out.trajectory[static_cast<size_t>(i)] = traj;
  sc.h = sc.u.colwise().squaredNorm().transpose();
  const OracleStateParts oracle = oracle_state_parts(ahat, sc.h);
  for (size_t p = 0; p < ms.plans.size(); ++p) {
    const PresetPlan& plan = ms.plans[p];
    baseline_gradients(s, ms, plan, w, sc, q, units);
    sc.gbar_j = sc.w;
    for (int j = 0; j < A; ++j) sc.gbar_j.col(j) += ahat.col(j).mean() * sc.u.col(j);
    sc.gbar = sc.gbar_j.rowwise().mean();
    const double ms_a =
        dT / (dA - 1.0) * (sc.gbar_j.colwise() - sc.gbar).colwise().squaredNorm().sum();
    if (s.config.skip_noise_correction) {
      out.action[p][static_cast<size_t>(i)] = ms_a / dT;
      out.noise[p][static_cast<size_t>(i)] = 0.0;
    } else {
      out.action[p][static_cast<size_t>(i)] = (ms_a - ms_ab) / dT;
      out.noise[p][static_cast<size_t>(i)] = (ms_a + ms_b - ms_ab) / (dA * dT);
    }
    sc.c = (sc.w.array() * sc.u.array()).colwise().sum().transpose();
    // Only for a preset without a baseline: one with a baseline holds a
    // state part of its own already, and V subtracted again would count
    // it twice.
    out.action_oracle_v[p][static_cast<size_t>(i)] =
        plan.has_baseline()
            ? std::nan("")
            : oracle_state_action(out.action[p][static_cast<size_t>(i)], oracle, ahat, sc.c);
    out.mean_grad[p].row(i) = sc.gbar.transpose();
  }
}

// The oracle per-block baseline's action term at state i for plan `o`
// (index `oi`), from sc's actions and their advantages (state_estimates
// ran first: sc.ahat).
double oracle_block_action(const Setup& s, const Measured& ms, Worker& w, int i, int oi,
                           const OraclePlan& o, StateScratch& sc) {
  const int A = s.config.actions, T = s.config.continuations;
  const int K = o.joined.num_blocks(), nb = o.sampled;
  const int n = A * nb * 2;
  const Eigen::Map<const MatrixD> ahat(sc.ahat.data(), T, A);
  const std::uint64_t tag =
      (static_cast<std::uint64_t>(i) << 20) + (static_cast<std::uint64_t>(oi) << 16);
  // Column (j nb + q) 2 + r: action j with block picks[(j 2 + r) nb + q] redrawn.
  Rng pick(s.config.seed, kOraclePickStream + tag);
  std::vector<int> order(static_cast<size_t>(K)), picks;
  for (int j = 0; j < A; ++j)
    for (int r = 0; r < 2; ++r) {
      std::iota(order.begin(), order.end(), 0);
      for (int q = 0; q < nb; ++q) {  // the first nb of a random permutation
        const auto at = q + static_cast<int>(pick.below(static_cast<std::uint64_t>(K - q)));
        std::swap(order[static_cast<size_t>(q)], order[static_cast<size_t>(at)]);
        picks.push_back(order[static_cast<size_t>(q)]);
      }
    }
  const Matrix obs = w.obs1.replicate(1, n);
  Rng fresh(s.config.seed, kOracleActionStream + tag);
  s.policy.sample(obs, fresh, sc.oracle_act, sc.oracle_xi, sc.oracle_ws);
  sc.first.resize(s.policy.act_dim(), n);
  sc.streams.resize(static_cast<size_t>(n));
  for (int j = 0; j < A; ++j)
    for (int q = 0; q < nb; ++q)
      for (int r = 0; r < 2; ++r) {
        const int c = (j * nb + q) * 2 + r;
        sc.first.col(c) = sc.act.col(j);
        const int k = picks[static_cast<size_t>((j * 2 + r) * nb + q)];
        for (const int d : o.joined.blocks()[static_cast<size_t>(k)])
          sc.first(d, c) = sc.oracle_act(d, c);
        sc.streams[static_cast<size_t>(c)] =
            kOracleContinuationStream + tag + static_cast<std::uint64_t>(c);
      }
  // In batches of the worker's copies.
  sc.oracle_adv.resize(n);
  const long before = w.env_steps;
  const auto copies = static_cast<int>(w.copies.size());
  for (int start = 0; start < n; start += copies) {
    const int len = std::min(copies, n - start);
    const Matrix first = sc.first.middleCols(start, len);
    const std::vector<std::uint64_t> streams(sc.streams.begin() + start,
                                             sc.streams.begin() + start + len);
    continue_batch(s, w, first, streams, sc, sc.oracle_adv.segment(start, len));
  }
  w.oracle_env_steps += w.env_steps - before;
  const Index P = s.policy.num_params();
  MatrixD y[2] = {MatrixD(P, A), MatrixD(P, A)};
  const double weight = static_cast<double>(K) / nb;
  for (int j = 0; j < A; ++j)
    for (int r = 0; r < 2; ++r) {
      sc.adv1.setZero(K, 1);
      for (int q = 0; q < nb; ++q) {
        const int c = (j * nb + q) * 2 + r;
        const double redrawn = (sc.oracle_adv(c) - ms.adv_mean) / (ms.adv_std + kAdvEpsilon);
        const int k = picks[static_cast<size_t>((j * 2 + r) * nb + q)];
        sc.adv1(k, 0) = static_cast<Scalar>(weight * (ahat(r, j) - redrawn));
      }
      sc.act1 = sc.act.col(j);
      sample_gradient(*o.policy, s, sc, w.obs1, sc.act1, sc.adv1, nullptr, nullptr, &o.to_measured,
                      y[r].col(j));
    }
  const double same = (y[0].array() * y[1].array()).sum();  // sum_j y1_j . y2_j
  const double cross = y[0].rowwise().sum().dot(y[1].rowwise().sum()) - same;
  return same / A - cross / (static_cast<double>(A) * (A - 1));
}

void measure_state(const Setup& s, const Measured& ms, Worker& w, int i, StateScratch& sc,
                   estimator::ActionValue* q, estimator::PolicyUnitsActionValue* units,
                   StateResults& out) {
  const int A = s.config.actions;
  Rng walk(s.config.seed, kStateStream + static_cast<std::uint64_t>(i));
  burn_in(s, w, walk);
  io::ByteWriter saved;
  w.walker->save_state(saved);
  sc.saved = saved.take();
  w.observe(w.raw, w.obs1);
  sc.obs_rep = w.obs1.replicate(1, A);
  sc.tau = time_left(*w.walker);
  if (s.time_input) {
    sc.state_rep.resize(w.obs1.rows() + 1, A);
    sc.state_rep.topRows(w.obs1.rows()) = sc.obs_rep;
    sc.state_rep.bottomRows(1).setConstant(sc.tau);
  }
  Rng actions(s.config.seed, kActionStream + static_cast<std::uint64_t>(i));
  s.policy.sample(sc.obs_rep, actions, sc.act, sc.xi, sc.actions_ws);
  sc.mean = sc.actions_ws.mean;
  continue_from_state(s, w, i, sc);
  state_estimates(s, ms, w, i, sc, q, units, out);
  for (size_t o = 0; o < ms.oracles.size(); ++o)
    out.action_oracle_blocks[o][static_cast<size_t>(i)] =
        oracle_block_action(s, ms, w, i, static_cast<int>(o), ms.oracles[o], sc);
}

StateScratch make_scratch(const Setup& s) {
  const int n = s.config.actions * s.config.continuations;
  StateScratch sc;
  sc.raw_batch.setZero(s.policy.obs_dim(), n);
  sc.act_batch.resize(s.policy.act_dim(), n);
  sc.xi_batch.resize(s.policy.act_dim(), n);
  sc.noise.resize(static_cast<size_t>(n));
  sc.alive.resize(static_cast<size_t>(n));
  sc.dones.resize(static_cast<size_t>(n));
  sc.a.resize(s.policy.act_dim());
  return sc;
}

// ---- over states: the decomposition and its bootstrap ------------------------

// The terms from per-state sums weighted by counts (all 1: the estimate;
// a resample's multiplicities: its replicate).
struct Terms {
  double state = 0, action = 0, trajectory = 0;
  double action_oracle_v = 0;  // the action term with the oracle state baseline
  [[nodiscard]] double total() const { return state + action + trajectory; }
};

// |sum_i c_i gbar_i|^2 for weights c, from the states' mean gradients M
// (S x P): as |M^T c|^2 (S P per call), or as c^T G c with the Gram matrix
// G = M M^T (S^2 per call after S^2 P once), whichever costs less over
// the bootstrap.
class WeightedSum {
 public:
  WeightedSum(const MatrixD& mean_grad, int calls) : m_(mean_grad) {
    const double S = static_cast<double>(m_.rows()), P = static_cast<double>(m_.cols());
    row_sq_ = m_.rowwise().squaredNorm();
    if (S * S * P + calls * S * S < calls * S * P) gram_.noalias() = m_ * m_.transpose();
  }
  [[nodiscard]] const VectorD& row_sq() const { return row_sq_; }  // |gbar_i|^2
  [[nodiscard]] double squared_norm(const VectorD& c) {
    if (gram_.size() > 0) return c.dot(gram_ * c);
    v_.noalias() = m_.transpose() * c;
    return v_.squaredNorm();
  }

 private:
  const MatrixD& m_;
  MatrixD gram_;
  VectorD row_sq_, v_;
};

Terms terms(const VectorD& counts, const VectorD& traj, const VectorD& action, const VectorD& noise,
            WeightedSum& sum) {
  const double S = static_cast<double>(counts.size());
  const double between = (counts.dot(sum.row_sq()) - sum.squared_norm(counts) / S) / (S - 1.0);
  return {.state = between - counts.dot(noise) / S,
          .action = counts.dot(action) / S,
          .trajectory = counts.dot(traj) / S};
}

Interval interval(double value, std::vector<double>& draws) {
  const double nan = std::nan("");
  if (std::isnan(value) ||
      std::any_of(draws.begin(), draws.end(), [](double d) { return std::isnan(d); }))
    return {value, nan, nan};
  std::sort(draws.begin(), draws.end());
  const auto at = [&](double q) {
    const double pos = q * static_cast<double>(draws.size() - 1);
    const auto lo = static_cast<size_t>(std::floor(pos));
    const size_t hi = std::min(lo + 1, draws.size() - 1);
    return draws[lo] + (pos - static_cast<double>(lo)) * (draws[hi] - draws[lo]);
  };
  return {value, at(0.025), at(0.975)};
}

// A quantity's point estimate (first) and its bootstrap replicates.
using Replicated = std::vector<double>;

Interval interval_of(const Replicated& r) {
  std::vector<double> draws(r.begin() + 1, r.end());
  return interval(r.front(), draws);
}

// The replicated quantities of a preset and of an oracle partition.
enum PresetQuantity {
  kTotal,
  kState,
  kAction,
  kTraj,
  kStateShare,
  kActionShare,
  kTrajShare,
  kTotalRatio,
  kActionRatio,
  kOracleVAction,
  kOracleVTotal,
  kOracleVRemovedShare,
  kCeilingReached,
  kPresetQuantities
};
enum OracleQuantity {
  kOracleAction,
  kOracleTotal,
  kOracleRemoved,
  kOracleBeyondV,
  kOracleQuantities
};

// The quantities at one set of state weights (all 1: the estimate; a
// resample's multiplicities: its replicate), appended to `preset` and
// `oracle`.
struct Replicator {
  const StateResults& res;
  const DecompositionReport& rep;
  std::vector<WeightedSum>& sums;
  int ppo = -1;  // the index of ppo among the presets, -1 if it is not one
  std::vector<std::array<Replicated, kPresetQuantities>> preset;
  std::vector<std::array<Replicated, kOracleQuantities>> oracle;

  static double mean(const VectorD& counts, const std::vector<double>& per_state) {
    return counts.dot(Eigen::Map<const VectorD>(per_state.data(), counts.size())) /
           static_cast<double>(counts.size());
  }
  void operator()(const VectorD& counts) {
    const size_t np = res.action.size(), no = res.action_oracle_blocks.size();
    const VectorD traj = Eigen::Map<const VectorD>(res.trajectory.data(), counts.size());
    std::vector<Terms> t(np);
    for (size_t p = 0; p < np; ++p) {
      t[p] = terms(counts, traj, Eigen::Map<const VectorD>(res.action[p].data(), counts.size()),
                   Eigen::Map<const VectorD>(res.noise[p].data(), counts.size()), sums[p]);
      t[p].action_oracle_v = mean(counts, res.action_oracle_v[p]);
    }
    const double nan = std::nan("");
    const double ppo_total = ppo >= 0 ? t[static_cast<size_t>(ppo)].total() : nan;
    std::vector<double> oracle_total(no);
    for (size_t o = 0; o < no; ++o) {
      // Its state and trajectory terms are u Ahat's: ppo's (any preset's
      // estimate of the same terms without it).
      const Terms& base = t[ppo >= 0 ? static_cast<size_t>(ppo) : 0];
      const double action = mean(counts, res.action_oracle_blocks[o]);
      oracle_total[o] = base.state + action + base.trajectory;
      const double v_total = base.state + base.action_oracle_v + base.trajectory;
      oracle[o][kOracleAction].push_back(action);
      oracle[o][kOracleTotal].push_back(oracle_total[o]);
      oracle[o][kOracleRemoved].push_back((ppo_total - oracle_total[o]) / ppo_total);
      oracle[o][kOracleBeyondV].push_back((v_total - oracle_total[o]) / ppo_total);
    }
    for (size_t p = 0; p < np; ++p) {
      const double total = t[p].total();
      auto& q = preset[p];
      q[kTotal].push_back(total);
      q[kState].push_back(t[p].state);
      q[kAction].push_back(t[p].action);
      q[kTraj].push_back(t[p].trajectory);
      q[kStateShare].push_back(t[p].state / total);
      q[kActionShare].push_back(t[p].action / total);
      q[kTrajShare].push_back(t[p].trajectory / total);
      q[kTotalRatio].push_back(total / ppo_total);
      q[kActionRatio].push_back(ppo >= 0 ? t[p].action / t[static_cast<size_t>(ppo)].action : nan);
      q[kOracleVAction].push_back(t[p].action_oracle_v);
      q[kOracleVTotal].push_back(t[p].state + t[p].action_oracle_v + t[p].trajectory);
      q[kOracleVRemovedShare].push_back((t[p].action - t[p].action_oracle_v) / total);
      const int o = rep.estimators[p].oracle;
      q[kCeilingReached].push_back(
          o >= 0 ? (ppo_total - total) / (ppo_total - oracle_total[static_cast<size_t>(o)]) : nan);
    }
  }
};

void summarise(const DecompositionConfig& config, const StateResults& res,
               const std::vector<PresetPlan>& plans, DecompositionReport& rep) {
  const Index S = config.states;
  const size_t np = plans.size();
  std::vector<WeightedSum> sums;
  for (size_t p = 0; p < np; ++p) sums.emplace_back(res.mean_grad[p], config.bootstrap + 1);
  Replicator replicate{.res = res,
                       .rep = rep,
                       .sums = sums,
                       .ppo = -1,
                       .preset = std::vector<std::array<Replicated, kPresetQuantities>>(np),
                       .oracle = std::vector<std::array<Replicated, kOracleQuantities>>(
                           res.action_oracle_blocks.size())};
  for (size_t p = 0; p < np; ++p)
    if (plans[p].preset == estimator::Preset::kPpo) replicate.ppo = static_cast<int>(p);
  replicate(VectorD::Ones(S));
  Rng rng(config.seed, kBootstrapStream);
  VectorD counts(S);
  for (int b = 0; b < config.bootstrap; ++b) {
    counts.setZero();
    for (Index i = 0; i < S; ++i)
      counts(static_cast<Index>(rng.below(static_cast<std::uint64_t>(S)))) += 1.0;
    replicate(counts);
  }
  for (size_t p = 0; p < np; ++p) {
    DecomposedEstimator& e = rep.estimators[p];
    const auto& q = replicate.preset[p];
    e.total = interval_of(q[kTotal]);
    e.state = interval_of(q[kState]);
    e.action = interval_of(q[kAction]);
    e.trajectory = interval_of(q[kTraj]);
    e.state_share = interval_of(q[kStateShare]);
    e.action_share = interval_of(q[kActionShare]);
    e.trajectory_share = interval_of(q[kTrajShare]);
    e.total_ratio_to_ppo = interval_of(q[kTotalRatio]);
    e.action_ratio_to_ppo = interval_of(q[kActionRatio]);
    e.oracle_v_action = interval_of(q[kOracleVAction]);
    e.oracle_v_total = interval_of(q[kOracleVTotal]);
    e.oracle_v_removed_share = interval_of(q[kOracleVRemovedShare]);
    e.ceiling_reached = interval_of(q[kCeilingReached]);
    e.batch_total = e.total.value / static_cast<double>(rep.batch_size);
  }
  for (size_t o = 0; o < rep.oracle_blocks.size(); ++o) {
    OracleBlockBaseline& b = rep.oracle_blocks[o];
    const auto& q = replicate.oracle[o];
    b.action = interval_of(q[kOracleAction]);
    b.total = interval_of(q[kOracleTotal]);
    b.removed_share = interval_of(q[kOracleRemoved]);
    b.beyond_v_share = interval_of(q[kOracleBeyondV]);
  }
}

void check_config(const DecompositionConfig& c) {
  POSA_REQUIRE(c.states >= 2, "states must be at least 2");
  POSA_REQUIRE(c.actions >= 2, "actions must be at least 2");
  POSA_REQUIRE(c.continuations >= 2, "continuations must be at least 2");
  POSA_REQUIRE(c.horizon >= 0, "horizon must be at least 1 (0: the default)");
  POSA_REQUIRE(c.bootstrap >= 2, "bootstrap must be at least 2");
  POSA_REQUIRE(c.threads >= 1, "threads must be at least 1");
  POSA_REQUIRE(c.reference_steps >= 64, "reference steps must be at least 64");
  POSA_REQUIRE(c.fit_epochs >= 1, "fit epochs must be at least 1");
  POSA_REQUIRE(!c.estimators.empty(), "estimators must name at least one estimator");
  POSA_REQUIRE(c.oracle_blocks >= 0, "oracle blocks must be at least 0 (0: none)");
  // Each oracle's continuations of a state have streams of their own
  // below 2^16 (kOracleContinuationStream).
  POSA_REQUIRE(2L * c.actions * c.oracle_blocks < (1L << 16),
               "actions x oracle blocks must be below 32768 (" + std::to_string(c.actions) + " x " +
                   std::to_string(c.oracle_blocks) + ")");
}

// The critic the presets' baselines read: the run's (with its shrink
// coefficients), else one fitted on the reference batch; none when no
// preset needs one.
CriticSource choose_critic(const DecompositionSubject& subject, const DecompositionConfig& config,
                           const policy::GaussianPolicy& policy, const ReferenceBatch& ref,
                           double adv_mean, double adv_std, ThreadPool& pool) {
  const RunSpec& spec = subject.trainer->spec();
  const TrainState& st = subject.trainer->state();
  CriticSource critic;
  bool needs_critic = false;
  const int m = static_cast<int>(policy.act_dim());
  for (auto p : config.estimators)
    needs_critic |= estimator::resolve_estimator(p, config.subspaces, std::nullopt, std::nullopt, m)
                        .needs_critic();
  critic.policy_units = spec.critic_action_units == estimator::ActionUnits::kPolicy;
  estimator::policy_std(policy.factor(), critic.sigma);
  if (!needs_critic) return critic;
  const VectorD target = (ref.adv.array() - adv_mean) / (adv_std + kAdvEpsilon);
  if (st.critic && !subject.fresh) {
    critic.kind = "run";
    critic.net = &st.critic->model.net;
    critic.params = &st.critic->model.params;
    critic.scale = spec.critic_shrink ? st.critic->baseline_scale : 1.0;
    if (spec.critic_shrink && spec.critic_shrink_blocks) {
      critic.dim_scale = st.critic->dim_scale;
    } else if (shrink_blocks(spec, config)) {
      critic.held_target = target;
    }
  } else {
    fit_critic(spec, config, ref, critic_input(critic, policy, ref), target, pool, critic);
  }
  return critic;
}

// Every state's estimates into `res`, state i on thread i mod threads.
void measure_states(const Setup& s, const Measured& ms, std::vector<Worker>& workers,
                    ThreadPool& pool, StateResults& res) {
  const int threads = s.config.threads;
  pool.run(threads, [&](int t) {
    Worker& w = workers[static_cast<size_t>(t)];
    StateScratch sc = make_scratch(s);
    std::unique_ptr<estimator::CriticActionValue> raw;
    std::unique_ptr<estimator::PolicyUnitsActionValue> units;
    if (ms.critic.net != nullptr) {
      raw = std::make_unique<estimator::CriticActionValue>(*ms.critic.net, *ms.critic.params,
                                                           s.spec.partition_statistic);
      if (ms.critic.policy_units) units = std::make_unique<estimator::PolicyUnitsActionValue>(*raw);
    }
    estimator::ActionValue* q =
        units ? static_cast<estimator::ActionValue*>(units.get()) : raw.get();
    for (int i = t; i < s.config.states; i += threads)
      measure_state(s, ms, w, i, sc, q, units.get(), res);
  });
}

// The report's entries of the presets and oracle partitions (their
// figures come from summarise).
void describe_plans(const std::vector<PresetPlan>& plans, const std::vector<OraclePlan>& oracles,
                    const CriticSource& critic, DecompositionReport& rep) {
  for (const auto& p : plans) {
    DecomposedEstimator e;
    e.name = estimator::preset_name(p.preset);
    e.baseline = estimator::baseline_name(p.spec.baseline);
    e.critic = p.has_baseline() ? critic.kind : "none";
    e.partition = p.joined.to_string();
    e.partition_source = p.source;
    e.subspaces = p.joined.num_blocks();
    e.block_scales.assign(p.block_scale.data(), p.block_scale.data() + p.block_scale.size());
    rep.estimators.push_back(e);
  }
  for (size_t o = 0; o < oracles.size(); ++o) {
    OracleBlockBaseline b;
    b.name = oracles[o].name;
    b.partition = oracles[o].joined.to_string();
    b.blocks = oracles[o].joined.num_blocks();
    b.sampled = oracles[o].sampled;
    rep.oracle_blocks.push_back(b);
    for (size_t p = 0; p < plans.size(); ++p)
      if (plans[p].joined == oracles[o].joined) rep.estimators[p].oracle = static_cast<int>(o);
  }
}

}  // namespace

int default_decomposition_horizon(double gamma, double lambda) {
  const double r = gamma * lambda;
  if (r <= 0.0) return 1;
  POSA_REQUIRE(r < 1.0, "gamma * lambda is 1: no horizon makes the GAE trace small");
  return static_cast<int>(std::floor(std::log(0.01) / std::log(r))) + 1;
}

DecompositionSubject fresh_subject(RunSpec spec) {
  spec.threads = 1;
  DecompositionSubject s;
  s.trainer = std::make_unique<Trainer>(spec);
  s.make_env = task_factory(s.trainer->spec());
  s.source = "fresh";
  s.fresh = true;
  return s;
}

DecompositionSubject checkpoint_subject(const io::Checkpoint& checkpoint,
                                        const std::string& source) {
  const RunSpec spec = read_spec(checkpoint);
  POSA_REQUIRE(spec.ranks == 1, source + ": a checkpoint of a run on " +
                                    std::to_string(spec.ranks) +
                                    " ranks; the decomposition reads one-process runs");
  // A run's last batch may overshoot its steps; the measurement trains nothing.
  const long done = read_policy(checkpoint).total_steps;
  DecompositionSubject s;
  s.trainer = Trainer::from_checkpoint(checkpoint, nullptr, nullptr, [done](RunSpec& r) {
    r.threads = 1;
    r.steps = std::max(r.steps, done);
  });
  s.make_env = task_factory(s.trainer->spec());
  s.source = source;
  s.fresh = false;
  return s;
}

DecompositionReport decompose_variance(const DecompositionSubject& subject,
                                       const DecompositionConfig& config) {
  check_config(config);
  const auto start = Clock::now();
  const Trainer& tr = *subject.trainer;
  const RunSpec& spec = tr.spec();
  const TrainState& st = tr.state();
  Setup s{.spec = spec,
          .config = config,
          .make_env = subject.make_env,
          .policy = st.policy,
          .value = st.value,
          .observer = {spec.normalize_obs, st.obs_norm},
          .reward = {},
          .gamma = *spec.gamma,
          .lambda = spec.gae_lambda,
          .horizon = config.horizon > 0
                         ? config.horizon
                         : default_decomposition_horizon(*spec.gamma, spec.gae_lambda),
          .time_input = spec.time_input};
  DecompositionReport rep;
  env::RewardScaler scaler = st.reward_scaler;
  if (subject.fresh && (spec.normalize_obs || spec.scale_reward))
    warm_up_normalisers(spec, s.make_env, s.policy, config.seed, s.observer.norm, scaler,
                        rep.env_steps);
  s.reward = {spec.scale_reward, std::sqrt(scaler.stats().var()[0] + kRewardEpsilon),
              spec.reward_clip};

  ThreadPool pool(config.threads);
  const int copies = config.actions * config.continuations;
  std::vector<Worker> workers;
  for (int t = 0; t < config.threads; ++t) workers.push_back(make_worker(s, copies));
  const ReferenceBatch ref = reference_batch(s, workers, pool);
  const double adv_mean = ref.adv.mean();
  const double adv_std = std::sqrt((ref.adv.array() - adv_mean).square().mean());

  CriticSource critic = choose_critic(subject, config, s.policy, ref, adv_mean, adv_std, pool);
  const std::optional<Partition> true_partition = workers[0].walker->true_partition();
  std::vector<PresetPlan> plans;
  for (auto p : config.estimators)
    plans.push_back(plan_preset(p, subject, config, ref, critic, true_partition));
  const std::vector<OraclePlan> oracles =
      plan_oracles(plans, true_partition, s.policy, config.oracle_blocks);
  const Measured ms{plans, critic, adv_mean, adv_std, oracles};

  const size_t np = plans.size();
  const Index P = s.policy.num_params();
  const auto per_preset = [&] {
    return std::vector<std::vector<double>>(np, std::vector<double>(config.states));
  };
  StateResults res{
      std::vector<double>(static_cast<size_t>(config.states)),
      per_preset(),
      per_preset(),
      per_preset(),
      std::vector<MatrixD>(np, MatrixD(config.states, P)),
      std::vector<std::vector<double>>(oracles.size(), std::vector<double>(config.states))};
  measure_states(s, ms, workers, pool, res);

  rep.env = spec.env;
  rep.source = subject.source;
  rep.iteration = st.iteration;
  rep.total_steps = st.total_steps;
  rep.gamma = s.gamma;
  rep.lambda = s.lambda;
  rep.horizon = s.horizon;
  rep.trace_weight = std::pow(s.gamma * s.lambda, s.horizon);
  rep.states = config.states;
  rep.actions = config.actions;
  rep.continuations = config.continuations;
  rep.bootstrap = config.bootstrap;
  rep.batch_size = spec.global_batch_size();
  rep.adv_mean = adv_mean;
  rep.adv_std = adv_std;
  rep.reference_steps = ref.adv.size();
  rep.critic = critic.kind;
  rep.baseline_scale = critic.scale;
  rep.threads = config.threads;
  rep.seed = config.seed;
  describe_plans(plans, oracles, critic, rep);
  summarise(config, res, plans, rep);
  for (const auto& w : workers) {
    rep.env_steps += w.env_steps;
    rep.oracle_env_steps += w.oracle_env_steps;
  }
  rep.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return rep;
}

}  // namespace posa::algo
