// The cost of the collectives posa's distributed training makes, measured
// through posa's own communicator: one sum (all-reduce) of n floats, for
// the gradient sizes of the benchmark tasks' networks, timed over many
// calls after a warm-up. Run under MPI with any number of ranks:
//
//   mpirun -np 2 build/bin/posa_allreduce_cost [calls]
//
// Rank 0 prints one line per size: the floats, the bytes, the median over
// 5 repetitions of the mean time per call in microseconds.

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "posa/dist/communicator.hpp"

int main(int argc, char** argv) {
  posa::dist::Communicator& comm = posa::dist::world();
  const int calls = argc > 1 ? std::max(1, std::atoi(argv[1])) : 2000;
  // policy + value of ppo on Hopper-v4 (5132 + 4993), the wide & deep
  // critic of asdg on Hopper-v4, policy + value on Humanoid-v4, and a
  // single number (latency).
  const std::vector<posa::Index> sizes{1, 10125, 12130, 58035};
  if (comm.rank() == 0)
    std::printf("ranks %d, %d calls per repetition\nfloats bytes us_per_call\n", comm.size(),
                calls);
  for (const posa::Index n : sizes) {
    std::vector<float> data(static_cast<size_t>(n), 1.0f);
    std::vector<double> reps;
    for (int rep = 0; rep < 6; ++rep) {
      const auto start = std::chrono::steady_clock::now();
      for (int c = 0; c < calls; ++c) {
        comm.sum(data.data(), n);
        // Keep the values bounded: every element is size^k otherwise.
        std::fill(data.begin(), data.end(), 1.0f);
      }
      const double us =
          std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start)
              .count() /
          calls;
      if (rep > 0) reps.push_back(us);  // the first is the warm-up
    }
    std::sort(reps.begin(), reps.end());
    if (comm.rank() == 0)
      std::printf("%ld %ld %.2f\n", static_cast<long>(n), static_cast<long>(n * 4),
                  reps[reps.size() / 2]);
  }
  return 0;
}
