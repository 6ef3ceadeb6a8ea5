#pragma once
// A uniformly random action within an environment's bounds, each dimension
// scaled by `scale` (above 1: beyond the bounds, to check the clipping).

#include <vector>

#include "posa/core/rng.hpp"
#include "posa/env/env.hpp"

namespace posa::testing {

inline std::vector<double> random_action(const env::Env& e, Rng& rng, double scale = 1.0) {
  std::vector<double> a(static_cast<size_t>(e.act_dim()));
  for (Index j = 0; j < e.act_dim(); ++j)
    a[static_cast<size_t>(j)] = scale * rng.uniform(e.action_low()[j], e.action_high()[j]);
  return a;
}

}  // namespace posa::testing
