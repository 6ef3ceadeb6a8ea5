#include "posa/estimator/true_gradient.hpp"

namespace posa::estimator {

double quadratic_objective(const env::QuadraticTask& task, const PolicyD& policy,
                           const MatrixD& states, const MatrixD& obs) {
  PolicyD::Workspace ws;
  const MatrixD& mean = policy.mean(obs, ws);
  const MatrixD l = policy.factor();
  double total = 0.0;
  for (Index b = 0; b < states.cols(); ++b)
    total += task.expected_reward(states.col(b), mean.col(b), l);
  return total / static_cast<double>(states.cols());
}

VectorD quadratic_objective_grad(const env::QuadraticTask& task, const PolicyD& policy,
                                 const MatrixD& states, const MatrixD& obs) {
  const Index n = states.cols();
  const Index m = policy.act_dim();
  PolicyD::Workspace ws;
  const MatrixD mean = policy.mean(obs, ws);
  const MatrixD l = policy.factor();
  MatrixD d_mean(m, n);
  MatrixD d_l_total = MatrixD::Zero(m, m);
  VectorD d_mu;
  MatrixD d_l;
  for (Index b = 0; b < n; ++b) {
    task.expected_reward_grad(states.col(b), mean.col(b), l, d_mu, d_l);
    d_mean.col(b) = d_mu / static_cast<double>(n);
    d_l_total += d_l / static_cast<double>(n);
  }
  // The mean network through the reparameterised upstream with xi = 0,
  // which contributes nothing to the covariance.
  const MatrixD zero_xi = MatrixD::Zero(m, n);
  PolicyD::Upstream up;
  up.reparam = &d_mean;
  up.xi = &zero_xi;
  VectorD grad = VectorD::Zero(policy.num_params());
  policy.backward(obs, ws, up, grad.data());
  // The covariance parameters C: free off-diagonals are L_ij, the diagonal log L_ii.
  for (Index j = 0; j < m; ++j)
    for (Index i = 0; i < m; ++i) {
      const Index p = policy.param_index(i, j);
      if (p < 0) continue;
      grad[p] += i == j ? d_l_total(i, i) * l(i, i) : d_l_total(i, j);
    }
  return grad;
}

PolicyD to_double(const policy::GaussianPolicy& policy) {
  PolicyD out(policy.config(), policy.partition());
  out.params() = policy.params().cast<double>();
  return out;
}

}  // namespace posa::estimator
