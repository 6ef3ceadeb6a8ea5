#pragma once
// The average-linkage agglomeration (UPGMA) behind split(kAverageLinkage)
// and auto_k(kLinkage), and the weights between its groups.
//
// The merge order is the plain algorithm's: at every step the two groups
// with the largest mean weight between them, the first such pair in (a, b)
// order (a < b), b merged into a. Scanning all pairs for it costs O(m^2) a
// merge and O(m^3) in all (43.6 s at m = 1000, docs/RESULTS.md, "How each
// phase grows with the action dimension"). Here every row keeps its best
// partner among the later rows, so finding the pair is a scan of the live
// groups' cached candidates, and a merge recomputes only the rows whose
// candidate it changed: O(m) a merge unless many rows shared a partner.
// Every loop walks the sorted list of live groups, so a dead row is never
// read again.

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "posa/core/types.hpp"

namespace posa::partition::detail {

class Agglomeration {
 public:
  Agglomeration() = default;
  // g: m x m, symmetric, non-negative off the diagonal (split's checks).
  explicit Agglomeration(const MatrixD& g) { reset(g); }
  // Starts again from g (every dim its own group) in the memory of the
  // last start.
  void reset(const MatrixD& g);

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
  std::vector<int> live_;  // the live groups' rows, ascending; a merged row leaves it
  std::vector<int> label_;
  std::vector<std::vector<int>> members_;
  std::vector<Pair> best_;  // per row a: the first b > a of the largest mean
};

// The weights g(i, j) between dims of different groups, as groups merge:
// their median after each merge without a sort of what is left. Every pair
// is ranked once by weight (a radix sort, O(m^2)); a bitmap over the ranks
// says which are still present, with a count per group of sqrt(m^2 / 128)
// words of it, so that a pair leaves in O(1) and a median is found in
// O(m): O(m^2) for all m - 1 merges.
class CrossWeights {
 public:
  CrossWeights() = default;
  explicit CrossWeights(const MatrixD& g) { reset(g); }
  // Every pair of g present again, ranked, in the memory of the last reset.
  void reset(const MatrixD& g);
  // The pairs between a member of one group and a member of the other
  // leave the set (the two groups are about to merge).
  void remove_between(const std::vector<int>& a, const std::vector<int>& b);
  // The median of the weights present, interpolated as split.cpp's
  // quantile_of_sorted(sorted, 0.5). At least one must be present.
  [[nodiscard]] double median() const;

 private:
  [[nodiscard]] int rank_of(int i, int j) const;
  [[nodiscard]] int kth_present(int k) const;  // rank of the k-th (from 0) present pair

  void rank_pairs(const MatrixD& g);  // sorted_ and rank_

  int m_ = 0;
  std::vector<double> sorted_;        // every pair's weight, ascending
  std::vector<int> rank_;             // per pair (its upper-triangle entry): its index in sorted_
  std::vector<std::uint64_t> words_;  // bit r: rank r is present
  size_t words_per_group_ = 1;        // words counted by one entry of group_count_
  std::vector<int> group_count_;      // present ranks per group of words
  int present_ = 0;
  // rank_pairs' scratch: per pair its key's high half over its entry, and
  // its key's low half; the sort's copy and counters; one run of ties.
  std::vector<std::uint64_t> packed_, packed_out_;
  std::vector<std::uint32_t> low_;
  std::vector<size_t> bucket_start_;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> run_;
};

// What auto_split(kLinkage, kAverageLinkage) keeps between calls (through
// a SplitScratch): at m = 1000 its arrays hold about 24 MB (8 MB of
// weights between groups, 16 MB for the ranking), which fresh memory pays
// for with a page fault per 4 KB.
struct LinkageScratch {
  Agglomeration agglomeration;
  CrossWeights cross;
  std::vector<std::pair<int, int>> merges;  // (a, b) of every merge, in order
  MatrixD graph;                            // the symmetric part, when w is not its own
};

}  // namespace posa::partition::detail
