#pragma once
// The per-block baselines of docs/ESTIMATORS.md for a batch, computed once per
// iteration with the critic as it stood before it saw the batch:
//   none:  b_k = 0
//   rb:    b_k = Q(s, (mu_old_k(s), a_{-k}))   (block k's own action replaced by its old mean)
//   stein: b_k = Q(s, a), and g = dQ/da at the stored a for the L_cv term

#include "posa/estimator/action_value.hpp"
#include "posa/estimator/preset.hpp"
#include "posa/partition/partition.hpp"

namespace posa::estimator {

struct BaselineWorkspace {
  RowVector q;
};

// obs (obs_dim x B), act and mean_old (act_dim x B). Writes baselines
// (K x B); for stein also action_grad (act_dim x B), which may be null otherwise.
void compute_baselines(ActionValue& critic, Baseline kind, const Partition& partition,
                       const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                       const Eigen::Ref<const Matrix>& mean_old, Matrix& baselines,
                       Matrix* action_grad, BaselineWorkspace& ws);

}  // namespace posa::estimator
