#pragma once
// What the baselines need from an advantage critic: values, action
// gradients and the action-Hessian statistic. The training loop uses the
// wide & deep critic; `posa variance` also plugs in the true quadratic
// (oracle) and deliberately wrong critics, which is how the estimators'
// unbiasedness under any critic is shown.

#include <functional>
#include <span>
#include <string>

#include "posa/core/enum_names.hpp"
#include "posa/core/types.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/partition/partition.hpp"

namespace posa::estimator {

using RowVector = Eigen::Matrix<Scalar, 1, Eigen::Dynamic>;

class ActionValue {
 public:
  virtual ~ActionValue() = default;
  [[nodiscard]] virtual Index act_dim() const = 0;
  // Q(s, a) per column (1 x B).
  virtual void value(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                     RowVector& q) = 0;
  // dQ/da per column (act_dim x B).
  virtual void action_gradient(const Eigen::Ref<const Matrix>& obs,
                               const Eigen::Ref<const Matrix>& act, Matrix& grad) = 0;
  // Mean over the batch of |offdiag(d^2 Q / da^2)| (act_dim x act_dim, zero diagonal).
  virtual void hessian_statistic(const Eigen::Ref<const Matrix>& obs,
                                 const Eigen::Ref<const Matrix>& act, MatrixD& h) = 0;
  // Q(s, a') for every block B_k of the partition (K x B, row k), a' = a
  // with the dims of B_k set to mean's (act_dim x B): the Rao-Blackwell
  // baselines. By default one value() per block; a critic may do better.
  virtual void block_mean_values(const Eigen::Ref<const Matrix>& obs,
                                 const Eigen::Ref<const Matrix>& act,
                                 const Eigen::Ref<const Matrix>& mean, const Partition& partition,
                                 Matrix& out);

 private:
  Matrix block_act_;  // the default block_mean_values' a'
  RowVector block_q_;
};

// How the per-state interaction matrices V(s) V(s)^T become one statistic.
enum class HessianStatistic {
  // |mean_b offdiag(V V^T)|: the default. A critic fitted on a few thousand
  // noisy samples gives V(s) a state-dependent error of random sign; the
  // mean cancels it, where taking |.| first rectifies it into a floor that
  // buries the structure (docs/RESULTS.md has the measurement).
  kAbsOfMean,
  // mean_b |offdiag(V V^T)|: docs/ESTIMATORS.md's literal form, which also keeps
  // interactions whose sign changes with the state.
  kMeanOfAbs,
};
HessianStatistic parse_hessian_statistic(
    const std::string& name);  // "abs-of-mean" or "mean-of-abs"
const char* hessian_statistic_name(HessianStatistic s);
std::span<const NamedValue<HessianStatistic>> all_names(HessianStatistic);

// The wide & deep critic at given parameters (both must outlive this).
// Its Hessian statistic comes from the factorization machine's V V^T.
class CriticActionValue final : public ActionValue {
 public:
  CriticActionValue(const critic::WideDeepCritic& critic, const Vector& params,
                    HessianStatistic statistic = HessianStatistic::kAbsOfMean)
      : critic_(critic), params_(params), statistic_(statistic) {}
  [[nodiscard]] Index act_dim() const override { return critic_.act_dim(); }
  void value(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
             RowVector& q) override;
  void action_gradient(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                       Matrix& grad) override;
  void hessian_statistic(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                         MatrixD& h) override;
  // The block values' deep passes and the Hessian statistic's rank updates
  // run on `pool` (null: the calling thread); the results do not depend on it.
  void use_pool(ThreadPool* pool) { pool_ = pool; }
  // The critic's closed-form block values (WideDeepCritic::block_mean_values).
  void block_mean_values(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                         const Eigen::Ref<const Matrix>& mean, const Partition& partition,
                         Matrix& out) override;
  // The same statistic over the batches of all workers: `average` replaces
  // this worker's batch mean (of V V^T or of |V V^T|) by the mean over the
  // workers before the absolute value is taken.
  void hessian_statistic(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                         MatrixD& h, const std::function<void(MatrixD&)>& average);

 private:
  const critic::WideDeepCritic& critic_;
  const Vector& params_;
  HessianStatistic statistic_;
  critic::WideDeepCritic::Cache cache_;
  critic::WideDeepCritic::InteractionScratch interaction_;  // accumulate_interaction's
  ThreadPool* pool_ = nullptr;
};

// The units of the critic's action input (RunSpec::critic_action_units).
enum class ActionUnits {
  // z = a: the critic sees the action as the environment does.
  kRaw,
  // z = (a - mu_old(s)) / sigma_old, per dimension: the action in units of
  // the policy that drew it. As the policy narrows, the part of the
  // advantage that is quadratic in a shrinks with sigma^2; in z it keeps
  // its size, so the critic's interaction statistic keeps its structure.
  kPolicy,
};
ActionUnits parse_action_units(const std::string& name);  // "raw" or "policy"
const char* action_units_name(ActionUnits u);
std::span<const NamedValue<ActionUnits>> all_names(ActionUnits);

// sigma_i = sqrt((L L^T)_ii), the policy's standard deviation of each
// action dim (act_dim): the row norms of its covariance factor L.
//
// Per-dimension, not whitening with L^{-1}: a diagonal rescaling D keeps
// the zero pattern of the action Hessian (H_z = D H_a D), whereas
// L^T H_a L mixes the dims inside the current blocks, so a partition that
// wrongly merged two blocks would see them interact in z and keep them
// merged.
void policy_std(const Eigen::Ref<const Matrix>& factor, Vector& std);

// An action value in raw units made of one in policy units (`inner`, which
// must outlive this):
//   Q(s, a)     = Q_z(s, z),  z = (a - mu_old(s)) / sigma_old
//   dQ/da       = (dQ_z/dz) / sigma_old                       (chain rule, per dim)
//   Hessian     = that of Q_z in z, the statistic the partition learns from
// mu_old (act_dim x B, column b that of sample b) and sigma_old (act_dim)
// are those of the policy that drew the batch; set_policy() fixes them for
// the batch that the following calls pass (same B, same column order).
// They depend on s only, so every baseline built from Q keeps its
// independence of the actions it must not see: rb's block k replaced by
// its old mean is z_k = 0 exactly.
class PolicyUnitsActionValue final : public ActionValue {
 public:
  explicit PolicyUnitsActionValue(ActionValue& inner) : inner_(inner) {}
  // mean (act_dim x B) must outlive the calls that follow; std is copied.
  void set_policy(const Matrix& mean, const Eigen::Ref<const Vector>& std);

  [[nodiscard]] Index act_dim() const override { return inner_.act_dim(); }
  void value(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
             RowVector& q) override;
  void action_gradient(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                       Matrix& grad) override;
  // The inner critic's statistic: already in policy units.
  void hessian_statistic(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                         MatrixD& h) override;
  // The inner critic's block values at z and at the means in z.
  void block_mean_values(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                         const Eigen::Ref<const Matrix>& mean, const Partition& partition,
                         Matrix& out) override;

 private:
  void to_z(const Eigen::Ref<const Matrix>& act);  // into z_

  ActionValue& inner_;
  const Matrix* mean_ = nullptr;
  Vector std_;
  Matrix z_, z_mean_;
};

// z = (act - mean) / std, dim by dim (act and mean act_dim x B, std act_dim).
void to_policy_units(const Eigen::Ref<const Matrix>& act, const Eigen::Ref<const Matrix>& mean,
                     const Eigen::Ref<const Vector>& std, Matrix& z);

}  // namespace posa::estimator
