// Tests of posa/critic: the wide & deep critic's forward pass against a
// direct computation, its parameter and action gradients against finite
// differences, float against double, the interaction statistics,
// serialisation, and CriticFitter (its loss, its minibatching, and recovery
// of a planted action-interaction structure).

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numeric>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "error_matchers.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/core/thread_pool.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/io/bytes.hpp"
#include "posa/nn/adam.hpp"
#include "posa/nn/mlp.hpp"

namespace posa::critic {
namespace {

using CriticD = WideDeepCriticT<double>;
using CriticF = WideDeepCriticT<float>;
using MlpD = nn::MlpT<double>;
using RowD = Eigen::Matrix<double, 1, Eigen::Dynamic>;
using nn::Activation;
using posa::testing::expect_error;

constexpr double kBeta1 = 0.7;
constexpr double kBeta2 = -1.3;

MatrixD random_matrix(Index rows, Index cols, Rng& rng, double scale = 1.0) {
  MatrixD m(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) m(i, j) = scale * rng.normal();
  return m;
}

// Weights ~ N(0, 1/fan_in), biases ~ N(0, 0.1^2): every head of the state
// network is of order one (unlike after init(), whose output layers are
// tiny), so a mistake in any head's formula shows.
void fill_random(const MlpD& net, double* p, Rng& rng) {
  for (Index l = 0; l < net.num_layers(); ++l) {
    const Index in = net.layer_sizes()[static_cast<size_t>(l)];
    const Index out = net.layer_sizes()[static_cast<size_t>(l) + 1];
    net.weight(p, l) = random_matrix(out, in, rng, 1.0 / std::sqrt(double(in)));
    net.bias(p, l) = random_matrix(out, 1, rng, 0.1);
  }
}

// Distinct, non-unit betas so that swapping them or dropping one is visible.
VectorD random_params(const CriticD& c, Rng& rng) {
  VectorD p(c.num_params());
  fill_random(c.state_network(), p.data(), rng);
  fill_random(c.deep_network(), p.data() + c.state_network().num_params(), rng);
  p[c.num_params() - 2] = kBeta1;
  p[c.num_params() - 1] = kBeta2;
  return p;
}

// An MLP forward pass written out layer by layer, independent of Mlp::forward.
// `preact` (optional) collects the hidden pre-activations.
MatrixD reference_mlp(const MlpD& net, const double* p, const MatrixD& x,
                      std::vector<MatrixD>* preact = nullptr) {
  MatrixD h = x;
  for (Index l = 0; l < net.num_layers(); ++l) {
    MatrixD z(net.weight(p, l).rows(), h.cols());
    for (Index b = 0; b < h.cols(); ++b)
      for (Index i = 0; i < z.rows(); ++i) {
        double s = net.bias(p, l)[i];
        for (Index j = 0; j < h.rows(); ++j) s += net.weight(p, l)(i, j) * h(j, b);
        z(i, b) = s;
      }
    if (l + 1 < net.num_layers()) {
      if (preact != nullptr) preact->push_back(z);
      h = net.activation() == Activation::kTanh ? MatrixD(z.array().tanh())
                                                : MatrixD(z.array().max(0.0));
    } else {
      h = z;
    }
  }
  return h;
}

MatrixD stack(const MatrixD& obs, const MatrixD& act) {
  MatrixD x(obs.rows() + act.rows(), obs.cols());
  x << obs, act;
  return x;
}

// V(s_b) from the state network's output rows [w0 | w1 | d | V column-major].
MatrixD factor(const MatrixD& heads, Index b, Index m, Index n_fm) {
  MatrixD v(m, n_fm);
  for (Index f = 0; f < n_fm; ++f)
    for (Index i = 0; i < m; ++i) v(i, f) = heads(1 + 2 * m + f * m + i, b);
  return v;
}

struct Reference {
  RowD wide, deep, q;
  std::vector<MatrixD> vvt;  // V V^T per sample
  std::vector<MatrixD> preact;
};

// The critic's definition evaluated term by term, with the pairwise sum as
// an explicit double loop over i < j.
Reference reference(const CriticD& c, const VectorD& p, const MatrixD& obs, const MatrixD& act) {
  const Index m = c.act_dim(), k = c.n_fm(), batch = obs.cols();
  Reference r;
  const MatrixD heads = reference_mlp(c.state_network(), p.data(), obs, &r.preact);
  const MatrixD deep = reference_mlp(c.deep_network(), p.data() + c.state_network().num_params(),
                                     stack(obs, act), &r.preact);
  r.wide.resize(batch);
  r.deep = deep.row(0);
  for (Index b = 0; b < batch; ++b) {
    const MatrixD v = factor(heads, b, m, k);
    const MatrixD vvt = v * v.transpose();
    double wide = heads(0, b);
    for (Index i = 0; i < m; ++i) {
      const double a = act(i, b);
      wide += heads(1 + i, b) * a + 0.5 * heads(1 + m + i, b) * a * a;
    }
    for (Index i = 0; i < m; ++i)
      for (Index j = i + 1; j < m; ++j) wide += vvt(i, j) * act(i, b) * act(j, b);
    r.wide[b] = wide;
    r.vvt.push_back(vvt);
  }
  const double beta1 = p[c.num_params() - 2], beta2 = p[c.num_params() - 1];
  r.q = beta1 * r.wide + beta2 * r.deep;
  return r;
}

double min_abs(const std::vector<MatrixD>& zs) {
  double lo = std::numeric_limits<double>::infinity();
  for (const MatrixD& z : zs)
    if (z.size() > 0) lo = std::min(lo, z.cwiseAbs().minCoeff());
  return lo;
}

WideDeepConfig small_config(Index m, Index n_fm, Activation act) {
  WideDeepConfig c;
  c.obs_dim = 4;
  c.act_dim = m;
  c.state_hidden = {6, 5};
  c.deep_hidden = {7};
  c.n_fm = n_fm;
  c.activation = act;
  return c;
}

// Observations and actions of unit scale, redrawn until no hidden
// pre-activation of either network lies within 1e-4 of zero, so a ReLU kink
// cannot sit inside a finite-difference step of 1e-6 (see test_nn.cpp).
std::pair<MatrixD, MatrixD> kink_free_inputs(const CriticD& c, const VectorD& p, Index batch,
                                             Rng& rng) {
  for (int attempt = 0; attempt < 100; ++attempt) {
    MatrixD obs = random_matrix(c.obs_dim(), batch, rng);
    MatrixD act = random_matrix(c.act_dim(), batch, rng);
    if (min_abs(reference(c, p, obs, act).preact) > 1e-4) return {obs, act};
  }
  ADD_FAILURE() << "no kink-free input found";
  return {};
}

double weighted_q(const CriticD& c, const VectorD& p, const MatrixD& obs, const MatrixD& act,
                  const RowD& r) {
  CriticD::Cache cache;
  return (r.array() * c.forward(p.data(), obs, act, cache).array()).sum();
}

// --- forward -----------------------------------------------------------------

TEST(CriticForward, MatchesTheTermByTermDefinition) {
  for (Activation act_fn : {Activation::kTanh, Activation::kRelu}) {
    for (const auto& [m, k] : std::vector<std::pair<Index, Index>>{{1, 1}, {3, 2}, {6, 4}}) {
      const CriticD critic(small_config(m, k, act_fn));
      EXPECT_EQ(critic.num_params(),
                critic.state_network().num_params() + critic.deep_network().num_params() + 2);
      EXPECT_EQ(critic.state_network().output_size(), 1 + 2 * m + m * k);
      EXPECT_EQ(critic.deep_network().input_size(), 4 + m);
      EXPECT_EQ(critic.deep_network().output_size(), 1);
      Rng rng(10 + static_cast<std::uint64_t>(m));
      const VectorD p = random_params(critic, rng);
      const MatrixD obs = random_matrix(4, 9, rng);
      const MatrixD act = random_matrix(m, 9, rng, 1.5);
      const Reference ref = reference(critic, p, obs, act);
      CriticD::Cache cache;
      const RowD q = critic.forward(p.data(), obs, act, cache);
      ASSERT_EQ(q.cols(), 9);
      const double scale = ref.q.cwiseAbs().maxCoeff();
      ASSERT_GT(scale, 0.1);
      EXPECT_LT((q - ref.q).cwiseAbs().maxCoeff(), 1e-12 * scale) << "m " << m << " n_fm " << k;
      EXPECT_LT((cache.wide - ref.wide).cwiseAbs().maxCoeff(), 1e-12 * scale);
      EXPECT_LT((cache.deep - ref.deep).cwiseAbs().maxCoeff(), 1e-12 * scale);
      // Both parts contribute: neither is negligible in this draw.
      EXPECT_GT(ref.wide.cwiseAbs().maxCoeff(), 0.1);
      EXPECT_GT(ref.deep.cwiseAbs().maxCoeff(), 0.1);
    }
  }
}

// The Rao-Blackwell block values in closed form against one forward pass
// per block with that block's dims set to the mean, for partitions of one
// block, of singletons and of uneven blocks, through a deep net of one and
// of two hidden layers, on a batch of a few columns and on one that spans
// several of the deep net's column chunks (the last one partial).
TEST(CriticBlockValues, AreForwardPassesWithTheBlockAtTheMean) {
  using Blocks = std::vector<std::vector<int>>;
  const Index wide_batch = 2 * CriticD::kBlockValueChunk + 37;
  ThreadPool pool(2);
  for (Activation act_fn : {Activation::kTanh, Activation::kRelu})
    for (const std::vector<Index>& deep : {std::vector<Index>{7}, std::vector<Index>{7, 5}})
      for (const auto& [m, k, cols] : std::vector<std::tuple<Index, Index, Index>>{
               {1, 1, 9}, {3, 2, 9}, {7, 4, 9}, {7, 4, wide_batch}}) {
        WideDeepConfig config = small_config(m, k, act_fn);
        config.deep_hidden = deep;
        const CriticD critic(config);
        Rng rng(30 + static_cast<std::uint64_t>(m));
        const VectorD p = random_params(critic, rng);
        const MatrixD obs = random_matrix(4, cols, rng);
        const MatrixD act = random_matrix(m, cols, rng, 1.5);
        const MatrixD mean = random_matrix(m, cols, rng);
        std::vector<Blocks> partitions{{{}}, {}};
        for (int i = 0; i < m; ++i) {
          partitions[0][0].push_back(i);
          partitions[1].push_back({i});
        }
        if (m == 7) partitions.push_back({{0, 5}, {1, 2, 3}, {4}, {6}});
        for (const Blocks& blocks : partitions) {
          CriticD::Cache cache, plain;
          MatrixD out;
          critic.block_mean_values(p.data(), obs, act, mean, blocks, cache, out);
          ASSERT_EQ(out.rows(), static_cast<Index>(blocks.size()));
          ASSERT_EQ(out.cols(), cols);
          // On two threads, a chunk of columns a task: the same values, bit for bit.
          MatrixD threaded;
          critic.block_mean_values(p.data(), obs, act, mean, blocks, cache, threaded, &pool);
          EXPECT_EQ(threaded, out);
          for (size_t j = 0; j < blocks.size(); ++j) {
            MatrixD moved = act;
            for (int i : blocks[j]) moved.row(i) = mean.row(i);
            const RowD q = critic.forward(p.data(), obs, moved, plain);
            const double scale = std::max(1.0, q.cwiseAbs().maxCoeff());
            EXPECT_LT((out.row(static_cast<Index>(j)) - q).cwiseAbs().maxCoeff(), 1e-12 * scale)
                << "m " << m << ", block " << j << ", deep layers " << deep.size();
          }
        }
      }
}

TEST(CriticForward, CacheReusedAcrossBatchSizesGivesFreshResults) {
  const CriticD critic(small_config(3, 2, Activation::kTanh));
  Rng rng(2);
  const VectorD p = random_params(critic, rng);
  const MatrixD obs = random_matrix(4, 7, rng), act = random_matrix(3, 7, rng);
  CriticD::Cache reused, fresh;
  critic.forward(p.data(), obs, act, reused);
  const RowD a = critic.forward(p.data(), obs.leftCols(2), act.leftCols(2), reused);
  const RowD b = critic.forward(p.data(), obs.leftCols(2), act.leftCols(2), fresh);
  ASSERT_EQ(a.cols(), 2);
  EXPECT_EQ(a, b);
  const RowD all = critic.forward(p.data(), obs, act, reused);
  EXPECT_LT((all.leftCols(2) - a).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(CriticForward, RejectsMismatchedInputs) {
  const CriticD critic(small_config(3, 2, Activation::kTanh));
  const VectorD p = VectorD::Zero(critic.num_params());
  CriticD::Cache cache;
  expect_error([&] { critic.forward(p.data(), MatrixD::Zero(5, 2), MatrixD::Zero(3, 2), cache); },
               {"observation has 5 rows, expected 4"});
  expect_error([&] { critic.forward(p.data(), MatrixD::Zero(4, 2), MatrixD::Zero(2, 2), cache); },
               {"action has 2 rows, expected 3"});
  expect_error([&] { critic.forward(p.data(), MatrixD::Zero(4, 2), MatrixD::Zero(3, 3), cache); },
               {"2 observations but 3 actions"});
  EXPECT_NO_THROW(critic.forward(p.data(), MatrixD::Zero(4, 2), MatrixD::Zero(3, 2), cache));
}

TEST(CriticConfig, ConstructorValidatesSizes) {
  auto with = [](auto change) {
    WideDeepConfig c = small_config(3, 2, Activation::kTanh);
    change(c);
    return c;
  };
  expect_error([&] { CriticD(with([](WideDeepConfig& c) { c.obs_dim = 0; })); },
               {"observation size must be positive, got 0"});
  expect_error([&] { CriticD(with([](WideDeepConfig& c) { c.act_dim = -1; })); },
               {"action size must be positive, got -1"});
  expect_error([&] { CriticD(with([](WideDeepConfig& c) { c.n_fm = 0; })); },
               {"n_fm", "positive, got 0"});
  expect_error([&] { CriticD(with([](WideDeepConfig& c) {
                       c.deep_hidden = {4, 0};
                     })); },
               {"hidden layer sizes must be positive"});
  EXPECT_NO_THROW(CriticD(with([](WideDeepConfig& c) { c.state_hidden = {}; })));
}

TEST(CriticInit, SmallOutputsAndConcaveWidePrior) {
  WideDeepConfig config = small_config(5, 3, Activation::kTanh);
  config.state_hidden = {64, 64};
  config.deep_hidden = {64, 64};
  const CriticD critic(config);
  Rng rng(3);
  VectorD p = VectorD::Constant(critic.num_params(), 7.0);
  critic.init(p.data(), rng);
  EXPECT_EQ(p[critic.num_params() - 2], -1.0);
  EXPECT_EQ(p[critic.num_params() - 1], 1.0);
  for (const auto& [net, base] :
       {std::pair{&critic.state_network(), p.data()},
        std::pair{&critic.deep_network(), p.data() + critic.state_network().num_params()}}) {
    for (Index l = 0; l < net->num_layers(); ++l) {
      EXPECT_EQ(net->bias(base, l).cwiseAbs().maxCoeff(), 0.0);
      const MatrixD w = net->weight(base, l);
      const double gain = l + 1 == net->num_layers() ? 0.01 : std::sqrt(2.0);
      const MatrixD g =
          w.rows() <= w.cols() ? MatrixD(w * w.transpose()) : MatrixD(w.transpose() * w);
      const MatrixD expected = gain * gain * MatrixD::Identity(g.rows(), g.cols());
      EXPECT_LT((g - expected).cwiseAbs().maxCoeff(), 1e-9) << "layer " << l;
    }
  }
  const MatrixD obs = random_matrix(4, 50, rng), act = random_matrix(5, 50, rng);
  CriticD::Cache cache;
  EXPECT_LT(critic.forward(p.data(), obs, act, cache).cwiseAbs().maxCoeff(), 0.5);
}

// --- gradients ---------------------------------------------------------------

using GradCase = std::tuple<Index, Index, Index, Activation>;  // m, n_fm, batch, activation

class CriticGradient : public ::testing::TestWithParam<GradCase> {};

// Loss = sum_b r_b Q_b with random r, so backward's grad_q is not all ones.
// Central differences with h = 1e-6 are accurate to about 1e-9 here (see
// test_nn.cpp), so a relative tolerance of 1e-6 leaves a wide margin, while a
// wrong factor (2, 1/2, a beta) or a missing term is off by order one.
TEST_P(CriticGradient, MatchesCentralFiniteDifferences) {
  const auto& [m, k, batch, act_fn] = GetParam();
  const CriticD critic(small_config(m, k, act_fn));
  Rng rng(100 + static_cast<std::uint64_t>(m * 10 + k), static_cast<std::uint64_t>(batch));
  const VectorD p = random_params(critic, rng);
  const RowD r = random_matrix(1, batch, rng);
  const auto [obs, act] = kink_free_inputs(critic, p, batch, rng);
  ASSERT_EQ(obs.cols(), batch);
  if (act_fn == Activation::kRelu) {
    // The ReLU mask must be exercised: some units are dead.
    bool dead = false;
    for (const MatrixD& z : reference(critic, p, obs, act).preact) dead = dead || z.minCoeff() < 0;
    ASSERT_TRUE(dead);
  }

  CriticD::Cache cache;
  critic.forward(p.data(), obs, act, cache);
  VectorD grad = VectorD::Zero(critic.num_params());
  MatrixD grad_act;
  critic.backward(p.data(), obs, act, cache, r, grad.data(), &grad_act);
  ASSERT_EQ(grad_act.rows(), m);
  ASSERT_EQ(grad_act.cols(), batch);

  // Every part of the parameter block gets a gradient: each head of the
  // state network (through its output bias), the deep network and both betas.
  const MlpD& sn = critic.state_network();
  const auto head_bias = sn.bias(grad.data(), sn.num_layers() - 1);
  EXPECT_GT(std::abs(head_bias[0]), 1e-3) << "w0";
  EXPECT_GT(head_bias.segment(1, m).cwiseAbs().maxCoeff(), 1e-3) << "w1";
  EXPECT_GT(head_bias.segment(1 + m, m).cwiseAbs().maxCoeff(), 1e-3) << "d";
  if (m > 1) {
    EXPECT_GT(head_bias.tail(m * k).cwiseAbs().maxCoeff(), 1e-3) << "V";
  }
  EXPECT_GT(grad.segment(sn.num_params(), critic.deep_network().num_params()).norm(), 1e-3);
  EXPECT_GT(std::abs(grad[critic.num_params() - 2]), 1e-3);
  EXPECT_GT(std::abs(grad[critic.num_params() - 1]), 1e-3);

  const double h = 1e-6;
  auto tolerance = [](double numeric) { return 1e-6 * std::abs(numeric) + 1e-8; };
  for (Index i = 0; i < critic.num_params(); ++i) {
    VectorD pp = p, pm = p;
    pp[i] += h;
    pm[i] -= h;
    const double numeric =
        (weighted_q(critic, pp, obs, act, r) - weighted_q(critic, pm, obs, act, r)) / (2 * h);
    EXPECT_NEAR(grad[i], numeric, tolerance(numeric)) << "parameter " << i;
  }
  for (Index b = 0; b < batch; ++b) {
    for (Index i = 0; i < m; ++i) {
      MatrixD ap = act, am = act;
      ap(i, b) += h;
      am(i, b) -= h;
      const double numeric =
          (weighted_q(critic, p, obs, ap, r) - weighted_q(critic, p, obs, am, r)) / (2 * h);
      EXPECT_NEAR(grad_act(i, b), numeric, tolerance(numeric))
          << "action (" << i << ", " << b << ")";
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, CriticGradient,
    ::testing::Combine(::testing::Values(Index{1}, Index{3}, Index{7}),
                       ::testing::Values(Index{1}, Index{4}), ::testing::Values(Index{1}, Index{5}),
                       ::testing::Values(Activation::kTanh, Activation::kRelu)),
    [](const ::testing::TestParamInfo<GradCase>& info) {
      return "m" + std::to_string(std::get<0>(info.param)) + "_fm" +
             std::to_string(std::get<1>(info.param)) + "_batch" +
             std::to_string(std::get<2>(info.param)) + "_" +
             nn::activation_name(std::get<3>(info.param));
    });

TEST(CriticBackward, AddsToTheGradientBuffer) {
  const CriticD critic(small_config(4, 3, Activation::kTanh));
  Rng rng(7);
  const VectorD p = random_params(critic, rng);
  const MatrixD obs = random_matrix(4, 6, rng), act = random_matrix(4, 6, rng);
  const RowD r = random_matrix(1, 6, rng);
  CriticD::Cache cache;
  critic.forward(p.data(), obs, act, cache);
  VectorD once = VectorD::Zero(critic.num_params());
  critic.backward(p.data(), obs, act, cache, r, once.data(), nullptr);
  ASSERT_GT(once.norm(), 0.0);
  const VectorD start = random_matrix(critic.num_params(), 1, rng);
  VectorD acc = start;
  critic.backward(p.data(), obs, act, cache, r, acc.data(), nullptr);
  // Every entry, betas included, is start + gradient.
  EXPECT_LT((acc - start - once).cwiseAbs().maxCoeff(), 1e-12 * (1 + start.cwiseAbs().maxCoeff()));
}

TEST(CriticBackward, ActionGradientWithoutParameterGradientIsTheSame) {
  const CriticD critic(small_config(5, 2, Activation::kRelu));
  Rng rng(8);
  const VectorD p = random_params(critic, rng);
  const MatrixD obs = random_matrix(4, 6, rng), act = random_matrix(5, 6, rng);
  const RowD r = random_matrix(1, 6, rng);
  CriticD::Cache cache;
  critic.forward(p.data(), obs, act, cache);
  VectorD grad = VectorD::Zero(critic.num_params());
  MatrixD with_params, without;
  critic.backward(p.data(), obs, act, cache, r, grad.data(), &with_params);
  critic.backward(p.data(), obs, act, cache, r, nullptr, &without);
  EXPECT_LT((with_params - without).cwiseAbs().maxCoeff(), 1e-14 * with_params.norm());
  ASSERT_GT(with_params.norm(), 0.1);

  // action_gradient is backward with grad_q = 1.
  MatrixD unit;
  critic.backward(p.data(), obs, act, cache, RowD::Ones(6), nullptr, &unit);
  MatrixD ag = MatrixD::Constant(2, 2, 9.0);  // wrong shape and contents: overwritten
  critic.action_gradient(p.data(), obs, act, cache, ag);
  ASSERT_EQ(ag.rows(), 5);
  ASSERT_EQ(ag.cols(), 6);
  EXPECT_LT((ag - unit).cwiseAbs().maxCoeff(), 1e-14 * unit.norm());
  // With grad_q = r, each column is r_b times the unit-weight one.
  EXPECT_LT((with_params - MatrixD(unit.array().rowwise() * r.array())).cwiseAbs().maxCoeff(),
            1e-12 * unit.norm());
}

// dQ/da per column, against finite differences of Q itself, for a network of
// the size training uses.
TEST(CriticBackward, ActionGradientMatchesFiniteDifferencesOfQ) {
  for (Activation act_fn : {Activation::kTanh, Activation::kRelu}) {
    WideDeepConfig config = small_config(6, 4, act_fn);
    config.obs_dim = 11;
    config.state_hidden = {64, 64};
    config.deep_hidden = {64, 64};
    const CriticD critic(config);
    Rng rng(9);
    const VectorD p = random_params(critic, rng);
    const auto [obs, act] = kink_free_inputs(critic, p, 4, rng);
    CriticD::Cache cache;
    MatrixD ag;
    critic.action_gradient(p.data(), obs, act, cache, ag);
    const double h = 1e-6;
    for (Index b = 0; b < act.cols(); ++b)
      for (Index i = 0; i < act.rows(); ++i) {
        MatrixD ap = act, am = act;
        ap(i, b) += h;
        am(i, b) -= h;
        CriticD::Cache c2;
        const double qp = critic.forward(p.data(), obs, ap, c2)[b];
        const double qm = critic.forward(p.data(), obs, am, c2)[b];
        const double numeric = (qp - qm) / (2 * h);
        EXPECT_NEAR(ag(i, b), numeric, 1e-6 * std::abs(numeric) + 1e-8) << i << ", " << b;
      }
  }
}

TEST(CriticBackward, RejectsMismatchedShapes) {
  const CriticD critic(small_config(3, 2, Activation::kTanh));
  const VectorD p = VectorD::Zero(critic.num_params());
  VectorD g = VectorD::Zero(critic.num_params());
  const MatrixD obs = MatrixD::Zero(4, 2), act = MatrixD::Zero(3, 2);
  CriticD::Cache cache;
  expect_error(
      [&] { critic.backward(p.data(), obs, act, cache, RowD::Ones(2), g.data(), nullptr); },
      {"without a matching forward"});
  critic.forward(p.data(), obs, act, cache);
  expect_error(
      [&] { critic.backward(p.data(), obs, act, cache, RowD::Ones(3), g.data(), nullptr); },
      {"3 columns, expected 2"});
  EXPECT_NO_THROW(critic.backward(p.data(), obs, act, cache, RowD::Ones(2), g.data(), nullptr));
}

// --- float against double --------------------------------------------------

// Float agrees with double to 1e-4 of each result's magnitude (the argument
// of test_nn.cpp's Mlp test; the factorization-machine identity's
// cancellation costs at most a factor n_fm * m more, still far below 1e-4),
// while a genuine difference between the instantiations is of order one.
TEST(CriticPrecision, FloatAgreesWithDouble) {
  for (Activation act_fn : {Activation::kTanh, Activation::kRelu}) {
    WideDeepConfig config = small_config(6, 4, act_fn);
    config.obs_dim = 11;
    config.state_hidden = {64, 64};
    config.deep_hidden = {64, 64};
    const CriticD cd(config);
    const CriticF cf(config);
    ASSERT_EQ(cd.num_params(), cf.num_params());
    Rng rng(11);
    const VectorT<float> pf = random_params(cd, rng).cast<float>();
    const VectorD pd = pf.cast<double>();
    const MatrixT<float> obs_f = random_matrix(11, 17, rng).cast<float>();
    const MatrixT<float> act_f = random_matrix(6, 17, rng).cast<float>();
    const Eigen::Matrix<float, 1, Eigen::Dynamic> r_f = random_matrix(1, 17, rng).cast<float>();
    const MatrixD obs = obs_f.cast<double>(), act = act_f.cast<double>();
    const RowD r = r_f.cast<double>();

    auto close = [](const MatrixD& d, const MatrixD& f, const char* what) {
      ASSERT_EQ(d.rows(), f.rows());
      ASSERT_EQ(d.cols(), f.cols());
      const double scale = d.cwiseAbs().maxCoeff();
      ASSERT_GT(scale, 0.0) << what;
      EXPECT_LT((d - f).cwiseAbs().maxCoeff(), 1e-4 * scale) << what;
    };
    CriticD::Cache cache_d;
    CriticF::Cache cache_f;
    close(cd.forward(pd.data(), obs, act, cache_d),
          cf.forward(pf.data(), obs_f, act_f, cache_f).cast<double>(), "Q");
    VectorD gd = VectorD::Zero(cd.num_params());
    VectorT<float> gf = VectorT<float>::Zero(cf.num_params());
    MatrixD gad;
    MatrixT<float> gaf;
    cd.backward(pd.data(), obs, act, cache_d, r, gd.data(), &gad);
    cf.backward(pf.data(), obs_f, act_f, cache_f, r_f, gf.data(), &gaf);
    const Index ns = cd.state_network().num_params(), nd = cd.deep_network().num_params();
    close(gd.head(ns), gf.head(ns).cast<double>(), "state network gradient");
    close(gd.segment(ns, nd), gf.segment(ns, nd).cast<double>(), "deep network gradient");
    close(gd.tail(2), gf.tail(2).cast<double>(), "beta gradient");
    close(gad, gaf.cast<double>(), "action gradient");
  }
}

// --- interaction statistics --------------------------------------------------

TEST(CriticInteraction, IsBeta1TimesVVt) {
  const CriticD critic(small_config(5, 3, Activation::kTanh));
  Rng rng(12);
  const VectorD p = random_params(critic, rng);
  const MatrixD obs = random_matrix(4, 6, rng), act = random_matrix(5, 6, rng);
  const Reference ref = reference(critic, p, obs, act);
  CriticD::Cache cache;
  critic.forward(p.data(), obs, act, cache);
  MatrixD out;
  for (Index b = 0; b < 6; ++b) {
    critic.interaction(p.data(), cache, b, out);
    ASSERT_EQ(out.rows(), 5);
    ASSERT_EQ(out.cols(), 5);
    const MatrixD expected = kBeta1 * ref.vvt[static_cast<size_t>(b)];
    EXPECT_LT((out - expected).cwiseAbs().maxCoeff(), 1e-12 * expected.cwiseAbs().maxCoeff())
        << "column " << b;
  }
  expect_error([&] { critic.interaction(p.data(), cache, 6, out); }, {"column 6", "batch of 6"});
}

// The wide part's action Hessian is beta_1 (V V^T) off the diagonal and
// beta_1 d on it; with the deep part switched off (beta_2 = 0) the finite-
// difference Hessian of Q must show exactly that.
TEST(CriticInteraction, IsTheOffDiagonalActionHessianOfTheWidePart) {
  const CriticD critic(small_config(4, 2, Activation::kTanh));
  Rng rng(13);
  VectorD p = random_params(critic, rng);
  p[critic.num_params() - 1] = 0.0;
  const MatrixD obs = random_matrix(4, 1, rng), act = random_matrix(4, 1, rng);
  CriticD::Cache cache;
  MatrixD gp, gm, inter;
  critic.forward(p.data(), obs, act, cache);
  critic.interaction(p.data(), cache, 0, inter);
  MatrixD heads = reference_mlp(critic.state_network(), p.data(), obs);
  const double h = 1e-5;
  for (Index j = 0; j < 4; ++j) {
    MatrixD ap = act, am = act;
    ap(j, 0) += h;
    am(j, 0) -= h;
    critic.action_gradient(p.data(), obs, ap, cache, gp);
    critic.action_gradient(p.data(), obs, am, cache, gm);
    const VectorD column = (gp - gm) / (2 * h);
    for (Index i = 0; i < 4; ++i) {
      const double expected = i == j ? kBeta1 * heads(1 + 4 + i, 0) : inter(i, j);
      EXPECT_NEAR(column[i], expected, 1e-7) << i << ", " << j;
    }
  }
  EXPECT_GT(inter.cwiseAbs().maxCoeff(), 0.05);
}

TEST(CriticInteraction, AccumulatesAbsoluteOffDiagonalOverTheBatch) {
  const CriticD critic(small_config(5, 3, Activation::kRelu));
  Rng rng(14);
  const VectorD p = random_params(critic, rng);
  const MatrixD obs = random_matrix(4, 7, rng), act = random_matrix(5, 7, rng);
  const Reference ref = reference(critic, p, obs, act);
  CriticD::Cache cache;
  critic.forward(p.data(), obs, act, cache);
  const MatrixD start = random_matrix(5, 5, rng);  // not symmetric, diagonal set
  MatrixD sum = start;
  critic.accumulate_abs_interaction(cache, sum);
  MatrixD expected = start;
  bool some_negative = false;
  for (const MatrixD& vvt : ref.vvt)
    for (Index i = 0; i < 5; ++i)
      for (Index j = 0; j < 5; ++j) {
        if (i != j) expected(i, j) += std::abs(vvt(i, j));
        some_negative = some_negative || vvt(i, j) < 0;
      }
  ASSERT_TRUE(some_negative);  // so that the absolute value matters
  for (Index i = 0; i < 5; ++i) EXPECT_EQ(sum(i, i), start(i, i)) << "diagonal " << i;
  EXPECT_LT((sum - expected).cwiseAbs().maxCoeff(), 1e-12 * expected.cwiseAbs().maxCoeff());
  // Not scaled by beta_1: the statistic is about V alone.
  MatrixD other = MatrixD::Zero(5, 5);
  VectorD q = p;
  q[critic.num_params() - 2] = 5.0;
  critic.forward(q.data(), obs, act, cache);
  critic.accumulate_abs_interaction(cache, other);
  EXPECT_LT((other - (expected - start)).cwiseAbs().maxCoeff(), 1e-12 * other.maxCoeff());

  MatrixD wrong = MatrixD::Zero(4, 5);
  expect_error([&] { critic.accumulate_abs_interaction(cache, wrong); }, {"4x5, expected 5x5"});
}

// The closed form through the Gram matrix of the output layer's input
// against the sum of the reference's V V^T: with two hidden layers and
// with none (V linear in the observation), for batches larger than that
// input (G of full rank) and smaller (G singular).
TEST(CriticInteraction, AccumulatedSumIsBeta1TimesTheSumOfVVt) {
  for (const std::vector<Index>& hidden : {std::vector<Index>{6, 5}, std::vector<Index>{}})
    for (const Index samples : {Index{300}, Index{3}}) {
      SCOPED_TRACE(::testing::Message()
                   << hidden.size() << " hidden layers, " << samples << " samples");
      WideDeepConfig config = small_config(5, 3, Activation::kTanh);
      config.state_hidden = hidden;
      const CriticD critic(config);
      Rng rng(15);
      const VectorD p = random_params(critic, rng);
      const MatrixD obs = random_matrix(4, samples, rng), act = random_matrix(5, samples, rng);
      const Reference ref = reference(critic, p, obs, act);
      CriticD::Cache cache;
      critic.forward(p.data(), obs, act, cache);
      const MatrixD half = random_matrix(5, 5, rng);
      const MatrixD start = half + half.transpose();
      MatrixD sum = start;
      CriticD::InteractionScratch scratch;
      critic.accumulate_interaction(p.data(), obs, cache, sum, scratch);
      MatrixD expected = start;
      for (const MatrixD& vvt : ref.vvt) expected += p[critic.num_params() - 2] * vvt;
      EXPECT_LT((sum - expected).cwiseAbs().maxCoeff(), 1e-12 * expected.cwiseAbs().maxCoeff());
      EXPECT_EQ(sum, sum.transpose());
      // Again with the same scratch: the same sum, bit for bit.
      MatrixD again = start;
      critic.accumulate_interaction(p.data(), obs, cache, again, scratch);
      EXPECT_EQ(again, sum);
    }
}

// In float, from heads of order 1: within float rounding of the double sum.
TEST(CriticInteraction, FloatSumAgreesWithTheDoubleReference) {
  const CriticD critic_d(small_config(6, 4, Activation::kTanh));
  const CriticF critic_f(small_config(6, 4, Activation::kTanh));
  Rng rng(16);
  const VectorD p = random_params(critic_d, rng);
  const MatrixD obs = random_matrix(4, 500, rng), act = random_matrix(6, 500, rng);
  const Reference ref = reference(critic_d, p, obs, act);
  MatrixD expected = MatrixD::Zero(6, 6);
  for (const MatrixD& vvt : ref.vvt) expected += p[critic_d.num_params() - 2] * vvt;
  const Eigen::VectorXf pf = p.cast<float>();
  const Eigen::MatrixXf obs_f = obs.cast<float>(), act_f = act.cast<float>();
  CriticF::Cache cache;
  critic_f.forward(pf.data(), obs_f, act_f, cache);
  MatrixD sum = MatrixD::Zero(6, 6);
  CriticF::InteractionScratch scratch;
  critic_f.accumulate_interaction(pf.data(), obs_f, cache, sum, scratch);
  EXPECT_LT((sum - expected).cwiseAbs().maxCoeff(), 1e-5 * expected.cwiseAbs().maxCoeff());
}

TEST(CriticInteraction, ASumOfTheWrongShapeOrOtherObservationsAreRefused) {
  const CriticD critic(small_config(5, 3, Activation::kTanh));
  Rng rng(17);
  const VectorD p = random_params(critic, rng);
  const MatrixD obs = random_matrix(4, 10, rng), act = random_matrix(5, 10, rng);
  CriticD::Cache cache;
  CriticD::InteractionScratch scratch;
  MatrixD sum = MatrixD::Zero(5, 5);
  expect_error([&] { critic.accumulate_interaction(p.data(), obs, cache, sum, scratch); },
               {"needs a forward pass first"});
  critic.forward(p.data(), obs, act, cache);
  MatrixD wrong = MatrixD::Zero(5, 4);
  expect_error([&] { critic.accumulate_interaction(p.data(), obs, cache, wrong, scratch); },
               {"5x4, expected 5x5"});
  const MatrixD fewer = obs.leftCols(9);
  expect_error([&] { critic.accumulate_interaction(p.data(), fewer, cache, sum, scratch); },
               {"not those of the last forward"});
}

// --- serialisation -----------------------------------------------------------

template <class T>
void expect_round_trip() {
  WideDeepConfig config = small_config(3, 2, Activation::kRelu);
  const WideDeepCriticT<T> critic(config);
  Rng rng(21);
  VectorD pd = random_params(WideDeepCriticT<double>(config), rng);
  const VectorT<T> p = pd.cast<T>();
  io::ByteWriter out;
  critic.save(out, p.data());
  const WideDeepCriticT<T> other(config);
  VectorT<T> q = VectorT<T>::Zero(other.num_params());
  io::ByteReader in(out.bytes(), "critic");
  other.load(in, q.data());
  in.expect_end();
  EXPECT_EQ(q, p);
}

TEST(CriticIo, SaveLoadRoundTrip) {
  expect_round_trip<float>();
  expect_round_trip<double>();
}

// The message of loading a critic saved with `saved` into one built with
// `target` ("" when it loads); checks that a failed load leaves the
// parameters alone.
std::string load_error(const WideDeepConfig& saved, const WideDeepConfig& target) {
  const CriticD from(saved), into(target);
  const VectorD p = VectorD::Ones(from.num_params());
  io::ByteWriter out;
  from.save(out, p.data());
  VectorD q = VectorD::Constant(into.num_params(), 3.0);
  io::ByteReader in(out.bytes(), "section 'critic'");
  try {
    into.load(in, q.data());
  } catch (const Error& e) {
    EXPECT_EQ(q, VectorD::Constant(into.num_params(), 3.0))
        << "parameters changed by a failed load";
    return e.what();
  }
  return "";
}

TEST(CriticIo, LoadIntoADifferentArchitectureNamesTheMismatch) {
  const WideDeepConfig base = small_config(3, 2, Activation::kTanh);
  auto with = [&](auto change) {
    WideDeepConfig c = base;
    change(c);
    return c;
  };
  EXPECT_EQ(load_error(base, base), "");
  const std::vector<std::pair<WideDeepConfig, std::string>> cases = {
      {with([](WideDeepConfig& c) { c.obs_dim = 5; }), "critic observation size 4, expected 5"},
      {with([](WideDeepConfig& c) { c.act_dim = 4; }), "critic action size 3, expected 4"},
      {with([](WideDeepConfig& c) { c.n_fm = 3; }),
       "critic factorization size (n_fm) 2, expected 3"},
      {with([](WideDeepConfig& c) { c.state_hidden = {6}; }),
       "critic state network hidden sizes 6x5, expected 6"},
      {with([](WideDeepConfig& c) { c.deep_hidden = {8}; }),
       "critic deep network hidden sizes 7, expected 8"},
      {with([](WideDeepConfig& c) { c.deep_hidden = {}; }),
       "critic deep network hidden sizes 7, expected none"},
      {with([](WideDeepConfig& c) { c.activation = Activation::kRelu; }),
       "critic activation tanh, expected relu"},
  };
  for (const auto& [target, fragment] : cases) {
    const std::string what = load_error(base, target);
    EXPECT_NE(what.find("section 'critic'"), std::string::npos) << what;
    EXPECT_NE(what.find(fragment), std::string::npos)
        << "'" << what << "' lacks '" << fragment << "'";
    EXPECT_EQ(what.find('\n'), std::string::npos) << what;
  }
}

TEST(CriticIo, TruncatedDataThrows) {
  const CriticD critic(small_config(2, 2, Activation::kTanh));
  const VectorD p = VectorD::Ones(critic.num_params());
  io::ByteWriter out;
  critic.save(out, p.data());
  const std::vector<std::uint8_t> bytes = out.take();
  for (size_t n : {size_t{0}, size_t{20}, bytes.size() / 2, bytes.size() - 1}) {
    const std::vector<std::uint8_t> cut(bytes.begin(), bytes.begin() + static_cast<long>(n));
    VectorD q = VectorD::Zero(critic.num_params());
    io::ByteReader in(cut, "critic");
    EXPECT_THROW(critic.load(in, q.data()), Error) << n << " bytes";
    EXPECT_EQ(q, VectorD::Zero(critic.num_params()));
  }
}

// --- fitting -----------------------------------------------------------------

WideDeepConfig fit_config(Index obs, Index act) {
  WideDeepConfig c;
  c.obs_dim = obs;
  c.act_dim = act;
  c.state_hidden = {16};
  c.deep_hidden = {16};
  c.n_fm = 3;
  return c;
}

struct FitData {
  Matrix obs, act;
  Vector target;
};

FitData noise_data(Index obs, Index act, Index n, Rng& rng) {
  return {random_matrix(obs, n, rng).cast<Scalar>(), random_matrix(act, n, rng).cast<Scalar>(),
          random_matrix(n, 1, rng).cast<Scalar>()};
}

TEST(CriticFitter, RejectsFewerSamplesThanMinibatches) {
  const WideDeepCritic critic(fit_config(2, 3));
  Rng rng(30);
  Vector p(critic.num_params());
  critic.init(p.data(), rng);
  const Vector p0 = p;
  nn::Adam adam(critic.num_params());
  CriticFitter fitter(critic, {.epochs = 2, .minibatches = 8});
  const FitData d = noise_data(2, 3, 7, rng);
  expect_error([&] { fitter.fit(p, adam, d.obs, d.act, d.target, rng); },
               {"7 samples", "8 minibatches"});
  EXPECT_EQ(p, p0);
  EXPECT_EQ(adam.steps(), 0);
  const FitData enough = noise_data(2, 3, 8, rng);
  EXPECT_NO_THROW(fitter.fit(p, adam, enough.obs, enough.act, enough.target, rng));
  EXPECT_EQ(adam.steps(), 16);  // epochs x minibatches
}

// The fit cuts every minibatch into two halves; run on a pool of either
// size or without one, the parameters must come out bit-identical (odd
// minibatch sizes, and a minibatch of one sample with an empty half).
TEST(CriticFitter, ResultDoesNotDependOnThePool) {
  const WideDeepCritic critic(fit_config(2, 3));
  for (const auto& [n, minibatches] : {std::pair<Index, int>{45, 3}, {4, 4}}) {
    Rng data_rng(40);
    Vector p0(critic.num_params());
    critic.init(p0.data(), data_rng);
    const FitData d = noise_data(2, 3, n, data_rng);
    std::vector<Vector> results;
    std::vector<double> losses;
    for (int threads : {0, 1, 2}) {
      std::unique_ptr<ThreadPool> pool;
      if (threads > 0) pool = std::make_unique<ThreadPool>(threads);
      Vector p = p0;
      nn::Adam adam(critic.num_params());
      CriticFitter fitter(critic, {.epochs = 3, .minibatches = minibatches});
      fitter.use_pool(pool.get());
      Rng rng(41);
      losses.push_back(fitter.fit(p, adam, d.obs, d.act, d.target, rng));
      results.push_back(p);
    }
    EXPECT_NE(results[0], p0);
    for (size_t i = 1; i < results.size(); ++i) {
      EXPECT_EQ(results[i], results[0]) << "n " << n << ", case " << i;
      EXPECT_EQ(losses[i], losses[0]);
    }
  }
}

TEST(CriticFitter, RejectsBadConfigAndData) {
  const WideDeepCritic critic(fit_config(2, 3));
  expect_error([&] { CriticFitter(critic, {.epochs = 0}); }, {"epochs must be positive"});
  expect_error([&] { CriticFitter(critic, {.minibatches = 0}); }, {"minibatches must be positive"});
  expect_error([&] { CriticFitter(critic, {.learning_rate = -1e-3}); }, {"learning rate"});
  Rng rng(31);
  Vector p = Vector::Zero(critic.num_params());
  nn::Adam adam(critic.num_params());
  CriticFitter fitter(critic, {.minibatches = 2});
  FitData d = noise_data(2, 3, 10, rng);
  expect_error([&] { fitter.fit(p, adam, d.obs, d.act, d.target.head(9), rng); },
               {"10 observations, 10 actions and 9 targets"});
  expect_error([&] { fitter.mse(p, d.obs.topRows(1), d.act, d.target); },
               {"rows 1/3, expected 2/3"});
  Vector short_p = Vector::Zero(5);
  expect_error([&] { fitter.fit(short_p, adam, d.obs, d.act, d.target, rng); }, {"5 parameters"});
}

TEST(CriticFitter, MseIsTheMeanSquaredResidual) {
  const WideDeepCritic critic(fit_config(2, 3));
  Rng rng(32);
  Vector p(critic.num_params());
  critic.init(p.data(), rng);
  const FitData d = noise_data(2, 3, 9, rng);
  CriticFitter fitter(critic, {});
  WideDeepCritic::Cache cache;
  const auto& q = critic.forward(p.data(), d.obs, d.act, cache);
  double expected = 0.0;
  for (Index j = 0; j < 9; ++j)
    expected += std::pow(static_cast<double>(q[j]) - static_cast<double>(d.target[j]), 2) / 9.0;
  EXPECT_NEAR(fitter.mse(p, d.obs, d.act, d.target), expected, 1e-6 * expected);
}

// With learning rate 0 nothing moves, so fit() must return the mean over the
// minibatches of their MSE under the documented order: a Fisher-Yates
// shuffle per epoch from rng, minibatches of floor(B / minibatches)
// consecutive shuffled indices, the leftover samples unused.
TEST(CriticFitter, ReturnsTheLastEpochsMeanMinibatchMse) {
  const WideDeepCritic critic(fit_config(2, 3));
  Rng init_rng(33);
  Vector p(critic.num_params());
  critic.init(p.data(), init_rng);
  p *= 30.0f;  // a critic far from the zero target, so minibatch MSEs differ
  const Index n = 11;
  const int minibatches = 3;
  const FitData d = noise_data(2, 3, n, init_rng);
  nn::Adam adam(critic.num_params());
  CriticFitter fitter(critic, {.epochs = 2, .minibatches = minibatches, .learning_rate = 0.0});
  Rng rng(34), replay(34);
  const Vector p0 = p;
  const double got = fitter.fit(p, adam, d.obs, d.act, d.target, rng);
  EXPECT_EQ(p, p0);

  std::vector<Index> perm(static_cast<size_t>(n));
  std::iota(perm.begin(), perm.end(), Index{0});
  const Index mb = n / minibatches;
  double expected = 0.0;
  std::vector<double> per_minibatch;
  for (int epoch = 0; epoch < 2; ++epoch) {
    for (Index i = n - 1; i > 0; --i)
      std::swap(perm[static_cast<size_t>(i)],
                perm[static_cast<size_t>(replay.below(static_cast<std::uint64_t>(i + 1)))]);
    if (epoch == 0) continue;
    for (int k = 0; k < minibatches; ++k) {
      Matrix o(2, mb), a(3, mb);
      Vector t(mb);
      for (Index j = 0; j < mb; ++j) {
        const Index s = perm[static_cast<size_t>(k * mb + j)];
        o.col(j) = d.obs.col(s);
        a.col(j) = d.act.col(s);
        t[j] = d.target[s];
      }
      per_minibatch.push_back(fitter.mse(p, o, a, t));
      expected += per_minibatch.back() / minibatches;
    }
  }
  ASSERT_GT(*std::max_element(per_minibatch.begin(), per_minibatch.end()) -
                *std::min_element(per_minibatch.begin(), per_minibatch.end()),
            0.01 * expected);
  EXPECT_NEAR(got, expected, 1e-5 * expected);
  // The whole batch's MSE is a different number (it includes the leftover
  // sample and weights the minibatches differently).
  EXPECT_GT(std::abs(fitter.mse(p, d.obs, d.act, d.target) - expected), 1e-4 * expected);
}

// One full-batch step through an Adam whose epsilon dwarfs the gradient moves
// the parameters by -lr g / epsilon (Adam's first step is lr g / (|g| + eps)),
// which exposes the gradient itself: it must be that of mean (Q - target)^2,
// optionally clipped to the global norm.
TEST(CriticFitter, StepsAlongTheGradientOfTheMeanSquaredError) {
  const WideDeepConfig config = fit_config(2, 3);
  const WideDeepCritic critic(config);
  const CriticD critic_d(config);
  Rng rng(35);
  const Vector p0 = random_params(critic_d, rng).cast<Scalar>();
  const FitData d = noise_data(2, 3, 6, rng);

  CriticD::Cache cache;
  const VectorD pd = p0.cast<double>();
  const MatrixD obs = d.obs.cast<double>(), act = d.act.cast<double>();
  const RowD residual =
      critic_d.forward(pd.data(), obs, act, cache) - RowD(d.target.cast<double>().transpose());
  VectorD g = VectorD::Zero(critic_d.num_params());
  critic_d.backward(pd.data(), obs, act, cache, (2.0 / 6.0) * residual, g.data(), nullptr);
  ASSERT_GT(g.norm(), 0.5);

  const double eps = 1e6;
  for (double max_norm : {0.0, 0.1}) {
    Vector p = p0;
    nn::Adam adam(critic.num_params(), {.epsilon = eps});
    CriticFitter fitter(
        critic, {.epochs = 1, .minibatches = 1, .learning_rate = eps, .max_grad_norm = max_norm});
    const double loss = fitter.fit(p, adam, d.obs, d.act, d.target, rng);
    EXPECT_NEAR(loss, residual.squaredNorm() / 6.0, 1e-5 * loss);
    const VectorD step = (p - p0).cast<double>();
    const VectorD expected = max_norm > 0 ? VectorD(-g * (max_norm / g.norm())) : VectorD(-g);
    EXPECT_LT((step - expected).cwiseAbs().maxCoeff(), 2e-3 * expected.cwiseAbs().maxCoeff())
        << "max_grad_norm " << max_norm;
  }
}

// Early stopping's contract, against plain fits of 1, 2, ... epochs from the
// same start (the same shuffles): it keeps the parameters after e epochs,
// where e + 1 is the first epoch whose held-out MSE is not below the best
// so far, reports that held-out MSE, and draws the same minibatch orders.
// Pure-noise targets on 48 samples: the fit first learns the targets' mean
// and then memorises, so the held-out error turns within a few epochs.
TEST(CriticFitter, EarlyStoppingKeepsTheEpochBeforeTheHeldOutErrorRises) {
  const WideDeepCritic critic(fit_config(2, 3));
  Rng data_rng(50);
  Vector p0(critic.num_params());
  critic.init(p0.data(), data_rng);
  FitData train = noise_data(2, 3, 48, data_rng);
  FitData held = noise_data(2, 3, 48, data_rng);
  train.target.array() += 0.7f;  // a mean to learn first
  held.target.array() += 0.7f;
  const CriticFitConfig config{.epochs = 60, .minibatches = 4, .learning_rate = 1e-2};
  auto plain = [&](int epochs) {
    Vector p = p0;
    nn::Adam adam(critic.num_params());
    CriticFitter fitter(critic, {.epochs = epochs,
                                 .minibatches = config.minibatches,
                                 .learning_rate = config.learning_rate});
    Rng rng(51);
    fitter.fit(p, adam, train.obs, train.act, train.target, rng);
    return std::pair{p, fitter.mse(p, held.obs, held.act, held.target)};
  };
  CriticFitter reference(critic, config);
  std::vector<double> held_mse{reference.mse(p0, held.obs, held.act, held.target)};
  int expected = -1;
  for (int e = 1; e <= config.epochs && expected < 0; ++e) {
    held_mse.push_back(plain(e).second);
    if (!(held_mse[static_cast<size_t>(e)] <
          *std::min_element(held_mse.begin(), held_mse.end() - 1)))
      expected = e - 1;
  }
  ASSERT_GT(expected, 0) << "the data should first be learnable";
  ASSERT_LT(expected, config.epochs - 1) << "and then memorised";

  Vector p = p0;
  nn::Adam adam(critic.num_params());
  CriticFitter fitter(critic, config);
  Rng rng(51);
  const CriticFitResult r = fitter.fit_early_stopping(p, adam, train.obs, train.act, train.target,
                                                      held.obs, held.act, held.target, rng);
  EXPECT_EQ(r.epochs, expected);
  EXPECT_EQ(p, plain(expected).first);
  EXPECT_NEAR(r.holdout_mse, held_mse[static_cast<size_t>(expected)], 1e-6 * r.holdout_mse);
  EXPECT_LT(r.holdout_mse, held_mse[0]);
  EXPECT_TRUE(std::isfinite(r.loss));
  // Run one epoch past the kept ones, then reset: Adam took those steps.
  EXPECT_EQ(adam.steps(), static_cast<long>(expected + 1) * config.minibatches);
}

// When no epoch helps on the held-out set, the parameters stay where they
// started and the reported training loss is theirs.
TEST(CriticFitter, EarlyStoppingCanKeepNoEpoch) {
  const WideDeepCritic critic(fit_config(2, 3));
  Rng rng(52);
  Vector p(critic.num_params());
  critic.init(p.data(), rng);
  const FitData train = noise_data(2, 3, 32, rng);
  FitData held = noise_data(2, 3, 32, rng);
  held.target = -train.target;  // what the fit learns makes the held-out error worse
  held.obs = train.obs;
  held.act = train.act;
  const Vector p0 = p;
  nn::Adam adam(critic.num_params());
  CriticFitter fitter(critic, {.epochs = 5, .minibatches = 2, .learning_rate = 1e-2});
  const CriticFitResult r = fitter.fit_early_stopping(p, adam, train.obs, train.act, train.target,
                                                      held.obs, held.act, held.target, rng);
  EXPECT_EQ(r.epochs, 0);
  EXPECT_EQ(p, p0);
  EXPECT_NEAR(r.loss, fitter.mse(p0, train.obs, train.act, train.target), 1e-6 * r.loss);
  EXPECT_NEAR(r.holdout_mse, fitter.mse(p0, held.obs, held.act, held.target), 1e-6 * r.holdout_mse);
  Matrix empty(2, 0);
  expect_error(
      [&] {
        fitter.fit_early_stopping(p, adam, train.obs, train.act, train.target, empty, Matrix(3, 0),
                                  Vector(0), rng);
      },
      {"held-out set is empty"});
}

// The partition learner relies on V V^T finding the action pairs that
// interact. Target: q(s, a) = a0 a3 - 0.8 a1 a4 + 1.2 a2 a5 + (C s)^T a + s0/2
// plus N(0, 0.3^2) noise, whose Hessian in a has exactly three off-diagonal
// pairs. The fitted mean |offdiag(V V^T)| must single them out, beta_1 V V^T
// must carry their signed weights, and the MSE must come close to the noise
// variance. The networks are small (one hidden layer of 8) because a fit's
// excess error over the noise is about sigma^2 * (parameters / samples): with
// 64 x 64 networks and a few thousand samples that alone would exceed the
// noise variance, and this test is about the structure, not capacity.
TEST(CriticFitter, RecoversAPlantedInteractionStructure) {
  const Index obs_dim = 3, m = 6, n = 4096, n_test = 2048;
  const double sigma = 0.3;
  Rng rng(40);
  const MatrixD c = random_matrix(m, obs_dim, rng, 0.5);
  const std::vector<std::tuple<Index, Index, double>> pairs = {
      {0, 3, 1.0}, {1, 4, -0.8}, {2, 5, 1.2}};
  auto make = [&](Index count) {
    FitData d{random_matrix(obs_dim, count, rng).cast<Scalar>(),
              random_matrix(m, count, rng).cast<Scalar>(), Vector(count)};
    for (Index b = 0; b < count; ++b) {
      const VectorD s = d.obs.col(b).cast<double>(), a = d.act.col(b).cast<double>();
      double q = (c * s).dot(a) + 0.5 * s[0];
      for (const auto& [i, j, w] : pairs) q += w * a[i] * a[j];
      d.target[b] = static_cast<Scalar>(q + sigma * rng.normal());
    }
    return d;
  };
  const FitData train = make(n);
  const FitData test = make(n_test);

  WideDeepConfig config;
  config.obs_dim = obs_dim;
  config.act_dim = m;
  config.state_hidden = {8};
  config.deep_hidden = {8};
  config.n_fm = 4;
  const WideDeepCritic critic(config);
  Vector p(critic.num_params());
  critic.init(p.data(), rng);
  nn::Adam adam(critic.num_params());
  CriticFitter fitter(critic, {.epochs = 150, .minibatches = 32, .learning_rate = 3e-3});
  const double noise_var = sigma * sigma;
  ASSERT_GT(fitter.mse(p, test.obs, test.act, test.target), 20 * noise_var);
  const double train_mse = fitter.fit(p, adam, train.obs, train.act, train.target, rng);
  const double test_mse = fitter.mse(p, test.obs, test.act, test.target);
  EXPECT_GT(train_mse, 0.8 * noise_var);
  EXPECT_LT(train_mse, 1.25 * noise_var);
  EXPECT_GT(test_mse, 0.8 * noise_var);
  EXPECT_LT(test_mse, 1.4 * noise_var);

  WideDeepCritic::Cache cache;
  critic.forward(p.data(), test.obs, test.act, cache);
  MatrixD h = MatrixD::Zero(m, m);
  critic.accumulate_abs_interaction(cache, h);
  h /= static_cast<double>(n_test);
  double planted_min = std::numeric_limits<double>::infinity(), other_max = 0.0;
  for (Index i = 0; i < m; ++i)
    for (Index j = i + 1; j < m; ++j) {
      bool planted = false;
      for (const auto& [pi, pj, w] : pairs) planted = planted || (i == pi && j == pj);
      if (planted) {
        planted_min = std::min(planted_min, h(i, j));
      } else {
        other_max = std::max(other_max, h(i, j));
      }
    }
  EXPECT_GT(planted_min, 3 * other_max) << "mean |offdiag V V^T|:\n" << h;

  MatrixD mean_hessian = MatrixD::Zero(m, m);
  Matrix one;
  for (Index b = 0; b < n_test; ++b) {
    critic.interaction(p.data(), cache, b, one);
    mean_hessian += one.cast<double>() / static_cast<double>(n_test);
  }
  for (const auto& [i, j, w] : pairs)
    EXPECT_NEAR(mean_hessian(i, j), w, 0.15 * std::abs(w))
        << i << "," << j << ": mean beta_1 V V^T\n"
        << mean_hessian;
}

}  // namespace
}  // namespace posa::critic
