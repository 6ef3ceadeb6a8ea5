#include <gtest/gtest.h>

#include "posa/algo/gae.hpp"
#include "posa/core/error.hpp"

namespace posa::algo {
namespace {

// One environment, 5 steps: an episode terminated at t = 1, a new one
// truncated at t = 3, then one still running at the end (bootstrapped from
// the last value). Worked out by hand with gamma = 0.9, lambda = 0.8.
TEST(Gae, HandComputedCaseWithBothKindsOfEpisodeEnd) {
  MatrixD r(1, 5), v(1, 5), fv = MatrixD::Zero(1, 5);
  r << 1.0, 2.0, 0.5, -1.0, 3.0;
  v << 0.2, 0.4, 0.1, 0.3, 0.6;
  fv(0, 3) = 0.7;  // V(final observation) of the truncated episode
  MatrixT<std::uint8_t> term = MatrixT<std::uint8_t>::Zero(1, 5),
                        trunc = MatrixT<std::uint8_t>::Zero(1, 5);
  term(0, 1) = 1;
  trunc(0, 3) = 1;
  VectorD last(1);
  last << 0.9;
  const double g = 0.9, l = 0.8;
  // t=4: delta = 3 + 0.9*0.9 - 0.6 = 3.21; A4 = 3.21
  // t=3: truncated: delta = -1 + 0.9*0.7 - 0.3 = -0.67; A3 = -0.67 (trace cut)
  // t=2: delta = 0.5 + 0.9*0.3 - 0.1 = 0.67; A2 = 0.67 + 0.72*(-0.67) = 0.1876
  // t=1: terminated: delta = 2 - 0.4 = 1.6; A1 = 1.6
  // t=0: delta = 1 + 0.9*0.4 - 0.2 = 1.16; A0 = 1.16 + 0.72*1.6 = 2.312
  const double expected[5] = {2.312, 1.6, 0.1876, -0.67, 3.21};
  MatrixD adv, ret;
  compute_gae({&r, &v, &fv, &term, &trunc, &last}, g, l, adv, ret);
  for (int t = 0; t < 5; ++t) {
    EXPECT_NEAR(adv(0, t), expected[t], 1e-12) << "t=" << t;
    EXPECT_NEAR(ret(0, t), expected[t] + v(0, t), 1e-12) << "t=" << t;
  }
}

TEST(Gae, EnvironmentsAreIndependentAndLambdaOneGivesDiscountedReturns) {
  // Two environments; with lambda = 1 and no episode end, returns are the
  // discounted reward sums bootstrapped with the last value.
  MatrixD r(2, 3), v = MatrixD::Zero(2, 3), fv = MatrixD::Zero(2, 3);
  r << 1, 2, 3, -1, 0, 1;
  v << 5, 6, 7, 0, 0, 0;
  MatrixT<std::uint8_t> none = MatrixT<std::uint8_t>::Zero(2, 3);
  VectorD last(2);
  last << 10, 20;
  MatrixD adv, ret;
  compute_gae({&r, &v, &fv, &none, &none, &last}, 0.5, 1.0, adv, ret);
  EXPECT_NEAR(ret(0, 0), 1 + 0.5 * 2 + 0.25 * 3 + 0.125 * 10, 1e-12);
  EXPECT_NEAR(ret(1, 0), -1 + 0 + 0.25 * 1 + 0.125 * 20, 1e-12);
  EXPECT_NEAR(ret(1, 2), 1 + 0.5 * 20, 1e-12);
  MatrixD wrong(1, 3);
  EXPECT_THROW(compute_gae({&r, &wrong, &fv, &none, &none, &last}, 0.5, 1.0, adv, ret), Error);
}

}  // namespace
}  // namespace posa::algo
