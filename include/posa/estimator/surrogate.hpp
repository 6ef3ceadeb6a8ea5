#pragma once
// The unified per-block clipped surrogate of docs/ESTIMATORS.md. For sample b
// and block k, with rho_k = exp(logp_k - logp_old_k) and the block's
// advantage A_k = Ahat - b_k (the baseline already subtracted):
//   L_k  = min(rho_k A_k, clip(rho_k, 1 - eps, 1 + eps) A_k)
//   L_cv = sum_k [1 - eps < rho_k < 1 + eps] g_k . f_k(theta)   (stein baseline only)
//   loss = -mean_b (sum_k L_k + L_cv)
// with g = dQ/da at the stored action (no gradient) and
// f(theta) = mu_theta(s) + L_theta xi. With K = 1 and no baseline this is
// PPO's clipped objective.

#include "posa/core/types.hpp"
#include "posa/partition/partition.hpp"

namespace posa::estimator {

struct SurrogateStats {
  double loss = 0.0;       // including the L_cv term when present
  double cv_term = 0.0;    // mean_b L_cv (0 without the stein term)
  double clip_frac = 0.0;  // fraction of (block, sample) ratios outside [1 - eps, 1 + eps]
  double approx_kl = 0.0;  // mean of (rho - 1) - log rho over samples, joint ratio (Schulman's k3)
};

// The stein control-variate term's inputs; all null means no L_cv.
struct ControlVariate {
  const Partition* partition = nullptr;   // blocks of the rows of logp (K = num_blocks)
  const Matrix* action_grad = nullptr;    // g, act_dim x B
  const Matrix* reparam_point = nullptr;  // f(theta) at the current parameters, act_dim x B
};

// logp_new, logp_old, advantages: K x B. Writes dloss/dlogp_new (K x B) and,
// with a control variate, dloss/df (act_dim x B) into grad_reparam, which
// the policy's reparameterised backward (with the stored xi) carries to theta.
SurrogateStats unified_surrogate(const Eigen::Ref<const Matrix>& logp_new,
                                 const Eigen::Ref<const Matrix>& logp_old,
                                 const Eigen::Ref<const Matrix>& advantages, double clip,
                                 const ControlVariate& cv, Matrix& grad_logp, Matrix* grad_reparam);

// The surrogate without a control variate.
SurrogateStats clipped_surrogate(const Eigen::Ref<const Matrix>& logp_new,
                                 const Eigen::Ref<const Matrix>& logp_old,
                                 const Eigen::Ref<const Matrix>& advantages, double clip,
                                 Matrix& grad_logp);

}  // namespace posa::estimator
