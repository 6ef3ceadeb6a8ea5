#pragma once
// What two runs must agree on to be the same run: every learning figure of an
// iteration's statistics, everything but the timings. NaN (for example the
// critic's loss in a run without a critic) matches NaN.

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "posa/algo/trainer.hpp"

namespace posa::testing {

inline std::vector<double> signature(const algo::IterationStats& s) {
  return {static_cast<double>(s.iteration),
          static_cast<double>(s.total_steps),
          s.episode_return_mean,
          static_cast<double>(s.episodes),
          s.policy_loss,
          s.value_loss,
          s.approx_kl,
          s.clip_frac,
          s.entropy,
          s.explained_variance,
          s.learning_rate,
          s.grad_norm,
          s.critic_loss,
          s.critic_explained_variance,
          static_cast<double>(s.subspaces)};
}

// `where` names the iteration or case in a failure message.
inline void expect_same(const std::vector<double>& a, const std::vector<double>& b,
                        const std::string& where = "") {
  ASSERT_EQ(a.size(), b.size()) << where;
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::isnan(a[i])) {
      EXPECT_TRUE(std::isnan(b[i])) << where << " entry " << i;
    } else {
      EXPECT_EQ(a[i], b[i]) << where << " entry " << i;
    }
  }
}

}  // namespace posa::testing
