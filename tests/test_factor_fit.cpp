// Tests for partition::fit_factor_model, the best diagonal-plus-rank-r fit
// of an interaction matrix: exact recovery of planted models, the K <= r
// bound on interacting blocks, a monotone objective, the optimum against
// an independent finite-difference gradient, and the errors.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "error_matchers.hpp"
#include "posa/core/rng.hpp"
#include "posa/core/types.hpp"
#include "posa/partition/factor_fit.hpp"
#include "posa/partition/partition.hpp"
#include "posa/partition/split.hpp"

namespace {

using posa::Index;
using posa::MatrixD;
using posa::Partition;
using posa::Rng;
using posa::VectorD;
using posa::partition::FactorFitOptions;
using posa::partition::fit_factor_model;
using posa::testing::expect_error;

MatrixD normal_matrix(Index rows, Index cols, Rng& rng) {
  MatrixD a(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) a(i, j) = rng.normal();
  return a;
}

double offdiag_sq(const MatrixD& a) {
  return a.squaredNorm() - a.diagonal().squaredNorm();
}

// K blocks of `size` contiguous dims, each diag + u u^T with u of one sign
// pattern: every block has a rank-1 off-diagonal part.
MatrixD rank_one_blocks(int k, int size, Rng& rng) {
  const Index m = static_cast<Index>(k) * size;
  MatrixD t = MatrixD::Zero(m, m);
  for (int b = 0; b < k; ++b) {
    const Index first = static_cast<Index>(b) * size;
    VectorD u(size);
    for (int i = 0; i < size; ++i) u(i) = 0.5 + std::abs(rng.normal());
    t.block(first, first, size, size) = u * u.transpose();
    for (int i = 0; i < size; ++i) t(first + i, first + i) += 1.0 + std::abs(rng.normal());
  }
  return t;
}

TEST(FactorFit, RecoversAPlantedPositiveSemidefiniteMatrixAtOnce) {
  Rng rng(3);
  const MatrixD v = normal_matrix(10, 3, rng);
  const MatrixD t = v * v.transpose();
  const auto fit = fit_factor_model(t, 3);
  EXPECT_LT(fit.offdiag_error, 1e-10);
  EXPECT_LT((fit.factor * fit.factor.transpose() - t).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT(fit.diagonal.cwiseAbs().maxCoeff(), 1e-9);
}

TEST(FactorFit, RecoversAPlantedDiagonalPlusLowRankModel) {
  Rng rng(5);
  const MatrixD v = normal_matrix(12, 2, rng);
  MatrixD t = v * v.transpose();
  for (Index i = 0; i < 12; ++i) t(i, i) += 3.0 + rng.normal();
  const auto fit = fit_factor_model(t, 2, {.max_alternations = 5000, .tolerance = 1e-14});
  EXPECT_LT(fit.offdiag_error, 1e-4);
}

TEST(FactorFit, RankKShowsKRankOneBlocksExactlyWithNoWeightAcross) {
  Rng rng(7);
  const int k = 4;
  const MatrixD t = rank_one_blocks(k, 3, rng);
  const auto fit = fit_factor_model(t, k, {.max_alternations = 5000, .tolerance = 1e-14});
  EXPECT_LT(fit.offdiag_error, 1e-4);
  MatrixD stat = (fit.factor * fit.factor.transpose()).cwiseAbs();
  stat.diagonal().setZero();
  const Partition truth(12, {{0, 1, 2}, {3, 4, 5}, {6, 7, 8}, {9, 10, 11}});
  EXPECT_LT(posa::partition::cut_fraction(stat, truth), 1e-4);
  EXPECT_EQ(posa::partition::split(stat, k, posa::partition::SplitMethod::kAverageLinkage), truth);
}

TEST(FactorFit, FewerDirectionsThanBlocksCannotFitThemAll) {
  // K <= r: with r = K - 1 some block's off-diagonal is lost or leaks.
  Rng rng(7);
  const int k = 4;
  const MatrixD t = rank_one_blocks(k, 3, rng);
  double smallest_block = 1e300;
  for (int b = 0; b < k; ++b)
    smallest_block = std::min(smallest_block, offdiag_sq(t.block(3 * b, 3 * b, 3, 3)));
  const auto fit = fit_factor_model(t, k - 1, {.max_alternations = 5000, .tolerance = 1e-14});
  EXPECT_GT(fit.offdiag_error, 0.05);
  // Dropping the weakest block is one feasible fit, so the optimum loses no more.
  EXPECT_LE(fit.offdiag_error * fit.offdiag_error, smallest_block / offdiag_sq(t) + 1e-9);
}

TEST(FactorFit, EachAlternationAndEachDescentStepLowersTheObjective) {
  Rng rng(11);
  const MatrixD a = normal_matrix(15, 15, rng);
  const MatrixD t = a + a.transpose();
  double previous = 1e300;
  for (int it = 1; it <= 12; ++it) {
    const auto fit =
        fit_factor_model(t, 4, {.max_alternations = it, .max_descent_steps = 0, .tolerance = 0});
    EXPECT_EQ(fit.alternations, it);
    EXPECT_LE(fit.offdiag_error, previous + 1e-12) << "after " << it << " alternations";
    previous = fit.offdiag_error;
  }
  for (int steps = 1; steps <= 12; ++steps) {
    const auto fit = fit_factor_model(
        t, 4, {.max_alternations = 12, .max_descent_steps = steps, .tolerance = 0});
    EXPECT_EQ(fit.descent_steps, steps);
    EXPECT_LT(fit.offdiag_error, previous) << "after " << steps << " descent steps";
    previous = fit.offdiag_error;
  }
}

// sum_{i != j} (T_ij - v_i . v_j)^2 written out, apart from the module's matrix form.
double objective_by_entries(const MatrixD& t, const MatrixD& v) {
  double sum = 0;
  for (Index i = 0; i < t.rows(); ++i)
    for (Index j = 0; j < t.cols(); ++j)
      if (i != j) sum += std::pow(t(i, j) - v.row(i).dot(v.row(j)), 2);
  return sum;
}

MatrixD finite_difference_gradient(const MatrixD& t, const MatrixD& v) {
  MatrixD g(v.rows(), v.cols());
  const double h = 1e-6;
  for (Index i = 0; i < v.rows(); ++i)
    for (Index k = 0; k < v.cols(); ++k) {
      MatrixD up = v, down = v;
      up(i, k) += h;
      down(i, k) -= h;
      g(i, k) = (objective_by_entries(t, up) - objective_by_entries(t, down)) / (2 * h);
    }
  return g;
}

TEST(FactorFit, EndsAtALocalMinimumByAnIndependentObjective) {
  Rng rng(13);
  for (int trial = 0; trial < 3; ++trial) {
    // Positive definite targets, as a critic's Hessian is; at rank 3 on
    // 7 x 7 the minimum is degenerate and approached too slowly to test.
    const MatrixD a = normal_matrix(7, 7, rng);
    const MatrixD t = a * a.transpose();
    for (int rank : {1, 2}) {
      const auto fit = fit_factor_model(t, rank, {.max_descent_steps = 20000, .tolerance = 1e-15});
      const double f = objective_by_entries(t, fit.factor);
      EXPECT_NEAR(
          fit.offdiag_error * fit.offdiag_error * objective_by_entries(t, MatrixD::Zero(7, 1)), f,
          1e-9 * (1 + f));
      // Stationary: the gradient is tiny against the gradient at a random start.
      const double start = finite_difference_gradient(t, normal_matrix(7, rank, rng)).norm();
      EXPECT_LT(finite_difference_gradient(t, fit.factor).norm(), 1e-4 * start)
          << "trial " << trial << ", rank " << rank;
      // And a minimum: no small random move lowers the objective.
      for (int probe = 0; probe < 20; ++probe)
        EXPECT_GE(objective_by_entries(t, fit.factor + 1e-3 * normal_matrix(7, rank, rng)),
                  f - 1e-12);
    }
  }
}

TEST(FactorFit, BadInputIsNamed) {
  expect_error([] { fit_factor_model(MatrixD::Zero(3, 4), 1); }, {"not square"});
  MatrixD asym = MatrixD::Identity(3, 3);
  asym(0, 1) = 1.0;
  expect_error([&] { fit_factor_model(asym, 1); }, {"not symmetric"});
  expect_error([] { fit_factor_model(MatrixD::Identity(3, 3), 0); }, {"rank 0", "[1, 3]"});
  expect_error([] { fit_factor_model(MatrixD::Identity(3, 3), 4); }, {"rank 4"});
  expect_error([] { fit_factor_model(MatrixD::Identity(3, 3), 1, {.max_alternations = 0}); },
               {"max_alternations"});
  expect_error([] { fit_factor_model(MatrixD::Identity(3, 3), 1, {.max_descent_steps = -1}); },
               {"max_descent_steps"});
  MatrixD nan = MatrixD::Identity(3, 3);
  nan(1, 1) = std::nan("");
  expect_error([&] { fit_factor_model(nan, 1); }, {"non-finite"});
}

}  // namespace
