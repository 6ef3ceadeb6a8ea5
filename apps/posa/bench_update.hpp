#pragma once
// `posa bench --update`: the FLOP rate of the policy-and-value update, as
// the trainer runs it, for a grid of network widths and minibatch sizes,
// beside a peak measured by a matrix product on the same machine.
//
// FLOPs of one sample through a network of layer sizes n_0 .. n_L (two per
// multiply-add; biases and activations, O(n) per layer, not counted):
//   forward  2 sum_l n_l n_{l+1}
//   backward 2 sum_l n_l n_{l+1} (weight gradients)
//            + 2 sum_{l>=1} n_l n_{l+1} (gradients into the hidden layers)
// The update of an iteration passes every sample of the batch once per
// epoch forward and backward through the policy's mean network and the
// value network; its rate is those FLOPs over the update's wall-clock time
// (gathering the minibatch, the surrogate, the gradient sums, the clip and
// the Adam steps included: the rate a user gets, not the kernel's alone).

#include <string>
#include <vector>

#include "posa/core/types.hpp"

namespace posa::cli {

struct UpdateBenchOptions {
  bool json = false;
  std::string env = "Hopper-v4";
  std::vector<Index> widths{64, 256};  // two hidden layers of this width, both networks
  std::vector<int> minibatches{64, 256, 1024, 4096};
  std::vector<int> threads{1, 2};
  int iterations = 3;  // timed iterations per figure, after one warm-up
};

// The FLOPs of one sample's forward and backward pass through a network of
// these layer sizes (input, hidden..., output), as above.
double network_flops_per_sample(const std::vector<Index>& sizes);

int run_update_bench(const UpdateBenchOptions& opt);

}  // namespace posa::cli
