// Tests of posa/nn: Mlp forward/backward against finite differences, float
// against double, orthogonal initialisation, Adam, gradient clipping and
// Mlp serialisation.

#include <gtest/gtest.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <ostream>
#include <string>
#include <tuple>
#include <vector>

#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/io/bytes.hpp"
#include "posa/nn/adam.hpp"
#include "posa/nn/init.hpp"
#include "posa/nn/mlp.hpp"

namespace posa::nn {
namespace {

using MlpD = MlpT<double>;
using MlpF = MlpT<float>;

MatrixD random_matrix(Index rows, Index cols, Rng& rng, double scale = 1.0) {
  MatrixD m(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) m(i, j) = scale * rng.normal();
  return m;
}

// Weights ~ N(0, 1/fan_in) and biases ~ N(0, 0.1^2): unit-scale
// pre-activations, so tanh is neither linear nor saturated and about half of
// the ReLUs are dead.
VectorD random_params(const MlpD& net, Rng& rng) {
  VectorD p(net.num_params());
  for (Index l = 0; l < net.num_layers(); ++l) {
    const Index in = net.layer_sizes()[static_cast<size_t>(l)];
    const Index out = net.layer_sizes()[static_cast<size_t>(l) + 1];
    net.weight(p.data(), l) = random_matrix(out, in, rng, 1.0 / std::sqrt(double(in)));
    net.bias(p.data(), l) = random_matrix(out, 1, rng, 0.1);
  }
  return p;
}

// The pre-activations of every hidden layer, recomputed independently of
// the network's own forward pass.
std::vector<MatrixD> hidden_preactivations(const MlpD& net, const double* p, const MatrixD& x) {
  std::vector<MatrixD> z;
  MatrixD a = x;
  for (Index l = 0; l + 1 < net.num_layers(); ++l) {
    MatrixD zl = net.weight(p, l) * a;
    zl.colwise() += net.bias(p, l);
    a = net.activation() == Activation::kTanh ? MatrixD(zl.array().tanh())
                                              : MatrixD(zl.array().max(0.0));
    z.push_back(std::move(zl));
  }
  return z;
}

double loss(const MlpD& net, const double* p, const MatrixD& x, const MatrixD& r) {
  MlpD::Cache cache;
  return (r.array() * net.forward(p, x, cache).array()).sum();
}

struct Shape {
  Index in;
  std::vector<Index> hidden;
  Index out;
};

std::string shape_name(const Shape& s) {
  std::string name = std::to_string(s.in);
  for (Index h : s.hidden) {
    name += 'x';
    name += std::to_string(h);
  }
  name += 'x';
  name += std::to_string(s.out);
  return name;
}

void PrintTo(const Shape& s, std::ostream* os) {
  *os << shape_name(s);
}

using GradCase = std::tuple<Shape, Index, Activation>;

class MlpGradient : public ::testing::TestWithParam<GradCase> {};

// Central differences with h = 1e-6 have truncation error O(h^2 |f'''|) ~
// 1e-12 and rounding error ~ eps |loss| / h ~ 1e-9 here, so a relative
// tolerance of 1e-6 (with an absolute floor of 1e-8 for components that are
// nearly zero) leaves a wide margin while any real mistake in a backward
// formula shows up at the 1e-2 level or worse.
//
// ReLU is not differentiable at 0: if a pre-activation lay within h * |dz/dp|
// of zero, the difference quotient would straddle the kink and disagree with
// the one-sided analytic derivative. We therefore redraw the inputs until no
// hidden pre-activation is within 1e-4 of zero, which is far more than the
// perturbation h = 1e-6 can move it.
TEST_P(MlpGradient, MatchesCentralFiniteDifferences) {
  const auto& [shape, batch, activation] = GetParam();
  const MlpD net(shape.in, shape.hidden, shape.out, activation);
  Rng rng(1234 + static_cast<std::uint64_t>(batch), static_cast<std::uint64_t>(shape.in));
  VectorD p = random_params(net, rng);
  const MatrixD r = random_matrix(shape.out, batch, rng);
  MatrixD x;
  bool kink_free = false;
  for (int attempt = 0; attempt < 100 && !kink_free; ++attempt) {
    x = random_matrix(shape.in, batch, rng);
    kink_free = true;
    for (const MatrixD& z : hidden_preactivations(net, p.data(), x))
      if (z.size() > 0 && z.cwiseAbs().minCoeff() < 1e-4) kink_free = false;
  }
  ASSERT_TRUE(kink_free);
  if (activation == Activation::kRelu && !shape.hidden.empty()) {
    // The test must exercise the ReLU mask: some units must be dead.
    const auto z = hidden_preactivations(net, p.data(), x);
    ASSERT_LT(z.front().minCoeff(), 0.0);
  }

  MlpD::Cache cache;
  const MatrixD out = net.forward(p.data(), x, cache);
  ASSERT_EQ(out.rows(), shape.out);
  ASSERT_EQ(out.cols(), batch);
  VectorD grad = VectorD::Zero(net.num_params());
  MatrixD grad_x;
  net.backward(p.data(), x, cache, r, grad.data(), &grad_x);
  ASSERT_EQ(grad_x.rows(), shape.in);
  ASSERT_EQ(grad_x.cols(), batch);
  ASSERT_GT(grad.cwiseAbs().maxCoeff(), 1e-3);

  const double h = 1e-6;
  auto tolerance = [](double numeric) { return 1e-6 * std::abs(numeric) + 1e-8; };
  // All parameters of small networks; a fixed random sample (plus the first
  // and last entry of every weight and bias) of large ones, to stay fast.
  std::vector<Index> indices;
  if (net.num_params() <= 400) {
    for (Index i = 0; i < net.num_params(); ++i) indices.push_back(i);
  } else {
    for (Index l = 0; l < net.num_layers(); ++l) {
      const double* w = net.weight(p.data(), l).data();
      const double* b = net.bias(p.data(), l).data();
      const auto in = net.layer_sizes()[static_cast<size_t>(l)];
      const auto o = net.layer_sizes()[static_cast<size_t>(l) + 1];
      indices.push_back(w - p.data());
      indices.push_back(w - p.data() + in * o - 1);
      indices.push_back(b - p.data());
      indices.push_back(b - p.data() + o - 1);
    }
    for (int k = 0; k < 300; ++k)
      indices.push_back(
          static_cast<Index>(rng.below(static_cast<std::uint64_t>(net.num_params()))));
  }
  for (Index i : indices) {
    VectorD pp = p, pm = p;
    pp[i] += h;
    pm[i] -= h;
    const double numeric = (loss(net, pp.data(), x, r) - loss(net, pm.data(), x, r)) / (2 * h);
    EXPECT_NEAR(grad[i], numeric, tolerance(numeric)) << "parameter " << i;
  }
  for (Index j = 0; j < batch; ++j) {
    for (Index i = 0; i < shape.in; ++i) {
      MatrixD xp = x, xm = x;
      xp(i, j) += h;
      xm(i, j) -= h;
      const double numeric = (loss(net, p.data(), xp, r) - loss(net, p.data(), xm, r)) / (2 * h);
      EXPECT_NEAR(grad_x(i, j), numeric, tolerance(numeric)) << "input (" << i << ", " << j << ")";
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, MlpGradient,
    ::testing::Combine(::testing::Values(Shape{3, {}, 2}, Shape{5, {7}, 3}, Shape{11, {64, 64}, 3},
                                         Shape{4, {8, 6, 5}, 2}),
                       ::testing::Values(Index{1}, Index{3}, Index{17}),
                       ::testing::Values(Activation::kTanh, Activation::kRelu)),
    [](const ::testing::TestParamInfo<GradCase>& info) {
      return shape_name(std::get<0>(info.param)) + "_batch" +
             std::to_string(std::get<1>(info.param)) + "_" +
             activation_name(std::get<2>(info.param));
    });

TEST(Mlp, BackwardAddsToTheGradientBuffer) {
  for (Activation act : {Activation::kTanh, Activation::kRelu}) {
    const MlpD net(4, {8, 6}, 3, act);
    Rng rng(7);
    const VectorD p = random_params(net, rng);
    const MatrixD x = random_matrix(4, 5, rng);
    const MatrixD r = random_matrix(3, 5, rng);
    MlpD::Cache cache;
    net.forward(p.data(), x, cache);
    VectorD once = VectorD::Zero(net.num_params());
    net.backward(p.data(), x, cache, r, once.data());
    ASSERT_GT(once.norm(), 0.0);

    VectorD twice = VectorD::Zero(net.num_params());
    net.backward(p.data(), x, cache, r, twice.data());
    net.backward(p.data(), x, cache, r, twice.data());
    EXPECT_LT((twice - 2 * once).cwiseAbs().maxCoeff(), 1e-12 * once.cwiseAbs().maxCoeff());

    const VectorD start = random_matrix(net.num_params(), 1, rng);
    VectorD acc = start;
    net.backward(p.data(), x, cache, r, acc.data());
    EXPECT_LT((acc - start - once).cwiseAbs().maxCoeff(),
              1e-12 * (1 + start.cwiseAbs().maxCoeff()));
  }
}

TEST(Mlp, CacheReusedAcrossBatchSizesGivesFreshResults) {
  const MlpD net(5, {7}, 3);
  Rng rng(3);
  const VectorD p = random_params(net, rng);
  const MatrixD big = random_matrix(5, 17, rng);
  const MatrixD small = random_matrix(5, 2, rng);
  MlpD::Cache reused, fresh;
  net.forward(p.data(), big, reused);
  const MatrixD a = net.forward(p.data(), small, reused);
  const MatrixD b = net.forward(p.data(), small, fresh);
  ASSERT_EQ(a.cols(), 2);
  EXPECT_EQ(a, b);
  // Column j of a batch depends only on sample j.
  const MatrixD first = net.forward(p.data(), big.leftCols(1), fresh);
  EXPECT_LT((first - net.forward(p.data(), big, reused).leftCols(1)).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Mlp, ParameterLayoutIsWeightThenBiasPerLayer) {
  const MlpD net(4, {8, 6, 5}, 2);
  EXPECT_EQ(net.num_layers(), 4);
  EXPECT_EQ(net.num_params(), (4 * 8 + 8) + (8 * 6 + 6) + (6 * 5 + 5) + (5 * 2 + 2));
  EXPECT_EQ(net.input_size(), 4);
  EXPECT_EQ(net.output_size(), 2);
  VectorD p = VectorD::Zero(net.num_params());
  const double* base = p.data();
  EXPECT_EQ(net.weight(base, 0).data(), base);
  EXPECT_EQ(net.bias(base, 0).data(), base + 32);
  EXPECT_EQ(net.weight(base, 1).data(), base + 40);
  EXPECT_EQ(net.weight(base, 3).rows(), 2);
  EXPECT_EQ(net.weight(base, 3).cols(), 5);
  EXPECT_EQ(net.bias(base, 3).data() + 2, base + net.num_params());
  // A pure bias network: the output is the last bias whatever the input.
  net.bias(p.data(), 3) << 0.25, -0.5;
  MlpD::Cache cache;
  const MatrixD out = net.forward(p.data(), MatrixD::Ones(4, 3), cache);
  EXPECT_EQ(out, (MatrixD(2, 3) << 0.25, 0.25, 0.25, -0.5, -0.5, -0.5).finished());
}

// Float agrees with double to a relative 1e-4 of each result's magnitude:
// float's unit roundoff is 6e-8 and each layer's dot products (length <= 64)
// and tanh add at most about 64 * 6e-8 = 4e-6 relative error in the worst
// case, so three layers stay well below 1e-4, while a genuine difference
// between the two instantiations would be of order one.
TEST(Mlp, FloatAgreesWithDouble) {
  for (Activation act : {Activation::kTanh, Activation::kRelu}) {
    const MlpD netd(11, {64, 64}, 3, act);
    const MlpF netf(11, {64, 64}, 3, act);
    ASSERT_EQ(netd.num_params(), netf.num_params());
    Rng rng(11);
    const VectorT<float> pf = random_params(netd, rng).cast<float>();
    const VectorD pd = pf.cast<double>();  // the float parameters, exactly
    const MatrixD x = random_matrix(11, 17, rng);
    const MatrixD r = random_matrix(3, 17, rng);
    const MatrixD xr = x.cast<float>().cast<double>();  // the float input, exactly

    MlpD::Cache cd;
    MlpF::Cache cf;
    const MatrixD outd = netd.forward(pd.data(), xr, cd);
    const MatrixT<float> outf = netf.forward(pf.data(), x.cast<float>(), cf);
    auto close = [](const MatrixD& d, const MatrixD& f, const char* what) {
      ASSERT_EQ(d.rows(), f.rows());
      ASSERT_EQ(d.cols(), f.cols());
      const double scale = d.cwiseAbs().maxCoeff();
      ASSERT_GT(scale, 0.0) << what;
      EXPECT_LT((d - f).cwiseAbs().maxCoeff(), 1e-4 * scale) << what;
    };
    close(outd, outf.cast<double>(), "output");

    VectorD gd = VectorD::Zero(netd.num_params());
    VectorT<float> gf = VectorT<float>::Zero(netf.num_params());
    MatrixD gxd;
    MatrixT<float> gxf;
    netd.backward(pd.data(), xr, cd, r, gd.data(), &gxd);
    netf.backward(pf.data(), x.cast<float>(), cf, r.cast<float>(), gf.data(), &gxf);
    for (Index l = 0; l < netd.num_layers(); ++l) {
      close(netd.weight(gd.data(), l), netf.weight(gf.data(), l).cast<double>(), "weight gradient");
      close(netd.bias(gd.data(), l), netf.bias(gf.data(), l).cast<double>(), "bias gradient");
    }
    close(gxd, gxf.cast<double>(), "input gradient");
  }
}

// A mask that keeps `share` of each weight (at least one a row), the
// biases whole.
VectorD random_mask(const MlpD& net, double share, Rng& rng) {
  VectorD mask = VectorD::Ones(net.num_params());
  for (Index l = 0; l < net.num_layers(); ++l) {
    auto w = net.weight(mask.data(), l);
    for (Index i = 0; i < w.rows(); ++i) {
      for (Index j = 0; j < w.cols(); ++j) w(i, j) = rng.uniform() < share ? 1.0 : 0.0;
      w(i, static_cast<Index>(rng.below(static_cast<std::uint64_t>(w.cols())))) = 1.0;
    }
  }
  return mask;
}

// A masked network's sparse layers against the dense products of the same
// (masked) weights: the same output, the same gradients where the mask
// keeps a weight, none where it drops one, and the same input gradient;
// a layer that keeps more than kSparseShare stays dense.
TEST(MlpMask, SparseLayersComputeTheDenseMaskedNetwork) {
  for (Activation act : {Activation::kTanh, Activation::kRelu}) {
    const MlpD dense(100, {64, 96}, 24, act);
    MlpD masked = dense;
    Rng rng(71);
    VectorD mask = random_mask(dense, 0.005, rng);
    masked.weight(mask.data(), 1).setOnes();  // layer 1 keeps every weight: dense
    masked.use_mask(mask);
    EXPECT_TRUE(masked.sparse(0));
    EXPECT_FALSE(masked.sparse(1));
    EXPECT_TRUE(masked.sparse(2));
    const VectorD p = random_params(dense, rng).cwiseProduct(mask);
    const MatrixD x = random_matrix(100, 19, rng);
    const MatrixD r = random_matrix(24, 19, rng);
    MlpD::Cache cd, cm;
    const MatrixD out_dense = dense.forward(p.data(), x, cd);
    const MatrixD out_masked = masked.forward(p.data(), x, cm);
    EXPECT_LT((out_dense - out_masked).cwiseAbs().maxCoeff(), 1e-12);
    VectorD gd = VectorD::Zero(dense.num_params()), gm = VectorD::Constant(dense.num_params(), 0.5);
    MatrixD gxd, gxm;
    dense.backward(p.data(), x, cd, r, gd.data(), &gxd);
    masked.backward(p.data(), x, cm, r, gm.data(), &gxm);
    gm.array() -= 0.5;  // backward adds to the buffer
    int dropped = 0;
    for (Index i = 0; i < dense.num_params(); ++i) {
      if (mask[i] == 0.0) {
        EXPECT_EQ(gm[i], 0.0) << i;
        dropped += std::abs(gd[i]) > 1e-6 ? 1 : 0;
      } else {
        EXPECT_NEAR(gm[i], gd[i], 1e-12 * (1.0 + std::abs(gd[i]))) << i;
      }
    }
    EXPECT_GT(dropped, 5000);  // the dense products do move the dropped weights
    EXPECT_LT((gxd - gxm).cwiseAbs().maxCoeff(), 1e-12);
  }
}

// The sparse layers' gradients against central finite differences of the
// masked network itself, kept weights, biases and inputs.
TEST(MlpMask, SparseGradientMatchesFiniteDifferences) {
  MlpD net(60, {60, 60}, 10, Activation::kTanh);
  Rng rng(72);
  const VectorD mask = random_mask(net, 0.005, rng);
  net.use_mask(mask);
  for (Index l = 0; l < net.num_layers(); ++l) ASSERT_TRUE(net.sparse(l)) << l;
  const VectorD p = random_params(net, rng).cwiseProduct(mask);
  const MatrixD x = random_matrix(60, 5, rng), r = random_matrix(10, 5, rng);
  MlpD::Cache cache;
  net.forward(p.data(), x, cache);
  VectorD grad = VectorD::Zero(net.num_params());
  MatrixD grad_x;
  net.backward(p.data(), x, cache, r, grad.data(), &grad_x);
  const double h = 1e-6;
  int checked = 0;
  for (Index i = 0; i < net.num_params(); ++i) {
    if (mask[i] == 0.0) continue;
    VectorD pp = p, pm = p;
    pp[i] += h;
    pm[i] -= h;
    const double numeric = (loss(net, pp.data(), x, r) - loss(net, pm.data(), x, r)) / (2 * h);
    EXPECT_NEAR(grad[i], numeric, 1e-6 * std::abs(numeric) + 1e-8) << "parameter " << i;
    ++checked;
  }
  EXPECT_GT(checked, 200);
  for (Index j = 0; j < x.cols(); ++j) {
    for (Index i = 0; i < x.rows(); ++i) {
      MatrixD xp = x, xm = x;
      xp(i, j) += h;
      xm(i, j) -= h;
      const double numeric = (loss(net, p.data(), xp, r) - loss(net, p.data(), xm, r)) / (2 * h);
      EXPECT_NEAR(grad_x(i, j), numeric, 1e-6 * std::abs(numeric) + 1e-8) << i << ", " << j;
    }
  }
}

TEST(MlpMask, DenseMasksAndWrongSizes) {
  MlpD net(6, {5}, 3);
  net.use_mask(VectorD::Ones(net.num_params()));
  EXPECT_FALSE(net.sparse(0));
  EXPECT_FALSE(net.sparse(1));
  try {
    net.use_mask(VectorD::Ones(net.num_params() - 1));
    ADD_FAILURE() << "a mask of the wrong size was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("network mask has 52 values, expected 53"),
              std::string::npos)
        << e.what();
  }
}

// From the first layer's pre-activation, as a caller forms it: the same
// output as the whole forward pass, for a single affine layer too.
TEST(Mlp, ForwardFromThePreActivationIsTheForwardPass) {
  for (const std::vector<Index>& hidden :
       {std::vector<Index>{}, std::vector<Index>{7}, std::vector<Index>{7, 6}})
    for (Activation a : {Activation::kTanh, Activation::kRelu}) {
      const MlpD net(5, hidden, 3, a);
      Rng rng(17);
      const VectorD p = random_params(net, rng);
      const MatrixD x = random_matrix(5, 4, rng);
      MlpD::Cache cache, from_pre;
      const MatrixD out = net.forward(p.data(), x, cache);
      MatrixD pre = net.weight(p.data(), 0) * x;
      pre.colwise() += net.bias(p.data(), 0);
      EXPECT_LT(
          (net.forward_from_pre_activation(p.data(), pre, from_pre) - out).cwiseAbs().maxCoeff(),
          1e-14)
          << hidden.size() << " hidden layers";
    }
  const MlpD net(5, {7}, 3);
  const VectorD p = VectorD::Zero(net.num_params());
  MlpD::Cache cache;
  EXPECT_THROW(net.forward_from_pre_activation(p.data(), MatrixD::Zero(6, 2), cache), Error);
}

TEST(Mlp, ForwardRejectsWrongInputRows) {
  const MlpD net(5, {7}, 3);
  const VectorD p = VectorD::Zero(net.num_params());
  MlpD::Cache cache;
  try {
    net.forward(p.data(), MatrixD::Zero(4, 2), cache);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("4 rows, expected 5"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(net.forward(p.data(), MatrixD::Zero(5, 2), cache));
}

TEST(Mlp, BackwardRejectsMismatchedShapes) {
  const MlpD net(5, {7}, 3);
  const VectorD p = VectorD::Zero(net.num_params());
  VectorD g = VectorD::Zero(net.num_params());
  MlpD::Cache cache;
  const MatrixD x = MatrixD::Zero(5, 2);
  EXPECT_THROW(net.backward(p.data(), x, cache, MatrixD::Zero(3, 2), g.data()), Error);
  net.forward(p.data(), x, cache);
  EXPECT_THROW(net.backward(p.data(), x, cache, MatrixD::Zero(2, 2), g.data()), Error);
  EXPECT_THROW(net.backward(p.data(), MatrixD::Zero(5, 3), cache, MatrixD::Zero(3, 3), g.data()),
               Error);
  EXPECT_NO_THROW(net.backward(p.data(), x, cache, MatrixD::Zero(3, 2), g.data()));
}

TEST(Mlp, ConstructorRejectsNonPositiveSizes) {
  EXPECT_THROW(MlpD(0, {4}, 2), Error);
  EXPECT_THROW(MlpD(3, {4}, 0), Error);
  EXPECT_THROW(MlpD(3, {4, 0}, 2), Error);
  EXPECT_NO_THROW(MlpD(3, {4}, 2));
}

// --- orthogonal initialisation ------------------------------------------

// W W^T (rows <= cols) or W^T W (rows > cols): the Gram matrix of the
// orthonormal family.
MatrixD gram(const MatrixD& w) {
  return w.rows() <= w.cols() ? MatrixD(w * w.transpose()) : MatrixD(w.transpose() * w);
}

TEST(Orthogonal, RowsOrColumnsAreOrthonormalTimesGain) {
  const std::vector<std::pair<Index, Index>> shapes = {{5, 5}, {8, 3},   {3, 8}, {1, 7},
                                                       {7, 1}, {64, 11}, {3, 64}};
  for (const auto& [rows, cols] : shapes) {
    for (double gain : {1.0, std::numbers::sqrt2, 0.01}) {
      Rng rng(5);
      const MatrixD w = orthogonal(rows, cols, gain, rng);
      ASSERT_EQ(w.rows(), rows);
      ASSERT_EQ(w.cols(), cols);
      const Index k = std::min(rows, cols);
      const MatrixD expected = gain * gain * MatrixD::Identity(k, k);
      EXPECT_LT((gram(w) - expected).cwiseAbs().maxCoeff(), 1e-10)
          << rows << "x" << cols << " gain " << gain;
    }
  }
}

// With the signs of R's diagonal folded into Q, the factorisation G = Q R of
// the Gaussian draw is the unique one with positive diag(R) (Gram-Schmidt),
// which is what makes Q Haar-distributed. The draw is reproduced here from
// the same seed: a big x small matrix filled column by column.
TEST(Orthogonal, IsTheGramSchmidtFactorOfTheGaussianDraw) {
  for (const auto& [rows, cols] : std::vector<std::pair<Index, Index>>{{6, 4}, {4, 6}, {5, 5}}) {
    Rng rng(77), replay(77);
    const MatrixD w = orthogonal(rows, cols, 1.0, rng);
    const MatrixD g = random_matrix(std::max(rows, cols), std::min(rows, cols), replay);
    const MatrixD q = rows >= cols ? w : MatrixD(w.transpose());
    const MatrixD r = q.transpose() * g;
    for (Index j = 0; j < r.cols(); ++j) {
      EXPECT_GT(r(j, j), 0.0) << rows << "x" << cols << " column " << j;
      for (Index i = j + 1; i < r.rows(); ++i) EXPECT_NEAR(r(i, j), 0.0, 1e-10);
    }
    EXPECT_LT((q * r - g).cwiseAbs().maxCoeff(), 1e-10);
  }
}

TEST(Orthogonal, SignsAreNotBiased) {
  // Haar-distributed 1x1 "matrices" are +1 and -1 with equal probability.
  Rng rng(9);
  int positive = 0;
  const int n = 400;
  for (int i = 0; i < n; ++i) positive += orthogonal(1, 1, 1.0, rng)(0, 0) > 0;
  // Binomial(400, 1/2) has sigma 10; allow 5 sigma.
  EXPECT_NEAR(positive, n / 2, 50);
}

TEST(Orthogonal, MlpInitUsesPpoGains) {
  const double sqrt2 = std::numbers::sqrt2;
  const MlpD net(11, {64, 64}, 3, Activation::kTanh);
  Rng rng(21);
  VectorD p = VectorD::Constant(net.num_params(), 7.0);
  net.init_orthogonal(p.data(), rng, sqrt2, 0.01);
  for (Index l = 0; l < net.num_layers(); ++l) {
    EXPECT_EQ(net.bias(p.data(), l), VectorD::Zero(net.bias(p.data(), l).size())) << "layer " << l;
    const MatrixD w = net.weight(p.data(), l);
    const double gain = l + 1 == net.num_layers() ? 0.01 : sqrt2;
    const Index k = std::min(w.rows(), w.cols());
    EXPECT_LT((gram(w) - gain * gain * MatrixD::Identity(k, k)).cwiseAbs().maxCoeff(), 1e-10)
        << "layer " << l;
    // Equivalently, all singular values equal the gain.
    const VectorD sv = w.jacobiSvd().singularValues();
    EXPECT_NEAR(sv.maxCoeff(), gain, 1e-10 * gain);
    EXPECT_NEAR(sv.minCoeff(), gain, 1e-10 * gain);
  }

  // Deterministic per seed, different across seeds.
  VectorD again(net.num_params()), other(net.num_params());
  Rng same(21), different(22);
  net.init_orthogonal(again.data(), same, sqrt2, 0.01);
  net.init_orthogonal(other.data(), different, sqrt2, 0.01);
  EXPECT_EQ(again, p);
  EXPECT_GT((other - p).cwiseAbs().maxCoeff(), 1e-3);

  // The float network gets the same weights rounded to float.
  const MlpF netf(11, {64, 64}, 3, Activation::kTanh);
  VectorT<float> pf(netf.num_params());
  Rng samef(21);
  netf.init_orthogonal(pf.data(), samef, std::sqrt(2.0f), 0.01f);
  EXPECT_LT((pf.cast<double>() - p).cwiseAbs().maxCoeff(), 1e-6);
}

// --- Adam ----------------------------------------------------------------

// Adam written out in double, textbook form (Kingma & Ba, Algorithm 1, with
// the PyTorch placement of epsilon outside the square root of v_hat).
struct ReferenceAdam {
  double beta1 = 0.9, beta2 = 0.999, eps = 1e-5, weight_decay = 0.0;
  VectorD m, v;
  int t = 0;
  void step(VectorD& p, const VectorD& grad, double lr) {
    if (m.size() == 0) m = v = VectorD::Zero(p.size());
    ++t;
    for (Index i = 0; i < p.size(); ++i) {
      const double g = grad[i] + weight_decay * p[i];
      m[i] = beta1 * m[i] + (1 - beta1) * g;
      v[i] = beta2 * v[i] + (1 - beta2) * g * g;
      const double m_hat = m[i] / (1 - std::pow(beta1, t));
      const double v_hat = v[i] / (1 - std::pow(beta2, t));
      p[i] -= lr * m_hat / (std::sqrt(v_hat) + eps);
    }
  }
};

// Parameters and gradients: the third component's gradients are so small
// (1e-4) that epsilon = 1e-5 changes its steps by about 10%, so a wrong
// default epsilon cannot pass.
const VectorD kP0 = (VectorD(4) << 0.5, -1.0, 2.0, 0.0).finished();
const std::vector<VectorD> kGrads = {(VectorD(4) << 0.3, -2.0, 1e-4, 0.0).finished(),
                                     (VectorD(4) << -0.1, -1.0, 2e-4, 0.5).finished(),
                                     (VectorD(4) << 0.2, 0.5, -1e-4, -0.5).finished()};

// Adam computes in float: the parameters (magnitude <= 2) carry a few float
// ulps (2.4e-7 at 2) of rounding per step, so 2e-6 absolute is a float
// tolerance; the quantities tested differ by at least 1e-4 under any mistake.
constexpr double kFloatTol = 2e-6;

TEST(Adam, FirstThreeStepsMatchHandComputation) {
  const double lr = 0.01;
  // Step 1 by hand: m_hat = g and v_hat = g^2, so the step is lr g / (|g| + eps).
  VectorD expected1 = kP0;
  for (Index i = 0; i < 4; ++i) expected1[i] -= lr * kGrads[0][i] / (std::abs(kGrads[0][i]) + 1e-5);

  Adam adam(4);
  EXPECT_EQ(adam.steps(), 0);
  EXPECT_EQ(adam.config().epsilon, 1e-5);
  Vector p = kP0.cast<Scalar>();
  ReferenceAdam ref;
  VectorD pr = kP0;
  for (int t = 0; t < 3; ++t) {
    adam.step(p, kGrads[static_cast<size_t>(t)].cast<Scalar>(), lr);
    ref.step(pr, kGrads[static_cast<size_t>(t)], lr);
    EXPECT_EQ(adam.steps(), t + 1);
    if (t == 0) {
      for (Index i = 0; i < 4; ++i) EXPECT_NEAR(p[i], expected1[i], kFloatTol) << i;
      EXPECT_NEAR(p[2], 2.0 - lr / 1.1, kFloatTol);  // 1e-4 / (1e-4 + 1e-5)
      EXPECT_EQ(p[3], 0.0f);                         // zero gradient, zero step
    }
    for (Index i = 0; i < 4; ++i) {
      EXPECT_NEAR(p[i], pr[i], kFloatTol) << "step " << t + 1 << " component " << i;
      EXPECT_NEAR(adam.first_moment()[i], ref.m[i], 1e-6 * (1 + std::abs(ref.m[i])));
      EXPECT_NEAR(adam.second_moment()[i], ref.v[i], 1e-6 * (1e-6 + std::abs(ref.v[i])));
    }
  }
  // The parameters moved by roughly lr per step against the gradient sign.
  EXPECT_LT(p[0], 0.5 - 0.005);
  EXPECT_GT(p[1], -1.0 + 0.02);
}

TEST(Adam, LongVectorsMatchTheReferenceInEveryChunk) {
  // 2,500 parameters: the step runs in chunks of 1,024, the last partial,
  // and every entry must take the reference's step, with weight decay.
  Rng rng(17);
  const Index n = 2500;
  AdamConfig config;
  config.weight_decay = 0.01;
  Adam adam(n, config);
  ReferenceAdam ref;
  ref.weight_decay = 0.01;
  VectorD pr(n);
  for (Index i = 0; i < n; ++i) pr[i] = rng.normal();
  Vector p = pr.cast<Scalar>();
  pr = p.cast<double>();
  for (int t = 0; t < 3; ++t) {
    VectorD g(n);
    for (Index i = 0; i < n; ++i) g[i] = rng.normal();
    const Vector gf = g.cast<Scalar>();
    adam.step(p, gf, 0.01);
    ref.step(pr, gf.cast<double>(), 0.01);
  }
  for (Index i = 0; i < n; ++i) ASSERT_NEAR(p[i], pr[i], 10 * kFloatTol) << i;
}

TEST(Adam, WeightDecayIsFoldedIntoTheGradient) {
  const double lr = 0.05;
  AdamConfig config;
  config.weight_decay = 0.1;
  Adam adam(4, config);
  Vector p = kP0.cast<Scalar>();
  ReferenceAdam ref;
  ref.weight_decay = 0.1;
  VectorD pr = kP0;
  ReferenceAdam plain;
  VectorD pp = kP0;
  for (int t = 0; t < 3; ++t) {
    adam.step(p, kGrads[static_cast<size_t>(t)].cast<Scalar>(), lr);
    ref.step(pr, kGrads[static_cast<size_t>(t)], lr);
    plain.step(pp, kGrads[static_cast<size_t>(t)], lr);
  }
  for (Index i = 0; i < 4; ++i) EXPECT_NEAR(p[i], pr[i], 10 * kFloatTol) << i;
  // Weight decay must make a visible difference (here on the third component,
  // whose gradient 1e-4 is dwarfed by 0.1 * 2.0).
  EXPECT_GT(std::abs(pr[2] - pp[2]), 1e-2);
}

TEST(Adam, SaveLoadContinuesLikeAnUninterruptedOptimiser) {
  Rng rng(4);
  const Index n = 10;
  std::vector<Vector> grads;
  for (int t = 0; t < 6; ++t) grads.push_back(random_matrix(n, 1, rng).cast<Scalar>());
  const Vector p0 = random_matrix(n, 1, rng).cast<Scalar>();

  Adam uninterrupted(n);
  Vector pu = p0;
  for (const Vector& g : grads) uninterrupted.step(pu, g, 0.01);

  Adam first(n);
  Vector p = p0;
  for (int t = 0; t < 3; ++t) first.step(p, grads[static_cast<size_t>(t)], 0.01);
  io::ByteWriter out;
  first.save(out);
  const std::vector<std::uint8_t> bytes = out.take();
  Adam resumed(n);
  io::ByteReader in(bytes, "adam state");
  resumed.load(in);
  in.expect_end();
  EXPECT_EQ(resumed.steps(), 3);
  EXPECT_EQ(resumed.first_moment(), first.first_moment());
  EXPECT_EQ(resumed.second_moment(), first.second_moment());
  for (int t = 3; t < 6; ++t) resumed.step(p, grads[static_cast<size_t>(t)], 0.01);
  EXPECT_EQ(p, pu);  // bit for bit
  EXPECT_EQ(resumed.steps(), 6);

  // A fresh optimiser (step count 0, zero moments) would not continue the same way.
  Adam warm(n), fresh(n);
  Vector pf = p0;
  for (int t = 0; t < 3; ++t) warm.step(pf, grads[static_cast<size_t>(t)], 0.01);
  for (int t = 3; t < 6; ++t) fresh.step(pf, grads[static_cast<size_t>(t)], 0.01);
  EXPECT_GT((pf - pu).cwiseAbs().maxCoeff(), 1e-4);
}

TEST(Adam, SizeMismatchThrows) {
  Adam adam(4);
  Vector p = Vector::Zero(4), g = Vector::Zero(4), short_params = Vector::Zero(3);
  EXPECT_THROW(adam.step(short_params, g, 0.1), Error);
  EXPECT_THROW(adam.step(p, Vector::Zero(5), 0.1), Error);
  EXPECT_EQ(adam.steps(), 0);
  EXPECT_NO_THROW(adam.step(p, g, 0.1));

  io::ByteWriter out;
  Adam(5).save(out);
  io::ByteReader in(out.bytes(), "adam state");
  try {
    adam.load(in);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("expected 4x1"), std::string::npos) << e.what();
  }
  EXPECT_EQ(adam.steps(), 1);  // unchanged by the failed load
}

TEST(Adam, ConfigIsValidated) {
  EXPECT_THROW(Adam(3, AdamConfig{.beta1 = 1.0}), Error);
  EXPECT_THROW(Adam(3, AdamConfig{.beta2 = -0.1}), Error);
  EXPECT_THROW(Adam(3, AdamConfig{.epsilon = 0.0}), Error);
  EXPECT_THROW(Adam(3, AdamConfig{.weight_decay = -1.0}), Error);
  EXPECT_NO_THROW(Adam(3, AdamConfig{.beta1 = 0.0}));
}

// --- gradient clipping -----------------------------------------------------

TEST(Clip, GlobalNormIsTheNormOfTheConcatenation) {
  Rng rng(8);
  const Vector a = random_matrix(3, 1, rng).cast<Scalar>();
  const Vector b = random_matrix(5, 1, rng).cast<Scalar>();
  const Vector empty;
  VectorD cat(8);
  cat << a.cast<double>(), b.cast<double>();
  EXPECT_NEAR(global_norm({&a, &empty, &b}), cat.norm(), 1e-12 * cat.norm());
  EXPECT_NEAR(global_norm({&a}), a.cast<double>().norm(), 1e-12);
  EXPECT_EQ(global_norm({}), 0.0);
}

TEST(Clip, BelowTheThresholdNothingChanges) {
  Rng rng(8);
  Vector a = random_matrix(3, 1, rng).cast<Scalar>();
  Vector b = random_matrix(5, 1, rng).cast<Scalar>();
  const Vector a0 = a, b0 = b;
  const double norm = global_norm({&a, &b});
  EXPECT_EQ(clip_global_norm({&a, &b}, 1.01 * norm), norm);
  EXPECT_EQ(a, a0);
  EXPECT_EQ(b, b0);
}

TEST(Clip, AboveTheThresholdScalesJointlyToMaxNorm) {
  Rng rng(8);
  Vector a = (3 * random_matrix(3, 1, rng)).cast<Scalar>();
  Vector b = (3 * random_matrix(5, 1, rng)).cast<Scalar>();
  const Vector a0 = a, b0 = b;
  const double norm = global_norm({&a, &b});
  ASSERT_GT(norm, 2.0);
  const double max_norm = 0.5;
  EXPECT_EQ(clip_global_norm({&a, &b}, max_norm), norm);  // the pre-clip norm
  EXPECT_NEAR(global_norm({&a, &b}), max_norm, 1e-5 * max_norm);
  // One factor for every component of both vectors (direction preserved).
  const double scale = max_norm / norm;
  for (Index i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], scale * a0[i], 1e-6 * std::abs(a0[i]));
  for (Index i = 0; i < b.size(); ++i) EXPECT_NEAR(b[i], scale * b0[i], 1e-6 * std::abs(b0[i]));
  // Clipping each vector separately would have given each norm max_norm.
  EXPECT_LT(a.cast<double>().norm(), max_norm * 0.999);
}

// --- serialisation and names ----------------------------------------------

template <class T>
void expect_round_trip() {
  const MlpT<T> net(5, {7, 4}, 3, Activation::kRelu);
  Rng rng(31);
  VectorT<T> p(net.num_params());
  net.init_orthogonal(p.data(), rng, T(1.5), T(0.5));
  for (Index l = 0; l < net.num_layers(); ++l)
    net.bias(p.data(), l) = random_matrix(net.bias(p.data(), l).size(), 1, rng).template cast<T>();
  io::ByteWriter out;
  net.save(out, p.data());
  VectorT<T> q = VectorT<T>::Zero(net.num_params());
  io::ByteReader in(out.bytes(), "network");
  net.load(in, q.data());
  in.expect_end();
  EXPECT_EQ(q, p);
}

TEST(MlpIo, SaveLoadRoundTrip) {
  expect_round_trip<float>();
  expect_round_trip<double>();
}

std::string load_error(const MlpD& saved, const MlpD& target, VectorD* target_params = nullptr) {
  const VectorD p = VectorD::Ones(saved.num_params());
  io::ByteWriter out;
  saved.save(out, p.data());
  VectorD local = VectorD::Constant(target.num_params(), 3.0);
  VectorD& q = target_params != nullptr ? *target_params : local;
  io::ByteReader in(out.bytes(), "section 'critic'");
  try {
    target.load(in, q.data());
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(MlpIo, LoadIntoADifferentArchitectureThrows) {
  VectorD q = VectorD::Constant(MlpD(5, {8}, 3).num_params(), 3.0);
  const std::string hidden = load_error(MlpD(5, {7}, 3), MlpD(5, {8}, 3), &q);
  EXPECT_NE(hidden.find("section 'critic'"), std::string::npos) << hidden;
  EXPECT_NE(hidden.find("layer size 7, expected 8"), std::string::npos) << hidden;
  EXPECT_EQ(q, VectorD::Constant(q.size(), 3.0));  // untouched

  const std::string depth = load_error(MlpD(5, {7}, 3), MlpD(5, {7, 7}, 3));
  EXPECT_NE(depth.find("3 layer sizes, expected 4"), std::string::npos) << depth;

  const std::string output = load_error(MlpD(5, {7}, 3), MlpD(5, {7}, 2));
  EXPECT_NE(output.find("layer size 3, expected 2"), std::string::npos) << output;

  const std::string act =
      load_error(MlpD(5, {7}, 3, Activation::kTanh), MlpD(5, {7}, 3, Activation::kRelu));
  EXPECT_NE(act.find("activation differs"), std::string::npos) << act;

  EXPECT_EQ(load_error(MlpD(5, {7}, 3), MlpD(5, {7}, 3)), "");
}

TEST(MlpIo, TruncatedDataThrows) {
  const MlpD net(3, {4}, 2);
  const VectorD p = VectorD::Ones(net.num_params());
  io::ByteWriter out;
  net.save(out, p.data());
  std::vector<std::uint8_t> bytes = out.take();
  for (size_t n : {size_t{0}, size_t{5}, bytes.size() / 2, bytes.size() - 1}) {
    const std::vector<std::uint8_t> cut(bytes.begin(), bytes.begin() + static_cast<long>(n));
    VectorD q(net.num_params());
    io::ByteReader in(cut, "network");
    EXPECT_THROW(net.load(in, q.data()), Error) << n << " bytes";
  }
}

TEST(MlpIo, ParseActivation) {
  EXPECT_EQ(parse_activation("tanh"), Activation::kTanh);
  EXPECT_EQ(parse_activation("relu"), Activation::kRelu);
  EXPECT_STREQ(activation_name(Activation::kTanh), "tanh");
  EXPECT_STREQ(activation_name(Activation::kRelu), "relu");
  for (Activation a : {Activation::kTanh, Activation::kRelu})
    EXPECT_EQ(parse_activation(activation_name(a)), a);
  try {
    parse_activation("sigmoid");
    FAIL() << "no error";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("'sigmoid'"), std::string::npos) << what;
    EXPECT_NE(what.find("tanh"), std::string::npos) << what;
    EXPECT_NE(what.find("relu"), std::string::npos) << what;
  }
  EXPECT_THROW(parse_activation("Tanh"), Error);
  EXPECT_THROW(parse_activation(""), Error);
}

}  // namespace
}  // namespace posa::nn
