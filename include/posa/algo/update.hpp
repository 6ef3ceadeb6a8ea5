#pragma once
// The PPO update of one iteration: epochs of minibatch steps on the policy
// (through estimator::policy_gradient, the entry point the variance
// instrument shares) and on the value network, with global gradient-norm
// clipping and Adam.
//
// The work is split by network, not by sample: part 0 differentiates the
// policy over the minibatch and takes its Adam step, part 1 the value
// network, each on its own thread of the pool for a whole epoch. The two
// meet once per minibatch to exchange their gradients' squared norms for
// the global-norm clip. Each part reads and writes only its own network,
// so no parameter or gradient moves between the cores. When the policy's
// work per sample is much larger than the value network's (many action
// dimensions), part 1 also takes a share of the policy's columns, and part
// 0 adds that share's gradient to its own. With one thread the parts take
// turns, and in a distributed run they are dispatched per minibatch with
// the ranks' average between them on the calling thread; the arithmetic
// is the same in every case, so the result does not depend on the thread
// count. (Measured in docs/RESULTS.md, "One network per thread".)

#include <array>
#include <vector>

#include "posa/algo/rollout.hpp"
#include "posa/algo/spec.hpp"
#include "posa/algo/stages.hpp"
#include "posa/algo/state.hpp"
#include "posa/algo/stats.hpp"
#include "posa/estimator/policy_gradient.hpp"
#include "posa/estimator/preset.hpp"
#include "posa/nn/param_spans.hpp"

namespace posa::algo {

// A share of the policy's minibatch: its columns [begin, begin + cols)
// gathered from the rollout, its gradient and workspace.
struct PolicyShare {
  Index begin = 0;   // first column within the minibatch
  Matrix obs, act;   // obs_dim, act_dim x cols
  Matrix logp_old;   // K x cols
  Matrix adv;        // K x cols: per-block advantages A - b_k
  Matrix xi, qgrad;  // act_dim x cols (stein only)
  estimator::PolicyGradientWorkspace pg;
  Vector grad;                          // the policy's parameters
  estimator::SurrogateStats surrogate;  // weighted by the share's part of the minibatch
};

// The value network's part of a minibatch (mb samples).
struct ValuePart {
  Matrix obs;           // the value input: obs_dim (+ 1 with time_input) x mb
  Vector ret, val_old;  // mb: value targets and values at collection
  Matrix grad_v;        // 1 x mb: d(value loss)/dv
  nn::Mlp::Cache cache;
  Vector grad;  // the value network's parameters
};

struct UpdateWorkspace {
  std::vector<Index> perm;  // batch: this epoch's order of the samples
  // Share 0 is part 0's; share 1 (no columns unless the policy's work
  // outweighs the value network's) is part 1's. Share 0's gradient becomes
  // the minibatch's.
  std::array<PolicyShare, 2> policy;
  // The policy's parameters that can be nonzero (GaussianPolicy::
  // live_spans): its gradients are zeroed, added, clipped and stepped over
  // these alone; their other entries stay zero.
  nn::ParamSpans policy_live;
  ValuePart value;
  // The parts' squared gradient norms, by minibatch parity (a part may
  // write the next minibatch's before the other has read this one's).
  double squared_norm[2][2] = {};
  Vector grad_reduce;  // distributed runs: both gradients, averaged over the ranks
};

// Columns of the policy's share 0 in a minibatch of mb: all of them when
// the networks' per-sample work (taken as their parameter counts) is
// alike; else the split that gives both threads the same work, p c =
// p (mb - c) + v mb, in whole blocks of 16 columns and at least half.
Index policy_share_columns(Index mb, Index policy_params, Index value_params);

UpdateWorkspace make_update_workspace(const RunSpec& spec, const TrainState& state, int ranks);

// The learning rate of the policy and value networks in the state's next
// iteration: learning_rate, annealed linearly to 0 (anneal_lr), or the
// adapted rate of the state (kl_target).
double iteration_learning_rate(const RunSpec& spec, const TrainState& state);
// The value network's rate in that iteration: value_lr, annealed like the
// policy's (anneal_lr) but not KL-adapted, else the policy's `policy_lr`.
double iteration_value_learning_rate(const RunSpec& spec, const TrainState& state,
                                     double policy_lr);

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
