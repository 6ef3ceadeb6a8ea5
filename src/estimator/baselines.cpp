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
  for (Index b = 0; b < obs.cols(); ++b) {
    critic_.interaction(params_.data(), cache_, b, interaction_);
    h += interaction_.cast<double>();
  }
  h /= n;
  if (average) average(h);
  h = h.cwiseAbs();
  h.diagonal().setZero();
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
      ws.act_mod.resize(m, batch);
      for (int j = 0; j < k; ++j) {
        ws.act_mod = act;
        for (int d : partition.block(j)) ws.act_mod.row(d) = mean_old.row(d);
        critic.value(obs, ws.act_mod, ws.q);
        baselines.row(j) = ws.q;
      }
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
