// Microbenchmarks of the per-iteration learning steps beside the critic's
// forward and backward passes (bench_critic.cpp):
// - the critic fit as the trainer runs it (8192 samples, 32 minibatches of
//   256, one epoch), without a pool and on a pool of 2 threads (its two
//   halves per minibatch side by side);
// - the unified per-block surrogate on a minibatch of 64 (value and
//   gradient), with K blocks, with and without the stein term;
// - the partition step: the learner's update (smoothing, K-way average
//   linkage split, auto K) on an m x m interaction matrix.

#include <benchmark/benchmark.h>

#include <memory>

#include "normal_matrix.hpp"
#include "posa/core/rng.hpp"
#include "posa/core/thread_pool.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/estimator/policy_gradient.hpp"
#include "posa/estimator/surrogate.hpp"
#include "posa/nn/mlp.hpp"
#include "posa/partition/learner.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace {

using posa::Index;
using posa::Matrix;
using posa::MatrixD;
using posa::Partition;
using posa::Rng;
using posa::Scalar;
using posa::Vector;

using posa::bench::normal_matrix;

// Arguments: obs, act, threads (0: no pool).
void BM_CriticFitEpoch(benchmark::State& state) {
  const Index obs_dim = state.range(0), act_dim = state.range(1);
  const int threads = static_cast<int>(state.range(2));
  posa::critic::WideDeepConfig c;
  c.obs_dim = obs_dim;
  c.act_dim = act_dim;
  c.state_hidden = {64, 64};
  c.deep_hidden = {64, 64};
  c.n_fm = 8;
  const posa::critic::WideDeepCritic critic(c);
  Rng rng(1);
  Vector params(critic.num_params());
  critic.init(params.data(), rng);
  const Index n = 8192;
  const Matrix obs = normal_matrix(obs_dim, n, rng), act = normal_matrix(act_dim, n, rng);
  const Vector target = normal_matrix(n, 1, rng);
  posa::nn::Adam adam(critic.num_params(), {.weight_decay = 1e-4});
  posa::critic::CriticFitter fitter(critic, {.epochs = 1, .minibatches = 32});
  std::unique_ptr<posa::ThreadPool> pool;
  if (threads > 0) pool = std::make_unique<posa::ThreadPool>(threads);
  fitter.use_pool(pool.get());
  for (auto _ : state) {
    benchmark::DoNotOptimize(fitter.fit(params, adam, obs, act, target, rng));
  }
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_CriticFitEpoch)
    ->ArgNames({"obs", "act", "threads"})
    ->Args({11, 3, 0})
    ->Args({11, 3, 2})
    ->Args({40, 40, 0})
    ->Args({40, 40, 2})
    ->Unit(benchmark::kMillisecond);

// Arguments: act (m), K, stein (0/1); minibatch 64.
void BM_UnifiedSurrogate(benchmark::State& state) {
  const Index m = state.range(0), k = state.range(1);
  const bool stein = state.range(2) != 0;
  const Index b = 64;
  Rng rng(2);
  std::vector<int> labels(static_cast<size_t>(m));
  for (Index i = 0; i < m; ++i) labels[static_cast<size_t>(i)] = static_cast<int>(i % k);
  const Partition partition = Partition::from_labels(labels);
  const Matrix logp_old = normal_matrix(k, b, rng);
  const Matrix logp_new = logp_old + 0.1f * normal_matrix(k, b, rng);
  const Matrix adv = normal_matrix(k, b, rng);
  const Matrix g = normal_matrix(m, b, rng), f = normal_matrix(m, b, rng);
  posa::estimator::ControlVariate cv;
  if (stein) cv = {.partition = &partition, .action_grad = &g, .reparam_point = &f};
  Matrix grad_logp, grad_f;
  for (auto _ : state) {
    const auto stats = posa::estimator::unified_surrogate(logp_new, logp_old, adv, 0.2, cv,
                                                          grad_logp, stein ? &grad_f : nullptr);
    benchmark::DoNotOptimize(stats.loss);
    benchmark::DoNotOptimize(grad_logp.data());
  }
  state.SetItemsProcessed(state.iterations() * b);
}
BENCHMARK(BM_UnifiedSurrogate)
    ->ArgNames({"m", "K", "stein"})
    ->Args({3, 1, 0})
    ->Args({40, 8, 0})
    ->Args({40, 8, 1})
    ->Args({40, 40, 0});

// Arguments: cols (a minibatch half), hidden. A Hopper-sized policy (11
// observations, 3 actions, one block): the whole policy step of a PPO
// minibatch half (log-probabilities, surrogate, backward through the
// Gaussian and its mean network), beside the bare mean network's forward
// and backward on the same batch, whose difference is the Gaussian's share.
void BM_PolicyGradient(benchmark::State& state) {
  const Index cols = state.range(0), hidden = state.range(1);
  constexpr Index kObs = 11, kAct = 3;
  Rng rng(4);
  posa::policy::GaussianPolicyConfig config;
  config.obs_dim = kObs;
  config.act_dim = kAct;
  config.hidden = {hidden, hidden};
  posa::policy::GaussianPolicy pi(config, Partition::single_block(kAct));
  pi.init(rng);
  const Matrix obs = normal_matrix(kObs, cols, rng), act = normal_matrix(kAct, cols, rng);
  const Matrix logp_old = normal_matrix(1, cols, rng), adv = normal_matrix(1, cols, rng);
  posa::estimator::PolicyGradientWorkspace ws;
  Vector grad = Vector::Zero(pi.num_params());
  for (auto _ : state) {
    const auto stats = posa::estimator::policy_gradient(
        pi, {.obs = &obs, .act = &act, .logp_old = &logp_old, .adv = &adv}, 0.2, 1.0f, 0.0f, ws,
        grad.data());
    benchmark::DoNotOptimize(stats.loss);
    benchmark::DoNotOptimize(grad.data());
  }
  state.SetItemsProcessed(state.iterations() * cols);
}
BENCHMARK(BM_PolicyGradient)->ArgNames({"cols", "hidden"})->ArgsProduct({{32, 64}, {64}});

void BM_MeanNetworkForwardBackward(benchmark::State& state) {
  const Index cols = state.range(0), hidden = state.range(1);
  constexpr Index kObs = 11, kAct = 3;
  Rng rng(4);
  const posa::nn::Mlp net(kObs, {hidden, hidden}, kAct, posa::nn::Activation::kTanh);
  Vector params(net.num_params());
  net.init_orthogonal(params.data(), rng, Scalar(1.41421356), Scalar(0.01));
  const Matrix obs = normal_matrix(kObs, cols, rng), up = normal_matrix(kAct, cols, rng);
  posa::nn::Mlp::Cache cache;
  Vector grad = Vector::Zero(net.num_params());
  for (auto _ : state) {
    benchmark::DoNotOptimize(net.forward(params.data(), obs, cache).data());
    net.backward(params.data(), obs, cache, up, grad.data());
    benchmark::DoNotOptimize(grad.data());
  }
  state.SetItemsProcessed(state.iterations() * cols);
}
BENCHMARK(BM_MeanNetworkForwardBackward)
    ->ArgNames({"cols", "hidden"})
    ->ArgsProduct({{32, 64}, {64}});

// Arguments: m. A planted block structure plus noise, fresh each call.
void BM_PartitionLearnerUpdate(benchmark::State& state) {
  const auto m = static_cast<int>(state.range(0));
  const int k = std::max(2, m / 5);
  Rng rng(3);
  MatrixD w = MatrixD::Zero(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < i; ++j)
      w(i, j) = w(j, i) = (i % k == j % k ? 1.0 : 0.0) + 0.2 * std::abs(rng.normal());
  posa::partition::PartitionLearner learner(m, {.warmup = 0});
  for (auto _ : state) {
    benchmark::DoNotOptimize(learner.update(w).num_blocks());
  }
}
BENCHMARK(BM_PartitionLearnerUpdate)->Arg(6)->Arg(20)->Arg(40)->Unit(benchmark::kMicrosecond);

}  // namespace
