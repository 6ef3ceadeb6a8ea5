#pragma once
// The exact policy objective of the quadratic task and its gradient: the
// reference every estimator is measured against (docs/ESTIMATORS.md,
// "Verification"). J(theta) = mean over fixed states of E[r | s] under
// pi_theta = N(mu_theta(obs), L_theta L_theta^T), in closed form.

#include "posa/env/quadratic.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace posa::estimator {

using PolicyD = policy::GaussianPolicyT<double>;

// states: the task's states (m x N), one per column; obs: what the policy
// sees for them (obs_dim x N; the states themselves unless normalised).
double quadratic_objective(const env::QuadraticTask& task, const PolicyD& policy,
                           const MatrixD& states, const MatrixD& obs);

// dJ/dtheta over the policy's flat parameters (zero for covariance entries
// that are not free).
VectorD quadratic_objective_grad(const env::QuadraticTask& task, const PolicyD& policy,
                                 const MatrixD& states, const MatrixD& obs);

// The same policy in double precision.
PolicyD to_double(const policy::GaussianPolicy& policy);

}  // namespace posa::estimator
