#include "posa/estimator/surrogate.hpp"

#include <algorithm>
#include <cmath>

#include "posa/core/error.hpp"

namespace posa::estimator {

SurrogateStats unified_surrogate(const Eigen::Ref<const Matrix>& logp_new,
                                 const Eigen::Ref<const Matrix>& logp_old,
                                 const Eigen::Ref<const Matrix>& advantages, double clip,
                                 const ControlVariate& cv, Matrix& grad_logp,
                                 Matrix* grad_reparam) {
  const Index k = logp_new.rows();
  const Index batch = logp_new.cols();
  POSA_REQUIRE(logp_old.rows() == k && logp_old.cols() == batch && advantages.rows() == k &&
                   advantages.cols() == batch && batch > 0,
               "surrogate inputs must all be K x B with B > 0");
  const bool with_cv = cv.action_grad != nullptr;
  if (with_cv) {
    POSA_REQUIRE(cv.partition != nullptr && cv.reparam_point != nullptr && grad_reparam != nullptr,
                 "the control variate needs a partition, f(theta) and an output for its gradient");
    const Index m = cv.partition->num_dims();
    POSA_REQUIRE(cv.partition->num_blocks() == k,
                 "the control variate's partition must have K blocks");
    POSA_REQUIRE(cv.action_grad->rows() == m && cv.action_grad->cols() == batch &&
                     cv.reparam_point->rows() == m && cv.reparam_point->cols() == batch,
                 "the control variate's action gradient and f(theta) must be act_dim x B");
    grad_reparam->resize(m, batch);
  }
  grad_logp.resize(k, batch);
  double total = 0.0, cv_total = 0.0, kl = 0.0;
  long clipped = 0;
  const double lo = 1.0 - clip, hi = 1.0 + clip;
  const double inv_b = 1.0 / static_cast<double>(batch);
  // The ratios of up to kChunk blocks at a time, exponentiated as one
  // vectorised array expression (on the stack): std::exp one block and
  // sample at a time took 16% of the policy gradient's time at m = 400 in
  // a profile (docs/RESULTS.md, "The critic's block values...").
  constexpr Index kChunk = 64;
  Eigen::Array<double, Eigen::Dynamic, 1, 0, kChunk, 1> log_ratios, ratios;
  for (Index b = 0; b < batch; ++b) {
    double joint_log_ratio = 0.0;
    for (Index j = 0; j < k; ++j) {
      const Index c = j % kChunk;
      if (c == 0) {
        const Index w = std::min(kChunk, k - j);
        log_ratios = logp_new.col(b).segment(j, w).cast<double>().array() -
                     logp_old.col(b).segment(j, w).cast<double>().array();
        ratios = log_ratios.exp();
      }
      const double log_ratio = log_ratios[c];
      const double rho = ratios[c];
      const double a = advantages(j, b);
      const double unclipped = rho * a;
      const double clipped_value = std::clamp(rho, lo, hi) * a;
      // The min picks the unclipped term (gradient rho * A) unless the
      // clipped one is smaller, where the ratio is outside the trust region
      // on the side that would improve the objective (gradient zero).
      const bool use_unclipped = unclipped <= clipped_value;
      total += use_unclipped ? unclipped : clipped_value;
      grad_logp(j, b) = use_unclipped ? static_cast<Scalar>(-unclipped * inv_b) : Scalar(0);
      const bool inside = rho > lo && rho < hi;
      if (!inside) ++clipped;
      if (with_cv) {
        // The control variate switches off with its block's ratio, like the
        // clipped score term, so the trust region bounds both.
        const Scalar w = inside ? static_cast<Scalar>(-inv_b) : Scalar(0);
        for (int d : cv.partition->block(static_cast<int>(j))) {
          const Scalar g = (*cv.action_grad)(d, b);
          (*grad_reparam)(d, b) = w * g;
          if (inside)
            cv_total += static_cast<double>(g) * static_cast<double>((*cv.reparam_point)(d, b));
        }
      }
      joint_log_ratio += log_ratio;
    }
    kl += std::expm1(joint_log_ratio) - joint_log_ratio;
  }
  SurrogateStats s;
  s.cv_term = cv_total * inv_b;
  s.loss = -(total + cv_total) * inv_b;
  s.clip_frac = static_cast<double>(clipped) / static_cast<double>(k * batch);
  s.approx_kl = kl * inv_b;
  return s;
}

SurrogateStats clipped_surrogate(const Eigen::Ref<const Matrix>& logp_new,
                                 const Eigen::Ref<const Matrix>& logp_old,
                                 const Eigen::Ref<const Matrix>& advantages, double clip,
                                 Matrix& grad_logp) {
  return unified_surrogate(logp_new, logp_old, advantages, clip, {}, grad_logp, nullptr);
}

}  // namespace posa::estimator
