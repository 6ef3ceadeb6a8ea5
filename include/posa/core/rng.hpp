#pragma once
// One seeded generator type for all of posa. A generator is identified by
// (seed, stream): streams of one seed are statistically independent, so
// each environment, each worker thread and each purpose draws from its own
// stream and results do not depend on how work is scheduled.
//
// The engine is xoshiro256** (Blackman & Vigna, 2018) seeded through
// SplitMix64; normals come from our own Box-Muller transform so that the
// numbers are identical across standard libraries.

#include <array>
#include <cstdint>
#include <utility>
#include <vector>

namespace posa {

class Rng {
 public:
  using result_type = std::uint64_t;

  explicit Rng(std::uint64_t seed = 0, std::uint64_t stream = 0);

  // A generator of an independent stream derived from this one's seed.
  [[nodiscard]] Rng stream(std::uint64_t stream_id) const { return Rng(seed_, stream_id); }

  std::uint64_t next_u64();
  result_type operator()() { return next_u64(); }
  static constexpr result_type min() { return 0; }
  static constexpr result_type max() { return ~std::uint64_t{0}; }

  // Uniform in [0, 1) with 53 random bits.
  double uniform();
  // Uniform in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // Uniform integer in [0, n), n > 0, without modulo bias.
  std::uint64_t below(std::uint64_t n);
  // Standard normal.
  double normal();

  // Full state, for checkpoints: restoring it continues the same sequence.
  struct State {
    std::array<std::uint64_t, 4> s;
    std::uint64_t seed;
    double spare_normal;
    bool has_spare;
  };
  [[nodiscard]] State state() const;
  void set_state(const State& state);

  [[nodiscard]] std::uint64_t seed() const { return seed_; }

 private:
  std::array<std::uint64_t, 4> s_{};
  std::uint64_t seed_ = 0;
  double spare_normal_ = 0.0;
  bool has_spare_ = false;
};

// Fisher-Yates shuffle of v in place: swaps v[i] with v[below(i + 1)] for
// i from the back, so every caller draws the same numbers in the same order.
template <class T>
void shuffle(std::vector<T>& v, Rng& rng) {
  for (std::size_t i = v.size(); i > 1; --i)
    std::swap(v[i - 1], v[static_cast<std::size_t>(rng.below(static_cast<std::uint64_t>(i)))]);
}

}  // namespace posa
