#pragma once
// The average-linkage agglomeration (UPGMA) behind split(kAverageLinkage)
// and auto_k(kLinkage), and the weights between its groups.
//
// The merge order is the plain algorithm's: at every step the two groups
// with the largest mean weight between them, the first such pair in (a, b)
// order (a < b), b merged into a. Scanning all pairs for it costs O(m^2) a
// merge and O(m^3) in all (43.6 s at m = 1000, docs/RESULTS.md, "How each
// phase grows with the action dimension"). Here every row keeps its best
// partner among the later rows, so finding the pair is a scan of m cached
// candidates, and a merge recomputes only the rows whose candidate it
// changed: O(m) a merge unless many rows shared a partner.

#include <vector>

#include "posa/core/types.hpp"

namespace posa::partition::detail {

class Agglomeration {
 public:
  // g: m x m, symmetric, non-negative off the diagonal (split's checks).
  explicit Agglomeration(const MatrixD& g);

  struct Pair {
    int a = -1, b = -1;  // a < b; a = -1 when one group is left
    double mean = -1.0;  // mean weight between the two groups
  };
  [[nodiscard]] Pair closest() const;
  void merge(const Pair& p);  // group b into group a

  // Each dim's group: the index of the group's row (its smallest dim).
  [[nodiscard]] const std::vector<int>& labels() const { return label_; }
  [[nodiscard]] const std::vector<int>& members(int group) const {
    return members_[static_cast<size_t>(group)];
  }

 private:
  [[nodiscard]] double mean(int a, int b) const;
  void refresh(int a);  // row a's best partner among the live rows after it

  MatrixD between_;  // total weight between groups, by their rows
  std::vector<double> size_;
  std::vector<bool> alive_;
  std::vector<int> label_;
  std::vector<std::vector<int>> members_;
  std::vector<Pair> best_;  // per row a: the first b > a of the largest mean
};

// The weights g(i, j) between dims of different groups, as groups merge:
// their median after each merge in O(log m) instead of a sort of m^2
// values. Every pair is ranked once by weight; a Fenwick tree counts the
// ranks still present.
class CrossWeights {
 public:
  explicit CrossWeights(const MatrixD& g);
  // The pairs between a member of one group and a member of the other
  // leave the set (the two groups are about to merge).
  void remove_between(const std::vector<int>& a, const std::vector<int>& b);
  // The median of the weights present, interpolated as split.cpp's
  // quantile_of_sorted(sorted, 0.5). At least one must be present.
  [[nodiscard]] double median() const;

 private:
  [[nodiscard]] int rank_of(int i, int j) const;
  [[nodiscard]] int kth_present(int k) const;  // rank of the k-th (from 0) present pair

  int m_;
  std::vector<double> sorted_;  // every pair's weight, ascending
  std::vector<int> rank_;       // m x m: pair (min, max)'s index in sorted_
  std::vector<int> tree_;       // Fenwick tree of presence over the ranks
  int present_ = 0;
  int top_bit_ = 1;  // the largest power of 2 not above sorted_.size()
};

}  // namespace posa::partition::detail
