#include "posa/estimator/variance.hpp"

#include <cmath>
#include <memory>

#include "posa/core/error.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/estimator/action_value.hpp"
#include "posa/estimator/baselines.hpp"
#include "posa/estimator/preset.hpp"
#include "posa/estimator/surrogate.hpp"
#include "posa/estimator/true_gradient.hpp"
#include "posa/partition/learner.hpp"

namespace posa::estimator {
namespace {

// Random streams of the measurement.
constexpr std::uint64_t kStatesStream = 0xA1;
constexpr std::uint64_t kPolicyStream = 0xA2;
constexpr std::uint64_t kWrongStream = 0xA3;
constexpr std::uint64_t kFitStream = 0xA4;
constexpr std::uint64_t kDrawStream = 0xA5;

// A quadratic critic -scale (a - W s - c)^T H (a - W s - c) / m - v(s);
// with the task's own H, W, scale 1, c = 0 and v the exact state value it
// is the true advantage r(s, a) - E[r | s] (the oracle), which is what a
// critic regressed on advantages aims at. v is given per fixed state
// (column), so it applies to batches of exactly those states.
class QuadraticActionValue final : public ActionValue {
 public:
  QuadraticActionValue(MatrixD h, MatrixD w, VectorD offset, double scale)
      : h_(std::move(h)),
        w_(std::move(w)),
        c_(std::move(offset)),
        scale_(scale / static_cast<double>(h_.rows())) {}
  [[nodiscard]] Index act_dim() const override { return h_.rows(); }
  void set_state_value(VectorD v) { v_ = std::move(v); }
  void value(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
             RowVector& q) override {
    residual(obs, act);
    POSA_REQUIRE(v_.size() == 0 || v_.size() == act.cols(),
                 "the oracle's state values are for other states");
    q.resize(act.cols());
    for (Index b = 0; b < act.cols(); ++b) {
      const double v = v_.size() == 0 ? 0.0 : v_(b);
      q(b) = static_cast<Scalar>(-scale_ * d_.col(b).dot(h_ * d_.col(b)) - v);
    }
  }
  void action_gradient(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                       Matrix& grad) override {
    residual(obs, act);
    grad = (-2.0 * scale_ * (h_ * d_)).cast<Scalar>();
  }
  void hessian_statistic(const Eigen::Ref<const Matrix>&, const Eigen::Ref<const Matrix>&,
                         MatrixD& h) override {
    h = (2.0 * scale_ * h_).cwiseAbs();
    h.diagonal().setZero();
  }

 private:
  void residual(const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act) {
    d_ = act.cast<double>() - w_ * obs.cast<double>();
    d_.colwise() -= c_;
  }
  MatrixD h_, w_;
  VectorD c_, v_;
  double scale_;
  MatrixD d_;
};

MatrixD gaussian(Index rows, Index cols, Rng& rng) {
  MatrixD x(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) x(i, j) = rng.normal();
  return x;
}

// States as the task draws them.
MatrixD draw_states(const env::QuadraticTask& task, Index n, Rng& rng) {
  if (task.spec().zero_state) return MatrixD::Zero(task.m(), n);
  return gaussian(task.m(), n, rng);
}

// The advantage the estimators see: r(s, a) - E[r | s] with the exact state
// value, so the ppo preset is the score-function estimator with the best
// state-dependent baseline and every gain beyond it is the action baseline's.
void advantages(const env::QuadraticTask& task, const MatrixD& states, const Matrix& act,
                const Matrix& mean, const MatrixD& l, VectorD& out) {
  out.resize(act.cols());
  for (Index b = 0; b < act.cols(); ++b) {
    const VectorD a = act.col(b).cast<double>();
    out(b) = task.reward(states.col(b), a) -
             task.expected_reward(states.col(b), mean.col(b).cast<double>(), l);
  }
}

// The policy under a preset: the mean network and log-stds of `base`, its
// free off-diagonal entries where the preset's covariance and partition
// keep them.
policy::GaussianPolicy preset_policy(const policy::GaussianPolicy& base, policy::Covariance cov,
                                     const Partition& partition) {
  policy::GaussianPolicyConfig c = base.config();
  c.covariance = cov;
  policy::GaussianPolicy p(c, partition);
  p.params() = base.params();
  auto cp = p.cov_params();
  for (Index j = 0; j < p.act_dim(); ++j)
    for (Index i = 0; i < p.act_dim(); ++i)
      if (i != j && !p.is_free(i, j)) cp(i, j) = 0;
  return p;
}

}  // namespace

CriticKind parse_critic_kind(const std::string& name) {
  if (name == "oracle") return CriticKind::kOracle;
  if (name == "fitted") return CriticKind::kFitted;
  if (name == "wrong") return CriticKind::kWrong;
  throw Error("unknown critic '" + name + "' (allowed: oracle, fitted, wrong)");
}

const char* critic_kind_name(CriticKind k) {
  switch (k) {
    case CriticKind::kOracle:
      return "oracle";
    case CriticKind::kFitted:
      return "fitted";
    case CriticKind::kWrong:
      return "wrong";
  }
  return "?";
}

VarianceReport measure_variance(const std::string& env_id, const env::QuadraticTask& task,
                                const VarianceConfig& config) {
  POSA_REQUIRE(config.repeats >= 2, "repeats must be at least 2");
  POSA_REQUIRE(config.batch >= 1, "batch must be at least 1");
  POSA_REQUIRE(!config.estimators.empty(), "estimators must name at least one estimator");
  const Index m = task.m();
  const Index n = config.batch;

  // The policy and what it sees.
  std::unique_ptr<policy::GaussianPolicy> fresh;
  const policy::GaussianPolicy* base = config.policy;
  if (base == nullptr) {
    policy::GaussianPolicyConfig pc;
    pc.obs_dim = m;
    pc.act_dim = m;
    fresh =
        std::make_unique<policy::GaussianPolicy>(pc, Partition::single_block(static_cast<int>(m)));
    Rng init(config.seed, kPolicyStream);
    fresh->init(init);
    base = fresh.get();
  }
  POSA_REQUIRE(base->obs_dim() == m && base->act_dim() == m,
               "the policy's sizes (obs " + std::to_string(base->obs_dim()) + ", act " +
                   std::to_string(base->act_dim()) + ") do not fit " + env_id);
  std::optional<env::ObsNormalizer> norm;
  if (config.obs_normalizer != nullptr) norm = *config.obs_normalizer;
  auto observe = [&](const MatrixD& states) {
    Matrix obs;
    if (norm) {
      norm->normalize(states, obs, false);
    } else {
      obs = states.cast<Scalar>();
    }
    return obs;
  };

  Rng state_rng(config.seed, kStatesStream);
  const MatrixD states = draw_states(task, n, state_rng);
  const Matrix obs = observe(states);
  const Matrix states_f = states.cast<Scalar>();

  // The critic. Oracle and wrong critics read the task's state; the fitted
  // one sees what the policy sees.
  std::unique_ptr<ActionValue> q;
  QuadraticActionValue* oracle = nullptr;
  std::unique_ptr<critic::WideDeepCritic> fitted;
  Vector fitted_params;
  bool critic_reads_obs = false;
  switch (config.critic) {
    case CriticKind::kOracle: {
      auto o = std::make_unique<QuadraticActionValue>(task.hessian(), task.target_map(),
                                                      VectorD::Zero(m), 1.0);
      oracle = o.get();
      q = std::move(o);
      break;
    }
    case CriticKind::kWrong: {
      Rng wr(config.seed, kWrongStream);
      const MatrixD b = gaussian(m, m, wr);
      MatrixD h = b * b.transpose() / static_cast<double>(m);
      h.diagonal().array() += 1.0;
      q = std::make_unique<QuadraticActionValue>(
          h, gaussian(m, m, wr) / std::sqrt(static_cast<double>(m)), gaussian(m, 1, wr), 3.0);
      break;
    }
    case CriticKind::kFitted: {
      POSA_REQUIRE(config.fit_samples >= 64, "fit_samples must be at least 64");
      critic::WideDeepConfig cc;
      cc.obs_dim = m;
      cc.act_dim = m;
      cc.n_fm = 8;
      fitted = std::make_unique<critic::WideDeepCritic>(cc);
      fitted_params.setZero(fitted->num_params());
      Rng fr(config.seed, kFitStream);
      fitted->init(fitted_params.data(), fr);
      // Independent samples of the same policy: no estimate's baseline
      // depends on its own action through the fit.
      const MatrixD fit_states = draw_states(task, config.fit_samples, fr);
      const Matrix fit_obs = observe(fit_states);
      policy::GaussianPolicy::Workspace ws;
      Matrix act, xi;
      base->sample(fit_obs, fr, act, xi, ws);
      VectorD adv;
      advantages(task, fit_states, act, ws.mean, base->factor().cast<double>(), adv);
      nn::Adam adam(fitted->num_params(), {.epsilon = 1e-5, .weight_decay = 1e-4});
      critic::CriticFitter fitter(
          *fitted, {.epochs = config.fit_epochs, .minibatches = 64, .learning_rate = 1e-3});
      const Vector target = adv.cast<Scalar>();
      fitter.fit(fitted_params, adam, fit_obs, act, target, fr);
      q = std::make_unique<CriticActionValue>(*fitted, fitted_params);
      critic_reads_obs = true;
      break;
    }
  }
  const Matrix& critic_in = critic_reads_obs ? obs : states_f;

  VarianceReport report;
  report.env = env_id;
  report.critic = critic_kind_name(config.critic);
  double ppo_var = std::nan("");
  for (size_t which = 0; which < config.estimators.size(); ++which) {
    const Preset preset = config.estimators[which];
    const EstimatorSpec spec = resolve_estimator(preset, config.subspaces, std::nullopt,
                                                 std::nullopt, static_cast<int>(m));
    Partition part = Partition::single_block(static_cast<int>(m));
    if (spec.source == PartitionSource::kFixed) {
      if (spec.fixed_k != 1) part = Partition::singletons(static_cast<int>(m));
    } else if (spec.source == PartitionSource::kTrue) {
      part = task.partition();
    } else {
      // Learned from this critic's Hessian at the fixed states, as the
      // training loop would after its warm-up.
      policy::GaussianPolicy::Workspace ws;
      Matrix act, xi;
      Rng pr(config.seed, kDrawStream);
      base->sample(obs, pr, act, xi, ws);
      MatrixD h;
      q->hessian_statistic(critic_in, act, h);
      const partition::LearnerConfig lc;
      const int k = spec.fixed_k > 0 ? spec.fixed_k : partition::auto_k(h, lc.tau, lc.auto_rule);
      part = partition::split(h, k, lc.method);
    }
    policy::GaussianPolicy pol = preset_policy(*base, spec.covariance, part);
    const VectorD g_true =
        quadratic_objective_grad(task, to_double(pol), states, obs.cast<double>());
    const double g_norm = g_true.norm();
    POSA_REQUIRE(g_norm > 0, "the true gradient is zero: nothing to measure");

    const MatrixD l = pol.factor().cast<double>();
    const Index k = part.num_blocks();
    if (oracle != nullptr) {
      policy::GaussianPolicy::Workspace vws;
      const Matrix& mu = pol.mean(obs, vws);
      VectorD v(n);
      for (Index b = 0; b < n; ++b)
        v(b) = task.expected_reward(states.col(b), mu.col(b).cast<double>(), l);
      oracle->set_state_value(v);
    }
    policy::GaussianPolicy::Workspace ws;
    BaselineWorkspace bws;
    Matrix act, xi, logp, base_k, qgrad, adv_k, grad_logp, grad_f;
    VectorD adv;
    Vector grad(pol.num_params());
    VectorD sum = VectorD::Zero(pol.num_params());
    double sum_sq = 0.0, sum_err = 0.0;
    Rng draw(config.seed, kDrawStream + 0x100 * (which + 1));
    const bool stein = spec.baseline == Baseline::kStein && !config.omit_stein_correction;
    for (int r = 0; r < config.repeats; ++r) {
      pol.sample(obs, draw, act, xi, ws);
      const Matrix mean = ws.mean;
      pol.log_prob_blocks(obs, act, logp, ws);
      advantages(task, states, act, mean, l, adv);
      compute_baselines(*q, spec.baseline, part, critic_in, act, mean, base_k, &qgrad, bws);
      adv_k = (-base_k).rowwise() + adv.transpose().cast<Scalar>();
      ControlVariate cv;
      // At theta = theta_old, f(theta) = mu + L xi is the stored action.
      if (stein) cv = {.partition = &part, .action_grad = &qgrad, .reparam_point = &act};
      unified_surrogate(logp, logp, adv_k, 0.2, cv, grad_logp, stein ? &grad_f : nullptr);
      grad.setZero();
      pol.backward(obs, ws,
                   {.log_prob = &grad_logp,
                    .reparam = stein ? &grad_f : nullptr,
                    .xi = stein ? &xi : nullptr},
                   grad.data());
      const VectorD g = -grad.cast<double>();  // ascent direction of the objective
      sum += g;
      sum_sq += g.squaredNorm();
      sum_err += (g - g_true).squaredNorm();
    }
    const double reps = config.repeats;
    const VectorD mean_g = sum / reps;
    const double trace_cov = std::max(0.0, (sum_sq - reps * mean_g.squaredNorm()) / (reps - 1.0));
    EstimatorVariance e;
    e.name = preset_name(preset);
    e.subspaces = static_cast<int>(k);
    e.partition = part.to_string();
    e.baseline = baseline_name(spec.baseline);
    e.covariance = policy::covariance_name(spec.covariance);
    e.grad_norm = g_norm;
    e.bias_rel = (mean_g - g_true).norm() / g_norm;
    e.bias_se = std::sqrt(trace_cov / reps) / g_norm;
    e.var_rel = sum_err / reps / (g_norm * g_norm);
    if (preset == Preset::kPpo) ppo_var = e.var_rel;
    report.estimators.push_back(e);
  }
  for (auto& e : report.estimators) e.var_ratio_to_ppo = e.var_rel / ppo_var;
  return report;
}

}  // namespace posa::estimator
