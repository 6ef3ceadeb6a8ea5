#include "posa/partition/split.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "agglomeration.hpp"
#include "posa/core/error.hpp"
#include "posa/core/number_text.hpp"
#include "posa/core/rng.hpp"

namespace posa::partition {
namespace {

// Float statistics (V V^T summed in single precision) are not exactly
// symmetric; a relative gap this large is a caller's mistake instead.
constexpr double kSymmetryTolerance = 1e-4;

// The spectral method's k-means: its own seed, so that the split depends on
// the matrix alone; restarts guard against a bad seeding.
constexpr std::uint64_t kSpectralSeed = 0x53706563747261ULL;  // "Spectra"
constexpr int kKMeansRestarts = 10;
constexpr int kKMeansIterations = 100;
// Weight added to every edge before the spectral embedding, relative to the
// mean edge weight. It keeps every degree positive (an isolated dim would
// otherwise divide by zero) and is too small to move a planted block.
constexpr double kSpectralRegularization = 1e-3;

// The default tau of each auto-K rule (measured in bench/partition_study).
constexpr double kComponentsTau = 2.0;
constexpr double kLinkageTau = 2.0;

// Calls f(i, j) for every pair i > j of an m x m matrix a tile of
// kTile x kTile at a time: within a tile the mirror entries (j, i), a
// cache line each when read down a column, stay in L1.
constexpr Index kTile = 32;
template <class F>
void for_each_lower_pair(Index m, F&& f) {
  for (Index jb = 0; jb < m; jb += kTile)
    for (Index ib = jb; ib < m; ib += kTile) {
      const Index j_end = std::min(jb + kTile, m), i_end = std::min(ib + kTile, m);
      for (Index j = jb; j < j_end; ++j)
        for (Index i = std::max(ib, j + 1); i < i_end; ++i) f(i, j);
    }
}

// The symmetric graph the methods work on: mean of both triangles, zero
// diagonal.
MatrixD symmetric_graph(const MatrixD& w) {
  MatrixD g;
  symmetric_part(w, g);
  return g;
}

class UnionFind {
 public:
  explicit UnionFind(int n) : parent_(static_cast<size_t>(n)) {
    std::iota(parent_.begin(), parent_.end(), 0);
  }
  int find(int x) {
    while (parent_[static_cast<size_t>(x)] != x) {
      auto& p = parent_[static_cast<size_t>(x)];
      p = parent_[static_cast<size_t>(p)];
      x = p;
    }
    return x;
  }
  // Joins the sets of a and b; false if they were one already. The smaller
  // root survives, which keeps the labels independent of merge order.
  bool unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a == b) return false;
    if (b < a) std::swap(a, b);
    parent_[static_cast<size_t>(b)] = a;
    return true;
  }
  std::vector<int> labels() {
    std::vector<int> out(parent_.size());
    for (size_t i = 0; i < out.size(); ++i) out[i] = find(static_cast<int>(i));
    return out;
  }

 private:
  std::vector<int> parent_;
};

struct Edge {
  double weight;
  int i, j;
};

// All pairs i < j, heaviest first; equal weights in (i, j) order.
std::vector<Edge> sorted_edges(const MatrixD& g) {
  const int m = static_cast<int>(g.rows());
  std::vector<Edge> edges;
  edges.reserve(static_cast<size_t>(m) * static_cast<size_t>(std::max(m - 1, 0)) / 2);
  for (int i = 0; i < m; ++i)
    for (int j = i + 1; j < m; ++j) edges.push_back({g(i, j), i, j});
  std::stable_sort(edges.begin(), edges.end(),
                   [](const Edge& a, const Edge& b) { return a.weight > b.weight; });
  return edges;
}

Partition split_greedy(const MatrixD& g, int k) {
  const int m = static_cast<int>(g.rows());
  UnionFind uf(m);
  int components = m;
  for (const Edge& e : sorted_edges(g)) {
    if (components == k) break;
    if (uf.unite(e.i, e.j)) --components;
  }
  return Partition::from_labels(uf.labels());
}

// Merges the closest groups until k remain. Returns each dim's group label.
std::vector<int> agglomerate(const MatrixD& g, int k) {
  detail::Agglomeration groups(g);
  for (int n = static_cast<int>(g.rows()); n > k; --n) groups.merge(groups.closest());
  return groups.labels();
}

Partition split_average(const MatrixD& g, int k) {
  return Partition::from_labels(agglomerate(g, k));
}

// ---------------------------------------------------------------------------
// Spectral clustering

double squared_distance(const MatrixD& x, Index row, const MatrixD& centers, Index c) {
  return (x.row(row) - centers.row(c)).squaredNorm();
}

struct KMeansResult {
  std::vector<int> labels;
  double inertia = std::numeric_limits<double>::infinity();
};

// k-means++ seeding (Arthur & Vassilvitskii 2007).
MatrixD seed_centers(const MatrixD& x, int k, Rng& rng) {
  const Index n = x.rows();
  MatrixD centers(k, x.cols());
  std::vector<bool> chosen(static_cast<size_t>(n), false);
  Index first = static_cast<Index>(rng.below(static_cast<std::uint64_t>(n)));
  centers.row(0) = x.row(first);
  chosen[static_cast<size_t>(first)] = true;
  std::vector<double> d2(static_cast<size_t>(n));
  for (int c = 1; c < k; ++c) {
    double total = 0.0;
    for (Index i = 0; i < n; ++i) {
      double best = std::numeric_limits<double>::infinity();
      for (int j = 0; j < c; ++j) best = std::min(best, squared_distance(x, i, centers, j));
      d2[static_cast<size_t>(i)] = chosen[static_cast<size_t>(i)] ? 0.0 : best;
      total += d2[static_cast<size_t>(i)];
    }
    Index pick = -1;
    if (total > 0.0) {
      const double u = rng.uniform() * total;
      double acc = 0.0;
      for (Index i = 0; i < n; ++i) {
        if (d2[static_cast<size_t>(i)] <= 0.0) continue;
        acc += d2[static_cast<size_t>(i)];
        pick = i;
        if (acc > u) break;
      }
    } else {
      // Every point coincides with a center: take the first unused one.
      for (Index i = 0; i < n && pick < 0; ++i)
        if (!chosen[static_cast<size_t>(i)]) pick = i;
    }
    centers.row(c) = x.row(pick);
    chosen[static_cast<size_t>(pick)] = true;
  }
  return centers;
}

// Lloyd's iterations, keeping every cluster non-empty: an empty cluster
// takes the point farthest from its own center (among clusters that can
// spare one), so the result always has exactly k groups.
KMeansResult lloyd(const MatrixD& x, int k, MatrixD centers) {
  const Index n = x.rows();
  std::vector<int> labels(static_cast<size_t>(n), -1);
  std::vector<int> previous;
  std::vector<int> count(static_cast<size_t>(k));
  for (int iter = 0; iter < kKMeansIterations; ++iter) {
    std::fill(count.begin(), count.end(), 0);
    for (Index i = 0; i < n; ++i) {
      int best_c = 0;
      double best = squared_distance(x, i, centers, 0);
      for (int c = 1; c < k; ++c) {
        const double d = squared_distance(x, i, centers, c);
        if (d < best) {
          best = d;
          best_c = c;
        }
      }
      labels[static_cast<size_t>(i)] = best_c;
      ++count[static_cast<size_t>(best_c)];
    }
    for (int c = 0; c < k; ++c) {
      if (count[static_cast<size_t>(c)] > 0) continue;
      Index far = -1;
      double far_d = -1.0;
      for (Index i = 0; i < n; ++i) {
        const int own = labels[static_cast<size_t>(i)];
        if (count[static_cast<size_t>(own)] < 2) continue;
        const double d = squared_distance(x, i, centers, own);
        if (d > far_d) {
          far_d = d;
          far = i;
        }
      }
      --count[static_cast<size_t>(labels[static_cast<size_t>(far)])];
      labels[static_cast<size_t>(far)] = c;
      count[static_cast<size_t>(c)] = 1;
    }
    centers.setZero();
    for (Index i = 0; i < n; ++i) centers.row(labels[static_cast<size_t>(i)]) += x.row(i);
    for (int c = 0; c < k; ++c)
      centers.row(c) /= static_cast<double>(count[static_cast<size_t>(c)]);
    if (labels == previous) break;
    previous = labels;
  }
  KMeansResult result;
  result.inertia = 0.0;
  for (Index i = 0; i < n; ++i)
    result.inertia += squared_distance(x, i, centers, labels[static_cast<size_t>(i)]);
  result.labels = std::move(labels);
  return result;
}

Partition split_spectral(const MatrixD& g, int k) {
  const Index m = g.rows();
  const double mean_edge = g.sum() / static_cast<double>(m * (m - 1));
  const double reg = mean_edge > 0.0 ? kSpectralRegularization * mean_edge : 1.0;
  MatrixD a = (g.array() + reg).matrix();
  a.diagonal().setZero();
  const VectorD inv_sqrt_degree = a.rowwise().sum().array().rsqrt();
  const MatrixD normalized = inv_sqrt_degree.asDiagonal() * a * inv_sqrt_degree.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<MatrixD> eig(0.5 * (normalized + normalized.transpose()));
  POSA_REQUIRE(eig.info() == Eigen::Success, "spectral split: the eigen-decomposition failed");
  // Eigenvalues ascend: the last k columns belong to the k largest.
  MatrixD x = eig.eigenvectors().rightCols(k);
  for (Index i = 0; i < m; ++i) {
    const double norm = x.row(i).norm();
    if (norm > 0.0) x.row(i) /= norm;
  }
  KMeansResult best;
  for (int r = 0; r < kKMeansRestarts; ++r) {
    Rng rng(kSpectralSeed, static_cast<std::uint64_t>(r));
    KMeansResult run = lloyd(x, k, seed_centers(x, k, rng));
    if (run.inertia < best.inertia) best = std::move(run);
  }
  return Partition::from_labels(best.labels);
}

// ---------------------------------------------------------------------------
// Recursive minimum cut

struct MinCut {
  double weight = std::numeric_limits<double>::infinity();
  std::vector<int> side;  // one shore, as indices into the block
};

// Stoer & Wagner (1997), O(n^3) with a dense matrix.
MinCut stoer_wagner(MatrixD g) {
  const int n = static_cast<int>(g.rows());
  std::vector<std::vector<int>> members(static_cast<size_t>(n));
  for (int v = 0; v < n; ++v) members[static_cast<size_t>(v)] = {v};
  std::vector<bool> merged(static_cast<size_t>(n), false);
  MinCut best;
  for (int phase = n; phase > 1; --phase) {
    std::vector<bool> added(static_cast<size_t>(n), false);
    std::vector<double> key(static_cast<size_t>(n), 0.0);
    int prev = -1, last = -1;
    for (int step = 0; step < phase; ++step) {
      int pick = -1;
      for (int v = 0; v < n; ++v) {
        if (merged[static_cast<size_t>(v)] || added[static_cast<size_t>(v)]) continue;
        if (pick < 0 || key[static_cast<size_t>(v)] > key[static_cast<size_t>(pick)]) pick = v;
      }
      added[static_cast<size_t>(pick)] = true;
      prev = last;
      last = pick;
      // g stays symmetric, so the column (contiguous) serves as the row.
      for (int v = 0; v < n; ++v)
        if (!merged[static_cast<size_t>(v)] && !added[static_cast<size_t>(v)])
          key[static_cast<size_t>(v)] += g(v, pick);
    }
    if (key[static_cast<size_t>(last)] < best.weight) {
      best.weight = key[static_cast<size_t>(last)];
      best.side = members[static_cast<size_t>(last)];
    }
    auto& into = members[static_cast<size_t>(prev)];
    const auto& from = members[static_cast<size_t>(last)];
    into.insert(into.end(), from.begin(), from.end());
    g.row(prev) += g.row(last);
    g.col(prev) += g.col(last);
    g(prev, prev) = 0.0;
    merged[static_cast<size_t>(last)] = true;
  }
  std::sort(best.side.begin(), best.side.end());
  return best;
}

Partition split_mincut(const MatrixD& g, int k) {
  struct Block {
    std::vector<int> dims;
    MinCut cut;
  };
  const auto make_block = [&g](std::vector<int> dims) {
    Block b{std::move(dims), {}};
    const auto n = static_cast<Index>(b.dims.size());
    if (n >= 2) {
      MatrixD sub(n, n);
      for (Index i = 0; i < n; ++i)
        for (Index j = 0; j < n; ++j)
          sub(i, j) = g(b.dims[static_cast<size_t>(i)], b.dims[static_cast<size_t>(j)]);
      b.cut = stoer_wagner(std::move(sub));
    }
    return b;
  };
  std::vector<int> all(static_cast<size_t>(g.rows()));
  std::iota(all.begin(), all.end(), 0);
  std::vector<Block> blocks;
  blocks.push_back(make_block(std::move(all)));
  while (static_cast<int>(blocks.size()) < k) {
    size_t pick = 0;
    for (size_t b = 1; b < blocks.size(); ++b)
      if (blocks[b].cut.weight < blocks[pick].cut.weight) pick = b;
    Block chosen = std::move(blocks[pick]);
    std::vector<int> inside, outside;
    std::vector<bool> in_side(chosen.dims.size(), false);
    for (int s : chosen.cut.side) in_side[static_cast<size_t>(s)] = true;
    for (size_t i = 0; i < chosen.dims.size(); ++i)
      (in_side[i] ? inside : outside).push_back(chosen.dims[i]);
    blocks[pick] = make_block(std::move(inside));
    blocks.insert(blocks.begin() + static_cast<std::ptrdiff_t>(pick) + 1,
                  make_block(std::move(outside)));
  }
  std::vector<std::vector<int>> dims;
  for (auto& b : blocks) dims.push_back(std::move(b.dims));
  return Partition(static_cast<int>(g.rows()), std::move(dims));
}

// ---------------------------------------------------------------------------
// Choosing K

// Linear interpolation between order statistics (q = 0.5: the usual
// median, the mean of the middle two for an even count).
double quantile_of_sorted(const std::vector<double>& sorted, double q) {
  const double pos = q * static_cast<double>(sorted.size() - 1);
  const auto lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (pos - static_cast<double>(lo)) * (sorted[hi] - sorted[lo]);
}

std::vector<double> upper_triangle(const MatrixD& g) {
  const int m = static_cast<int>(g.rows());
  std::vector<double> values;
  values.reserve(static_cast<size_t>(m) * static_cast<size_t>(m - 1) / 2);
  for (int i = 0; i < m; ++i)
    for (int j = i + 1; j < m; ++j) values.push_back(g(i, j));
  return values;
}

int auto_k_components(const MatrixD& g, double tau) {
  const int m = static_cast<int>(g.rows());
  std::vector<double> values = upper_triangle(g);
  std::sort(values.begin(), values.end());
  const double threshold = tau * quantile_of_sorted(values, 0.5);
  UnionFind uf(m);
  int components = m;
  for (int i = 0; i < m; ++i)
    for (int j = i + 1; j < m; ++j)
      if (g(i, j) > threshold && uf.unite(i, j)) --components;
  return std::clamp(components, 1, m);
}

// The rule's K; s.merges the merges it judged, in order: the first m - K
// of them leave the groups of split(g, K, kAverageLinkage).
int linkage_merges(const MatrixD& g, double tau, detail::LinkageScratch& s) {
  const int m = static_cast<int>(g.rows());
  // The merges are replayed in agglomerate()'s order, so that the groups
  // left after the accepted ones are split(g, K, kAverageLinkage).
  detail::Agglomeration& agg = s.agglomeration;
  detail::CrossWeights& cross = s.cross;
  agg.reset(g);
  cross.reset(g);
  s.merges.clear();
  int k = m;
  for (int groups = m; groups > 1; --groups) {
    const detail::Agglomeration::Pair best = agg.closest();
    // The noise floor is the median of the weights between the groups
    // after the merge, not of all pairs: once a block has formed its
    // in-block pairs no longer count, so the floor is a cross-block weight
    // even when most pairs lie inside blocks (K = 2 with one large block).
    // For the same reason K follows the last merge above the threshold,
    // not the first one below it: the early merges inside a large block are
    // judged against a floor that still holds in-block pairs. The final
    // merge leaves no pairs between groups and is judged against the two
    // groups it joins.
    const double last_floor = groups == 2 ? cross.median() : 0.0;
    cross.remove_between(agg.members(best.a), agg.members(best.b));
    agg.merge(best);
    s.merges.emplace_back(best.a, best.b);
    const double noise = groups == 2 ? last_floor : cross.median();
    if (best.mean > tau * noise) k = groups - 1;
  }
  return k;
}

int auto_k_linkage(const MatrixD& g, double tau) {
  detail::LinkageScratch s;
  return linkage_merges(g, tau, s);
}

// The groups after the first `count` merges. A group is named by its
// smallest dim, which is the row a merge keeps (b into a, a < b), so the
// union-find's roots are agglomerate()'s labels.
Partition after_merges(int m, const std::vector<std::pair<int, int>>& merges, int count) {
  UnionFind uf(m);
  for (int i = 0; i < count; ++i)
    uf.unite(merges[static_cast<size_t>(i)].first, merges[static_cast<size_t>(i)].second);
  return Partition::from_labels(uf.labels());
}

}  // namespace

constexpr NamedValue<SplitMethod> kSplitMethods[] = {{SplitMethod::kGreedy, "greedy"},
                                                     {SplitMethod::kAverageLinkage, "average"},
                                                     {SplitMethod::kSpectral, "spectral"},
                                                     {SplitMethod::kRecursiveCut, "mincut"}};
constexpr NamedValue<AutoKRule> kAutoKRules[] = {{AutoKRule::kComponents, "components"},
                                                 {AutoKRule::kLinkage, "linkage"}};
POSA_DEFINE_ENUM_NAMES(SplitMethod, kSplitMethods, "split method", parse_split_method,
                       split_method_name)

const char* split_method_choices() {
  static const std::string choices = choices_of(all_names(SplitMethod{}));
  return choices.c_str();
}

void symmetric_part(const MatrixD& w, MatrixD& out) {
  POSA_REQUIRE(w.rows() == w.cols(), "symmetric_part: the matrix must be square, got " +
                                         std::to_string(w.rows()) + "x" + std::to_string(w.cols()));
  POSA_REQUIRE(&w != &out, "symmetric_part: the output must be another matrix");
  const Index m = w.rows();
  out.resize(m, m);
  out.diagonal().setZero();
  for_each_lower_pair(m,
                      [&](Index i, Index j) { out(i, j) = out(j, i) = 0.5 * (w(i, j) + w(j, i)); });
}

namespace {

// check_weights' checks; true when w is moreover exactly symmetric with a
// zero diagonal, so that it is its own symmetric_part. One pass over the
// pairs in tiles finds whether every entry off the diagonal is finite and
// non-negative, the largest of them and the largest gap between the two
// triangles; only a failed check looks again, entry by entry, to name the
// first offending entry.
bool check_weights_exact(const MatrixD& w, const std::string& what) {
  POSA_REQUIRE(w.rows() == w.cols(), what + " must be square, got " + std::to_string(w.rows()) +
                                         "x" + std::to_string(w.cols()));
  POSA_REQUIRE(w.rows() >= 1, what + " is empty (at least one dimension is needed)");
  const Index m = w.rows();
  constexpr double kLargest = std::numeric_limits<double>::max();
  double scale = 0.0, gap = 0.0;
  bool valid = true, exact = true;
  for_each_lower_pair(m, [&](Index i, Index j) {
    const double x = w(i, j), y = w(j, i);
    // A NaN fails both comparisons, an infinity the second.
    valid &= x >= 0.0 && y >= 0.0 && x <= kLargest && y <= kLargest;
    scale = std::max(scale, std::max(x, y));
    gap = std::max(gap, std::abs(x - y));
    exact &= x == y;
  });
  for (Index j = 0; j < m && !valid; ++j)
    for (Index i = 0; i < m; ++i) {
      if (i == j) continue;
      const double x = w(i, j);
      POSA_REQUIRE(std::isfinite(x), what + " has a non-finite entry at (" + std::to_string(i) +
                                         "," + std::to_string(j) + ")");
      POSA_REQUIRE(x >= 0.0, what + " has a negative entry " + number_text(x) + " at (" +
                                 std::to_string(i) + "," + std::to_string(j) + ")");
    }
  if (gap > kSymmetryTolerance * scale)
    for_each_lower_pair(m, [&](Index i, Index j) {
      POSA_REQUIRE(std::abs(w(i, j) - w(j, i)) <= kSymmetryTolerance * scale,
                   what + " is not symmetric: (" + std::to_string(i) + "," + std::to_string(j) +
                       ") = " + number_text(w(i, j)) + " but (" + std::to_string(j) + "," +
                       std::to_string(i) + ") = " + number_text(w(j, i)));
    });
  for (Index i = 0; i < m; ++i) exact = exact && w(i, i) == 0.0;
  return exact;
}

}  // namespace

void check_weights(const MatrixD& w, const std::string& what) {
  (void)check_weights_exact(w, what);
}

Partition split(const MatrixD& w, int k, SplitMethod method) {
  check_weights(w, "split: the weight matrix");
  const int m = static_cast<int>(w.rows());
  POSA_REQUIRE(k >= 1 && k <= m, "split: the number of blocks must lie in 1.." + std::to_string(m) +
                                     ", got " + std::to_string(k));
  if (k == 1) return Partition::single_block(m);
  if (k == m) return Partition::singletons(m);
  const MatrixD g = symmetric_graph(w);
  switch (method) {
    case SplitMethod::kGreedy:
      return split_greedy(g, k);
    case SplitMethod::kAverageLinkage:
      return split_average(g, k);
    case SplitMethod::kSpectral:
      return split_spectral(g, k);
    case SplitMethod::kRecursiveCut:
      return split_mincut(g, k);
  }
  throw Error("split: unknown method " + std::to_string(static_cast<int>(method)));
}

POSA_DEFINE_ENUM_NAMES(AutoKRule, kAutoKRules, "auto-K rule", parse_auto_k_rule, auto_k_rule_name)

const char* auto_k_rule_choices() {
  static const std::string choices = choices_of(all_names(AutoKRule{}));
  return choices.c_str();
}

double default_tau(AutoKRule rule) {
  switch (rule) {
    case AutoKRule::kComponents:
      return kComponentsTau;
    case AutoKRule::kLinkage:
      return kLinkageTau;
  }
  throw Error("default_tau: unknown auto-K rule " + std::to_string(static_cast<int>(rule)));
}

int auto_k(const MatrixD& w, double tau) {
  return auto_k(w, tau, AutoKRule::kComponents);
}

int auto_k(const MatrixD& w, double tau, AutoKRule rule) {
  check_weights(w, "auto_k: the weight matrix");
  POSA_REQUIRE(std::isfinite(tau) && tau >= 0.0,
               "auto_k: tau must be a finite number >= 0, got " + number_text(tau));
  const int m = static_cast<int>(w.rows());
  if (m == 1) return 1;
  const MatrixD g = symmetric_graph(w);
  if (rule == AutoKRule::kComponents) return auto_k_components(g, tau);
  if (rule == AutoKRule::kLinkage) return auto_k_linkage(g, tau);
  throw Error("auto_k: unknown rule " + std::to_string(static_cast<int>(rule)));
}

SplitScratch::SplitScratch() : linkage_(std::make_unique<detail::LinkageScratch>()) {}
SplitScratch::~SplitScratch() = default;
SplitScratch::SplitScratch(const SplitScratch&) : SplitScratch() {}
SplitScratch& SplitScratch::operator=(const SplitScratch&) {
  return *this;
}
SplitScratch::SplitScratch(SplitScratch&&) noexcept = default;
SplitScratch& SplitScratch::operator=(SplitScratch&&) noexcept = default;

AutoSplit auto_split(const MatrixD& w, double tau, AutoKRule rule, SplitMethod method) {
  SplitScratch scratch;
  return auto_split(w, tau, rule, method, scratch);
}

AutoSplit auto_split(const MatrixD& w, double tau, AutoKRule rule, SplitMethod method,
                     SplitScratch& scratch) {
  if (rule != AutoKRule::kLinkage || method != SplitMethod::kAverageLinkage) {
    const int k = auto_k(w, tau, rule);
    return {k, split(w, k, method)};
  }
  const bool exact = check_weights_exact(w, "auto_split: the weight matrix");
  POSA_REQUIRE(std::isfinite(tau) && tau >= 0.0,
               "auto_split: tau must be a finite number >= 0, got " + number_text(tau));
  const int m = static_cast<int>(w.rows());
  if (m == 1) return {1, Partition::single_block(1)};
  if (!scratch.linkage_) scratch.linkage_ = std::make_unique<detail::LinkageScratch>();
  detail::LinkageScratch& s = *scratch.linkage_;
  // The learner's smoothed statistic is exactly symmetric: no copy.
  if (!exact) symmetric_part(w, s.graph);
  const int k = linkage_merges(exact ? w : s.graph, tau, s);
  // split() takes K = 1 and K = m without merging; the merges give the same.
  return {k, after_merges(m, s.merges, m - k)};
}

double adjusted_rand_index(const Partition& a, const Partition& b) {
  POSA_REQUIRE(a.num_dims() == b.num_dims(), "adjusted_rand_index: the partitions cover " +
                                                 std::to_string(a.num_dims()) + " and " +
                                                 std::to_string(b.num_dims()) + " dims");
  __extension__ using i128 = __int128;
  const int n = a.num_dims();
  const auto pairs = [](i128 x) { return x * (x - 1) / 2; };
  // Contingency table as sorted (block in a, block in b) pairs: O(m log m)
  // and no K_a x K_b table (which would be m^2 for singletons).
  std::vector<std::pair<int, int>> cells(static_cast<size_t>(n));
  for (int d = 0; d < n; ++d) cells[static_cast<size_t>(d)] = {a.block_of(d), b.block_of(d)};
  std::sort(cells.begin(), cells.end());
  i128 index = 0;
  for (size_t i = 0; i < cells.size();) {
    size_t j = i;
    while (j < cells.size() && cells[j] == cells[i]) ++j;
    index += pairs(static_cast<i128>(j - i));
    i = j;
  }
  i128 sum_a = 0, sum_b = 0;
  for (const auto& block : a.blocks()) sum_a += pairs(static_cast<i128>(block.size()));
  for (const auto& block : b.blocks()) sum_b += pairs(static_cast<i128>(block.size()));
  const i128 total = pairs(n);
  // ARI = (index - E) / (max - E), E = sum_a sum_b / total, max = (sum_a +
  // sum_b) / 2, multiplied through by 2 total to stay in integers.
  const i128 numerator = 2 * total * index - 2 * sum_a * sum_b;
  const i128 denominator = total * (sum_a + sum_b) - 2 * sum_a * sum_b;
  // Zero only when both are one block or both are singletons.
  if (denominator == 0) return 1.0;
  return static_cast<double>(numerator) / static_cast<double>(denominator);
}

double cut_fraction(const MatrixD& w, const Partition& p) {
  check_weights(w, "cut_fraction: the weight matrix");
  POSA_REQUIRE(p.num_dims() == w.rows(), "cut_fraction: the partition covers " +
                                             std::to_string(p.num_dims()) + " dims, the matrix " +
                                             std::to_string(w.rows()));
  const MatrixD g = symmetric_graph(w);
  double cut = 0.0, total = 0.0;
  for (int i = 0; i < p.num_dims(); ++i)
    for (int j = i + 1; j < p.num_dims(); ++j) {
      total += g(i, j);
      if (!p.same_block(i, j)) cut += g(i, j);
    }
  return total > 0.0 ? cut / total : 0.0;
}

}  // namespace posa::partition
