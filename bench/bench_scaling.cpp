// How each phase of an asdg iteration grows with the action dimension m
// and the number of blocks K (issue 22's measurement). Every benchmark runs
// one call of a phase at the shape the trainer uses on Quadratic-m<m>-k<K>
// (observations of m, 64 x 64 networks, the critic's defaults), so that
// scripts/scaling_table.py can turn the times into milliseconds per
// iteration of 2048 steps:
//   BM_ScaleInference         sample + per-block log-probabilities, 16 envs  (128 calls)
//   BM_ScaleLogProb           per-block log-probabilities, a minibatch of 64 (320 calls)
//   BM_ScalePolicyGradient    log-probabilities, surrogate, backward, 64     (320 calls)
//   BM_ScaleValueGradient     the value network's forward and backward, 64   (320 calls)
//   BM_ScaleBaselines         the K Rao-Blackwell baselines of 2048 samples  (1 call)
//   BM_ScaleCriticStep        the critic's forward and backward, 230 samples (160 calls)
//   BM_ScaleHessianStatistic  the critic's Hessian statistic, 2048 samples   (1 call)
//   BM_ScalePartition         the learner's update (smoothing, split, auto K) (1 call)
// The calls per iteration are those of the defaults: 10 epochs of 32
// minibatches; the critic's up to 5 epochs of 32 minibatches over a replay
// of 4 batches with 10% held out (4 x 2048 x 0.9 / 32 = 230 samples).
// Arguments: m, K (contiguous blocks of m / K dims).

#include <benchmark/benchmark.h>

#include <cmath>
#include <memory>
#include <vector>

#include "normal_matrix.hpp"
#include "posa/core/rng.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/estimator/action_value.hpp"
#include "posa/estimator/baselines.hpp"
#include "posa/estimator/policy_gradient.hpp"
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

// K contiguous blocks of the m dims (the first m % K one dim larger).
Partition blocks(int m, int k) {
  std::vector<int> labels(static_cast<size_t>(m));
  for (int i = 0; i < m; ++i)
    labels[static_cast<size_t>(i)] =
        static_cast<int>(static_cast<long>(i) * k / m);  // 0 .. k-1, in order
  return Partition::from_labels(labels);
}

// A policy with K blocks, as init() leaves it (the covariance algebra costs
// the same whatever the factor's values).
std::unique_ptr<posa::policy::GaussianPolicy> make_policy(int m, int k, Rng& rng) {
  posa::policy::GaussianPolicyConfig config;
  config.obs_dim = m;
  config.act_dim = m;
  config.hidden = {64, 64};
  auto pi = std::make_unique<posa::policy::GaussianPolicy>(config, blocks(m, k));
  pi->init(rng);
  return pi;
}

posa::critic::WideDeepConfig critic_config(int m) {
  posa::critic::WideDeepConfig c;
  c.obs_dim = m;
  c.act_dim = m;
  c.state_hidden = {64, 64};
  c.deep_hidden = {64, 64};
  c.n_fm = 8;
  return c;
}

int arg_m(const benchmark::State& s) {
  return static_cast<int>(s.range(0));
}
int arg_k(const benchmark::State& s) {
  return static_cast<int>(s.range(1));
}

void BM_ScaleInference(benchmark::State& state) {
  const int m = arg_m(state), k = arg_k(state);
  Rng rng(1);
  const auto pi = make_policy(m, k, rng);
  const Matrix obs = normal_matrix(m, 16, rng);
  Matrix act, xi, logp;
  posa::policy::GaussianPolicy::Workspace ws;
  for (auto _ : state) {
    pi->sample(obs, rng, act, xi, logp, ws);
    benchmark::DoNotOptimize(logp.data());
  }
}

void BM_ScaleLogProb(benchmark::State& state) {
  const int m = arg_m(state), k = arg_k(state);
  Rng rng(2);
  const auto pi = make_policy(m, k, rng);
  const Matrix obs = normal_matrix(m, 64, rng), act = normal_matrix(m, 64, rng);
  Matrix logp;
  posa::policy::GaussianPolicy::Workspace ws;
  for (auto _ : state) {
    pi->log_prob_blocks(obs, act, logp, ws);
    benchmark::DoNotOptimize(logp.data());
  }
}

void BM_ScalePolicyGradient(benchmark::State& state) {
  const int m = arg_m(state), k = arg_k(state);
  Rng rng(3);
  const auto pi = make_policy(m, k, rng);
  const Matrix obs = normal_matrix(m, 64, rng), act = normal_matrix(m, 64, rng);
  const Matrix logp_old = normal_matrix(k, 64, rng), adv = normal_matrix(k, 64, rng);
  posa::estimator::PolicyGradientWorkspace ws;
  Vector grad = Vector::Zero(pi->num_params());
  for (auto _ : state) {
    const auto stats = posa::estimator::policy_gradient(
        *pi, {.obs = &obs, .act = &act, .logp_old = &logp_old, .adv = &adv}, 0.2, 1.0f, 0.0f, ws,
        grad.data());
    benchmark::DoNotOptimize(stats.loss);
    benchmark::DoNotOptimize(grad.data());
  }
}

void BM_ScaleValueGradient(benchmark::State& state) {
  const int m = arg_m(state);
  Rng rng(4);
  const posa::nn::Mlp net(m, {64, 64}, 1, posa::nn::Activation::kTanh);
  Vector params(net.num_params());
  net.init_orthogonal(params.data(), rng, Scalar(1.41421356), Scalar(1));
  const Matrix obs = normal_matrix(m, 64, rng), up = normal_matrix(1, 64, rng);
  posa::nn::Mlp::Cache cache;
  Vector grad = Vector::Zero(net.num_params());
  for (auto _ : state) {
    benchmark::DoNotOptimize(net.forward(params.data(), obs, cache).data());
    net.backward(params.data(), obs, cache, up, grad.data());
    benchmark::DoNotOptimize(grad.data());
  }
}

// The critic and a batch for the phases that read it.
struct CriticSetup {
  posa::critic::WideDeepCritic critic;
  Vector params;
  Matrix obs, act;
  CriticSetup(int m, Index batch, Rng& rng)
      : critic(critic_config(m)),
        params(critic.num_params()),
        obs(normal_matrix(m, batch, rng)),
        act(normal_matrix(m, batch, rng)) {
    critic.init(params.data(), rng);
  }
};

void BM_ScaleBaselines(benchmark::State& state) {
  const int m = arg_m(state), k = arg_k(state);
  Rng rng(5);
  CriticSetup s(m, 2048, rng);
  posa::estimator::CriticActionValue q(s.critic, s.params);
  const Partition partition = blocks(m, k);
  const Matrix mean = normal_matrix(m, 2048, rng);
  Matrix baselines;
  posa::estimator::BaselineWorkspace ws;
  for (auto _ : state) {
    posa::estimator::compute_baselines(q, posa::estimator::Baseline::kRb, partition, s.obs, s.act,
                                       mean, baselines, nullptr, ws);
    benchmark::DoNotOptimize(baselines.data());
  }
}

void BM_ScaleCriticStep(benchmark::State& state) {
  const int m = arg_m(state);
  Rng rng(6);
  CriticSetup s(m, 230, rng);
  const Eigen::Matrix<Scalar, 1, Eigen::Dynamic> grad_q = normal_matrix(1, 230, rng);
  posa::critic::WideDeepCritic::Cache cache;
  Vector grad = Vector::Zero(s.critic.num_params());
  for (auto _ : state) {
    s.critic.forward(s.params.data(), s.obs, s.act, cache);
    s.critic.backward(s.params.data(), s.obs, s.act, cache, grad_q, grad.data(), nullptr);
    benchmark::DoNotOptimize(grad.data());
  }
}

void BM_ScaleHessianStatistic(benchmark::State& state) {
  const int m = arg_m(state);
  Rng rng(7);
  CriticSetup s(m, 2048, rng);
  posa::estimator::CriticActionValue q(s.critic, s.params);
  MatrixD h;
  for (auto _ : state) {
    q.hessian_statistic(s.obs, s.act, h);
    benchmark::DoNotOptimize(h.data());
  }
}

// A planted block structure plus noise, redrawn each call (outside the
// timing), as the critic's statistic changes every iteration.
void BM_ScalePartition(benchmark::State& state) {
  const int m = arg_m(state), k = arg_k(state);
  Rng rng(8);
  const Partition truth = blocks(m, k);
  posa::partition::PartitionLearner learner(m, {.warmup = 0, .patience = 1});
  MatrixD w(m, m);
  for (auto _ : state) {
    state.PauseTiming();
    for (int i = 0; i < m; ++i) {
      w(i, i) = 0.0;
      for (int j = 0; j < i; ++j) {
        const bool same = truth.block_of(i) == truth.block_of(j);
        w(i, j) = w(j, i) = (same ? 1.0 : 0.0) + 0.2 * std::abs(rng.normal());
      }
    }
    state.ResumeTiming();
    benchmark::DoNotOptimize(learner.update(w).num_blocks());
  }
}

// m from 25 to 1000 with K = m / 5 (the quadratic task's blocks of 5), then
// K from 1 to m at m = 400.
void shapes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"m", "K"});
  for (long m : {25, 50, 100, 200, 400, 1000}) b->Args({m, m / 5});
  for (long k : {1, 8, 400}) b->Args({400, k});
  b->Unit(benchmark::kMillisecond);
}

// Phases that do not read the partition: m only (K = m / 5 in the names).
void m_shapes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"m", "K"});
  for (long m : {25, 50, 100, 200, 400, 1000}) b->Args({m, m / 5});
  b->Unit(benchmark::kMillisecond);
}

BENCHMARK(BM_ScaleInference)->Apply(shapes);
BENCHMARK(BM_ScaleLogProb)->Apply(shapes);
BENCHMARK(BM_ScalePolicyGradient)->Apply(shapes);
BENCHMARK(BM_ScaleValueGradient)->Apply(m_shapes);
BENCHMARK(BM_ScaleBaselines)->Apply(shapes);
BENCHMARK(BM_ScaleCriticStep)->Apply(m_shapes);
BENCHMARK(BM_ScaleHessianStatistic)->Apply(m_shapes);
BENCHMARK(BM_ScalePartition)->Apply(shapes);

}  // namespace
