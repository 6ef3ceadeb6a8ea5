#pragma once
// The policy gradient of one batch of samples under the unified per-block
// surrogate (surrogate.hpp): log-probabilities at the current parameters,
// the surrogate with its stein control variate where there is one, and the
// backward pass to the policy's parameters. Training's minibatch update
// and the variance instrument both call policy_gradient(), so the
// instrument measures exactly what training uses.

#include "posa/estimator/surrogate.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace posa::estimator {

// One batch of n samples (columns). The baselines are already subtracted:
// adv row k is A - b_k.
struct PolicyGradientBatch {
  const Matrix* obs = nullptr;       // obs_dim x n, as the policy sees them
  const Matrix* act = nullptr;       // act_dim x n, the actions taken
  const Matrix* logp_old = nullptr;  // K x n, per-block log-probabilities they were drawn with
  const Matrix* adv = nullptr;       // K x n, per-block advantages
  // The stein control variate (both null without it): the normal draws of
  // the actions (act = mu + L xi when drawn) and dQ/da at the actions.
  const Matrix* xi = nullptr;     // act_dim x n
  const Matrix* qgrad = nullptr;  // act_dim x n
};

// Buffers of one batch size; after the first call none allocates.
struct PolicyGradientWorkspace {
  policy::GaussianPolicy::Workspace policy;
  Matrix logp_new;   // K x n
  Matrix reparam;    // f(theta) = mu(s) + L xi, act_dim x n (stein)
  Matrix grad_logp;  // d(weight * loss)/d logp_new, K x n
  Matrix grad_f;     // d(weight * loss)/d f, act_dim x n (stein)
};

// Adds to grad (pi.num_params() values) the gradient of
//   weight * loss + entropy_weight * H(pi)
// (an entropy bonus has a negative weight),
// loss the surrogate's mean over the batch with clip epsilon `clip`, and
// returns the surrogate's statistics times weight (a batch that is a share
// `weight` of a larger mean contributes its part of that mean).
SurrogateStats policy_gradient(const policy::GaussianPolicy& pi, const PolicyGradientBatch& batch,
                               double clip, Scalar weight, Scalar entropy_weight,
                               PolicyGradientWorkspace& ws, Scalar* grad);

}  // namespace posa::estimator
