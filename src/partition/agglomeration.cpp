#include "agglomeration.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace posa::partition::detail {

Agglomeration::Agglomeration(const MatrixD& g)
    : between_(g),
      size_(static_cast<size_t>(g.rows()), 1.0),
      alive_(static_cast<size_t>(g.rows()), true),
      label_(static_cast<size_t>(g.rows())),
      members_(static_cast<size_t>(g.rows())),
      best_(static_cast<size_t>(g.rows())) {
  const int m = static_cast<int>(g.rows());
  std::iota(label_.begin(), label_.end(), 0);
  for (int a = 0; a < m; ++a) members_[static_cast<size_t>(a)] = {a};
  for (int a = 0; a < m; ++a) refresh(a);
}

double Agglomeration::mean(int a, int b) const {
  return between_(a, b) / (size_[static_cast<size_t>(a)] * size_[static_cast<size_t>(b)]);
}

void Agglomeration::refresh(int a) {
  const int m = static_cast<int>(between_.rows());
  Pair best{a, -1, -1.0};
  for (int b = a + 1; b < m; ++b) {
    if (!alive_[static_cast<size_t>(b)]) continue;
    const double v = mean(a, b);
    if (v > best.mean) best = {a, b, v};
  }
  best_[static_cast<size_t>(a)] = best;
}

Agglomeration::Pair Agglomeration::closest() const {
  Pair best;
  for (size_t a = 0; a < best_.size(); ++a) {
    if (!alive_[a] || best_[a].b < 0) continue;
    if (best_[a].mean > best.mean) best = best_[a];
  }
  return best;
}

void Agglomeration::merge(const Pair& p) {
  const int a = p.a, b = p.b;
  between_.row(a) += between_.row(b);
  between_.col(a) += between_.col(b);
  between_(a, a) = 0.0;
  size_[static_cast<size_t>(a)] += size_[static_cast<size_t>(b)];
  alive_[static_cast<size_t>(b)] = false;
  auto& into = members_[static_cast<size_t>(a)];
  for (int d : members_[static_cast<size_t>(b)]) {
    label_[static_cast<size_t>(d)] = a;
    into.push_back(d);
  }
  members_[static_cast<size_t>(b)].clear();
  best_[static_cast<size_t>(b)] = {};
  refresh(a);
  // Rows before a: their weight to a changed and to b is gone. A row whose
  // partner was a or b is scanned again (its mean to a may have fallen);
  // any other keeps its partner unless a now beats it (on a tie the
  // smaller index wins, as in a scan).
  for (int c = 0; c < a; ++c) {
    if (!alive_[static_cast<size_t>(c)]) continue;
    Pair& best = best_[static_cast<size_t>(c)];
    if (best.b == a || best.b == b) {
      refresh(c);
      continue;
    }
    const double v = mean(c, a);
    if (v > best.mean || (v == best.mean && a < best.b)) best = {c, a, v};
  }
  // Rows between a and b only lose b.
  for (int c = a + 1; c < b; ++c)
    if (alive_[static_cast<size_t>(c)] && best_[static_cast<size_t>(c)].b == b) refresh(c);
}

CrossWeights::CrossWeights(const MatrixD& g)
    : m_(static_cast<int>(g.rows())), rank_(static_cast<size_t>(m_) * static_cast<size_t>(m_)) {
  struct Entry {
    double w;
    int i, j;
  };
  std::vector<Entry> pairs;
  pairs.reserve(static_cast<size_t>(m_) * static_cast<size_t>(std::max(m_ - 1, 0)) / 2);
  for (int i = 0; i < m_; ++i)
    for (int j = i + 1; j < m_; ++j) pairs.push_back({g(i, j), i, j});
  // Ties in (i, j) order: any order of equal weights gives the same median.
  std::sort(pairs.begin(), pairs.end(), [](const Entry& x, const Entry& y) {
    return x.w < y.w || (x.w == y.w && (x.i < y.i || (x.i == y.i && x.j < y.j)));
  });
  sorted_.resize(pairs.size());
  for (size_t r = 0; r < pairs.size(); ++r) {
    sorted_[r] = pairs[r].w;
    rank_[static_cast<size_t>(pairs[r].i) * static_cast<size_t>(m_) +
          static_cast<size_t>(pairs[r].j)] = static_cast<int>(r);
  }
  // Every rank present: node i (1-based) covers the lowbit(i) ranks ending at i.
  const int n = static_cast<int>(sorted_.size());
  tree_.assign(static_cast<size_t>(n) + 1, 0);
  for (int i = 1; i <= n; ++i) tree_[static_cast<size_t>(i)] = i & -i;
  present_ = n;
  while (top_bit_ * 2 <= n) top_bit_ *= 2;
}

int CrossWeights::rank_of(int i, int j) const {
  const int lo = std::min(i, j), hi = std::max(i, j);
  return rank_[static_cast<size_t>(lo) * static_cast<size_t>(m_) + static_cast<size_t>(hi)];
}

void CrossWeights::remove_between(const std::vector<int>& a, const std::vector<int>& b) {
  const int n = static_cast<int>(sorted_.size());
  for (int i : a)
    for (int j : b) {
      for (int node = rank_of(i, j) + 1; node <= n; node += node & -node)
        --tree_[static_cast<size_t>(node)];
      --present_;
    }
}

int CrossWeights::kth_present(int k) const {
  // The smallest rank r with k + 1 present ranks in [0, r].
  int pos = 0, remaining = k + 1;
  for (int step = top_bit_; step > 0; step /= 2) {
    const int next = pos + step;
    if (next < static_cast<int>(tree_.size()) && tree_[static_cast<size_t>(next)] < remaining) {
      pos = next;
      remaining -= tree_[static_cast<size_t>(next)];
    }
  }
  return pos;  // the 1-based node pos + 1, as a 0-based rank
}

double CrossWeights::median() const {
  const double pos = 0.5 * static_cast<double>(present_ - 1);
  const auto lo = static_cast<int>(std::floor(pos));
  const int hi = std::min(lo + 1, present_ - 1);
  const double low = sorted_[static_cast<size_t>(kth_present(lo))];
  const double high = sorted_[static_cast<size_t>(kth_present(hi))];
  return low + (pos - static_cast<double>(lo)) * (high - low);
}

}  // namespace posa::partition::detail
