#include "posa/estimator/baselines.hpp"

#include "posa/core/error.hpp"

namespace posa::estimator {

void CriticActionValue::value(const Eigen::Ref<const Matrix>& obs,
                              const Eigen::Ref<const Matrix>& act, RowVector& q) {
  q = critic_.forward(params_.data(), obs, act, cache_);
}

void CriticActionValue::action_gradient(const Eigen::Ref<const Matrix>& obs,
                                        const Eigen::Ref<const Matrix>& act, Matrix& grad) {
  critic_.action_gradient(params_.data(), obs, act, cache_, grad);
}

void ActionValue::block_mean_values(const Eigen::Ref<const Matrix>& obs,
                                    const Eigen::Ref<const Matrix>& act,
                                    const Eigen::Ref<const Matrix>& mean,
                                    const Partition& partition, Matrix& out) {
  out.resize(partition.num_blocks(), act.cols());
  for (int j = 0; j < partition.num_blocks(); ++j) {
    block_act_ = act;
    for (int d : partition.block(j)) block_act_.row(d) = mean.row(d);
    value(obs, block_act_, block_q_);
    out.row(j) = block_q_;
  }
}

void CriticActionValue::block_mean_values(const Eigen::Ref<const Matrix>& obs,
                                          const Eigen::Ref<const Matrix>& act,
                                          const Eigen::Ref<const Matrix>& mean,
                                          const Partition& partition, Matrix& out) {
  critic_.block_mean_values(params_.data(), obs, act, mean, partition.blocks(), cache_, out, pool_);
}

constexpr NamedValue<HessianStatistic> kStatistics[] = {
    {HessianStatistic::kAbsOfMean, "abs-of-mean"}, {HessianStatistic::kMeanOfAbs, "mean-of-abs"}};
POSA_DEFINE_ENUM_NAMES(HessianStatistic, kStatistics, "Hessian statistic", parse_hessian_statistic,
                       hessian_statistic_name)

void CriticActionValue::hessian_statistic(const Eigen::Ref<const Matrix>& obs,
                                          const Eigen::Ref<const Matrix>& act, MatrixD& h) {
  hessian_statistic(obs, act, h, {});
}

void CriticActionValue::hessian_statistic(const Eigen::Ref<const Matrix>& obs,
                                          const Eigen::Ref<const Matrix>& act, MatrixD& h,
                                          const std::function<void(MatrixD&)>& average) {
  critic_.forward(params_.data(), obs, act, cache_);
  const Index m = critic_.act_dim();
  h.setZero(m, m);
  const double n = static_cast<double>(std::max<Index>(obs.cols(), 1));
  if (statistic_ == HessianStatistic::kMeanOfAbs) {
    critic_.accumulate_abs_interaction(cache_, h);
    h /= n;
    if (average) average(h);
    return;
  }
  critic_.accumulate_interaction(params_.data(), obs, cache_, h, interaction_);
  h /= n;
  if (average) average(h);
  h = h.cwiseAbs();
  h.diagonal().setZero();
}

constexpr NamedValue<ActionUnits> kActionUnits[] = {{ActionUnits::kRaw, "raw"},
                                                    {ActionUnits::kPolicy, "policy"}};
POSA_DEFINE_ENUM_NAMES(ActionUnits, kActionUnits, "critic action units", parse_action_units,
                       action_units_name)

void policy_std(const Eigen::Ref<const Matrix>& factor, Vector& std) {
  std = factor.rowwise().norm();
}

void to_policy_units(const Eigen::Ref<const Matrix>& act, const Eigen::Ref<const Matrix>& mean,
                     const Eigen::Ref<const Vector>& std, Matrix& z) {
  POSA_REQUIRE(mean.rows() == act.rows() && mean.cols() == act.cols() && std.size() == act.rows(),
               "policy units: action, mean and standard deviation disagree in size");
  z.resize(act.rows(), act.cols());
  z.array() = (act - mean).array().colwise() / std.array();
}

void PolicyUnitsActionValue::set_policy(const Matrix& mean, const Eigen::Ref<const Vector>& std) {
  POSA_REQUIRE(mean.rows() == inner_.act_dim() && std.size() == inner_.act_dim(),
               "policy units: mean or standard deviation of the wrong size");
  POSA_REQUIRE((std.array() > 0).all(), "policy units: a standard deviation is not positive");
  mean_ = &mean;
  std_ = std;
}

void PolicyUnitsActionValue::to_z(const Eigen::Ref<const Matrix>& act) {
  POSA_REQUIRE(mean_ != nullptr, "policy units: set_policy() before the first call");
  to_policy_units(act, *mean_, std_, z_);
}

void PolicyUnitsActionValue::value(const Eigen::Ref<const Matrix>& obs,
                                   const Eigen::Ref<const Matrix>& act, RowVector& q) {
  to_z(act);
  inner_.value(obs, z_, q);
}

void PolicyUnitsActionValue::action_gradient(const Eigen::Ref<const Matrix>& obs,
                                             const Eigen::Ref<const Matrix>& act, Matrix& grad) {
  to_z(act);
  inner_.action_gradient(obs, z_, grad);
  // dQ/da_i = dQ_z/dz_i dz_i/da_i, dz_i/da_i = 1 / sigma_i.
  grad.array().colwise() /= std_.array();
}

void PolicyUnitsActionValue::hessian_statistic(const Eigen::Ref<const Matrix>& obs,
                                               const Eigen::Ref<const Matrix>& act, MatrixD& h) {
  to_z(act);
  inner_.hessian_statistic(obs, z_, h);
}

void PolicyUnitsActionValue::block_mean_values(const Eigen::Ref<const Matrix>& obs,
                                               const Eigen::Ref<const Matrix>& act,
                                               const Eigen::Ref<const Matrix>& mean,
                                               const Partition& partition, Matrix& out) {
  to_z(act);
  to_policy_units(mean, *mean_, std_, z_mean_);
  inner_.block_mean_values(obs, z_, z_mean_, partition, out);
}

void compute_baselines(ActionValue& critic, Baseline kind, const Partition& partition,
                       const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                       const Eigen::Ref<const Matrix>& mean_old, Matrix& baselines,
                       Matrix* action_grad, BaselineWorkspace& ws) {
  const Index m = act.rows(), batch = act.cols();
  const int k = partition.num_blocks();
  POSA_REQUIRE(partition.num_dims() == m && critic.act_dim() == m && mean_old.rows() == m &&
                   mean_old.cols() == batch && obs.cols() == batch,
               "baseline inputs disagree in size");
  baselines.resize(k, batch);
  switch (kind) {
    case Baseline::kNone:
      baselines.setZero();
      return;
    case Baseline::kRb:
      critic.block_mean_values(obs, act, mean_old, partition, baselines);
      return;
    case Baseline::kStein:
      POSA_REQUIRE(action_grad != nullptr,
                   "the stein baseline needs an output for the action gradient");
      critic.value(obs, act, ws.q);
      for (int j = 0; j < k; ++j) baselines.row(j) = ws.q;
      critic.action_gradient(obs, act, *action_grad);
      return;
  }
}

}  // namespace posa::estimator
