// Microbenchmarks of the wide & deep critic (float, two hidden layers of 64
// in both networks, n_fm 4): forward; forward + backward with parameter
// gradients, as in critic fitting; and the action gradient of the stein
// baseline. Shapes: Hopper-like (11 observations, 3 actions) and a
// high-dimensional action space (40 and 40), at a minibatch (64) and a
// rollout (2048). Arguments: batch, obs, act.

#include <benchmark/benchmark.h>

#include "posa/core/rng.hpp"
#include "posa/critic/wide_deep.hpp"

namespace {

using posa::Index;
using posa::Matrix;
using posa::Rng;
using posa::Scalar;
using posa::Vector;
using posa::critic::WideDeepConfig;
using posa::critic::WideDeepCritic;

struct Setup {
  WideDeepCritic critic;
  Vector params;
  Matrix obs, act;
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> grad_q;
  WideDeepCritic::Cache cache;

  static WideDeepConfig config(Index obs_dim, Index act_dim) {
    WideDeepConfig c;
    c.obs_dim = obs_dim;
    c.act_dim = act_dim;
    c.state_hidden = {64, 64};
    c.deep_hidden = {64, 64};
    c.n_fm = 4;
    return c;
  }

  Setup(Index batch, Index obs_dim, Index act_dim)
      : critic(config(obs_dim, act_dim)),
        params(critic.num_params()),
        obs(obs_dim, batch),
        act(act_dim, batch),
        grad_q(batch) {
    Rng rng(1);
    critic.init(params.data(), rng);
    for (Index j = 0; j < batch; ++j) {
      for (Index i = 0; i < obs_dim; ++i) obs(i, j) = static_cast<Scalar>(rng.normal());
      for (Index i = 0; i < act_dim; ++i) act(i, j) = static_cast<Scalar>(rng.normal());
      grad_q[j] = static_cast<Scalar>(rng.normal());
    }
  }
};

void shapes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"batch", "obs", "act"});
  for (long batch : {64, 2048}) {
    b->Args({batch, 11, 3});
    b->Args({batch, 40, 40});
  }
}

void BM_CriticForward(benchmark::State& state) {
  const Index batch = state.range(0);
  Setup s(batch, state.range(1), state.range(2));
  for (auto _ : state) {
    const auto& q = s.critic.forward(s.params.data(), s.obs, s.act, s.cache);
    benchmark::DoNotOptimize(q.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}

void BM_CriticForwardBackward(benchmark::State& state) {
  const Index batch = state.range(0);
  Setup s(batch, state.range(1), state.range(2));
  // Zeroed once, not per iteration: backward adds, and the figure should be
  // the critic's cost alone (see bench_mlp.cpp).
  Vector grad = Vector::Zero(s.critic.num_params());
  for (auto _ : state) {
    s.critic.forward(s.params.data(), s.obs, s.act, s.cache);
    s.critic.backward(s.params.data(), s.obs, s.act, s.cache, s.grad_q, grad.data(), nullptr);
    benchmark::DoNotOptimize(grad.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}

void BM_CriticActionGradient(benchmark::State& state) {
  const Index batch = state.range(0);
  Setup s(batch, state.range(1), state.range(2));
  Matrix grad_action;
  for (auto _ : state) {
    s.critic.action_gradient(s.params.data(), s.obs, s.act, s.cache, grad_action);
    benchmark::DoNotOptimize(grad_action.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}

BENCHMARK(BM_CriticForward)->Apply(shapes);
BENCHMARK(BM_CriticForwardBackward)->Apply(shapes);
BENCHMARK(BM_CriticActionGradient)->Apply(shapes);

}  // namespace
