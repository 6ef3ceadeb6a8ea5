#pragma once
// The variance decomposition of the single-sample policy gradient on any
// task (docs/ESTIMATORS.md, "The variance decomposition"; Tucker et al.
// 2018). For one sample g (a state s from the policy's visitation, an
// action a ~ pi(.|s), a trajectory tau after it), by the law of total
// variance
//
//   tr Var[g] = tr Var_s(E[g|s])            state
//             + E_s tr Var_a(E[g|s,a])       action
//             + E_{s,a} tr Var_tau(g|s,a)    trajectory
//
// and only the action term can be removed by an action-dependent baseline.
//
// The measurement is nested: S states, A actions per state, T
// continuations per (state, action).
//   - States: each from its own rollout of the policy (its own reset seed
//     and action stream), taken after a burn-in of U[0, horizon) steps
//     (episodes that end meanwhile restart, as in training), so the S
//     states are independent draws of the policy's visitation; save_state
//     keeps them.
//   - Actions a_ij ~ pi(.|s_i), i.i.d.
//   - Continuations: load_state, a step with a_ij, then up to L - 1 steps
//     of the policy. Continuation k of state i draws its policy noise from
//     one stream for every action j (common random numbers). The
//     advantage of the first step is GAE with the run's gamma, lambda and
//     value network, the trace cut at L and bootstrapped by V there:
//       A_ijk = sum_{t < L} (gamma lambda)^t delta_t,
//       delta_t = r_t + gamma (1 - term_t) V(o_{t+1}) - V(o_t),
//     the sum stopping at an episode end. L defaults to the smallest with
//     (gamma lambda)^L < 0.01 (1 when gamma lambda = 0). A run with
//     time_input reads V(o, tau) and the critic at [s; tau], tau the time
//     left in the episode of each copy (load_state restores its elapsed
//     steps), and a truncation is terminal there as in its training.
//   - Rewards pass through the run's frozen reward scaler, observations
//     through its frozen normaliser. Training normalises advantages per
//     batch; here one mean and standard deviation, those of a separate
//     reference batch drawn like the states, normalise every advantage:
//     Ahat = (A - mean) / (std + 1e-8). They are constants, so no estimate
//     is biased by them.
//
// The gradient of a sample at theta_old (ratios 1, inside the clip) is
// that of the unified surrogate (estimator/policy_gradient.hpp), which is
// linear in the advantage:
//
//   g_ijk = u_ij Ahat_ijk + w_ij,  u = grad log pi(a|s),
//   w = -sum_k grad log pi_k(a_k|s) b_k(s, a) (+ grad L_cv for stein).
//
// Every preset is measured on the same policy (the run's, as it is), so u
// and the trajectory term are the same for all of them; the presets differ
// in their baselines only. A preset's partition is joined with the blocks
// of the policy's covariance (dims a free covariance entry links stay in
// one block), so that a_k is independent of a_{-k} and its rb baseline
// stays unbiased; the gradient is taken over the policy's own free
// parameters.
//
// Per state i, with d_jk = Ahat_ijk - mean_k Ahat_ijk, gbar_j = mean_k g_ijk,
// gbar = mean_j gbar_j and e_k = mean_j u_j d_jk (the mean over actions of
// continuation k's deviation), a two-way layout (actions x streams):
//   MS_A  = T/(A-1) sum_j |gbar_j - gbar|^2
//   MS_B  = A/(T-1) sum_k |e_k|^2
//   MS_AB = 1/((A-1)(T-1)) sum_jk |u_j d_jk - e_k|^2
//   trajectory_i = 1/(A(T-1)) sum_j |u_j|^2 sum_k d_jk^2
//   action_i     = (MS_A - MS_AB) / T
//   noise_i      = (MS_A + MS_B - MS_AB) / (A T)     (estimates tr Var(gbar_i | s_i))
// each unbiased under the common random numbers (the streams are i.i.d.
// and independent of the actions). Over states, with gbar_i the state's
// mean gradient:
//   state = 1/(S-1) sum_i |gbar_i - mean_i gbar_i|^2 - mean_i noise_i
//   action = mean_i action_i,  trajectory = mean_i trajectory_i.
// 95% intervals: percentile bootstrap resampling states (the same
// resamples for every preset, so ratios are paired).
//
// The critic (the run's, or one fitted on the reference batch) reads its
// actions in the run's critic_action_units: in policy units z = (a -
// mu(s)) / sigma of the measured policy, as training's critic does.
//
// Task randomness inside an episode is part of the saved state, so
// continuations share it; only the policy's noise differs between them.
// That is exact for the MuJoCo tasks (deterministic dynamics) and for the
// quadratic tasks at their discount 0.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "posa/algo/spec.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/env/registry.hpp"
#include "posa/estimator/preset.hpp"

namespace posa::io {
class Checkpoint;
}

namespace posa::algo {

// What is measured: a policy with its value network, frozen normalisers,
// and critic where the run has one; held by a Trainer built from a
// checkpoint or from a specification (a fresh policy).
struct DecompositionSubject {
  std::unique_ptr<Trainer> trainer;
  env::EnvFactory make_env;
  std::string source;  // "fresh" or where the checkpoint came from
  bool fresh = false;  // normalisers still empty: warmed up on one batch first
};

// A fresh policy and value network for `spec` (unset settings resolved as
// training would).
DecompositionSubject fresh_subject(RunSpec spec);
// The run saved in `checkpoint` (one-process runs only); `source` names it.
DecompositionSubject checkpoint_subject(const io::Checkpoint& checkpoint,
                                        const std::string& source);

struct DecompositionConfig {
  std::vector<estimator::Preset> estimators{estimator::Preset::kPpo, estimator::Preset::kGadb,
                                            estimator::Preset::kAdfb, estimator::Preset::kAsdg};
  int states = 256;        // S
  int actions = 8;         // A per state (>= 2)
  int continuations = 4;   // T per (state, action) (>= 2)
  int horizon = 0;         // L; 0: the smallest with (gamma lambda)^L < 0.01
  int bootstrap = 1000;    // resamples of the states
  std::uint64_t seed = 1;  // every random draw of the measurement
  int threads = 2;
  // Override of every preset's subspaces (unset: each preset's own; true:
  // the task's known partition).
  std::optional<estimator::Subspaces> subspaces;
  // The reference batch (advantage scale; the critic's fit when the run has
  // no critic): steps in total, and the critic's epochs.
  int reference_steps = 16384;
  int fit_epochs = 30;
  // One c per block (critic_shrink_blocks) or one for all; unset: the
  // run's. A run's own per-block c where it has them, else fitted on
  // reference samples the critic did not see.
  std::optional<bool> shrink_blocks;
  // The oracle per-block baselines (variance_decomposition.cpp, "the
  // oracle per-block baseline"), one for each measured preset's partition
  // and the task's true one: at most this many blocks redrawn per action,
  // 2 continuations each (K / n weights when a partition has more); 0: no
  // oracle per-block baselines.
  int oracle_blocks = 4;
  // A deliberately wrong variant for the tests: no correction for the
  // within-state noise (state and action terms biased upwards).
  bool skip_noise_correction = false;
};

// A point estimate and its bootstrap 95% interval.
struct Interval {
  double value = 0.0, lo = 0.0, hi = 0.0;
};

struct DecomposedEstimator {
  std::string name;              // preset
  std::string baseline;          // none, rb or stein
  std::string critic;            // none, run or fitted
  std::string partition;         // the baselines' blocks (joined with the covariance's)
  std::string partition_source;  // fixed, true, run, learned
  int subspaces = 1;
  // With critic_shrink_blocks, c of each block of `partition`; else empty
  // (every block's baselines from the report's baseline_scale Q).
  std::vector<double> block_scales;
  // Per-sample traces.
  Interval total, state, action, trajectory;
  Interval state_share, action_share, trajectory_share;  // of the total
  Interval total_ratio_to_ppo, action_ratio_to_ppo;      // NaN without ppo
  // The oracle state baseline: the same estimator with V(s) = E[Ahat | s]
  // subtracted (times the score), the baseline of an exact value network.
  // The state and trajectory terms are unchanged; the action term and the
  // total become these, and removed_share is what it takes away, as a
  // share of `total`. NaN for a preset with a baseline (its own baselines
  // carry a state part already) and with fewer than 3 actions per state.
  Interval oracle_v_action, oracle_v_total, oracle_v_removed_share;
  // The oracle per-block baseline on this preset's partition (an index
  // into DecompositionReport::oracle_blocks; -1 without them), and the
  // share of its ceiling this preset's fitted baselines reach: (ppo's
  // total - this total) / (ppo's total - the oracle's total). NaN without
  // ppo.
  int oracle = -1;
  Interval ceiling_reached;
  // tr Var of one batch's mean gradient, total / batch, assuming the
  // batch's samples independent.
  double batch_total = 0.0;
};

// The oracle per-block baseline on one partition: b_k = E_{a_k}[Q(s, a)]
// for each block k, estimated from continuations in which only block k's
// action is redrawn.
struct OracleBlockBaseline {
  std::string name;       // "K=1", "K=m", "true", or a preset's partition source
  std::string partition;  // joined with the covariance's blocks
  int blocks = 0;         // K
  int sampled = 0;        // blocks redrawn per action (all when it is K)
  // Its action term and total; removed_share: (ppo's total - its total) /
  // ppo's; beyond_v_share: (the oracle state baseline's total - its
  // total) / ppo's, what action dependence removes beyond an exact value
  // network. The ratios are NaN without ppo.
  Interval action, total, removed_share, beyond_v_share;
};

struct DecompositionReport {
  std::string env, source;
  long iteration = 0, total_steps = 0;
  double gamma = 0.0, lambda = 0.0;
  int horizon = 0;            // L
  double trace_weight = 0.0;  // (gamma lambda)^L
  int states = 0, actions = 0, continuations = 0, bootstrap = 0;
  long batch_size = 0;                   // the run's batch (all ranks)
  double adv_mean = 0.0, adv_std = 0.0;  // the reference batch's raw GAE advantages
  long reference_steps = 0;
  std::string critic;           // none, run or fitted
  double baseline_scale = 1.0;  // c of the baselines c Q
  long env_steps = 0;           // environment steps the measurement took
  long oracle_env_steps = 0;    // of those, the oracle per-block baselines'
  double seconds = 0.0;
  int threads = 0;
  std::uint64_t seed = 0;
  std::vector<DecomposedEstimator> estimators;
  std::vector<OracleBlockBaseline> oracle_blocks;
};

// The smallest L >= 1 with (gamma lambda)^L < 0.01.
int default_decomposition_horizon(double gamma, double lambda);

DecompositionReport decompose_variance(const DecompositionSubject& subject,
                                       const DecompositionConfig& config);

}  // namespace posa::algo
