#include "posa/algo/evaluate.hpp"

#include <algorithm>
#include <cmath>

#include "posa/core/error.hpp"

namespace posa::algo {
void summarize(Evaluation& e) {
  const auto n = static_cast<double>(e.returns.size());
  e.min = *std::min_element(e.returns.begin(), e.returns.end());
  e.max = *std::max_element(e.returns.begin(), e.returns.end());
  e.mean = 0.0;
  for (double r : e.returns) e.mean += r / n;
  double sq = 0.0;
  for (double r : e.returns) sq += (r - e.mean) * (r - e.mean) / n;
  e.std = std::sqrt(sq);
}

std::vector<std::uint64_t> evaluation_seeds(std::uint64_t seed, int episodes,
                                            std::uint64_t stream) {
  Rng seeds(seed, stream);
  std::vector<std::uint64_t> out;
  for (int i = 0; i < episodes; ++i) out.push_back(seeds.next_u64());
  return out;
}

Episode run_episode(SavedPolicy& saved, env::Env& task, std::uint64_t reset_seed,
                    bool deterministic, Rng& noise, const StepHook& after_step) {
  const policy::GaussianPolicy& pi = saved.policy;
  policy::GaussianPolicy::Workspace ws;
  MatrixD obs(task.obs_dim(), 1);
  Matrix obs_f, action, xi;
  std::vector<double> act(static_cast<size_t>(task.act_dim()));
  const std::span<double> obs_span(obs.data(), static_cast<size_t>(obs.size()));
  task.reset(reset_seed, obs_span);
  Episode e;
  if (after_step && !after_step(0)) {
    e.cut = true;
    return e;
  }
  for (;;) {
    saved.observe(obs, obs_f);
    if (deterministic) {
      action = pi.mean(obs_f, ws);
    } else {
      pi.sample(obs_f, noise, action, xi, ws);
    }
    for (size_t j = 0; j < act.size(); ++j) act[j] = action(static_cast<Index>(j), 0);
    const env::StepResult r = task.step(act, obs_span);
    e.episode_return += r.reward;
    ++e.length;
    const bool more = !after_step || after_step(e.length);
    if (r.terminated || r.truncated) return e;
    if (!more) {
      e.cut = true;
      return e;
    }
  }
}

Evaluation evaluate_policy(SavedPolicy& saved, env::Env& task, int episodes, bool deterministic,
                           std::uint64_t seed) {
  POSA_REQUIRE(episodes >= 1, "episodes must be at least 1, got " + std::to_string(episodes));
  POSA_REQUIRE(task.obs_dim() == saved.policy.obs_dim() && task.act_dim() == saved.policy.act_dim(),
               "the task " + task.id() + " does not fit the policy's sizes");
  Rng noise(seed, kEvalNoiseStream);
  Evaluation e;
  for (const std::uint64_t reset_seed : evaluation_seeds(seed, episodes)) {
    const Episode ep = run_episode(saved, task, reset_seed, deterministic, noise);
    e.returns.push_back(ep.episode_return);
    e.lengths.push_back(ep.length);
  }
  summarize(e);
  return e;
}

}  // namespace posa::algo
