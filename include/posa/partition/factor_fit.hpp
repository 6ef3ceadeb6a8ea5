#pragma once
// How many blocks a factorization machine can show. The wide part of the
// critic (critic/wide_deep.hpp) expresses the action Hessian as
// diag(d(s)) + V(s) V(s)^T with V(s) of m x n_fm, and the partition is read
// off |offdiag(V V^T)|. For a target interaction matrix T (m x m,
// symmetric) this module finds the best such fit with a free diagonal,
//   min over V (m x r), D diagonal of  || T - D - V V^T ||_F ,
// which is what a critic fitted by least squares on a quadratic advantage
// under a Gaussian policy converges to: E[(z^T E z)^2] for z ~ N(0, I) is
// 2 ||E||_F^2 + tr(E)^2, and the free d_i terms take the diagonal.
//
// The bound it measures: if offdiag(V V^T) is block-diagonal with K blocks
// that each have a non-zero off-diagonal entry, the rows of V in different
// blocks are orthogonal and each block spans at least one direction of
// R^r, so K <= r. A critic with n_fm = 8 cannot express 200 interacting
// blocks; its best fit keeps the strongest few and leaks the rest
// (docs/RESULTS.md, "How many blocks a rank-n_fm critic can show").

#include "posa/core/types.hpp"

namespace posa::partition {

struct FactorFit {
  MatrixD factor;            // V, m x r
  VectorD diagonal;          // D's diagonal, m
  double offdiag_error = 0;  // ||offdiag(T - V V^T)||_F / ||offdiag(T)||_F (0 if T is diagonal)
  int alternations = 0;      // principal-factor alternations run
  int descent_steps = 0;     // gradient steps of the refinement taken
};

struct FactorFitOptions {
  int max_alternations = 100;
  int max_descent_steps = 1000;
  // Either phase stops once one of its steps lowers the objective by less
  // than this share.
  double tolerance = 1e-10;
};

// Two phases, each of which cannot increase the objective:
// 1. the principal-factor iteration: V from the r largest positive
//    eigenpairs of T - D (Eckart-Young with V V^T positive semidefinite),
//    then D = diag(T - V V^T), from D = 0. It slows down near the end and
//    can stop at a point that is not stationary in V;
// 2. L-BFGS with a backtracking line search on
//    f(V) = ||offdiag(T - V V^T)||_F^2 (D at its optimum for each V),
//    gradient -4 offdiag(T - V V^T) V.
// The problem is not convex: the result is a local minimum, so its error
// is an upper bound on the best fit's. Cost: O(m^3) per alternation (a
// dense symmetric eigensolver), O(m^2 r) per objective evaluation.
// Errors: T not square or not symmetric, rank outside [1, m], an option
// out of range.
FactorFit fit_factor_model(const MatrixD& target, int rank, const FactorFitOptions& options = {});

}  // namespace posa::partition
