#pragma once
// The two helpers every `posa bench` figure is measured with.

#include <algorithm>
#include <chrono>
#include <vector>

namespace posa::cli {

using BenchClock = std::chrono::steady_clock;

// Seconds since `since`.
inline double elapsed(BenchClock::time_point since) {
  return std::chrono::duration<double>(BenchClock::now() - since).count();
}

// The median of `v` (0 when empty).
inline double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace posa::cli
