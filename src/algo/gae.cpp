#include "posa/algo/gae.hpp"

#include "posa/core/error.hpp"

namespace posa::algo {

void compute_gae(const GaeInput& in, double gamma, double lambda, MatrixD& advantages,
                 MatrixD& returns) {
  const MatrixD& r = *in.rewards;
  const MatrixD& v = *in.values;
  const Index n = r.rows();
  const Index steps = r.cols();
  POSA_REQUIRE(v.rows() == n && v.cols() == steps && in.final_values->rows() == n &&
                   in.final_values->cols() == steps && in.terminated->rows() == n &&
                   in.terminated->cols() == steps && in.truncated->rows() == n &&
                   in.truncated->cols() == steps && in.last_values->size() == n,
               "GAE inputs must all be N x T (and the last values N)");
  advantages.resize(n, steps);
  returns.resize(n, steps);
  for (Index e = 0; e < n; ++e) {
    double next_advantage = 0.0;
    for (Index t = steps; t-- > 0;) {
      const bool terminated = (*in.terminated)(e, t) != 0;
      const bool truncated = (*in.truncated)(e, t) != 0;
      double next_value = 0.0;
      if (truncated) {
        next_value = (*in.final_values)(e, t);
      } else if (t + 1 < steps) {
        next_value = v(e, t + 1);
      } else {
        next_value = (*in.last_values)[e];
      }
      const double delta = r(e, t) + gamma * (terminated ? 0.0 : next_value) - v(e, t);
      const bool done = terminated || truncated;
      next_advantage = delta + (done ? 0.0 : gamma * lambda * next_advantage);
      advantages(e, t) = next_advantage;
    }
  }
  returns = advantages + v;
}

}  // namespace posa::algo
