// The shrink coefficients of the baselines (estimator/shrink.hpp): the
// regression against a direct least-squares fit, the per-dim bookkeeping
// across partitions, and in training: one c per block is the one c where
// every block's baseline is the same (stein), it is fitted on the batch
// before the one it is used with, and it survives a checkpoint.
#include <gtest/gtest.h>

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <vector>

#include "error_matchers.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/core/rng.hpp"
#include "posa/estimator/shrink.hpp"
#include "posa/io/checkpoint.hpp"
#include "small_spec.hpp"

namespace posa::estimator {
namespace {

// The slope of y on x with an intercept, by the normal equations of the
// design [1 x] solved by Eigen's QR: an independent route to the same number.
double least_squares_slope(const VectorD& y, const VectorD& x) {
  MatrixD design(x.size(), 2);
  design.col(0).setOnes();
  design.col(1) = x;
  return design.colPivHouseholderQr().solve(y)[1];
}

TEST(Shrink, CoefficientIsTheClippedLeastSquaresSlope) {
  Rng rng(5, 0);
  const Index n = 4000;
  VectorD x(n), noise(n);
  for (Index i = 0; i < n; ++i) {
    x[i] = rng.normal();
    noise[i] = rng.normal();
  }
  Matrix rows(3, n);
  rows.row(0) = x.transpose().cast<Scalar>();
  rows.row(1) = (2.0 * x).transpose().cast<Scalar>();
  rows.row(2) = (-x).transpose().cast<Scalar>();
  const VectorD y = 0.6 * x + noise;
  MatrixD sums(5, 4);
  sums.col(3).setConstant(-7.0);  // beyond K: untouched
  regression_sums(y.cast<Scalar>(), rows, sums);
  const VectorD yf = y.cast<Scalar>().cast<double>();
  for (Index k = 0; k < 3; ++k) {
    const double slope = least_squares_slope(yf, rows.row(k).transpose().cast<double>());
    EXPECT_NEAR(shrink_coefficient(sums.col(k)), std::clamp(slope, 0.0, 1.0), 1e-9) << k;
  }
  EXPECT_NEAR(shrink_coefficient(sums.col(0)), 0.6, 0.05);
  EXPECT_NEAR(shrink_coefficient(sums.col(1)), 0.3, 0.03);  // half the slope of row 0
  EXPECT_EQ(shrink_coefficient(sums.col(2)), 0.0);          // negative slope: clipped to 0
  EXPECT_EQ(sums(0, 3), -7.0);
  // A slope above 1 is clipped to 1; a constant predictor gets 0.
  Matrix half = 0.25 * rows.topRows(1);
  regression_sums(y.cast<Scalar>(), half, sums);
  EXPECT_EQ(shrink_coefficient(sums.col(0)), 1.0);
  Matrix flat = Matrix::Constant(1, n, 3.0f);
  regression_sums(y.cast<Scalar>(), flat, sums);
  EXPECT_EQ(shrink_coefficient(sums.col(0)), 0.0);
  testing::expect_error([&] { regression_sums(y.head(10).cast<Scalar>(), rows, sums); },
                        {"disagree in size"});
}

TEST(Shrink, PerDimScalesCarryOverAChangeOfPartition) {
  const Partition fine(4, {{0, 2}, {1}, {3}});
  VectorD block(4), dims = VectorD::Zero(4);
  block << 0.2, 0.5, 0.9, -1.0;  // the last entry is beyond K
  spread_to_dims(fine, block, dims);
  EXPECT_EQ(dims, (VectorD(4) << 0.2, 0.5, 0.2, 0.9).finished());
  // Merging blocks {0,2} and {3}: the mean of the three dims' c.
  const Partition merged(4, {{0, 2, 3}, {1}});
  VectorD out = VectorD::Constant(4, -1.0);
  block_scales(merged, dims, out);
  EXPECT_NEAR(out[0], (0.2 + 0.2 + 0.9) / 3, 1e-15);
  EXPECT_EQ(out[1], 0.5);
  EXPECT_EQ(out[2], -1.0);  // untouched
  // The baselines of block k and (stein) the rows of its dims, times c_k.
  Matrix b = Matrix::Ones(2, 3), g = Matrix::Ones(4, 3);
  scale_baselines(merged, out, b, &g);
  EXPECT_FLOAT_EQ(b(0, 1), static_cast<float>(out[0]));
  EXPECT_FLOAT_EQ(b(1, 2), 0.5f);
  for (int d : {0, 2, 3}) EXPECT_FLOAT_EQ(g(d, 0), static_cast<float>(out[0]));
  EXPECT_FLOAT_EQ(g(1, 0), 0.5f);
  Matrix wrong = Matrix::Ones(3, 3);
  testing::expect_error([&] { scale_baselines(merged, out, wrong, nullptr); },
                        {"disagree in size"});
}

}  // namespace
}  // namespace posa::estimator

namespace posa::algo {
namespace {

RunSpec shrink_spec(const char* preset, const char* subspaces, int iterations) {
  RunSpec c = testing::small_spec("Quadratic-m6-k2:horizon=50", preset, iterations);
  c.threads = 2;
  c.seed = 11;
  set_setting(c, "subspaces", subspaces);
  return c;
}

// stein's baselines are Q(s, a) in every block, so each block's
// regression is the one regression of critic_shrink: the runs are the same.
TEST(ShrinkBlocks, IsTheOneShrinkWhereEveryBlockHasTheSameBaseline) {
  RunSpec one = shrink_spec("asdg", "2", 5);
  set_setting(one, "baseline", "stein");
  RunSpec per_block = one;
  per_block.critic_shrink_blocks = true;
  Trainer a(one), b(per_block);
  while (!a.done()) {
    const IterationStats sa = a.iterate(), sb = b.iterate();
    EXPECT_NEAR(sa.baseline_scale, sb.baseline_scale, 1e-12) << sa.iteration;
  }
  EXPECT_TRUE(a.policy().params() == b.policy().params());
}

// rb: each block's c is its own, fitted on the previous batch (0 in the
// first iteration, so the first update is the one without baselines), in
// [0, 1], one value over each block's dims; a resumed run is the same run.
TEST(ShrinkBlocks, EachBlockGetsItsOwnCoefficientFromThePreviousBatch) {
  RunSpec c = shrink_spec("asdg", "true", 6);
  c.critic_shrink_blocks = true;
  RunSpec none = c;
  set_setting(none, "baseline", "none");
  none.critic_shrink_blocks = false;
  Trainer t(c), plain(none);
  EXPECT_EQ(t.iterate().baseline_scale, 0.0);
  plain.iterate();
  EXPECT_TRUE(t.policy().params() == plain.policy().params());

  Trainer straight(c);
  std::vector<double> scales;
  while (!straight.done()) scales.push_back(straight.iterate().baseline_scale);
  for (double s : scales) {
    EXPECT_GE(s, 0.0);
    EXPECT_LE(s, 1.0);
  }
  EXPECT_GT(*std::max_element(scales.begin(), scales.end()), 0.0);

  Trainer first(c);
  for (int i = 0; i < 3; ++i) first.iterate();
  auto resumed = Trainer::from_checkpoint(
      io::Checkpoint::decode(first.checkpoint().encode(), "test checkpoint"));
  for (size_t i = 3; i < scales.size(); ++i)
    EXPECT_EQ(resumed->iterate().baseline_scale, scales[i]);
  EXPECT_TRUE(resumed->policy().params() == straight.policy().params());
}

TEST(ShrinkBlocks, NeedsTheShrink) {
  RunSpec c = shrink_spec("asdg", "2", 1);
  c.critic_shrink = false;
  c.critic_shrink_blocks = true;
  testing::expect_error([&] { c.validate(); }, {"critic_shrink_blocks needs critic_shrink"});
}

}  // namespace
}  // namespace posa::algo
