#pragma once
// Episodes of a saved policy on its task: what `posa eval` reports and
// what the Python Policy.evaluate returns. Episode k starts from the k-th
// seed of stream (seed, 0xE0); stochastic actions draw from (seed, 0xE1).

#include <cstdint>
#include <functional>
#include <vector>

#include "posa/algo/saved_policy.hpp"
#include "posa/core/rng.hpp"
#include "posa/env/env.hpp"

namespace posa::algo {

struct Evaluation {
  std::vector<double> returns;  // undiscounted, per episode
  std::vector<int> lengths;
  double mean = 0.0, std = 0.0, min = 0.0, max = 0.0;  // of the returns (std: population)
};

// One episode from reset(reset_seed): its undiscounted return and length.
// Stochastic actions draw from `noise`. `after_step`, where given, is
// called with 0 after the reset and with t after step t; returning false
// ends the episode there (cut: neither terminated nor truncated).
struct Episode {
  double episode_return = 0.0;
  int length = 0;
  bool cut = false;
};
using StepHook = std::function<bool(int step)>;
Episode run_episode(SavedPolicy& saved, env::Env& task, std::uint64_t reset_seed,
                    bool deterministic, Rng& noise, const StepHook& after_step = {});
// Mean, std (population), min and max of `e.returns`.
void summarize(Evaluation& e);

// The reset seeds of episodes 0..n-1 of evaluate_policy(..., seed): the
// draws of stream (seed, stream).
inline constexpr std::uint64_t kEvalSeedStream = 0xE0, kEvalNoiseStream = 0xE1;
std::vector<std::uint64_t> evaluation_seeds(std::uint64_t seed, int episodes,
                                            std::uint64_t stream = kEvalSeedStream);

// Acts with the mean (deterministic) or a sample of the policy; the task
// clips the actions to its bounds.
Evaluation evaluate_policy(SavedPolicy& saved, env::Env& task, int episodes, bool deterministic,
                           std::uint64_t seed);

}  // namespace posa::algo
