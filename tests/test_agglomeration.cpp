// The average-linkage split and the linkage rule of auto_k against a plain
// implementation of their definitions (written here, from
// docs/ESTIMATORS.md's "Learning the partition"): at every step merge the
// two groups with the largest mean weight between them, the first such
// pair in (a, b) order on ties; the linkage rule's K is the group count
// after the last merge whose mean exceeds tau times the median weight
// between the groups left (for the final merge, between the two it joins).
// The library's version caches each row's best partner and keeps the
// weights between groups ranked; it must give the same partitions and the
// same K, ties included.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "posa/core/rng.hpp"
#include "posa/partition/partition.hpp"
#include "posa/partition/split.hpp"

namespace posa::partition {
namespace {

struct PlainAgglomeration {
  MatrixD between;
  std::vector<double> size;
  std::vector<bool> alive;
  std::vector<int> label;

  explicit PlainAgglomeration(const MatrixD& g)
      : between(g),
        size(static_cast<size_t>(g.rows()), 1.0),
        alive(static_cast<size_t>(g.rows()), true),
        label(static_cast<size_t>(g.rows())) {
    for (size_t i = 0; i < label.size(); ++i) label[i] = static_cast<int>(i);
  }
  struct Pair {
    int a = -1, b = -1;
    double mean = -1.0;
  };
  [[nodiscard]] Pair closest() const {
    const int m = static_cast<int>(between.rows());
    Pair best;
    for (int a = 0; a < m; ++a)
      for (int b = a + 1; b < m; ++b) {
        if (!alive[static_cast<size_t>(a)] || !alive[static_cast<size_t>(b)]) continue;
        const double mean =
            between(a, b) / (size[static_cast<size_t>(a)] * size[static_cast<size_t>(b)]);
        if (mean > best.mean) best = {a, b, mean};
      }
    return best;
  }
  void merge(const Pair& p) {
    between.row(p.a) += between.row(p.b);
    between.col(p.a) += between.col(p.b);
    between(p.a, p.a) = 0.0;
    size[static_cast<size_t>(p.a)] += size[static_cast<size_t>(p.b)];
    alive[static_cast<size_t>(p.b)] = false;
    for (int& l : label)
      if (l == p.b) l = p.a;
  }
  [[nodiscard]] double median_between(const MatrixD& g) const {
    std::vector<double> cross;
    for (size_t i = 0; i < label.size(); ++i)
      for (size_t j = i + 1; j < label.size(); ++j)
        if (label[i] != label[j]) cross.push_back(g(static_cast<Index>(i), static_cast<Index>(j)));
    std::sort(cross.begin(), cross.end());
    const double pos = 0.5 * static_cast<double>(cross.size() - 1);
    const auto lo = static_cast<size_t>(std::floor(pos));
    const size_t hi = std::min(lo + 1, cross.size() - 1);
    return cross[lo] + (pos - static_cast<double>(lo)) * (cross[hi] - cross[lo]);
  }
};

Partition plain_split(const MatrixD& g, int k) {
  PlainAgglomeration groups(g);
  for (int n = static_cast<int>(g.rows()); n > k; --n) groups.merge(groups.closest());
  return Partition::from_labels(groups.label);
}

int plain_auto_k(const MatrixD& g, double tau) {
  const int m = static_cast<int>(g.rows());
  PlainAgglomeration groups(g);
  int k = m;
  for (int n = m; n > 1; --n) {
    const auto best = groups.closest();
    const double before = n == 2 ? groups.median_between(g) : 0.0;
    groups.merge(best);
    const double floor = n == 2 ? before : groups.median_between(g);
    if (best.mean > tau * floor) k = n - 1;
  }
  return k;
}

// Symmetric, zero diagonal. kind 0: continuous noise; 1: small integers
// (many ties); 2: planted blocks of 4 plus noise; 3: all equal; 4: 1 plus
// a few units in the last place (the ranking's high bits all equal, some
// exact ties).
MatrixD weights(int m, int kind, Rng& rng) {
  MatrixD g = MatrixD::Zero(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < i; ++j) {
      double w = 0.0;
      if (kind == 0) w = std::abs(rng.normal());
      if (kind == 1) w = static_cast<double>(rng.below(3));
      if (kind == 2) w = (i / 4 == j / 4 ? 1.0 : 0.0) + 0.3 * std::abs(rng.normal());
      if (kind == 3) w = 1.0;
      if (kind == 4) w = 1.0 + static_cast<double>(rng.below(40)) * 0x1p-52;
      g(i, j) = g(j, i) = w;
    }
  return g;
}

TEST(Agglomeration, SplitIsThePlainAverageLinkage) {
  Rng rng(21);
  for (int m : {1, 2, 3, 5, 8, 13, 31, 64})
    for (int kind = 0; kind < 5; ++kind) {
      const MatrixD g = weights(m, kind, rng);
      for (int k : {1, 2, (m + 1) / 2, m}) {
        if (k > m) continue;
        EXPECT_EQ(split(g, k, SplitMethod::kAverageLinkage), plain_split(g, k))
            << "m " << m << ", kind " << kind << ", K " << k;
      }
    }
}

TEST(Agglomeration, LinkageRuleIsThePlainOne) {
  Rng rng(22);
  for (int m : {1, 2, 3, 5, 8, 13, 31, 64})
    for (int kind = 0; kind < 5; ++kind) {
      const MatrixD g = weights(m, kind, rng);
      for (double tau : {0.0, 1.5, 2.0, 3.0})
        EXPECT_EQ(auto_k(g, tau, AutoKRule::kLinkage), plain_auto_k(g, tau))
            << "m " << m << ", kind " << kind << ", tau " << tau;
    }
}

// auto_split's one agglomeration gives the plain rule's K and the plain
// split at that K; the other rules and methods are auto_k then split. One
// scratch serves every size, large to small and back.
TEST(Agglomeration, AutoSplitIsThePlainRuleThenThePlainSplit) {
  Rng rng(24);
  SplitScratch scratch;
  for (int m : {64, 1, 2, 3, 5, 8, 13, 31, 64})
    for (int kind = 0; kind < 5; ++kind) {
      MatrixD g = weights(m, kind, rng);
      if (kind == 0 && m > 2) g(1, 2) *= 1.0 + 1e-9;  // not exactly symmetric
      for (double tau : {0.0, 1.5, 2.0, 3.0}) {
        const AutoSplit s =
            auto_split(g, tau, AutoKRule::kLinkage, SplitMethod::kAverageLinkage, scratch);
        const int k = plain_auto_k(g, tau);
        EXPECT_EQ(s.k, k) << "m " << m << ", kind " << kind << ", tau " << tau;
        EXPECT_EQ(s.partition, plain_split(g, k))
            << "m " << m << ", kind " << kind << ", tau " << tau;
        const AutoSplit c = auto_split(g, tau, AutoKRule::kComponents, SplitMethod::kGreedy);
        EXPECT_EQ(c.k, auto_k(g, tau, AutoKRule::kComponents));
        EXPECT_EQ(c.partition, split(g, c.k, SplitMethod::kGreedy));
      }
    }
  Rng planted(25);
  const MatrixD g = weights(200, 2, planted);
  const AutoSplit s = auto_split(g, 2.0, AutoKRule::kLinkage, SplitMethod::kAverageLinkage);
  EXPECT_EQ(s.k, plain_auto_k(g, 2.0));
  EXPECT_EQ(s.partition, plain_split(g, s.k));
  EXPECT_GT(s.k, 1);
  EXPECT_LT(s.k, 200);
}

// A size where the cached partners matter: many merges and rows sharing
// partners; the planted blocks are mostly found.
TEST(Agglomeration, LargerPlantedMatrix) {
  Rng rng(23);
  const MatrixD g = weights(200, 2, rng);
  const Partition p = split(g, 50, SplitMethod::kAverageLinkage);
  EXPECT_EQ(p, plain_split(g, 50));
  EXPECT_EQ(auto_k(g, 2.0, AutoKRule::kLinkage), plain_auto_k(g, 2.0));
  std::vector<int> labels(200);
  for (int i = 0; i < 200; ++i) labels[static_cast<size_t>(i)] = i / 4;
  EXPECT_GE(adjusted_rand_index(p, Partition::from_labels(labels)), 0.9);
}

}  // namespace
}  // namespace posa::partition
