#include "agglomeration.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <string>
#include <tuple>
#include <utility>

#include "posa/core/error.hpp"

namespace posa::partition::detail {

void Agglomeration::reset(const MatrixD& g) {
  const int m = static_cast<int>(g.rows());
  const auto n = static_cast<size_t>(m);
  between_ = g;
  size_.assign(n, 1.0);
  label_.resize(n);
  std::iota(label_.begin(), label_.end(), 0);
  members_.resize(n);
  for (int a = 0; a < m; ++a) members_[static_cast<size_t>(a)].assign(1, a);
  live_.resize(n);
  std::iota(live_.begin(), live_.end(), 0);
  best_.assign(n, Pair{});
  for (int a = 0; a < m; ++a) refresh(a);
}

double Agglomeration::mean(int a, int b) const {
  return between_(a, b) / (size_[static_cast<size_t>(a)] * size_[static_cast<size_t>(b)]);
}

void Agglomeration::refresh(int a) {
  Pair best{a, -1, -1.0};
  // between_ stays symmetric, so column a (contiguous) serves as row a.
  const double* column = between_.col(a).data();
  const double size_a = size_[static_cast<size_t>(a)];
  for (auto it = std::upper_bound(live_.begin(), live_.end(), a); it != live_.end(); ++it) {
    const int b = *it;
    const double v = column[b] / (size_a * size_[static_cast<size_t>(b)]);
    if (v > best.mean) best = {a, b, v};
  }
  best_[static_cast<size_t>(a)] = best;
}

Agglomeration::Pair Agglomeration::closest() const {
  Pair best;
  for (int a : live_) {
    const Pair& candidate = best_[static_cast<size_t>(a)];
    if (candidate.b >= 0 && candidate.mean > best.mean) best = candidate;
  }
  return best;
}

void Agglomeration::merge(const Pair& p) {
  const int a = p.a, b = p.b;
  // Only the live groups' weights are read again. Row a is m doubles apart
  // in memory; the columns are contiguous.
  double* col_a = between_.col(a).data();
  const double* col_b = between_.col(b).data();
  for (int c : live_) {
    col_a[c] += col_b[c];
    between_(a, c) = col_a[c];
  }
  between_(a, a) = 0.0;
  live_.erase(std::lower_bound(live_.begin(), live_.end(), b));
  size_[static_cast<size_t>(a)] += size_[static_cast<size_t>(b)];
  auto& into = members_[static_cast<size_t>(a)];
  for (int d : members_[static_cast<size_t>(b)]) {
    label_[static_cast<size_t>(d)] = a;
    into.push_back(d);
  }
  members_[static_cast<size_t>(b)].clear();
  refresh(a);
  // Rows before a: their weight to a changed and to b is gone. A row whose
  // partner was a or b is scanned again (its mean to a may have fallen);
  // any other keeps its partner unless a now beats it (on a tie the
  // smaller index wins, as in a scan).
  const auto a_at = std::lower_bound(live_.begin(), live_.end(), a);
  for (auto it = live_.begin(); it != a_at; ++it) {
    const int c = *it;
    Pair& best = best_[static_cast<size_t>(c)];
    if (best.b == a || best.b == b) {
      refresh(c);
      continue;
    }
    const double v = mean(c, a);
    if (v > best.mean || (v == best.mean && a < best.b)) best = {c, a, v};
  }
  // Rows between a and b only lose b.
  for (auto it = a_at + 1; it != live_.end() && *it < b; ++it)
    if (best_[static_cast<size_t>(*it)].b == b) refresh(*it);
}

namespace {

constexpr int kMaxDims = 65535;

// The IEEE bits of a non-negative double order as the values do; -0 is
// made +0 first, so that the two compare equal as they do as numbers.
std::uint64_t order_key(double w) {
  return std::bit_cast<std::uint64_t>(w + 0.0);
}

// A pair's entry in the upper triangle, column by column: pair (i < j)
// is entry j (j - 1) / 2 + i. At most kMaxDims (kMaxDims - 1) / 2 < 2^31.
size_t pair_index(size_t i, size_t j) {
  return j * (j - 1) / 2 + i;
}

constexpr std::uint64_t kLow = 0xffffffffULL;

// Sorts the packed entries [begin, end), whose high halves are equal, by
// the low halves of their keys, then by pair.
void sort_run(std::vector<std::uint64_t>& packed, const std::vector<std::uint32_t>& low,
              size_t begin, size_t end, std::vector<std::pair<std::uint32_t, std::uint32_t>>& run) {
  const std::uint64_t high = packed[begin] & ~kLow;
  run.clear();
  for (size_t i = begin; i < end; ++i) {
    const auto p = static_cast<std::uint32_t>(packed[i] & kLow);
    run.emplace_back(low[p], p);
  }
  std::sort(run.begin(), run.end());
  for (size_t i = begin; i < end; ++i) packed[i] = high | run[i - begin].second;
}

// Sorts the packed entries (a key's high half over its pair's entry) by
// their high halves, stably: a least-significant-digit radix sort, 11
// bits a pass (its 2,048 counters stay in L1), a pass skipped when all
// entries share its digit. O(n), where a comparison sort of the m^2 / 2
// pairs was O(m^2 log m) (at m = 1000 it took 29% of the learner's
// update). Eight bytes an entry: the key's low half waits in its own
// array, read again only for runs of equal high halves, so each pass moves
// two thirds of what a (key, pair) sort moved. out and start are scratch.
void radix_sort_high(std::vector<std::uint64_t>& packed, std::vector<std::uint64_t>& out,
                     std::vector<size_t>& start) {
  constexpr int kBits = 11;
  constexpr size_t kBuckets = size_t{1} << kBits;
  const size_t n = packed.size();
  out.resize(n);
  start.resize(kBuckets);
  for (int shift = 32; shift < 64; shift += kBits) {
    std::fill(start.begin(), start.end(), 0);
    for (std::uint64_t k : packed) ++start[(k >> shift) & (kBuckets - 1)];
    if (n == 0 || start[(packed[0] >> shift) & (kBuckets - 1)] == n) continue;
    size_t offset = 0;
    for (size_t& s : start) offset += std::exchange(s, offset);
    for (size_t i = 0; i < n; ++i) out[start[(packed[i] >> shift) & (kBuckets - 1)]++] = packed[i];
    packed.swap(out);
  }
}

}  // namespace

void CrossWeights::rank_pairs(const MatrixD& g) {
  const size_t m = static_cast<size_t>(m_);
  const size_t n = m * (m > 0 ? m - 1 : 0) / 2;
  // Column by column, where g's entries are contiguous (row by row each
  // read was m doubles from the last).
  packed_.resize(n);
  low_.resize(n);
  size_t p = 0;
  for (size_t j = 1; j < m; ++j) {
    const double* column = g.col(static_cast<Index>(j)).data();
    for (size_t i = 0; i < j; ++i, ++p) {
      const std::uint64_t key = order_key(column[i]);
      packed_[p] = (key & ~kLow) | p;
      low_[p] = static_cast<std::uint32_t>(key);
    }
  }
  radix_sort_high(packed_, packed_out_, bucket_start_);
  // Ascending by the whole key, equal keys by pair, so that the order
  // depends on the weights alone (any order of equal weights gives the
  // same median).
  for (size_t begin = 0; begin < n;) {
    size_t end = begin + 1;
    while (end < n && (packed_[end] ^ packed_[begin]) >> 32 == 0) ++end;
    if (end - begin > 1) sort_run(packed_, low_, begin, end, run_);
    begin = end;
  }
  rank_.resize(n);
  sorted_.resize(n);
  for (size_t r = 0; r < n; ++r) {
    const size_t pair = packed_[r] & kLow;
    sorted_[r] = std::bit_cast<double>((packed_[r] & ~kLow) | low_[pair]);
    rank_[pair] = static_cast<int>(r);
  }
}

void CrossWeights::reset(const MatrixD& g) {
  m_ = static_cast<int>(g.rows());
  // A pair's entry in the upper triangle is held in 32 bits.
  POSA_REQUIRE(m_ <= kMaxDims, "partition: at most " + std::to_string(kMaxDims) +
                                   " action dims can be split, got " + std::to_string(m_));
  rank_pairs(g);
  const size_t n = sorted_.size();
  // Every rank present.
  present_ = static_cast<int>(n);
  words_.assign((n + 63) / 64, ~std::uint64_t{0});
  if (n % 64 != 0) words_.back() = (std::uint64_t{1} << (n % 64)) - 1;
  words_per_group_ = std::max<size_t>(1, static_cast<size_t>(std::sqrt(words_.size())));
  group_count_.assign((words_.size() + words_per_group_ - 1) / words_per_group_, 0);
  for (size_t w = 0; w < words_.size(); ++w)
    group_count_[w / words_per_group_] += std::popcount(words_[w]);
}

int CrossWeights::rank_of(int i, int j) const {
  const auto lo = static_cast<size_t>(std::min(i, j)), hi = static_cast<size_t>(std::max(i, j));
  return rank_[pair_index(lo, hi)];
}

void CrossWeights::remove_between(const std::vector<int>& a, const std::vector<int>& b) {
  for (int i : a)
    for (int j : b) {
      const auto r = static_cast<size_t>(rank_of(i, j));
      words_[r / 64] &= ~(std::uint64_t{1} << (r % 64));
      --group_count_[r / 64 / words_per_group_];
      --present_;
    }
}

int CrossWeights::kth_present(int k) const {
  // The k-th (from 0) set bit: whole groups, then whole words, then the bit.
  size_t group = 0;
  while (k >= group_count_[group]) k -= group_count_[group++];
  size_t w = group * words_per_group_;
  while (k >= std::popcount(words_[w])) k -= std::popcount(words_[w++]);
  std::uint64_t word = words_[w];
  for (; k > 0; --k) word &= word - 1;  // drop the lowest set bit k times
  return static_cast<int>(w * 64 + static_cast<size_t>(std::countr_zero(word)));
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
