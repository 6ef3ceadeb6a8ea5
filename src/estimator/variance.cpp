#include "posa/estimator/variance.hpp"

#include <cmath>
#include <memory>

#include "posa/core/error.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/estimator/action_value.hpp"
#include "posa/estimator/baselines.hpp"
#include "posa/estimator/policy_gradient.hpp"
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
  const Index net = p.mean_network().num_params();
  p.params().head(net) = base.params().head(net);
  p.set_cov_matrix(base.cov_matrix());
  return p;
}

}  // namespace

constexpr NamedValue<CriticKind> kCriticKinds[] = {{CriticKind::kOracle, "oracle"},
                                                   {CriticKind::kFitted, "fitted"},
                                                   {CriticKind::kWrong, "wrong"}};
POSA_DEFINE_ENUM_NAMES(CriticKind, kCriticKinds, "critic", parse_critic_kind, critic_kind_name)

namespace {

// The critic the baselines come from. Oracle and wrong critics read the
// task's state; the fitted one sees what the policy sees. Not movable: the
// fitted critic's Q refers to its network and parameters.
struct MeasuredCritic {
  std::unique_ptr<ActionValue> q;
  QuadraticActionValue* oracle = nullptr;  // q, when it is the oracle
  // q read in policy units (VarianceConfig::action_units), else null.
  std::unique_ptr<PolicyUnitsActionValue> units;
  std::unique_ptr<critic::WideDeepCritic> fitted;
  Vector fitted_params;
  bool reads_obs = false;
};

// What every estimator is measured on: the task, one policy and its fixed states.
struct Measurement {
  const env::QuadraticTask& task;
  const VarianceConfig& config;
  const policy::GaussianPolicy& base;
  std::optional<env::ObsNormalizer> norm;
  MatrixD states;  // m x batch
  Matrix obs;      // what the policy sees of them
  Matrix states_f;

  [[nodiscard]] Matrix observe(const MatrixD& raw) {
    Matrix out;
    if (norm) {
      norm->normalize(raw, out, false);
    } else {
      out = raw.cast<Scalar>();
    }
    return out;
  }
};

std::unique_ptr<policy::GaussianPolicy> fresh_policy(Index m, std::uint64_t seed) {
  policy::GaussianPolicyConfig pc;
  pc.obs_dim = m;
  pc.act_dim = m;
  auto p =
      std::make_unique<policy::GaussianPolicy>(pc, Partition::single_block(static_cast<int>(m)));
  Rng init(seed, kPolicyStream);
  p->init(init);
  return p;
}

// The wide & deep critic fitted on independent samples of the same policy:
// no estimate's baseline depends on its own action through the fit.
void fit_critic(Measurement& at, MeasuredCritic& c) {
  const VarianceConfig& config = at.config;
  const Index m = at.task.m();
  POSA_REQUIRE(config.fit_samples >= 64, "fit_samples must be at least 64");
  critic::WideDeepConfig cc;
  cc.obs_dim = m;
  cc.act_dim = m;
  cc.n_fm = 8;
  c.fitted = std::make_unique<critic::WideDeepCritic>(cc);
  c.fitted_params.setZero(c.fitted->num_params());
  Rng fr(config.seed, kFitStream);
  c.fitted->init(c.fitted_params.data(), fr);
  const MatrixD fit_states = draw_states(at.task, config.fit_samples, fr);
  const Matrix fit_obs = at.observe(fit_states);
  policy::GaussianPolicy::Workspace ws;
  Matrix act, xi;
  at.base.sample(fit_obs, fr, act, xi, ws);
  VectorD adv;
  advantages(at.task, fit_states, act, ws.mean, at.base.factor().cast<double>(), adv);
  nn::Adam adam(c.fitted->num_params(), {.epsilon = 1e-5, .weight_decay = 1e-4});
  critic::CriticFitter fitter(
      *c.fitted, {.epochs = config.fit_epochs, .minibatches = 64, .learning_rate = 1e-3});
  const Vector target = adv.cast<Scalar>();
  if (config.action_units == ActionUnits::kPolicy) {
    Vector std;
    policy_std(at.base.factor(), std);
    Matrix z;
    to_policy_units(act, ws.mean, std, z);
    act = z;
  }
  fitter.fit(c.fitted_params, adam, fit_obs, act, target, fr);
  c.q = std::make_unique<CriticActionValue>(*c.fitted, c.fitted_params);
  c.reads_obs = true;
}

std::unique_ptr<MeasuredCritic> make_critic(Measurement& at) {
  auto c = std::make_unique<MeasuredCritic>();
  const env::QuadraticTask& task = at.task;
  const Index m = task.m();
  switch (at.config.critic) {
    case CriticKind::kOracle: {
      auto o = std::make_unique<QuadraticActionValue>(task.hessian(), task.target_map(),
                                                      VectorD::Zero(m), 1.0);
      c->oracle = o.get();
      c->q = std::move(o);
      break;
    }
    case CriticKind::kWrong: {
      Rng wr(at.config.seed, kWrongStream);
      const MatrixD b = gaussian(m, m, wr);
      MatrixD h = b * b.transpose() / static_cast<double>(m);
      h.diagonal().array() += 1.0;
      c->q = std::make_unique<QuadraticActionValue>(
          h, gaussian(m, m, wr) / std::sqrt(static_cast<double>(m)), gaussian(m, 1, wr), 3.0);
      break;
    }
    case CriticKind::kFitted:
      fit_critic(at, *c);
      break;
  }
  if (at.config.action_units == ActionUnits::kPolicy && c->oracle == nullptr)
    c->units = std::make_unique<PolicyUnitsActionValue>(*c->q);
  return c;
}

// The preset's partition: fixed, the task's, or learned from this critic's
// Hessian at the fixed states, as the training loop would after its warm-up.
Partition partition_for(const EstimatorSpec& spec, const std::string& env_id, const Measurement& at,
                        MeasuredCritic& critic) {
  const int m = static_cast<int>(at.task.m());
  const Partition part = initial_partition(spec, m, at.task.partition(), env_id);
  if (spec.source != PartitionSource::kLearned) return part;
  policy::GaussianPolicy::Workspace ws;
  Matrix act, xi;
  Rng pr(at.config.seed, kDrawStream);
  at.base.sample(at.obs, pr, act, xi, ws);
  MatrixD h;
  critic.q->hessian_statistic(critic.reads_obs ? at.obs : at.states_f, act, h);
  const partition::LearnerConfig lc;
  const int k = spec.fixed_k > 0 ? spec.fixed_k : partition::auto_k(h, lc.tau, lc.auto_rule);
  return partition::split(h, k, lc.method);
}

// Sums over the repeats of the gradient estimates g: sum g, sum |g|^2 and
// sum |g - g_true|^2.
struct Moments {
  VectorD sum;
  double sum_sq = 0.0, sum_err = 0.0;
};

Moments draw_gradients(const EstimatorSpec& spec, const policy::GaussianPolicy& pol,
                       const Measurement& at, MeasuredCritic& critic, const VectorD& g_true,
                       Rng& draw) {
  const Matrix& obs = at.obs;
  const MatrixD l = pol.factor().cast<double>();
  Vector std;
  policy_std(pol.factor(), std);
  const bool stein = spec.baseline == Baseline::kStein && !at.config.omit_stein_correction;
  policy::GaussianPolicy::Workspace ws;
  BaselineWorkspace bws;
  PolicyGradientWorkspace pws;
  Matrix act, xi, logp, base_k, qgrad, adv_k;
  VectorD adv;
  Vector grad(pol.num_params());
  Moments mo{VectorD::Zero(pol.num_params())};
  for (int r = 0; r < at.config.repeats; ++r) {
    pol.sample(obs, draw, act, xi, ws);
    const Matrix mean = ws.mean;
    pol.log_prob_blocks(obs, act, logp, ws);
    advantages(at.task, at.states, act, mean, l, adv);
    ActionValue* q = critic.q.get();
    if (critic.units) {
      critic.units->set_policy(mean, std);
      q = critic.units.get();
    }
    compute_baselines(*q, spec.baseline, pol.partition(), critic.reads_obs ? obs : at.states_f, act,
                      mean, base_k, &qgrad, bws);
    adv_k = (-base_k).rowwise() + adv.transpose().cast<Scalar>();
    // The single-batch gradient exactly as training computes it, at
    // theta = theta_old (ratios 1).
    grad.setZero();
    policy_gradient(pol,
                    {.obs = &obs,
                     .act = &act,
                     .logp_old = &logp,
                     .adv = &adv_k,
                     .xi = stein ? &xi : nullptr,
                     .qgrad = stein ? &qgrad : nullptr},
                    0.2, Scalar(1), Scalar(0), pws, grad.data());
    const VectorD g = -grad.cast<double>();  // ascent direction of the objective
    mo.sum += g;
    mo.sum_sq += g.squaredNorm();
    mo.sum_err += (g - g_true).squaredNorm();
  }
  return mo;
}

// The oracle's exact state values under `pol` at the fixed states.
void set_oracle_values(const policy::GaussianPolicy& pol, const Measurement& at,
                       QuadraticActionValue& oracle) {
  policy::GaussianPolicy::Workspace vws;
  const Matrix& mu = pol.mean(at.obs, vws);
  const MatrixD l = pol.factor().cast<double>();
  VectorD v(at.obs.cols());
  for (Index b = 0; b < v.size(); ++b)
    v(b) = at.task.expected_reward(at.states.col(b), mu.col(b).cast<double>(), l);
  oracle.set_state_value(v);
}

EstimatorVariance measure_one(Preset preset, size_t which, const std::string& env_id,
                              const Measurement& at, MeasuredCritic& critic) {
  const int m = static_cast<int>(at.task.m());
  const EstimatorSpec spec =
      resolve_estimator(preset, at.config.subspaces, std::nullopt, std::nullopt, m);
  const Partition part = partition_for(spec, env_id, at, critic);
  const policy::GaussianPolicy pol = preset_policy(at.base, spec.covariance, part);
  const VectorD g_true =
      quadratic_objective_grad(at.task, to_double(pol), at.states, at.obs.cast<double>());
  const double g_norm = g_true.norm();
  POSA_REQUIRE(g_norm > 0, "the true gradient is zero: nothing to measure");
  if (critic.oracle != nullptr) set_oracle_values(pol, at, *critic.oracle);
  Rng draw(at.config.seed, kDrawStream + 0x100 * (which + 1));
  const Moments mo = draw_gradients(spec, pol, at, critic, g_true, draw);
  const double reps = at.config.repeats;
  const VectorD mean_g = mo.sum / reps;
  const double trace_cov = std::max(0.0, (mo.sum_sq - reps * mean_g.squaredNorm()) / (reps - 1.0));
  EstimatorVariance e;
  e.name = preset_name(preset);
  e.subspaces = static_cast<int>(part.num_blocks());
  e.partition = part.to_string();
  e.baseline = baseline_name(spec.baseline);
  e.covariance = policy::covariance_name(spec.covariance);
  e.grad_norm = g_norm;
  e.bias_rel = (mean_g - g_true).norm() / g_norm;
  e.bias_se = std::sqrt(trace_cov / reps) / g_norm;
  e.var_rel = mo.sum_err / reps / (g_norm * g_norm);
  return e;
}

}  // namespace

VarianceReport measure_variance(const std::string& env_id, const env::QuadraticTask& task,
                                const VarianceConfig& config) {
  POSA_REQUIRE(config.repeats >= 2, "repeats must be at least 2");
  POSA_REQUIRE(config.batch >= 1, "batch must be at least 1");
  POSA_REQUIRE(!config.estimators.empty(), "estimators must name at least one estimator");
  const Index m = task.m();
  const std::unique_ptr<policy::GaussianPolicy> fresh =
      config.policy == nullptr ? fresh_policy(m, config.seed) : nullptr;
  const policy::GaussianPolicy& base = config.policy != nullptr ? *config.policy : *fresh;
  POSA_REQUIRE(base.obs_dim() == m && base.act_dim() == m,
               "the policy's sizes (obs " + std::to_string(base.obs_dim()) + ", act " +
                   std::to_string(base.act_dim()) + ") do not fit " + env_id);
  Measurement at{task, config, base, std::nullopt, {}, {}, {}};
  if (config.obs_normalizer != nullptr) at.norm = *config.obs_normalizer;
  Rng state_rng(config.seed, kStatesStream);
  at.states = draw_states(task, config.batch, state_rng);
  at.obs = at.observe(at.states);
  at.states_f = at.states.cast<Scalar>();
  const std::unique_ptr<MeasuredCritic> critic = make_critic(at);

  VarianceReport report;
  report.env = env_id;
  report.critic = critic_kind_name(config.critic);
  if (config.action_units == ActionUnits::kPolicy && config.critic != CriticKind::kOracle)
    report.critic.append(", policy units");
  double ppo_var = std::nan("");
  for (size_t which = 0; which < config.estimators.size(); ++which) {
    const Preset preset = config.estimators[which];
    report.estimators.push_back(measure_one(preset, which, env_id, at, *critic));
    if (preset == Preset::kPpo) ppo_var = report.estimators.back().var_rel;
  }
  for (auto& e : report.estimators) e.var_ratio_to_ppo = e.var_rel / ppo_var;
  return report;
}

}  // namespace posa::estimator
