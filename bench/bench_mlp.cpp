// Microbenchmarks of nn::Mlp (float): forward, and forward + backward, for
// the network shapes of PPO on MuJoCo (17 inputs, 6 outputs, tanh) at batch
// sizes of one environment step (1), a minibatch (64) and a rollout (2048).
// Arguments: batch, hidden width (two hidden layers of that width). Then
// the factored policy's masked mean network, sparse against dense.

#include <benchmark/benchmark.h>

#include "posa/core/rng.hpp"
#include "posa/nn/mlp.hpp"
#include "posa/partition/partition.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace {

using posa::Index;
using posa::Matrix;
using posa::Rng;
using posa::Scalar;
using posa::Vector;
using posa::nn::Mlp;

constexpr Index kInput = 17;
constexpr Index kOutput = 6;

struct Setup {
  Mlp net;
  Vector params;
  Matrix x;
  Matrix grad_out;
  Mlp::Cache cache;

  Setup(Index batch, Index hidden)
      : net(kInput, {hidden, hidden}, kOutput, posa::nn::Activation::kTanh),
        params(net.num_params()),
        x(kInput, batch),
        grad_out(kOutput, batch) {
    Rng rng(1);
    net.init_orthogonal(params.data(), rng, Scalar(1.41421356), Scalar(0.01));
    for (Index j = 0; j < batch; ++j)
      for (Index i = 0; i < kInput; ++i) x(i, j) = static_cast<Scalar>(rng.normal());
    for (Index j = 0; j < batch; ++j)
      for (Index i = 0; i < kOutput; ++i) grad_out(i, j) = static_cast<Scalar>(rng.normal());
  }
};

void BM_MlpForward(benchmark::State& state) {
  const Index batch = state.range(0);
  Setup s(batch, state.range(1));
  for (auto _ : state) {
    const Matrix& out = s.net.forward(s.params.data(), s.x, s.cache);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}

void BM_MlpForwardBackward(benchmark::State& state) {
  const Index batch = state.range(0);
  Setup s(batch, state.range(1));
  // Backward adds into the gradient; it is zeroed once, not per iteration,
  // so that the figure is the network's cost alone (a trainer zeroes once
  // per minibatch, which for batch 1 would otherwise dominate).
  // The input gradient is not requested, as in policy and critic training.
  Vector grad = Vector::Zero(s.net.num_params());
  for (auto _ : state) {
    s.net.forward(s.params.data(), s.x, s.cache);
    s.net.backward(s.params.data(), s.x, s.cache, s.grad_out, grad.data());
    benchmark::DoNotOptimize(grad.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}

// The factored policy's mean network on the many-agent point mass (each
// agent's block sees its own 5 observation values and moves its 2 action
// dims; docs/ESTIMATORS.md, "The factored policy"): its masked layers
// computed sparse (the policy's default) or as the dense products of the
// masked weights. Forward and backward of one minibatch, as in the update.
// Arguments: agents, hidden width (two layers), sparse (1) or dense (0), batch.
void BM_FactoredMean(benchmark::State& state) {
  const auto agents = static_cast<int>(state.range(0));
  const Index hidden = state.range(1), batch = state.range(3);
  posa::policy::GaussianPolicyConfig cfg;
  cfg.obs_dim = 5 * agents;
  cfg.act_dim = 2 * agents;
  cfg.hidden = {hidden, hidden};
  for (int i = 0; i < agents; ++i)
    cfg.mean_factors.push_back(
        {.obs = {5 * i, 5 * i + 1, 5 * i + 2, 5 * i + 3, 5 * i + 4}, .act = {2 * i, 2 * i + 1}});
  posa::policy::GaussianPolicy policy(cfg,
                                      posa::Partition::singletons(static_cast<int>(cfg.act_dim)));
  Rng rng(1);
  policy.init(rng);
  const Mlp& masked = policy.mean_network();
  const Mlp dense(cfg.obs_dim, cfg.hidden, cfg.act_dim);
  const Mlp& net = state.range(2) != 0 ? masked : dense;
  const Vector params = policy.params().head(net.num_params());
  Matrix x(cfg.obs_dim, batch), grad_out(cfg.act_dim, batch);
  for (Index j = 0; j < batch; ++j) {
    for (Index i = 0; i < cfg.obs_dim; ++i) x(i, j) = static_cast<Scalar>(rng.normal());
    for (Index i = 0; i < cfg.act_dim; ++i) grad_out(i, j) = static_cast<Scalar>(rng.normal());
  }
  Mlp::Cache cache;
  Vector grad = Vector::Zero(net.num_params());
  for (auto _ : state) {
    net.forward(params.data(), x, cache);
    net.backward(params.data(), x, cache, grad_out, grad.data());
    benchmark::DoNotOptimize(grad.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}

BENCHMARK(BM_FactoredMean)
    ->ArgNames({"agents", "hidden", "sparse", "batch"})
    ->ArgsProduct({{20}, {64}, {0, 1}, {16, 64}})
    ->ArgsProduct({{100}, {100}, {0, 1}, {16, 64}})
    ->ArgsProduct({{500}, {500}, {0, 1}, {16, 64}});

BENCHMARK(BM_MlpForward)->ArgNames({"batch", "hidden"})->ArgsProduct({{1, 64, 2048}, {64, 256}});
BENCHMARK(BM_MlpForwardBackward)
    ->ArgNames({"batch", "hidden"})
    ->ArgsProduct({{1, 64, 2048}, {64, 256}});

}  // namespace
