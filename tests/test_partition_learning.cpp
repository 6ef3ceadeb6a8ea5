// Tests for partition learning: the adjusted Rand index, the split methods
// (hand-made graphs and planted partitions), auto K, and the learner
// (warm-up, smoothing, hysteresis, fixed K, save/load, input checks).

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "error_matchers.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/io/bytes.hpp"
#include "posa/partition/learner.hpp"
#include "posa/partition/partition.hpp"
#include "posa/partition/split.hpp"

namespace {

using posa::Index;
using posa::MatrixD;
using posa::Partition;
using posa::Rng;
using posa::partition::adjusted_rand_index;
using posa::partition::auto_k;
using posa::partition::AutoKRule;
using posa::partition::LearnerConfig;
using posa::partition::PartitionLearner;
using posa::partition::split;
using posa::partition::SplitMethod;
using posa::testing::expect_error;

constexpr SplitMethod kAllMethods[] = {SplitMethod::kGreedy, SplitMethod::kAverageLinkage,
                                       SplitMethod::kSpectral, SplitMethod::kRecursiveCut};

// A symmetric matrix with the given upper-triangle edges, zero elsewhere.
MatrixD graph(int m, const std::vector<std::pair<std::pair<int, int>, double>>& edges) {
  MatrixD w = MatrixD::Zero(m, m);
  for (const auto& [ij, weight] : edges) w(ij.first, ij.second) = w(ij.second, ij.first) = weight;
  return w;
}

// k blocks of sizes >= 2 on randomly permuted dims (the remaining dims go
// to random blocks), never all contiguous for k >= 2.
Partition planted(int m, int k, Rng& rng) {
  for (;;) {
    std::vector<int> sizes(static_cast<size_t>(k), 2);
    for (int extra = 2 * k; extra < m; ++extra) ++sizes[rng.below(static_cast<std::uint64_t>(k))];
    std::vector<int> order(static_cast<size_t>(m));
    std::iota(order.begin(), order.end(), 0);
    for (size_t i = order.size() - 1; i > 0; --i) std::swap(order[i], order[rng.below(i + 1)]);
    std::vector<std::vector<int>> blocks;
    size_t next = 0;
    bool contiguous = true;
    for (int s : sizes) {
      std::vector<int> b(
          order.begin() + static_cast<std::ptrdiff_t>(next),
          order.begin() + static_cast<std::ptrdiff_t>(next + static_cast<size_t>(s)));
      std::sort(b.begin(), b.end());
      for (size_t i = 1; i < b.size(); ++i) contiguous = contiguous && b[i] == b[i - 1] + 1;
      blocks.push_back(std::move(b));
      next += static_cast<size_t>(s);
    }
    if (!contiguous || k == 1) return Partition(m, std::move(blocks));
  }
}

// Clean planted weights: inside a block U(0.5, 1.5), across blocks U(0, 0.01).
MatrixD clean_weights(const Partition& p, Rng& rng) {
  const int m = p.num_dims();
  MatrixD w = MatrixD::Zero(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = i + 1; j < m; ++j)
      w(i, j) = w(j, i) = p.same_block(i, j) ? rng.uniform(0.5, 1.5) : rng.uniform(0.0, 0.01);
  return w;
}

// What a critic's statistic might look like: |planted strength + sigma N(0, 1)|.
MatrixD noisy_weights(const MatrixD& signal, double sigma, Rng& rng) {
  const Index m = signal.rows();
  MatrixD w = MatrixD::Zero(m, m);
  for (Index i = 0; i < m; ++i)
    for (Index j = i + 1; j < m; ++j)
      w(i, j) = w(j, i) = std::abs(signal(i, j) + sigma * rng.normal());
  return w;
}

MatrixD planted_signal(const Partition& p) {
  const int m = p.num_dims();
  MatrixD s = MatrixD::Zero(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j)
      if (i != j && p.same_block(i, j)) s(i, j) = 1.0;
  return s;
}

// ---------------------------------------------------------------------------
// Adjusted Rand index

TEST(PartitionLearningAri, IdenticalPartitionsScoreOne) {
  const Partition p = Partition::parse(7, "0,5|1,3,6|2,4");
  EXPECT_DOUBLE_EQ(adjusted_rand_index(p, p), 1.0);
  // The 0/0 cases: both one block, both singletons.
  EXPECT_DOUBLE_EQ(adjusted_rand_index(Partition::single_block(5), Partition::single_block(5)),
                   1.0);
  EXPECT_DOUBLE_EQ(adjusted_rand_index(Partition::singletons(5), Partition::singletons(5)), 1.0);
  EXPECT_DOUBLE_EQ(adjusted_rand_index(Partition::single_block(1), Partition::singletons(1)), 1.0);
}

TEST(PartitionLearningAri, HandComputedValues) {
  // {0,1,2|3,4,5} against {0,1|2,3|4,5}: 2 agreeing pairs, sum_a = 6,
  // sum_b = 3, 15 pairs: (2 - 6*3/15) / ((6+3)/2 - 6*3/15) = 0.8 / 3.3 = 8/33.
  const Partition a = Partition::parse(6, "0,1,2|3,4,5");
  const Partition b = Partition::parse(6, "0,1|2,3|4,5");
  EXPECT_NEAR(adjusted_rand_index(a, b), 8.0 / 33.0, 1e-15);
  // Labels {0,0,1,1} against {0,0,1,2}: (1 - 2/6) / (1.5 - 2/6) = 4/7.
  EXPECT_NEAR(adjusted_rand_index(Partition::from_labels({0, 0, 1, 1}),
                                  Partition::from_labels({0, 0, 1, 2})),
              4.0 / 7.0, 1e-15);
  // {0,1|2,3} against {0,2|1,3}: no agreeing pair, (0 - 4/6) / (2 - 4/6) = -1/2.
  EXPECT_NEAR(adjusted_rand_index(Partition::parse(4, "0,1|2,3"), Partition::parse(4, "0,2|1,3")),
              -0.5, 1e-15);
  // One block against singletons: the index equals its expectation.
  EXPECT_NEAR(adjusted_rand_index(Partition::single_block(6), Partition::singletons(6)), 0.0,
              1e-15);
}

TEST(PartitionLearningAri, SymmetricAndInvariantToLabelsAndDimOrder) {
  Rng rng(11);
  for (int trial = 0; trial < 50; ++trial) {
    const int m = 3 + static_cast<int>(rng.below(15));
    std::vector<int> la(static_cast<size_t>(m)), lb(static_cast<size_t>(m));
    for (auto& l : la) l = static_cast<int>(rng.below(4));
    for (auto& l : lb) l = static_cast<int>(rng.below(5));
    const Partition a = Partition::from_labels(la);
    const Partition b = Partition::from_labels(lb);
    const double ari = adjusted_rand_index(a, b);
    EXPECT_DOUBLE_EQ(adjusted_rand_index(b, a), ari);
    // Renaming labels (here: an affine map that reverses their order).
    std::vector<int> renamed(la.size());
    for (size_t i = 0; i < la.size(); ++i) renamed[i] = 100 - 7 * la[i];
    EXPECT_DOUBLE_EQ(adjusted_rand_index(Partition::from_labels(renamed), b), ari);
    // Relabelling the dims of both partitions the same way.
    std::vector<int> perm(static_cast<size_t>(m));
    std::iota(perm.begin(), perm.end(), 0);
    for (size_t i = perm.size() - 1; i > 0; --i) std::swap(perm[i], perm[rng.below(i + 1)]);
    std::vector<int> pa(la.size()), pb(lb.size());
    for (size_t i = 0; i < la.size(); ++i) {
      pa[static_cast<size_t>(perm[i])] = la[i];
      pb[static_cast<size_t>(perm[i])] = lb[i];
    }
    EXPECT_NEAR(adjusted_rand_index(Partition::from_labels(pa), Partition::from_labels(pb)), ari,
                1e-12);
    EXPECT_LE(ari, 1.0);
  }
}

TEST(PartitionLearningAri, NearZeroForRandomPartitions) {
  Rng rng(5);
  double sum = 0.0;
  const int trials = 400;
  for (int t = 0; t < trials; ++t) {
    std::vector<int> la(30), lb(30);
    for (auto& l : la) l = static_cast<int>(rng.below(4));
    for (auto& l : lb) l = static_cast<int>(rng.below(4));
    sum += adjusted_rand_index(Partition::from_labels(la), Partition::from_labels(lb));
  }
  EXPECT_NEAR(sum / trials, 0.0, 0.01);
}

TEST(PartitionLearningAri, RejectsDifferentDimCounts) {
  expect_error(
      [] { (void)adjusted_rand_index(Partition::single_block(3), Partition::single_block(4)); },
      {"adjusted_rand_index", "3", "4"});
}

// ---------------------------------------------------------------------------
// Split methods

TEST(PartitionLearningSplit, GreedyIsSingleLinkage) {
  // Heaviest first: (3,4) 6, (0,1) 5, (1,2) 4, (2,3) 3, (0,5) 2, (4,5) 1.
  const MatrixD w = graph(
      6,
      {{{0, 1}, 5.0}, {{1, 2}, 4.0}, {{3, 4}, 6.0}, {{4, 5}, 1.0}, {{2, 3}, 3.0}, {{0, 5}, 2.0}});
  EXPECT_EQ(split(w, 5, SplitMethod::kGreedy).to_string(), "0|1|2|3,4|5");
  EXPECT_EQ(split(w, 4, SplitMethod::kGreedy).to_string(), "0,1|2|3,4|5");
  EXPECT_EQ(split(w, 3, SplitMethod::kGreedy).to_string(), "0,1,2|3,4|5");
  // Chaining: the 3-edge joins everything but dim 5.
  EXPECT_EQ(split(w, 2, SplitMethod::kGreedy).to_string(), "0,1,2,3,4|5");
  EXPECT_EQ(split(w, 1, SplitMethod::kGreedy).to_string(), "0,1,2,3,4,5");
  EXPECT_EQ(split(w, 6, SplitMethod::kGreedy).to_string(), "0|1|2|3|4|5");
}

TEST(PartitionLearningSplit, AverageLinkageOnHandMadeGraph) {
  // Same graph: after {3,4}, {0,1} and {0,1,2} the mean links are
  // {0,1,2}-{3,4} 3/6, {0,1,2}-{5} 2/3, {3,4}-{5} 1/2, so 5 joins {0,1,2}.
  const MatrixD w = graph(
      6,
      {{{0, 1}, 5.0}, {{1, 2}, 4.0}, {{3, 4}, 6.0}, {{4, 5}, 1.0}, {{2, 3}, 3.0}, {{0, 5}, 2.0}});
  EXPECT_EQ(split(w, 3, SplitMethod::kAverageLinkage).to_string(), "0,1,2|3,4|5");
  EXPECT_EQ(split(w, 2, SplitMethod::kAverageLinkage).to_string(), "0,1,2,5|3,4");
}

TEST(PartitionLearningSplit, RecursiveCutOnHandMadeGraph) {
  // A triangle {0,2,4} (weights 5) and a triangle {1,3,5} (5, 6, 4) joined
  // by one edge of 1: the minimum cut is that edge. Next, isolating 3 costs
  // 5 + 4 = 9, less than 5's 10, 1's 11 or any cut of {0,2,4} (10).
  const MatrixD w = graph(6, {{{0, 2}, 5.0},
                              {{0, 4}, 5.0},
                              {{2, 4}, 5.0},
                              {{1, 3}, 5.0},
                              {{1, 5}, 6.0},
                              {{3, 5}, 4.0},
                              {{4, 5}, 1.0}});
  EXPECT_EQ(split(w, 2, SplitMethod::kRecursiveCut).to_string(), "0,2,4|1,3,5");
  EXPECT_EQ(split(w, 3, SplitMethod::kRecursiveCut).to_string(), "0,2,4|1,5|3");
}

TEST(PartitionLearningSplit, EveryMethodRecoversCleanPlantedPartitions) {
  Rng rng(2024);
  for (SplitMethod method : kAllMethods) {
    for (int m : {6, 12, 20, 40}) {
      for (int k = 2; k <= 8 && 2 * k <= m; ++k) {
        for (int rep = 0; rep < 3; ++rep) {
          const Partition truth = planted(m, k, rng);
          const MatrixD w = clean_weights(truth, rng);
          const Partition got = split(w, k, method);
          EXPECT_TRUE(got == truth)
              << posa::partition::split_method_name(method) << " m=" << m << " k=" << k << ": got "
              << got.to_string() << ", planted " << truth.to_string();
        }
      }
    }
  }
}

TEST(PartitionLearningSplit, ExactlyKBlocksEvenWithoutStructure) {
  Rng rng(3);
  for (SplitMethod method : kAllMethods) {
    const int m = 9;
    MatrixD zero = MatrixD::Zero(m, m);
    MatrixD ones = MatrixD::Ones(m, m);
    MatrixD random(m, m);
    for (int i = 0; i < m; ++i)
      for (int j = i; j < m; ++j) random(i, j) = random(j, i) = rng.uniform();
    for (const MatrixD* w : {&zero, &ones, &random})
      for (int k = 1; k <= m; ++k)
        EXPECT_EQ(split(*w, k, method).num_blocks(), k)
            << posa::partition::split_method_name(method) << " k=" << k;
  }
}

TEST(PartitionLearningSplit, DeterministicAndDiagonalIgnored) {
  Rng rng(8);
  const Partition truth = planted(20, 4, rng);
  const MatrixD w = noisy_weights(planted_signal(truth), 0.6, rng);
  for (SplitMethod method : kAllMethods) {
    const Partition first = split(w, 4, method);
    for (int rep = 0; rep < 3; ++rep) EXPECT_TRUE(split(MatrixD(w), 4, method) == first);
    MatrixD odd_diagonal = w;
    for (int i = 0; i < 20; ++i) odd_diagonal(i, i) = i % 2 == 0 ? 1e6 : -3.0;
    odd_diagonal(3, 3) = std::numeric_limits<double>::quiet_NaN();
    EXPECT_TRUE(split(odd_diagonal, 4, method) == first)
        << posa::partition::split_method_name(method);
  }
}

TEST(PartitionLearningSplit, ToleratesFloatRoundingAsymmetry) {
  Rng rng(4);
  const Partition truth = planted(12, 3, rng);
  MatrixD w = clean_weights(truth, rng);
  w(0, 1) *= 1.0 + 1e-7;
  w(5, 2) *= 1.0 - 1e-7;
  for (SplitMethod method : kAllMethods) EXPECT_TRUE(split(w, 3, method) == truth);
}

// The tiled symmetric part is Eigen's (w + w^T) / 2 with a zero diagonal,
// bit for bit, for sizes below, at and across the tile.
TEST(PartitionLearningSplit, SymmetricPartIsTheMeanOfBothTriangles) {
  posa::Rng rng(31);
  for (int m : {1, 2, 31, 32, 33, 70}) {
    MatrixD w(m, m);
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < m; ++i) w(i, j) = std::abs(rng.normal());
    MatrixD expected = 0.5 * (w + w.transpose());
    expected.diagonal().setZero();
    MatrixD out(3, 5);
    posa::partition::symmetric_part(w, out);
    EXPECT_EQ(out, expected) << "m " << m;
  }
  MatrixD w = MatrixD::Ones(3, 3);
  expect_error([&] { posa::partition::symmetric_part(w, w); }, {"another matrix"});
  MatrixD out;
  expect_error([&] { posa::partition::symmetric_part(MatrixD::Ones(2, 3), out); },
               {"square", "2x3"});
}

TEST(PartitionLearningSplit, RejectsBadInput) {
  const MatrixD good = MatrixD::Ones(4, 4);
  expect_error([] { (void)split(MatrixD::Ones(3, 4), 2, SplitMethod::kGreedy); },
               {"square", "3x4"});
  expect_error([] { (void)split(MatrixD(0, 0), 1, SplitMethod::kGreedy); }, {"empty"});
  expect_error([&] { (void)split(good, 0, SplitMethod::kSpectral); }, {"1..4", "got 0"});
  expect_error([&] { (void)split(good, 5, SplitMethod::kSpectral); }, {"1..4", "got 5"});
  MatrixD asym = good;
  asym(0, 2) = 2.0;
  expect_error([&] { (void)split(asym, 2, SplitMethod::kAverageLinkage); },
               {"not symmetric", "(2,0)", "(0,2)"});
  MatrixD negative = good;
  negative(1, 3) = negative(3, 1) = -0.5;
  expect_error([&] { (void)split(negative, 2, SplitMethod::kGreedy); },
               {"negative", "-0.5", "(3,1)"});
  MatrixD nan = good;
  nan(2, 1) = nan(1, 2) = std::numeric_limits<double>::quiet_NaN();
  expect_error([&] { (void)split(nan, 2, SplitMethod::kRecursiveCut); }, {"non-finite", "(2,1)"});
  MatrixD inf = good;
  inf(0, 3) = inf(3, 0) = std::numeric_limits<double>::infinity();
  expect_error([&] { (void)split(inf, 2, SplitMethod::kSpectral); }, {"non-finite"});
  // Both triangles are checked: an entry bad on one side only is named,
  // not reported as an asymmetry.
  MatrixD upper_nan = good;
  upper_nan(1, 2) = std::numeric_limits<double>::quiet_NaN();
  expect_error([&] { (void)split(upper_nan, 2, SplitMethod::kGreedy); }, {"non-finite", "(1,2)"});
  MatrixD lower_negative = good;
  lower_negative(2, 0) = -1.0;
  expect_error([&] { (void)split(lower_negative, 2, SplitMethod::kGreedy); },
               {"negative", "-1", "(2,0)"});
  expect_error([&] { (void)split(good, 2, static_cast<SplitMethod>(42)); }, {"unknown method"});
  const auto linkage = [](const MatrixD& w, double tau) {
    (void)posa::partition::auto_split(w, tau, posa::partition::AutoKRule::kLinkage,
                                      SplitMethod::kAverageLinkage);
  };
  expect_error([&] { linkage(negative, 2.0); }, {"auto_split", "negative", "(3,1)"});
  expect_error([&] { linkage(asym, 2.0); }, {"auto_split", "not symmetric"});
  MatrixD lower_inf = good;
  lower_inf(3, 0) = std::numeric_limits<double>::infinity();
  expect_error([&] { linkage(lower_inf, 2.0); }, {"auto_split", "non-finite", "(3,0)"});
  expect_error([&] { linkage(good, -1.0); }, {"auto_split", "tau", "-1"});
  expect_error([&] { linkage(good, std::nan("")); }, {"auto_split", "tau"});
}

TEST(PartitionLearningSplit, MethodNamesRoundTrip) {
  for (SplitMethod method : kAllMethods)
    EXPECT_EQ(posa::partition::parse_split_method(posa::partition::split_method_name(method)),
              method);
  EXPECT_EQ(posa::partition::parse_split_method("greedy"), SplitMethod::kGreedy);
  EXPECT_EQ(posa::partition::parse_split_method("spectral"), SplitMethod::kSpectral);
  expect_error([] { (void)posa::partition::parse_split_method("kmeans"); },
               {"'kmeans'", "greedy, average, spectral, mincut"});
  const std::string msg =
      posa::testing::error_message([] { (void)posa::partition::parse_split_method(""); });
  EXPECT_EQ(msg.find('\n'), std::string::npos);
}

// ---------------------------------------------------------------------------
// auto K

TEST(PartitionLearningAutoK, CountsComponents) {
  // Components {0,1}, {2,3,4}, {5}; tau = 0 drops exactly the zero edges.
  const MatrixD w = graph(6, {{{0, 1}, 1.0}, {{2, 3}, 0.5}, {{3, 4}, 2.0}});
  EXPECT_EQ(auto_k(w, 0.0), 3);
  EXPECT_EQ(auto_k(MatrixD::Zero(5, 5), 0.0), 5);
  EXPECT_EQ(auto_k(MatrixD::Ones(5, 5), 0.0), 1);
  EXPECT_EQ(auto_k(MatrixD::Ones(1, 1), 3.0), 1);
}

TEST(PartitionLearningAutoK, ThresholdIsTauTimesMedian) {
  // Off-diagonal values {1, 1, 1, 1, 4, 4}: median 1.
  MatrixD w = MatrixD::Ones(4, 4);
  w(0, 1) = w(1, 0) = 4.0;
  w(2, 3) = w(3, 2) = 4.0;
  EXPECT_EQ(auto_k(w, 0.5), 1);
  EXPECT_EQ(auto_k(w, 0.999), 1);
  // Edges equal to the threshold are dropped: only the 4s remain.
  EXPECT_EQ(auto_k(w, 1.0), 2);
  EXPECT_EQ(auto_k(w, 3.9), 2);
  EXPECT_EQ(auto_k(w, 4.0), 4);
  EXPECT_EQ(auto_k(w, 100.0), 4);
  // Even count: the median is the mean of the middle two (here 1 and 4).
  MatrixD v = MatrixD::Ones(4, 4);
  v(0, 1) = v(1, 0) = 4.0;
  v(2, 3) = v(3, 2) = 4.0;
  v(0, 2) = v(2, 0) = 4.0;
  EXPECT_EQ(auto_k(v, 1.0), 1);  // threshold 2.5: 4s connect 1-0-2-3
  EXPECT_EQ(auto_k(v, 1.7), 4);  // threshold 4.25: nothing left
}

TEST(PartitionLearningAutoK, FindsPlantedBlockCount) {
  Rng rng(9);
  for (int m : {6, 12, 20, 40})
    for (int k = 2; k <= 8 && 2 * k <= m; ++k) {
      const Partition truth = planted(m, k, rng);
      MatrixD w = clean_weights(truth, rng);
      // Cross edges at most 0.01, in-block at least 0.5: any tau between
      // 0.01 / median and 0.5 / median separates them.
      EXPECT_EQ(auto_k(w, 0.0), 1);
      for (int i = 0; i < m; ++i)
        for (int j = 0; j < m; ++j)
          if (!truth.same_block(i, j)) w(i, j) = 0.0;
      EXPECT_EQ(auto_k(w, 0.0), k) << "m=" << m << " k=" << k;
    }
}

TEST(PartitionLearningAutoK, RejectsBadTau) {
  const MatrixD w = MatrixD::Ones(3, 3);
  expect_error([&] { (void)auto_k(w, -1.0); }, {"tau", ">= 0", "-1"});
  expect_error([&] { (void)auto_k(w, std::numeric_limits<double>::quiet_NaN()); }, {"tau"});
  expect_error([] { (void)auto_k(MatrixD::Ones(2, 3), 1.0); }, {"square"});
  expect_error([&] { (void)auto_k(w, -1.0, AutoKRule::kLinkage); }, {"tau", ">= 0", "-1"});
  expect_error([&] { (void)auto_k(w, 1.0, static_cast<AutoKRule>(7)); }, {"unknown rule", "7"});
}

TEST(PartitionLearningAutoK, TwoArgumentFormIsTheComponentsRule) {
  // Two heavy blocks {0,1,2}, {3,4,5} joined by one heavy edge.
  MatrixD w = MatrixD::Constant(6, 6, 0.2);
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      if (i / 3 == j / 3) w(i, j) = 1.0;
  w(0, 3) = w(3, 0) = 1.0;
  EXPECT_EQ(auto_k(w, 2.0), 1);
  EXPECT_EQ(auto_k(w, 2.0, AutoKRule::kComponents), 1);
  EXPECT_EQ(auto_k(w, 2.0, AutoKRule::kLinkage), 2) << auto_k(w, 2.0, AutoKRule::kLinkage);
}

TEST(PartitionLearningAutoK, RuleNamesRoundTrip) {
  for (AutoKRule rule : {AutoKRule::kComponents, AutoKRule::kLinkage})
    EXPECT_EQ(posa::partition::parse_auto_k_rule(posa::partition::auto_k_rule_name(rule)), rule);
  EXPECT_EQ(posa::partition::parse_auto_k_rule("components"), AutoKRule::kComponents);
  EXPECT_EQ(posa::partition::parse_auto_k_rule("linkage"), AutoKRule::kLinkage);
  EXPECT_STREQ(posa::partition::auto_k_rule_name(static_cast<AutoKRule>(5)), "unknown");
  expect_error([] { (void)posa::partition::parse_auto_k_rule("average"); },
               {"'average'", "components, linkage"});
  expect_error([] { (void)posa::partition::parse_auto_k_rule("Linkage"); }, {"'Linkage'"});
  expect_error([] { (void)posa::partition::parse_auto_k_rule(""); }, {"auto-K rule"});
  expect_error([] { (void)posa::partition::default_tau(static_cast<AutoKRule>(5)); },
               {"unknown auto-K rule"});
  // The learner's tau is the one its rule was tuned for.
  const LearnerConfig c;
  EXPECT_EQ(c.tau, posa::partition::default_tau(c.auto_rule));
}

TEST(PartitionLearningAutoK, LinkageFindsCleanPlantedPartitions) {
  Rng rng(21);
  const double tau = posa::partition::default_tau(AutoKRule::kLinkage);
  int cases = 0;
  for (int m : {6, 7, 12, 20, 31, 40})
    for (int k = 2; k <= 8 && 2 * k <= m; ++k) {
      const Partition truth = planted(m, k, rng);
      const MatrixD w = clean_weights(truth, rng);
      const int found = auto_k(w, tau, AutoKRule::kLinkage);
      EXPECT_EQ(found, k) << "m=" << m << " k=" << k;
      // The groups the rule stopped at are average linkage's split.
      EXPECT_EQ(split(w, found, SplitMethod::kAverageLinkage), truth)
          << "m=" << m << " k=" << k << ": "
          << split(w, found, SplitMethod::kAverageLinkage).to_string() << " vs "
          << truth.to_string();
      ++cases;
    }
  EXPECT_EQ(cases, 30);
}

TEST(PartitionLearningAutoK, LinkageWithTauZeroJoinsPositiveWeight) {
  Rng rng(4);
  for (int m : {6, 20})
    for (int k : {2, 3}) {
      const Partition truth = planted(m, k, rng);
      MatrixD w = clean_weights(truth, rng);
      EXPECT_EQ(auto_k(w, 0.0, AutoKRule::kLinkage), 1);
      for (int i = 0; i < m; ++i)
        for (int j = 0; j < m; ++j)
          if (!truth.same_block(i, j)) w(i, j) = 0.0;
      EXPECT_EQ(auto_k(w, 0.0, AutoKRule::kLinkage), k) << "m=" << m << " k=" << k;
    }
  EXPECT_EQ(auto_k(MatrixD::Zero(5, 5), 0.0, AutoKRule::kLinkage), 5);
  EXPECT_EQ(auto_k(MatrixD::Ones(1, 1), 2.0, AutoKRule::kLinkage), 1);
}

TEST(PartitionLearningAutoK, OneSpuriousEdgeFoolsComponentsNotLinkage) {
  // Three blocks of four, in-block weights about 1, cross-block about 0.2,
  // and one cross-block edge as heavy as an in-block one.
  Rng rng(5);
  const Partition truth = Partition::parse(12, "0,3,6,9|1,4,7,10|2,5,8,11");
  MatrixD w = MatrixD::Zero(12, 12);
  for (int i = 0; i < 12; ++i)
    for (int j = i + 1; j < 12; ++j)
      w(i, j) = w(j, i) = truth.same_block(i, j) ? rng.uniform(0.8, 1.2) : rng.uniform(0.1, 0.3);
  const double tau = 2.0;
  // Without the edge both rules see three blocks.
  EXPECT_EQ(auto_k(w, tau, AutoKRule::kComponents), 3);
  EXPECT_EQ(auto_k(w, tau, AutoKRule::kLinkage), 3);
  w(0, 1) = w(1, 0) = 0.7;
  EXPECT_EQ(auto_k(w, tau, AutoKRule::kComponents), 2);
  EXPECT_EQ(auto_k(w, tau, AutoKRule::kLinkage), 3);
  const Partition found =
      split(w, auto_k(w, tau, AutoKRule::kLinkage), SplitMethod::kAverageLinkage);
  EXPECT_EQ(found, truth) << found.to_string();
}

TEST(PartitionLearningAutoK, LinkageCountsNoisyBlocksWhereComponentsCollapse) {
  // Like a fitted critic's statistic on 40 dims with 8 blocks: in-block
  // about 1, cross-block half-normal noise about a fifth of that, whose
  // tail puts many single cross edges above twice the median.
  Rng rng(8);
  const Partition truth = planted(40, 8, rng);
  MatrixD w = MatrixD::Zero(40, 40);
  for (int i = 0; i < 40; ++i)
    for (int j = i + 1; j < 40; ++j)
      w(i, j) = w(j, i) =
          truth.same_block(i, j) ? rng.uniform(0.5, 1.5) : std::abs(0.25 * rng.normal());
  const double tau = 2.0;
  EXPECT_LE(auto_k(w, tau, AutoKRule::kComponents), 2);
  const int k = auto_k(w, tau, AutoKRule::kLinkage);
  EXPECT_EQ(k, 8);
  EXPECT_GT(adjusted_rand_index(split(w, k, SplitMethod::kAverageLinkage), truth), 0.95);
}

TEST(PartitionLearningAutoK, LinkageFloorIgnoresInBlockMajority) {
  // K = 2 with blocks of 10 and 2: 46 of the 66 pairs lie inside blocks, so
  // the median of all pairs is an in-block weight.
  Rng rng(6);
  const Partition truth = Partition::parse(12, "0,1,2,3,4,5,6,7,8,9|10,11");
  MatrixD w = MatrixD::Zero(12, 12);
  for (int i = 0; i < 12; ++i)
    for (int j = i + 1; j < 12; ++j)
      w(i, j) = w(j, i) = truth.same_block(i, j) ? rng.uniform(0.8, 1.2) : rng.uniform(0.1, 0.3);
  EXPECT_EQ(auto_k(w, 2.0, AutoKRule::kLinkage), 2) << auto_k(w, 2.0, AutoKRule::kLinkage);
  // The components rule's threshold, 2 x an in-block weight, drops every edge.
  EXPECT_EQ(auto_k(w, 2.0, AutoKRule::kComponents), 12) << auto_k(w, 2.0, AutoKRule::kComponents);
}

// ---------------------------------------------------------------------------
// PartitionLearner

LearnerConfig config_with(int subspaces, int warmup, double smoothing, int patience) {
  LearnerConfig c;
  c.subspaces = subspaces;
  c.warmup = warmup;
  c.smoothing = smoothing;
  c.patience = patience;
  return c;
}

TEST(PartitionLearningLearner, KeepsOneBlockDuringWarmup) {
  Rng rng(1);
  const Partition truth = planted(12, 3, rng);
  const MatrixD w = clean_weights(truth, rng);
  for (int subspaces : {0, 3}) {
    PartitionLearner learner(12, config_with(subspaces, 4, 0.5, 3));
    EXPECT_TRUE(learner.current() == Partition::single_block(12));
    for (int t = 1; t <= 4; ++t) {
      EXPECT_TRUE(learner.update(w) == Partition::single_block(12)) << "update " << t;
      EXPECT_EQ(learner.updates(), t);
    }
    // The first split is taken at once, without waiting for patience.
    EXPECT_TRUE(learner.update(w) == truth) << learner.current().to_string();
  }
  // No warm-up: the first update already splits.
  PartitionLearner eager(12, config_with(3, 0, 0.9, 3));
  EXPECT_TRUE(eager.update(w) == truth);
}

TEST(PartitionLearningLearner, SmoothingFollowsTheFormula) {
  Rng rng(6);
  const double alpha = 0.7;
  PartitionLearner learner(5, config_with(2, 1, alpha, 1));
  MatrixD expected = MatrixD::Zero(5, 5);
  for (int t = 0; t < 6; ++t) {
    MatrixD h(5, 5);
    for (int i = 0; i < 5; ++i)
      for (int j = i; j < 5; ++j) h(i, j) = h(j, i) = rng.uniform(0.0, 3.0);
    learner.update(h);
    MatrixD offdiag = h;
    offdiag.diagonal().setZero();
    expected = alpha * expected + (1.0 - alpha) * offdiag;
    EXPECT_LT((learner.smoothed() - expected).cwiseAbs().maxCoeff(), 1e-14) << "update " << t + 1;
  }
  // alpha = 0: the smoothed matrix is the last statistic.
  PartitionLearner raw(3, config_with(0, 0, 0.0, 1));
  const MatrixD h = graph(3, {{{0, 1}, 2.0}, {{1, 2}, 0.5}});
  raw.update(MatrixD::Ones(3, 3));
  raw.update(h);
  EXPECT_EQ(raw.smoothed(), h);
}

TEST(PartitionLearningLearner, RecoversPlantedPartitionFromNoise) {
  Rng rng(77);
  for (int subspaces : {-1, 0}) {
    for (int m : {12, 20}) {
      const int k = m == 12 ? 3 : 4;
      const Partition truth = planted(m, k, rng);
      const MatrixD signal = planted_signal(truth);
      LearnerConfig c;  // the defaults
      c.subspaces = subspaces < 0 ? k : 0;
      PartitionLearner learner(m, c);
      int correct_late = 0;
      for (int t = 1; t <= 60; ++t) {
        // Noise large enough that single iterations mislead.
        const Partition& p = learner.update(noisy_weights(signal, 0.5, rng));
        if (t <= c.warmup) {
          EXPECT_EQ(p.num_blocks(), 1);
        }
        if (t > 40 && p == truth) ++correct_late;
      }
      EXPECT_EQ(correct_late, 20) << "m=" << m << " subspaces=" << c.subspaces << ": "
                                  << learner.current().to_string() << " vs " << truth.to_string();
    }
  }
}

TEST(PartitionLearningLearner, RawSplitsWouldFlapOnTheSameNoise) {
  // The reason for smoothing: the same noise makes per-iteration splits
  // disagree with the planted partition most of the time.
  Rng rng(77);
  const Partition truth = planted(20, 4, rng);
  const MatrixD signal = planted_signal(truth);
  int wrong = 0;
  for (int t = 0; t < 40; ++t)
    if (!(split(noisy_weights(signal, 0.5, rng), 4, SplitMethod::kGreedy) == truth)) ++wrong;
  EXPECT_GT(wrong, 20);
}

TEST(PartitionLearningLearner, FixedSubspacesAreRespected) {
  Rng rng(12);
  const Partition truth = planted(15, 3, rng);
  const MatrixD signal = planted_signal(truth);
  for (int k : {1, 2, 4, 7, 15}) {
    PartitionLearner learner(15, config_with(k, 2, 0.8, 2));
    for (int t = 1; t <= 20; ++t) {
      const Partition& p = learner.update(noisy_weights(signal, 0.3, rng));
      EXPECT_EQ(p.num_blocks(), t <= 2 ? 1 : k) << "k=" << k << " update " << t;
    }
  }
}

TEST(PartitionLearningLearner, PatienceDelaysAChange) {
  const Partition a = Partition::parse(6, "0,1,2|3,4,5");
  const Partition b = Partition::parse(6, "0,3,4|1,2,5");
  const MatrixD wa = planted_signal(a);
  const MatrixD wb = planted_signal(b);
  for (int patience : {1, 2, 4}) {
    // No smoothing, so that the split follows the input at once.
    PartitionLearner learner(6, config_with(2, 0, 0.0, patience));
    EXPECT_TRUE(learner.update(wa) == a);
    for (int t = 1; t < patience; ++t) {
      EXPECT_TRUE(learner.update(wb) == a) << "patience " << patience << ", update " << t;
      EXPECT_TRUE(learner.candidate() == b);
    }
    EXPECT_TRUE(learner.update(wb) == b) << "patience " << patience;
    EXPECT_TRUE(learner.candidate() == b);
  }
}

TEST(PartitionLearningLearner, AnAgreeingUpdateResetsTheCount) {
  const Partition a = Partition::parse(6, "0,1,2|3,4,5");
  const Partition b = Partition::parse(6, "0,3,4|1,2,5");
  PartitionLearner learner(6, config_with(2, 0, 0.0, 3));
  learner.update(planted_signal(a));
  learner.update(planted_signal(b));
  learner.update(planted_signal(b));
  EXPECT_TRUE(learner.update(planted_signal(a)) == a);
  EXPECT_TRUE(learner.update(planted_signal(b)) == a);
  EXPECT_TRUE(learner.update(planted_signal(b)) == a);
  EXPECT_TRUE(learner.update(planted_signal(b)) == b);
}

TEST(PartitionLearningLearner, VaryingDisagreementStillReplacesTheCurrentPartition) {
  // Three different splits in a row, none equal to the current partition:
  // after `patience` of them the latest is adopted.
  const Partition a = Partition::parse(6, "0,1,2|3,4,5");
  const Partition b = Partition::parse(6, "0,3,4|1,2,5");
  const Partition c = Partition::parse(6, "0,1,5|2,3,4");
  const Partition d = Partition::parse(6, "0,2,4|1,3,5");
  PartitionLearner learner(6, config_with(2, 0, 0.0, 3));
  learner.update(planted_signal(a));
  EXPECT_TRUE(learner.update(planted_signal(b)) == a);
  EXPECT_TRUE(learner.update(planted_signal(c)) == a);
  EXPECT_TRUE(learner.candidate() == c);
  EXPECT_TRUE(learner.update(planted_signal(d)) == d);
}

TEST(PartitionLearningLearner, SaveLoadResumesIdentically) {
  Rng data_rng(31);
  const Partition truth = planted(16, 4, data_rng);
  const MatrixD signal = planted_signal(truth);
  std::vector<MatrixD> inputs;
  for (int t = 0; t < 60; ++t) inputs.push_back(noisy_weights(signal, 0.9, data_rng));
  for (int subspaces : {0, 4}) {
    LearnerConfig c;
    c.subspaces = subspaces;
    PartitionLearner reference(16, c);
    for (int save_at : {3, 12, 25}) {
      PartitionLearner first(16, c);
      for (int t = 0; t < save_at; ++t) first.update(inputs[static_cast<size_t>(t)]);
      posa::io::ByteWriter out;
      first.save(out);
      const std::vector<std::uint8_t> bytes = out.take();
      PartitionLearner resumed(16, c);
      posa::io::ByteReader in(bytes, "learner state");
      resumed.load(in);
      in.expect_end();
      EXPECT_EQ(resumed.updates(), save_at);
      EXPECT_TRUE(resumed.current() == first.current());
      EXPECT_TRUE(resumed.candidate() == first.candidate());
      EXPECT_EQ(resumed.smoothed(), first.smoothed());
      for (int t = save_at; t < 60; ++t) {
        const Partition& a = first.update(inputs[static_cast<size_t>(t)]);
        const Partition& b = resumed.update(inputs[static_cast<size_t>(t)]);
        ASSERT_TRUE(a == b) << "save at " << save_at << ", update " << t + 1;
        ASSERT_TRUE(first.candidate() == resumed.candidate());
        ASSERT_EQ(first.smoothed(), resumed.smoothed());
      }
    }
  }
}

TEST(PartitionLearningLearner, LoadRejectsMismatchedOrCorruptState) {
  PartitionLearner learner(5, LearnerConfig{});
  learner.update(MatrixD::Ones(5, 5));
  posa::io::ByteWriter out;
  learner.save(out);
  const std::vector<std::uint8_t> bytes = out.bytes();

  PartitionLearner other(6, LearnerConfig{});
  posa::io::ByteReader in(bytes, "checkpoint section 'partition'");
  expect_error([&] { other.load(in); }, {"checkpoint section 'partition'", "5 dims", "6"});

  std::vector<std::uint8_t> truncated(bytes.begin(), bytes.end() - 3);
  PartitionLearner same(5, LearnerConfig{});
  posa::io::ByteReader short_in(truncated, "state");
  expect_error([&] { same.load(short_in); }, {"state", "truncated"});

  posa::io::ByteWriter wrong;
  wrong.put_string("something else");
  const std::vector<std::uint8_t> wrong_bytes = wrong.bytes();
  posa::io::ByteReader wrong_in(wrong_bytes, "state");
  expect_error([&] { same.load(wrong_in); }, {"does not hold a partition learner"});
  // A failed load leaves the learner as it was.
  EXPECT_EQ(same.updates(), 0);
}

TEST(PartitionLearningLearner, RejectsBadConfigAndInput) {
  const auto make = [](int m, LearnerConfig c) { PartitionLearner learner(m, c); };
  LearnerConfig c;
  expect_error([&] { make(0, c); }, {"at least 1"});
  c.subspaces = 5;
  expect_error([&] { make(4, c); }, {"subspaces", "0..4", "got 5"});
  c = LearnerConfig{};
  c.subspaces = -1;
  expect_error([&] { make(4, c); }, {"subspaces", "got -1"});
  c = LearnerConfig{};
  c.smoothing = 1.0;
  expect_error([&] { make(4, c); }, {"smoothing", "[0, 1)", "got 1"});
  c.smoothing = -0.1;
  expect_error([&] { make(4, c); }, {"smoothing"});
  c = LearnerConfig{};
  c.tau = -2.0;
  expect_error([&] { make(4, c); }, {"tau", "got -2"});
  c.tau = std::numeric_limits<double>::infinity();
  expect_error([&] { make(4, c); }, {"tau"});
  c = LearnerConfig{};
  c.warmup = -1;
  expect_error([&] { make(4, c); }, {"warmup", "got -1"});
  c = LearnerConfig{};
  c.patience = 0;
  expect_error([&] { make(4, c); }, {"patience", ">= 1", "got 0"});
  c = LearnerConfig{};
  c.method = static_cast<SplitMethod>(9);
  expect_error([&] { make(4, c); }, {"unknown split method"});
  c = LearnerConfig{};
  c.auto_rule = static_cast<AutoKRule>(9);
  expect_error([&] { make(4, c); }, {"unknown auto-K rule", "9"});

  PartitionLearner learner(4, LearnerConfig{});
  expect_error([&] { learner.update(MatrixD::Ones(3, 3)); }, {"3x3", "expected 4x4"});
  MatrixD negative = MatrixD::Ones(4, 4);
  negative(0, 1) = negative(1, 0) = -1.0;
  expect_error([&] { learner.update(negative); }, {"Hessian statistic", "negative"});
  MatrixD nan = MatrixD::Ones(4, 4);
  nan(2, 3) = nan(3, 2) = std::numeric_limits<double>::quiet_NaN();
  expect_error([&] { learner.update(nan); }, {"Hessian statistic", "non-finite"});
  // Rejected input leaves the state untouched.
  EXPECT_EQ(learner.updates(), 0);
  EXPECT_EQ(learner.smoothed(), MatrixD::Zero(4, 4));
}

}  // namespace
