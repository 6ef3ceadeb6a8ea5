// Tests of posa/nn/param_spans.hpp: the spans themselves, the vector
// operations over them against plain loops, the whole vector's exact
// results for one span over it, Adam over spans against the whole-vector
// step, and a masked network's live spans against its mask.

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "error_matchers.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/nn/adam.hpp"
#include "posa/nn/mlp.hpp"
#include "posa/nn/param_spans.hpp"

namespace posa::nn {
namespace {

Vector random_vector(Index n, Rng& rng) {
  Vector v(n);
  for (Index i = 0; i < n; ++i) v[i] = static_cast<Scalar>(rng.normal());
  return v;
}

// Whether entry i lies in a span, by a walk of the spans.
std::vector<bool> covered(const ParamSpans& live, Index n) {
  std::vector<bool> in(static_cast<size_t>(n), false);
  for (const Span& s : live.spans())
    for (Index i = s.begin; i < s.begin + s.size; ++i) in[static_cast<size_t>(i)] = true;
  return in;
}

// Spans over 3,000 entries: single entries, short runs, a run longer than
// Adam's chunk of 1,024, and gaps between them.
ParamSpans scattered() {
  ParamSpans live;
  live.add(3, 1);
  live.add(4, 2);  // extends [3, 4) to [3, 6)
  live.add(10, 1);
  live.add(40, 7);
  live.add(100, 1500);
  live.add(1700, 0);  // empty: nothing
  live.add(2999, 1);
  return live;
}

TEST(ParamSpans, AddCoalescesAndCounts) {
  const ParamSpans live = scattered();
  ASSERT_EQ(live.spans().size(), 5u);
  EXPECT_EQ(live.spans()[0].begin, 3);
  EXPECT_EQ(live.spans()[0].size, 3);
  EXPECT_EQ(live.count(), 3 + 1 + 7 + 1500 + 1);
  EXPECT_EQ(live.end(), 3000);
  EXPECT_FALSE(live.is_whole(3000));
  EXPECT_TRUE(ParamSpans::whole(12).is_whole(12));
  EXPECT_FALSE(ParamSpans::whole(12).is_whole(13));
  EXPECT_TRUE(ParamSpans().is_whole(0));
  ParamSpans bad = live;
  testing::expect_error([&] { bad.add(2000, 4); },
                        {"parameter span [2000, 2004) is out of order or negative"});
  testing::expect_error([&] { bad.add(3000, -1); }, {"out of order or negative"});
}

TEST(ParamSpans, OperationsTouchTheSpansAloneAsPlainLoopsDo) {
  Rng rng(5);
  const Index n = 3000;
  const ParamSpans live = scattered();
  const std::vector<bool> in = covered(live, n);
  const Vector a = random_vector(n, rng), b = random_vector(n, rng);
  Vector zeroed = a, added = a, scaled = a;
  zero(live, zeroed);
  add(live, added, b);
  scale(live, scaled, Scalar(-0.375));
  double squares = 0.0;
  for (Index i = 0; i < n; ++i) {
    const bool live_i = in[static_cast<size_t>(i)];
    EXPECT_EQ(zeroed[i], live_i ? Scalar(0) : a[i]) << i;
    EXPECT_EQ(added[i], live_i ? a[i] + b[i] : a[i]) << i;
    EXPECT_EQ(scaled[i], live_i ? a[i] * Scalar(-0.375) : a[i]) << i;
    if (live_i) squares += static_cast<double>(a[i]) * static_cast<double>(a[i]);
  }
  EXPECT_NEAR(squared_norm(live, a), squares, 1e-12 * squares);
  Vector short_v = Vector::Zero(2999);
  testing::expect_error([&] { zero(live, short_v); },
                        {"parameter spans reach entry 3000 of a vector of 2999"});
}

// One span over the whole vector gives the whole vector's results bit for
// bit: an unmasked run's update is unchanged.
TEST(ParamSpans, OneSpanIsTheWholeVectorExactly) {
  Rng rng(6);
  const Index n = 2053;
  const ParamSpans live = ParamSpans::whole(n);
  const Vector a = random_vector(n, rng), b = random_vector(n, rng);
  EXPECT_EQ(squared_norm(live, a), a.cast<double>().squaredNorm());
  Vector x = a;
  add(live, x, b);
  EXPECT_EQ(x, Vector(a + b));
  scale(live, x, Scalar(0.3));
  EXPECT_EQ(x, Vector((a + b) * Scalar(0.3)));
  zero(live, x);
  EXPECT_EQ(x, Vector::Zero(n));
}

// Adam over spans: the live entries take exactly the whole-vector step of
// a vector whose other entries and gradients are zero; the others keep
// their values and moments whatever they hold. One whole span is the
// whole-vector step.
TEST(ParamSpans, AdamOverSpansIsTheWholeStepOfTheLiveEntries) {
  Rng rng(7);
  const Index n = 3000;
  const ParamSpans live = scattered();
  const std::vector<bool> in = covered(live, n);
  AdamConfig config;
  config.weight_decay = 0.01;
  Adam spans(n, config), whole(n, config), one_span(n, config);
  Vector p = random_vector(n, rng);
  for (Index i = 0; i < n; ++i)
    if (!in[static_cast<size_t>(i)]) p[i] = 0;
  Vector p_whole = p, p_one = p, p_spans = p;
  for (Index i = 0; i < n; ++i)
    if (!in[static_cast<size_t>(i)]) p_spans[i] = 9;  // never read nor written
  for (int t = 0; t < 3; ++t) {
    Vector g = random_vector(n, rng);
    for (Index i = 0; i < n; ++i)
      if (!in[static_cast<size_t>(i)]) g[i] = 0;
    whole.step(p_whole, g, 1e-2);
    one_span.step(p_one, g, 1e-2, ParamSpans::whole(n));
    for (Index i = 0; i < n; ++i)
      if (!in[static_cast<size_t>(i)]) g[i] = 5;  // never read
    spans.step(p_spans, g, 1e-2, live);
  }
  EXPECT_EQ(p_one, p_whole);
  EXPECT_EQ(one_span.first_moment(), whole.first_moment());
  EXPECT_EQ(one_span.second_moment(), whole.second_moment());
  EXPECT_EQ(spans.steps(), 3);
  for (Index i = 0; i < n; ++i) {
    if (in[static_cast<size_t>(i)]) {
      EXPECT_EQ(p_spans[i], p_whole[i]) << i;
      EXPECT_EQ(spans.second_moment()[i], whole.second_moment()[i]) << i;
    } else {
      EXPECT_EQ(p_spans[i], Scalar(9)) << i;
      EXPECT_EQ(spans.first_moment()[i], Scalar(0)) << i;
    }
  }
  Vector short_p = Vector::Zero(10), short_g = Vector::Zero(10);
  Adam small(10);
  testing::expect_error([&] { small.step(short_p, short_g, 1e-2, live); },
                        {"Adam: a parameter span reaches past the parameters"});
}

// A masked network's live spans: every dense layer whole, a sparse layer's
// kept weights and bias, nothing else; at an offset in its owner's vector.
TEST(ParamSpans, AMaskedNetworksLiveSpansAreItsKeptWeightsAndBiases) {
  using MlpF = MlpT<Scalar>;
  MlpF net(100, {64, 96}, 24);
  Rng rng(8);
  Vector mask = Vector::Zero(net.num_params());
  for (Index l = 0; l < net.num_layers(); ++l) {
    auto w = net.weight(mask.data(), l);
    for (Index j = 0; j < w.cols(); ++j)
      for (Index i = 0; i < w.rows(); ++i) w(i, j) = rng.uniform() < 0.01 ? 1 : 0;
    net.bias(mask.data(), l).setOnes();  // the biases are never masked
  }
  net.weight(mask.data(), 1).setConstant(1);  // layer 1 keeps every weight: dense
  net.use_mask(mask);
  ASSERT_TRUE(net.sparse(0) && !net.sparse(1) && net.sparse(2));
  const Index offset = 17;
  ParamSpans live;
  live.add(0, 3);
  net.add_live_spans(offset, live);
  const std::vector<bool> in = covered(live, offset + net.num_params());
  for (Index i = 0; i < 3; ++i) EXPECT_TRUE(in[static_cast<size_t>(i)]);
  for (Index i = 3; i < offset; ++i) EXPECT_FALSE(in[static_cast<size_t>(i)]);
  Index expected = 3;
  for (Index i = 0; i < net.num_params(); ++i) {
    EXPECT_EQ(in[static_cast<size_t>(offset + i)], mask[i] != 0) << i;
    expected += mask[i] != 0 ? 1 : 0;
  }
  EXPECT_EQ(live.count(), expected);
  // Unmasked, the network is one span.
  const MlpF dense(100, {64, 96}, 24);
  ParamSpans whole;
  dense.add_live_spans(0, whole);
  EXPECT_TRUE(whole.is_whole(dense.num_params()));
}

}  // namespace
}  // namespace posa::nn
