#pragma once
// What the baselines need from an advantage critic: values, action
// gradients and the action-Hessian statistic. The training loop uses the
// wide & deep critic; `posa variance` also plugs in the true quadratic
// (oracle) and deliberately wrong critics, which is how the estimators'
// unbiasedness under any critic is shown.

#include <functional>
#include <string>

#include "posa/core/enum_names.hpp"
#include "posa/core/types.hpp"
#include "posa/critic/wide_deep.hpp"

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
  Matrix interaction_;
};

}  // namespace posa::estimator
