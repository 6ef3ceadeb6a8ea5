#include "posa/partition/factor_fit.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <deque>
#include <string>
#include <utility>
#include <vector>

#include "posa/core/error.hpp"

namespace posa::partition {
namespace {

// residual = offdiag(T - V V^T); returns its squared Frobenius norm.
double offdiag_residual(const MatrixD& target, const MatrixD& factor, MatrixD& residual) {
  residual = target;
  residual.noalias() -= factor * factor.transpose();
  residual.diagonal().setZero();
  return residual.squaredNorm();
}

// V V^T as close as a positive semidefinite rank-r matrix gets to the
// symmetric a: the r largest eigenpairs, negative eigenvalues dropped.
void best_psd_factor(const MatrixD& a, int rank, Eigen::SelfAdjointEigenSolver<MatrixD>& eig,
                     MatrixD& factor) {
  eig.compute(a);
  const Index m = a.rows();
  factor.setZero(m, rank);
  for (int k = 0; k < rank; ++k) {
    const Index col = m - 1 - k;  // eigenvalues ascend
    const double lambda = eig.eigenvalues()(col);
    if (lambda <= 0) break;
    factor.col(k) = eig.eigenvectors().col(col) * std::sqrt(lambda);
  }
}

bool small_gain(double before, double after, double tolerance) {
  return before - after <= tolerance * std::max(before, 1e-300);
}

// Phase 1; returns the objective at its end.
double alternate(const MatrixD& target, int rank, const FactorFitOptions& options, FactorFit& fit,
                 MatrixD& residual) {
  const Index m = target.rows();
  Eigen::SelfAdjointEigenSolver<MatrixD> eig(m);
  MatrixD shifted = target;
  VectorD diagonal = VectorD::Zero(m);
  double objective = -1;
  for (int it = 1; it <= options.max_alternations; ++it) {
    shifted.diagonal() = target.diagonal() - diagonal;
    best_psd_factor(shifted, rank, eig, fit.factor);
    const double next = offdiag_residual(target, fit.factor, residual);
    diagonal = (target - fit.factor * fit.factor.transpose()).diagonal();
    fit.alternations = it;
    const bool done = objective >= 0 && small_gain(objective, next, options.tolerance);
    objective = next;
    if (done) break;
  }
  return objective;
}

// L-BFGS's memory of the last kMemory steps s and gradient changes y
// (Nocedal & Wright 2006, algorithm 7.4).
class LbfgsMemory {
 public:
  static constexpr std::size_t kMemory = 8;

  // -H gradient by the two-loop recursion; with nothing remembered,
  // -gradient * first_scale.
  void direction(const MatrixD& gradient, double first_scale, MatrixD& out) {
    out = gradient;
    alpha_.resize(s_.size());
    for (std::size_t k = s_.size(); k-- > 0;) {
      alpha_[k] = rho_[k] * s_[k].cwiseProduct(out).sum();
      out -= alpha_[k] * y_[k];
    }
    out *= s_.empty() ? first_scale
                      : s_.back().cwiseProduct(y_.back()).sum() / y_.back().squaredNorm();
    for (std::size_t k = 0; k < s_.size(); ++k)
      out += (alpha_[k] - rho_[k] * y_[k].cwiseProduct(out).sum()) * s_[k];
    out = -out;
  }
  // Keeps the pair only if it has positive curvature.
  void remember(MatrixD s, MatrixD y) {
    const double sy = s.cwiseProduct(y).sum();
    if (sy <= 1e-12 * s.norm() * y.norm()) return;
    if (s_.size() == kMemory) {
      s_.pop_front();
      y_.pop_front();
      rho_.pop_front();
    }
    s_.push_back(std::move(s));
    y_.push_back(std::move(y));
    rho_.push_back(1.0 / sy);
  }
  void clear() {
    s_.clear();
    y_.clear();
    rho_.clear();
  }

 private:
  std::deque<MatrixD> s_, y_;
  std::deque<double> rho_;
  std::vector<double> alpha_;
};

// Phase 2, L-BFGS with a backtracking line search; plain steepest descent
// needed more than 20,000 steps on 7 x 7 targets at rank 3. Returns the
// objective at its end.
double descend(const MatrixD& target, const FactorFitOptions& options, double objective,
               FactorFit& fit, MatrixD& residual) {
  const double first_scale =
      1.0 / std::max(1.0, target.cwiseAbs().maxCoeff() * static_cast<double>(target.rows()));
  LbfgsMemory memory;
  MatrixD gradient = -4.0 * residual * fit.factor;
  MatrixD direction, trial, trial_residual, trial_gradient;
  for (int it = 0; it < options.max_descent_steps; ++it) {
    if (gradient.squaredNorm() <= 1e-30 * std::max(objective, 1e-300)) break;
    memory.direction(gradient, first_scale, direction);
    double slope = gradient.cwiseProduct(direction).sum();
    if (slope >= 0) {  // not a descent direction: start again from the gradient
      memory.clear();
      memory.direction(gradient, first_scale, direction);
      slope = gradient.cwiseProduct(direction).sum();
    }
    double step = 1.0, next = objective;
    for (int halvings = 0; halvings < 60; ++halvings, step *= 0.5) {
      trial = fit.factor + step * direction;
      next = offdiag_residual(target, trial, trial_residual);
      if (next <= objective + 1e-4 * step * slope) break;
    }
    if (next >= objective) break;  // no step lowers f any more
    trial_gradient.noalias() = -4.0 * trial_residual * trial;
    memory.remember(trial - fit.factor, trial_gradient - gradient);
    const bool done = small_gain(objective, next, options.tolerance);
    fit.factor.swap(trial);
    residual.swap(trial_residual);
    gradient.swap(trial_gradient);
    objective = next;
    fit.descent_steps = it + 1;
    if (done) break;
  }
  return objective;
}

}  // namespace

FactorFit fit_factor_model(const MatrixD& target, int rank, const FactorFitOptions& options) {
  POSA_REQUIRE(target.rows() == target.cols(), "factor fit: the target is not square");
  const Index m = target.rows();
  POSA_REQUIRE(rank >= 1 && rank <= m, "factor fit: rank " + std::to_string(rank) +
                                           " is outside [1, " + std::to_string(m) + "]");
  POSA_REQUIRE(options.max_alternations >= 1, "factor fit: max_alternations must be at least 1");
  POSA_REQUIRE(options.max_descent_steps >= 0, "factor fit: max_descent_steps must be >= 0");
  POSA_REQUIRE(options.tolerance >= 0, "factor fit: tolerance must be >= 0");
  POSA_REQUIRE(target.allFinite(), "factor fit: the target has a non-finite entry");
  const double scale = target.cwiseAbs().maxCoeff();
  POSA_REQUIRE((target - target.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * std::max(scale, 1.0),
               "factor fit: the target is not symmetric");

  FactorFit fit;
  MatrixD residual;
  double objective = alternate(target, rank, options, fit, residual);
  objective = descend(target, options, objective, fit, residual);
  fit.diagonal = (target - fit.factor * fit.factor.transpose()).diagonal();
  MatrixD off = target;
  off.diagonal().setZero();
  const double reference = off.squaredNorm();
  fit.offdiag_error = reference > 0 ? std::sqrt(objective / reference) : 0.0;
  return fit;
}

}  // namespace posa::partition
