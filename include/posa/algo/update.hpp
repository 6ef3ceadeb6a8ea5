#pragma once
// The PPO update of one iteration: epochs of minibatch steps on the policy
// (through estimator::policy_gradient, the entry point the variance
// instrument shares) and on the value network, with global gradient-norm
// clipping and Adam.
//
// A minibatch is cut into two fixed halves, each gathered and
// differentiated (policy and value) on its own thread; the halves'
// gradients are summed in a fixed order, so the result does not depend on
// the thread count. In a distributed run every rank's minibatch gradient
// is averaged over the ranks before the step.

#include <array>
#include <vector>

#include "posa/algo/rollout.hpp"
#include "posa/algo/spec.hpp"
#include "posa/algo/stages.hpp"
#include "posa/algo/state.hpp"
#include "posa/algo/stats.hpp"
#include "posa/estimator/policy_gradient.hpp"
#include "posa/estimator/preset.hpp"

namespace posa::algo {

// One half of a minibatch, gathered from the rollout (cols samples).
struct MinibatchHalf {
  Index begin = 0;      // first column within the minibatch
  Matrix obs, act;      // obs_dim, act_dim x cols
  Matrix value_obs;     // obs_dim + 1 x cols: [obs; tau] (time_input only)
  Matrix logp_old;      // K x cols
  Matrix adv;           // K x cols: per-block advantages A - b_k
  Matrix xi, qgrad;     // act_dim x cols (stein only)
  Vector ret, val_old;  // cols: value targets and values at collection
  Matrix grad_v;        // 1 x cols: d(value loss)/dv
  estimator::PolicyGradientWorkspace pg;
  nn::Mlp::Cache value_cache;
  Vector policy_grad, value_grad;       // this half's gradients
  estimator::SurrogateStats surrogate;  // weighted by the half's share of the minibatch
  double value_loss = 0.0;              // sum over the half's samples of 0.5 (v - R)^2
  double policy_seconds = 0.0, value_seconds = 0.0;
};

struct UpdateWorkspace {
  std::vector<Index> perm;  // batch: this epoch's order of the samples
  std::array<MinibatchHalf, 2> halves;
  Vector policy_grad, value_grad;  // the minibatch's gradients
  Vector grad_reduce;              // distributed runs: both, averaged over the ranks
};

UpdateWorkspace make_update_workspace(const RunSpec& spec, const TrainState& state, int ranks);

// The learning rate of the policy and value networks in the state's next
// iteration: learning_rate, annealed linearly to 0 (anneal_lr), or the
// adapted rate of the state (kl_target).
double iteration_learning_rate(const RunSpec& spec, const TrainState& state);

// The KL-targeted rule (kl_target; rl_games' adaptive schedule, the
// constants of Schulman et al. 2017's adaptive KL penalty): `lr` divided
// by 1.5 when `kl` exceeds twice `target`, multiplied by 1.5 when it is
// below half of it, else unchanged; then clipped to [lr_min, lr_max]. A
// NaN kl leaves it unchanged.
double kl_adapted_learning_rate(double lr, double kl, double target, double lr_min, double lr_max);

// With kl_target, the next iteration's rate from the KL of the one just
// done (its approx_kl, averaged over the ranks, so that every rank keeps
// the same rate); nothing otherwise.
void adapt_learning_rate(const RunSpec& spec, TrainState& state, double approx_kl);

// Sets the loss, KL, clip fraction, gradient-norm, learning-rate and
// entropy statistics; an Error names a quantity that became non-finite.
void update_policy_value(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                         TrainState& state, const RolloutBuffer& buffer, UpdateWorkspace& ws,
                         Workers& workers, IterationStats& stats);

}  // namespace posa::algo
