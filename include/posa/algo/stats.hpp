#pragma once
// What one training iteration reports: its statistics (a row of
// progress.csv) and the wall-clock time of its phases.

#include <chrono>
#include <string>

namespace posa::algo {

// Wall-clock seconds of one iteration's phases (for `posa bench` and
// profiling; they sum to a little less than the iteration).
struct PhaseTimes {
  double inference = 0.0;   // policy sampling and value prediction in the rollout
  double env_step = 0.0;    // VecEnv steps, observation and reward normalisation
  double advantages = 0.0;  // GAE and the critic's baselines
  double update = 0.0;      // wall-clock time of the epochs of minibatch steps (2 threads)
  // Each part's working time within the update (algo/update.hpp; its own
  // thread's, the waits for the other part left out): gather,
  // log-probabilities, surrogate, backward, clip and Adam step (policy);
  // gather, forward, backward, clip and Adam step (value), plus the
  // policy's columns that part takes when the policy is the much larger
  // network.
  double policy_update = 0.0;
  double value_update = 0.0;
  double critic_fit = 0.0;
  double partition = 0.0;  // Hessian statistic and partition learner
  // Time inside collectives with the other ranks of a distributed run,
  // waiting included (part of the phases above; 0 for one process).
  double communication = 0.0;
};

// Adds the seconds since the last lap (or construction) to a phase total.
class Lap {
 public:
  Lap() : last_(std::chrono::steady_clock::now()) {}
  void to(double& total) {
    const auto now = std::chrono::steady_clock::now();
    total += std::chrono::duration<double>(now - last_).count();
    last_ = now;
  }

 private:
  std::chrono::steady_clock::time_point last_;
};

struct IterationStats {
  long iteration = 0;
  long total_steps = 0;
  double wall_s = 0.0;               // training time so far, over all sessions of the run
  double sps = 0.0;                  // environment steps per second in this iteration (all ranks)
  double episode_return_mean = 0.0;  // raw returns of the episodes that ended in this iteration
  long episodes = 0;
  // In a distributed run, episodes are those of all ranks; the losses, KL,
  // clip fraction and explained variances are means over the ranks.
  double policy_loss = 0.0, value_loss = 0.0, entropy = 0.0, approx_kl = 0.0, clip_frac = 0.0;
  double explained_variance = 0.0, learning_rate = 0.0, grad_norm = 0.0;
  // The advantage critic (NaN for presets without one): its MSE on the
  // batch after fitting, and how much of Ahat's variance it explained
  // before it saw the batch (a held-out figure).
  double critic_loss = 0.0, critic_explained_variance = 0.0;
  int critic_epochs = 0;        // epochs the critic's fit kept (early stopping)
  double baseline_scale = 1.0;  // c of the baselines c Q (RunSpec::critic_shrink)
  int subspaces = 1;
  std::string partition;
  PhaseTimes times;
};

}  // namespace posa::algo
