#include "posa/estimator/policy_gradient.hpp"

#include "posa/core/error.hpp"

namespace posa::estimator {

SurrogateStats policy_gradient(const policy::GaussianPolicy& pi, const PolicyGradientBatch& batch,
                               double clip, Scalar weight, Scalar entropy_weight,
                               PolicyGradientWorkspace& ws, Scalar* grad) {
  POSA_REQUIRE((batch.xi == nullptr) == (batch.qgrad == nullptr),
               "the stein control variate needs both the action draws and dQ/da");
  const bool stein = batch.qgrad != nullptr;
  pi.log_prob_blocks(*batch.obs, *batch.act, ws.logp_new, ws.policy);
  ControlVariate cv;
  if (stein) {
    // f(theta) = mu_theta(s) + L_theta xi at the current parameters.
    ws.reparam = ws.policy.mean;
    pi.add_factor_times(*batch.xi, ws.reparam, ws.policy);
    cv = {.partition = &pi.partition(), .action_grad = batch.qgrad, .reparam_point = &ws.reparam};
  }
  SurrogateStats s = unified_surrogate(ws.logp_new, *batch.logp_old, *batch.adv, clip, cv,
                                       ws.grad_logp, stein ? &ws.grad_f : nullptr);
  s.loss *= weight;
  s.approx_kl *= weight;
  s.clip_frac *= weight;
  s.cv_term *= weight;
  ws.grad_logp *= weight;
  if (stein) ws.grad_f *= weight;
  pi.backward(*batch.obs, ws.policy,
              {.log_prob = &ws.grad_logp,
               .reparam = stein ? &ws.grad_f : nullptr,
               .xi = batch.xi,
               .entropy = entropy_weight},
              grad);
  return s;
}

}  // namespace posa::estimator
