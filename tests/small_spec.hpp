#pragma once
// A small run for the tests: `iterations` iterations of
// `steps_per_iteration` steps on 2 environments, 2 epochs of 4 minibatches;
// the caller sets anything else it needs.

#include <string>

#include "posa/algo/spec.hpp"

namespace posa::testing {

inline algo::RunSpec small_spec(const std::string& env, const std::string& estimator,
                                int iterations, int steps_per_iteration = 256) {
  algo::RunSpec s;
  s.env = env;
  algo::set_setting(s, "estimator", estimator);
  s.envs = 2;
  s.steps_per_iteration = steps_per_iteration;
  s.epochs = 2;
  s.minibatches = 4;
  s.steps = static_cast<long>(steps_per_iteration) * iterations;
  return s;
}

}  // namespace posa::testing
