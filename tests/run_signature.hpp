#pragma once
// What two runs must agree on to be the same run: every learning figure of an
// iteration's statistics, everything but the timings. NaN (for example the
// critic's loss in a run without a critic) matches NaN.

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "posa/algo/trainer.hpp"
#include "posa/io/checkpoint.hpp"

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

// Every iteration's signature of a run to its end.
inline std::vector<std::vector<double>> run_to_end(algo::Trainer& t) {
  std::vector<std::vector<double>> rows;
  while (!t.done()) rows.push_back(signature(t.iterate()));
  return rows;
}

// A run of `spec` interrupted after `iterations` iterations and resumed
// through the checkpoint's file encoding, as a real resume is.
inline std::unique_ptr<algo::Trainer> resumed_after(const algo::RunSpec& spec, int iterations) {
  algo::Trainer first(spec);
  for (int i = 0; i < iterations; ++i) first.iterate();
  const auto bytes = first.checkpoint().encode();
  return algo::Trainer::from_checkpoint(io::Checkpoint::decode(bytes, "test checkpoint"));
}

// The next iterations of `t` against rows[from..]: the same run.
inline void expect_continues(algo::Trainer& t, const std::vector<std::vector<double>>& rows,
                             size_t from) {
  for (size_t i = from; i < rows.size(); ++i)
    expect_same(signature(t.iterate()), rows[i], "iteration " + std::to_string(i));
}

}  // namespace posa::testing
