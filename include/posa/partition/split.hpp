#pragma once
// Splitting the action dims into blocks from a graph of interaction
// weights (docs/ESTIMATORS.md, "Learning the partition"): w(i, j) >= 0 says how
// strongly dims i and j interact; a good split keeps heavy edges inside
// blocks. Exact minimum K-cut is hard, so several heuristics are offered.
//
// Every function here is deterministic: the same matrix gives the same
// partition on every run (ties are broken by dim index, and the spectral
// method's k-means draws from a fixed internal seed).

#include <memory>
#include <string>

#include "posa/core/enum_names.hpp"
#include "posa/core/types.hpp"
#include "posa/partition/partition.hpp"

namespace posa::partition {

enum class SplitMethod {
  // The source paper's procedure: single linkage (Kruskal), merging along
  // the heaviest edges until K components remain. Prone to chaining: one
  // heavy spurious edge joins two blocks, a weakly tied dim stays alone.
  kGreedy,
  // Agglomeration by the mean edge weight between groups (UPGMA): one
  // spurious edge barely moves a mean, so it does not chain.
  kAverageLinkage,
  // Normalized spectral clustering (Ng, Jordan & Weiss 2001): the K
  // leading eigenvectors of D^-1/2 W D^-1/2, rows scaled to unit length,
  // grouped by k-means (k-means++ seeding, several restarts). Approximates
  // the normalized cut, which favours balanced blocks.
  kSpectral,
  // Splitting algorithm for minimum K-cut (Saran & Vazirani 1995): split
  // the block whose Stoer-Wagner minimum cut is lightest until K blocks
  // remain; a (2 - 2/K)-approximation of the minimum K-cut.
  kRecursiveCut,
};

// "greedy", "average", "spectral" or "mincut"; anything else is an Error
// listing these.
SplitMethod parse_split_method(const std::string& name);
std::span<const NamedValue<SplitMethod>> all_names(SplitMethod);
const char* split_method_name(SplitMethod method);
// The accepted names, for help texts: "greedy, average, spectral, mincut".
const char* split_method_choices();

// K-way split of a symmetric non-negative weight matrix w (m x m; the
// diagonal is ignored) into exactly k non-empty blocks, 1 <= k <= m.
// w may be asymmetric by float rounding (the mean of the two triangles is
// used); a real asymmetry, a negative or non-finite entry is an Error.
Partition split(const MatrixD& w, int k, SplitMethod method);

// How auto_k reads a number of blocks off the graph.
enum class AutoKRule {
  // Edges not heavier than tau * median(off-diagonal w) are dropped and K
  // is the number of connected components of what is left. Single-linkage
  // thresholding: one spurious edge above the threshold joins two blocks.
  kComponents,
  // Average-linkage agglomeration (as SplitMethod::kAverageLinkage) down
  // to one group; a merge counts as within a block when the mean weight
  // between the two groups exceeds tau times the median of the weights
  // left between groups after it (the noise floor), and K is the number of
  // groups after the last merge that does, so split(w, K, kAverageLinkage)
  // returns exactly the groups the rule saw. One heavy edge barely moves a
  // mean between groups, so it joins nothing.
  kLinkage,
};

// "components" or "linkage"; anything else is an Error listing these.
AutoKRule parse_auto_k_rule(const std::string& name);
std::span<const NamedValue<AutoKRule>> all_names(AutoKRule);
const char* auto_k_rule_name(AutoKRule rule);
// The accepted names, for help texts: "components, linkage".
const char* auto_k_rule_choices();
// The tau each rule was tuned for (the thresholds are relative to different
// reference levels, so one tau does not suit both).
double default_tau(AutoKRule rule);

// The number of blocks the graph suggests, always in [1, m]. With tau = 0
// both rules join exactly along the positive-weight edges (components) or
// positive-mean group pairs (linkage).
int auto_k(const MatrixD& w, double tau, AutoKRule rule);

// auto_k(w, tau, rule) and split(w, that K, method) in one call. For the
// linkage rule with the average-linkage split the two are one
// agglomeration: the rule's merges are kept and the first m - K of them
// replayed, where the two calls would run it twice.
struct AutoSplit {
  int k;
  Partition partition;
};
namespace detail {
struct LinkageScratch;
}
// The memory auto_split works in, kept from one call to the next: at
// m = 1000 tens of MB, which fresh memory pays for with a page fault per
// 4 KB. A copy starts empty.
class SplitScratch {
 public:
  SplitScratch();
  ~SplitScratch();
  SplitScratch(const SplitScratch&);
  SplitScratch& operator=(const SplitScratch&);
  SplitScratch(SplitScratch&&) noexcept;
  SplitScratch& operator=(SplitScratch&&) noexcept;

 private:
  friend AutoSplit auto_split(const MatrixD&, double, AutoKRule, SplitMethod, SplitScratch&);
  std::unique_ptr<detail::LinkageScratch> linkage_;
};
AutoSplit auto_split(const MatrixD& w, double tau, AutoKRule rule, SplitMethod method,
                     SplitScratch& scratch);
AutoSplit auto_split(const MatrixD& w, double tau, AutoKRule rule, SplitMethod method);
// The components rule, kept for callers that predate the choice.
int auto_k(const MatrixD& w, double tau);

// Adjusted Rand index (Hubert & Arabie 1985) between two partitions of the
// same dims: 1 when they group the dims identically, about 0 (it can be
// negative) for unrelated groupings. Pairs of identical trivial partitions
// (both one block, or both singletons), where the index is 0/0, give 1.
double adjusted_rand_index(const Partition& a, const Partition& b);

// Weight of the edges between different blocks over the total off-diagonal
// weight (0 when w has no weight): the share of interaction a partition
// ignores.
double cut_fraction(const MatrixD& w, const Partition& p);

// out = (w + w^T) / 2 with a zero diagonal: the symmetric graph every
// method here works on. w square; out (resized) another matrix.
void symmetric_part(const MatrixD& w, MatrixD& out);

// The checks split() and auto_k() apply to w, for callers that validate
// up front; `what` names the matrix in the message.
void check_weights(const MatrixD& w, const std::string& what);

}  // namespace posa::partition
