#pragma once
// Generalised advantage estimation (Schulman et al. 2016) over a rollout
// of T steps of N environments, with both kinds of episode end:
//   delta_t = r_t + gamma * (1 - terminated_t) * V(next_t) - V(s_t)
//   A_t     = delta_t + gamma * lambda * (1 - done_t) * A_{t+1}
// where next_t is the final observation of the episode when it was
// truncated at t (bootstrap from it), s_{t+1} otherwise, and done_t is
// terminated_t or truncated_t (the trace stops at every episode end).

#include <cstdint>

#include "posa/core/types.hpp"

namespace posa::algo {

struct GaeInput {
  // All N x T, column t = step t.
  const MatrixD* rewards = nullptr;
  const MatrixD* values = nullptr;        // V(s_t)
  const MatrixD* final_values = nullptr;  // V(final observation) where truncated_t, else unused
  const MatrixT<std::uint8_t>* terminated = nullptr;
  const MatrixT<std::uint8_t>* truncated = nullptr;
  const VectorD* last_values = nullptr;  // V(s_T): the observations after the last step (N)
};

// Writes advantages and returns (= advantages + values), both N x T.
void compute_gae(const GaeInput& in, double gamma, double lambda, MatrixD& advantages,
                 MatrixD& returns);

}  // namespace posa::algo
