#include "posa/algo/trainer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>

#include "posa/algo/gae.hpp"
#include "posa/core/error.hpp"
#include "posa/estimator/surrogate.hpp"
#include "posa/io/bytes.hpp"
#include "posa/io/checkpoint.hpp"
#include "posa/version.hpp"

namespace posa::algo {
namespace {

// Random streams of a run (rank r's VecEnv uses streams r N .. r N + N - 1
// of the seed). Every rank initialises the networks from the same stream;
// rank r samples actions and minibatches from kTrainStream + 16 r.
constexpr std::uint64_t kInitStream = 0xF0000001;
constexpr std::uint64_t kTrainStream = 0xF0000002;
constexpr std::uint64_t kTrainStreamPerRank = 16;

dist::Communicator* or_single(dist::Communicator* comm) {
  return comm != nullptr ? comm : &dist::single_process();
}

RunSpec with_ranks(RunSpec c, const dist::Communicator& comm) {
  c.ranks = comm.size();
  return c;
}

env::EnvArgs parse_args(const std::vector<std::string>& items) {
  env::EnvArgs args;
  for (const auto& item : items) env::parse_env_arg(item, args);
  return args;
}

std::vector<Index> to_index(const std::vector<long>& v) {
  return {v.begin(), v.end()};
}

policy::GaussianPolicyConfig policy_config(const RunSpec& c, Index obs_dim, Index act_dim,
                                           policy::Covariance covariance) {
  policy::GaussianPolicyConfig p;
  p.obs_dim = obs_dim;
  p.act_dim = act_dim;
  p.hidden = to_index(c.policy_hidden);
  p.activation = c.activation;
  p.covariance = covariance;
  p.init_log_std = c.init_log_std;
  return p;
}

RunSpec validated(RunSpec c) {
  c.validate();
  return c;
}

// The partition a run starts from: the fixed one, the environment's true
// one, or K = 1 while a learned partition warms up.
Partition initial_partition(const estimator::EstimatorSpec& spec, const env::VecEnv& venv) {
  const int m = static_cast<int>(venv.act_dim());
  switch (spec.source) {
    case estimator::PartitionSource::kFixed:
      return spec.fixed_k == 1 ? Partition::single_block(m) : Partition::singletons(m);
    case estimator::PartitionSource::kTrue: {
      const auto p = venv.env(0).true_partition();
      POSA_REQUIRE(p.has_value(),
                   "subspaces true: environment " + venv.env(0).id() + " has no known partition");
      return *p;
    }
    case estimator::PartitionSource::kLearned:
      return Partition::single_block(m);
  }
  return Partition::single_block(m);
}

partition::LearnerConfig learner_config(const RunSpec& c, const estimator::EstimatorSpec& spec) {
  partition::LearnerConfig l;
  l.subspaces = spec.fixed_k;
  l.method = c.partition_method;
  l.auto_rule = c.partition_auto_rule;
  l.tau = c.partition_tau;
  l.smoothing = c.partition_smoothing;
  l.warmup = c.partition_warmup;
  l.patience = c.partition_patience;
  return l;
}

// The specification with the estimator's and the task's choices made, so
// that the run's config.json says exactly what ran.
RunSpec resolved(RunSpec c, const env::VecEnv& venv) {
  if (!c.gamma) c.gamma = venv.env(0).default_discount();
  const estimator::EstimatorSpec s = estimator::resolve_estimator(
      c.estimator, c.subspaces, c.baseline, c.covariance, static_cast<int>(venv.act_dim()));
  c.subspaces = s.subspaces;
  c.baseline = s.baseline;
  c.covariance = s.covariance;
  return c;
}

estimator::EstimatorSpec estimator_of(const RunSpec& c, Index act_dim) {
  return estimator::resolve_estimator(c.estimator, c.subspaces, c.baseline, c.covariance,
                                      static_cast<int>(act_dim));
}

// 1 - Var[target - prediction] / Var[target] over two array expressions of
// the same shape, without temporaries (it runs every iteration).
template <class Target, class Prediction>
double explained_variance(const Target& target, const Prediction& prediction) {
  const double var_target = (target - target.mean()).square().mean();
  const double mean_resid = (target - prediction).mean();
  const double var_resid = ((target - prediction) - mean_resid).square().mean();
  return var_target > 0 ? 1.0 - var_resid / var_target : 0.0;
}

}  // namespace

Trainer::Trainer(RunSpec spec, dist::Communicator* comm)
    : Trainer(validated(with_ranks(std::move(spec), *or_single(comm))), or_single(comm), 0) {}

Trainer::Trainer(RunSpec&& spec, dist::Communicator* comm, int)
    : comm_(comm),
      venv_(env::env_factory(spec.env, parse_args(spec.env_arg)), spec.envs, spec.threads,
            spec.seed,
            static_cast<std::uint64_t>(comm_->rank()) * static_cast<std::uint64_t>(spec.envs)),
      config_(resolved(std::move(spec), venv_)),
      spec_(estimator_of(config_, venv_.act_dim())),
      policy_(policy_config(config_, venv_.obs_dim(), venv_.act_dim(), spec_.covariance),
              initial_partition(spec_, venv_)),
      value_net_(venv_.obs_dim(), to_index(config_.value_hidden), 1, config_.activation),
      value_params_(Vector::Zero(value_net_.num_params())),
      policy_adam_(policy_.num_params(), {.epsilon = config_.adam_epsilon}),
      value_adam_(value_net_.num_params(), {.epsilon = config_.adam_epsilon}),
      obs_norm_(venv_.obs_dim(), config_.obs_clip),
      reward_scaler_(config_.envs, *config_.gamma, config_.reward_clip),
      rng_(config_.seed,
           kTrainStream + kTrainStreamPerRank * static_cast<std::uint64_t>(comm_->rank())),
      obs_sync_(venv_.obs_dim()),
      return_sync_(1) {
  Rng init(config_.seed, kInitStream);
  policy_.init(init);
  value_net_.init_orthogonal(value_params_.data(), init, std::sqrt(2.0f), 1.0f);
  if (spec_.needs_critic()) {
    critic::WideDeepConfig cc;
    cc.obs_dim = venv_.obs_dim();
    cc.act_dim = venv_.act_dim();
    cc.state_hidden = to_index(config_.critic_hidden);
    cc.deep_hidden = to_index(config_.critic_hidden);
    cc.n_fm = config_.critic_fm;
    cc.activation = config_.activation;
    critic_ = std::make_unique<critic::WideDeepCritic>(cc);
    critic_params_.setZero(critic_->num_params());
    critic_->init(critic_params_.data(), init);
    critic_adam_ = std::make_unique<nn::Adam>(
        critic_->num_params(), nn::AdamConfig{.epsilon = config_.adam_epsilon,
                                              .weight_decay = config_.critic_weight_decay});
    critic_fitter_ = std::make_unique<critic::CriticFitter>(
        *critic_, critic::CriticFitConfig{.epochs = config_.critic_epochs,
                                          .minibatches = config_.critic_minibatches,
                                          .learning_rate = config_.critic_lr});
    critic_fitter_->use_pool(&venv_.pool());
    critic_fitter_->use_communicator(comm_);
    // Held across iterations: its buffers keep their size.
    action_value_ = std::make_unique<estimator::CriticActionValue>(*critic_, critic_params_,
                                                                   config_.partition_statistic);
  }
  if (critic_) {
    const Index slots = static_cast<Index>(config_.critic_replay) * config_.batch_size();
    replay_obs_.setZero(venv_.obs_dim(), slots);
    replay_act_.setZero(venv_.act_dim(), slots);
    replay_adv_.setZero(slots);
  }
  if (spec_.source == estimator::PartitionSource::kLearned) {
    learner_ = std::make_unique<partition::PartitionLearner>(static_cast<int>(venv_.act_dim()),
                                                             learner_config(config_, spec_));
  }

  const Index n = config_.envs, steps = config_.steps_per_env(), batch = config_.batch_size();
  const Index obs_dim = venv_.obs_dim(), act_dim = venv_.act_dim();
  const Index k = policy_.partition().num_blocks();
  const Index mb = config_.minibatch_size();
  obs_now_.setZero(obs_dim, n);
  obs_buf_.setZero(obs_dim, batch);
  act_buf_.setZero(act_dim, batch);
  xi_buf_.setZero(act_dim, batch);
  logp_buf_.setZero(k, batch);
  mean_buf_.setZero(act_dim, batch);
  rewards_.setZero(n, steps);
  values_.setZero(n, steps);
  final_values_.setZero(n, steps);
  terminated_.setZero(n, steps);
  truncated_.setZero(n, steps);
  last_values_.setZero(n);
  scaled_rewards_.setZero(n);
  dones_.assign(static_cast<size_t>(n), 0);
  final_obs_f_.setZero(obs_dim, 1);
  adv_flat_.setZero(batch);
  ret_flat_.setZero(batch);
  val_flat_.setZero(batch);
  perm_.resize(static_cast<size_t>(batch));
  for (int h = 0; h < 2; ++h) {
    MinibatchHalf& half = halves_[static_cast<size_t>(h)];
    half.begin = mb * h / 2;
    const Index cols = mb * (h + 1) / 2 - half.begin;
    half.obs.setZero(obs_dim, cols);
    half.act.setZero(act_dim, cols);
    half.xi.setZero(act_dim, cols);
    half.qgrad.setZero(act_dim, cols);
    half.grad_v.setZero(1, cols);
    half.ret.setZero(cols);
    half.val_old.setZero(cols);
    half.policy_grad.setZero(policy_.num_params());
    half.value_grad.setZero(value_net_.num_params());
  }
  resize_block_buffers();
  policy_grad_.setZero(policy_.num_params());
  value_grad_.setZero(value_net_.num_params());
  episode_returns_.reserve(static_cast<size_t>(batch));
  if (comm_->size() > 1) {
    grad_reduce_.setZero(policy_.num_params() + value_net_.num_params());
    average_hessian_ = [this](MatrixD& h) {
      comm_->sum(h.data(), h.size());
      h /= static_cast<double>(comm_->size());
    };
  }
  minibatch_job_ = [this](int h) { minibatch_half(h); };
  adam_job_ = [this](int part) {
    if (part == 0) {
      policy_adam_.step(policy_.params(), policy_grad_, mb_lr_);
    } else {
      value_adam_.step(value_params_, value_grad_, mb_lr_);
    }
  };
}

namespace {

// Adds the seconds since the last lap to a phase total.
class Lap {
 public:
  Lap() : last_(std::chrono::steady_clock::now()) {}
  void to(double& total) {
    const auto now = std::chrono::steady_clock::now();
    total += std::chrono::duration<double>(now - last_).count();
    last_ = now;
  }

 private:
  std::chrono::steady_clock::time_point last_;
};

}  // namespace

void Trainer::resize_block_buffers() {
  // Only on a partition change: K rows per sample.
  const Index k = policy_.partition().num_blocks();
  const Index batch = config_.batch_size();
  if (logp_buf_.rows() != k) logp_buf_.setZero(k, batch);
  for (auto& half : halves_) {
    const Index cols = half.obs.cols();
    if (half.logp_old.rows() != k) half.logp_old.setZero(k, cols);
    if (half.adv.rows() != k) half.adv.setZero(k, cols);
  }
  if (base_buf_.rows() != k || base_buf_.cols() != batch) base_buf_.setZero(k, batch);
}

void Trainer::check_finite(const char* what, double value) const {
  POSA_REQUIRE(std::isfinite(value), "iteration " + std::to_string(iteration_ + 1) + ": " + what +
                                         " is not finite (" + std::to_string(value) +
                                         "); the last good checkpoint is kept");
}

void Trainer::normalize_current_obs() {
  if (config_.normalize_obs) {
    obs_norm_.normalize(venv_.obs(), obs_now_, true);
    if (comm_->size() > 1) obs_sync_.pending().update(venv_.obs());
  } else {
    obs_now_ = venv_.obs().cast<Scalar>();
  }
}

void Trainer::collect_rollout(IterationStats& stats) {
  if (!started_) {
    venv_.reset();
    normalize_current_obs();
    started_ = true;
  }
  const Index n = config_.envs;
  resize_block_buffers();
  episode_returns_.clear();
  Lap lap;
  for (Index t = 0; t < config_.steps_per_env(); ++t) {
    obs_buf_.middleCols(t * n, n) = obs_now_;
    policy_.sample(obs_now_, rng_, act_step_, xi_step_, roll_ws_);
    mean_buf_.middleCols(t * n, n) = roll_ws_.mean;
    policy_.log_prob_blocks(obs_now_, act_step_, logp_step_, roll_ws_);
    act_buf_.middleCols(t * n, n) = act_step_;
    xi_buf_.middleCols(t * n, n) = xi_step_;
    logp_buf_.middleCols(t * n, n) = logp_step_;
    values_.col(t) =
        value_net_.forward(value_params_.data(), obs_now_, value_cache_).transpose().cast<double>();
    lap.to(stats.times.inference);

    venv_.step(act_step_);
    for (Index e = 0; e < n; ++e) {
      const auto ee = static_cast<size_t>(e);
      terminated_(e, t) = venv_.terminated()[ee];
      truncated_(e, t) = venv_.truncated()[ee];
      dones_[ee] = (venv_.terminated()[ee] || venv_.truncated()[ee]) ? 1 : 0;
      if (venv_.truncated()[ee]) {
        // Bootstrap value of the truncated episode's last observation,
        // normalised with the statistics as they stand (not updated by it).
        if (config_.normalize_obs) {
          obs_norm_.normalize(venv_.final_obs().col(e), final_obs_f_, false);
        } else {
          final_obs_f_ = venv_.final_obs().col(e).cast<Scalar>();
        }
        final_values_(e, t) =
            value_net_.forward(value_params_.data(), final_obs_f_, final_value_cache_)(0, 0);
      }
    }
    if (config_.scale_reward) {
      reward_scaler_.scale(venv_.rewards(), dones_, scaled_rewards_, true,
                           comm_->size() > 1 ? &return_sync_.pending() : nullptr);
      rewards_.col(t) = scaled_rewards_;
    } else {
      rewards_.col(t) = venv_.rewards();
    }
    for (const auto& ep : venv_.finished()) episode_returns_.push_back(ep.episode_return);
    normalize_current_obs();
    lap.to(stats.times.env_step);
  }
  last_values_ =
      value_net_.forward(value_params_.data(), obs_now_, value_cache_).transpose().cast<double>();
  stats.episodes = static_cast<long>(episode_returns_.size());
  double sum = 0.0;
  for (double r : episode_returns_) sum += r;
  stats.episode_return_mean =
      episode_returns_.empty() ? std::nan("") : sum / static_cast<double>(stats.episodes);
}

void Trainer::compute_advantages() {
  compute_gae({&rewards_, &values_, &final_values_, &terminated_, &truncated_, &last_values_},
              *config_.gamma, config_.gae_lambda, advantages_, returns_);
  const Index n = config_.envs;
  for (Index t = 0; t < advantages_.cols(); ++t)
    for (Index e = 0; e < n; ++e) {
      adv_flat_[t * n + e] = static_cast<Scalar>(advantages_(e, t));
      ret_flat_[t * n + e] = static_cast<Scalar>(returns_(e, t));
      val_flat_[t * n + e] = static_cast<Scalar>(values_(e, t));
    }
  // Advantages normalised over the batch of all ranks (ESTIMATORS.md: mean
  // 0, std 1); two passes, as over one batch.
  double sums[2] = {adv_flat_.cast<double>().sum(), static_cast<double>(adv_flat_.size())};
  comm_->sum(sums, 2);
  const double mean = sums[0] / sums[1];
  double sq = (adv_flat_.cast<double>().array() - mean).square().sum();
  comm_->sum(&sq, 1);
  const double var = sq / sums[1];
  adv_flat_ =
      ((adv_flat_.cast<double>().array() - mean) / (std::sqrt(var) + 1e-8)).cast<Scalar>().matrix();
}

void Trainer::compute_baselines(IterationStats& stats) {
  stats.critic_loss = std::nan("");
  stats.critic_explained_variance = std::nan("");
  if (!critic_) return;
  // The critic as it stood before it saw this batch (ESTIMATORS.md: no
  // sample's baseline may depend on its own action through the fit).
  estimator::CriticActionValue& q = *action_value_;
  q.value(obs_buf_, act_buf_, q_row_);
  stats.critic_explained_variance = explained_variance(adv_flat_.cast<double>().array(),
                                                       q_row_.transpose().cast<double>().array());
  const bool stein = spec_.baseline == estimator::Baseline::kStein;
  estimator::compute_baselines(q, spec_.baseline, policy_.partition(), obs_buf_, act_buf_,
                               mean_buf_, base_buf_, stein ? &qgrad_buf_ : nullptr, base_ws_);
  stats.baseline_scale = 1.0;
  if (!config_.critic_shrink) return;
  // Every baseline is linear in Q, so scaling the baselines (and dQ/da)
  // by c is fitting them with the critic c Q.
  const auto c = static_cast<Scalar>(baseline_scale_);
  base_buf_ *= c;
  if (stein) qgrad_buf_ *= c;
  stats.baseline_scale = baseline_scale_;
  // The next batch's c: least squares of Ahat on this batch's predictions,
  // made before the critic saw it, over all ranks.
  const auto a = adv_flat_.cast<double>().array();
  const auto p = q_row_.transpose().cast<double>().array();
  double sums[5] = {a.sum(), p.sum(), (a * p).sum(), p.square().sum(),
                    static_cast<double>(a.size())};
  comm_->sum(sums, 5);
  const double n = sums[4];
  const double cov = sums[2] / n - (sums[0] / n) * (sums[1] / n);
  const double var = sums[3] / n - (sums[1] / n) * (sums[1] / n);
  baseline_scale_ = var > 0 ? std::clamp(cov / var, 0.0, 1.0) : 0.0;
}

void Trainer::update_critic_and_partition(IterationStats& stats) {
  if (!critic_) return;
  // Several batches regularise the fit: one batch of a few thousand noisy
  // advantages is easily memorised by the critic.
  const Index batch = config_.batch_size();
  const Index held = config_.critic_holdout_size(), fitted = batch - held;
  const Index ring = iteration_ % config_.critic_replay;
  const Index slot = ring * fitted;
  Lap lap;
  if (held == 0) {
    replay_obs_.middleCols(slot, batch) = obs_buf_;
    replay_act_.middleCols(slot, batch) = act_buf_;
    replay_adv_.segment(slot, batch) = adv_flat_;
  } else {
    // A random subset, not a stretch of time steps: neighbouring samples
    // of one environment are correlated.
    for (Index i = 0; i < batch; ++i) perm_[static_cast<size_t>(i)] = i;
    shuffle(perm_, rng_);
    const Index held_slot = config_.critic_replay * fitted + ring * held;
    for (Index j = 0; j < batch; ++j) {
      const Index src = perm_[static_cast<size_t>(j)];
      const Index dst = j < held ? held_slot + j : slot + j - held;
      replay_obs_.col(dst) = obs_buf_.col(src);
      replay_act_.col(dst) = act_buf_.col(src);
      replay_adv_[dst] = adv_flat_[src];
    }
  }
  replay_filled_ = std::min<long>(replay_filled_ + 1, config_.critic_replay);
  const Index n = replay_filled_ * fitted;
  if (held == 0) {
    stats.critic_loss = critic_fitter_->fit(critic_params_, *critic_adam_, replay_obs_.leftCols(n),
                                            replay_act_.leftCols(n), replay_adv_.head(n), rng_);
    stats.critic_epochs = config_.critic_epochs;
  } else {
    const Index h0 = config_.critic_replay * fitted, nh = replay_filled_ * held;
    const critic::CriticFitResult fit = critic_fitter_->fit_early_stopping(
        critic_params_, *critic_adam_, replay_obs_.leftCols(n), replay_act_.leftCols(n),
        replay_adv_.head(n), replay_obs_.middleCols(h0, nh), replay_act_.middleCols(h0, nh),
        replay_adv_.segment(h0, nh), rng_);
    stats.critic_loss = fit.loss;
    stats.critic_epochs = fit.epochs;
  }
  check_finite("critic loss", stats.critic_loss);
  POSA_REQUIRE(critic_params_.allFinite(),
               "iteration " + std::to_string(iteration_ + 1) +
                   ": critic parameters are not finite; the last good checkpoint is kept");
  lap.to(stats.times.critic_fit);
  if (!learner_) return;
  action_value_->hessian_statistic(obs_buf_, act_buf_, hessian_, average_hessian_);
  const Partition& next = learner_->update(hessian_);
  // The next rollout samples under the new partition, so its old
  // log-probabilities are those of the partition it was drawn under.
  if (!(next == policy_.partition())) policy_.set_partition(next);
  lap.to(stats.times.partition);
}

void Trainer::update(IterationStats& stats) {
  const Index batch = config_.batch_size();
  const Index mb = config_.minibatch_size();
  const double frac =
      config_.anneal_lr ? 1.0 - static_cast<double>(iteration_) / config_.num_iterations() : 1.0;
  const double lr = config_.learning_rate * frac;
  mb_lr_ = lr;
  double policy_loss = 0, value_loss = 0, kl = 0, clip_frac = 0, grad_norm = 0;
  long count = 0;
  for (Index i = 0; i < batch; ++i) perm_[static_cast<size_t>(i)] = i;
  for (int epoch = 0; epoch < config_.epochs; ++epoch) {
    shuffle(perm_, rng_);
    for (int m = 0; m < config_.minibatches; ++m) {
      current_minibatch_ = m;
      venv_.pool().run(2, minibatch_job_);
      Lap lap;
      estimator::SurrogateStats ss;
      double vl = 0.0;
      for (auto& half : halves_) {
        stats.times.policy_update += half.policy_seconds;
        stats.times.value_update += half.value_seconds;
        ss.loss += half.surrogate.loss;
        ss.approx_kl += half.surrogate.approx_kl;
        ss.clip_frac += half.surrogate.clip_frac;
        vl += half.value_loss;
      }
      policy_grad_ = halves_[0].policy_grad;
      policy_grad_ += halves_[1].policy_grad;
      value_grad_ = halves_[0].value_grad;
      value_grad_ += halves_[1].value_grad;
      if (comm_->size() > 1) {
        // Every rank's minibatch is the same size: the mean of the ranks'
        // gradients is the gradient of the union of their minibatches.
        const Index np = policy_grad_.size(), nv = value_grad_.size();
        grad_reduce_.head(np) = policy_grad_;
        grad_reduce_.tail(nv) = value_grad_;
        comm_->sum(grad_reduce_.data(), grad_reduce_.size());
        const auto inv = static_cast<Scalar>(1.0 / comm_->size());
        policy_grad_ = grad_reduce_.head(np) * inv;
        value_grad_ = grad_reduce_.tail(nv) * inv;
      }
      grad_norm += nn::clip_global_norm({&policy_grad_, &value_grad_}, config_.max_grad_norm);
      venv_.pool().run(2, adam_job_);
      lap.to(stats.times.policy_update);
      policy_loss += ss.loss;
      value_loss += vl / static_cast<double>(mb);
      kl += ss.approx_kl;
      clip_frac += ss.clip_frac;
      ++count;
    }
  }
  stats.policy_loss = policy_loss / count;
  stats.value_loss = value_loss / count;
  stats.approx_kl = kl / count;
  stats.clip_frac = clip_frac / count;
  stats.grad_norm = grad_norm / count;
  stats.learning_rate = lr;
  stats.entropy = policy_.entropy();
  check_finite("policy loss", stats.policy_loss);
  check_finite("value loss", stats.value_loss);
  check_finite("gradient norm", stats.grad_norm);
  POSA_REQUIRE(policy_.params().allFinite(),
               "iteration " + std::to_string(iteration_ + 1) +
                   ": policy parameters are not finite; the last good checkpoint is kept");
  POSA_REQUIRE(value_params_.allFinite(),
               "iteration " + std::to_string(iteration_ + 1) +
                   ": value parameters are not finite; the last good checkpoint is kept");
}

void Trainer::minibatch_half(int h) {
  using clock = std::chrono::steady_clock;
  MinibatchHalf& half = halves_[static_cast<size_t>(h)];
  const auto start = clock::now();
  const Index cols = half.obs.cols();
  half.policy_grad.setZero();
  half.value_grad.setZero();
  half.surrogate = {};
  half.value_loss = 0.0;
  half.policy_seconds = half.value_seconds = 0.0;
  if (cols == 0) return;  // a minibatch of one sample
  const Index mb = config_.minibatch_size();
  const bool stein = spec_.baseline == estimator::Baseline::kStein;
  for (Index j = 0; j < cols; ++j) {
    const Index s = perm_[static_cast<size_t>(current_minibatch_ * mb + half.begin + j)];
    half.obs.col(j) = obs_buf_.col(s);
    half.act.col(j) = act_buf_.col(s);
    half.logp_old.col(j) = logp_buf_.col(s);
    // Per-block advantages A_k = Ahat - b_k (b = 0 without a baseline).
    half.adv.col(j) = base_buf_.col(s).unaryExpr([&](Scalar b) { return adv_flat_[s] - b; });
    if (stein) {
      half.xi.col(j) = xi_buf_.col(s);
      half.qgrad.col(j) = qgrad_buf_.col(s);
    }
    half.ret[j] = ret_flat_[s];
    half.val_old[j] = val_flat_[s];
  }

  // Policy: the surrogate is a mean over the half; its share of the
  // minibatch mean is cols / mb.
  const auto share = static_cast<Scalar>(static_cast<double>(cols) / static_cast<double>(mb));
  policy_.log_prob_blocks(half.obs, half.act, half.logp_new, half.ws);
  estimator::ControlVariate cv;
  if (stein) {
    // f(theta) = mu_theta(s) + L_theta xi at the current parameters.
    policy_.factor(half.factor);
    half.f = half.ws.mean;
    half.f.noalias() += half.factor * half.xi;
    cv = {.partition = &policy_.partition(), .action_grad = &half.qgrad, .reparam_point = &half.f};
  }
  half.surrogate =
      estimator::unified_surrogate(half.logp_new, half.logp_old, half.adv, config_.clip, cv,
                                   half.grad_logp, stein ? &half.grad_f : nullptr);
  half.surrogate.loss *= share;
  half.surrogate.approx_kl *= share;
  half.surrogate.clip_frac *= share;
  half.surrogate.cv_term *= share;
  half.grad_logp *= share;
  if (stein) half.grad_f *= share;
  // The entropy bonus does not depend on the samples: added once, by half 0.
  policy_.backward(half.obs, half.ws,
                   {.log_prob = &half.grad_logp,
                    .reparam = stein ? &half.grad_f : nullptr,
                    .xi = stein ? &half.xi : nullptr,
                    .entropy = h == 0 ? -static_cast<Scalar>(config_.entropy_coef) : Scalar(0)},
                   half.policy_grad.data());
  const auto policy_done = clock::now();
  half.policy_seconds = std::chrono::duration<double>(policy_done - start).count();

  // Value network: 0.5 (v - R)^2 averaged over the whole minibatch.
  const auto& v = value_net_.forward(value_params_.data(), half.obs, half.value_cache);
  double vl = 0.0;
  const auto clip = static_cast<Scalar>(config_.clip);
  const auto scale = static_cast<Scalar>(config_.value_coef / static_cast<double>(mb));
  for (Index j = 0; j < cols; ++j) {
    const Scalar diff = v(0, j) - half.ret[j];
    Scalar grad = diff;  // d/dv of 0.5 (v - R)^2
    Scalar loss = diff * diff;
    if (config_.clip_value) {
      // Value clipping as in the PPO reference code: the larger of the
      // clipped and unclipped errors, around the rollout's value.
      const Scalar vc = half.val_old[j] + std::clamp(v(0, j) - half.val_old[j], -clip, clip);
      const Scalar dc = vc - half.ret[j];
      if (dc * dc > loss) {
        loss = dc * dc;
        const bool inside = std::abs(v(0, j) - half.val_old[j]) < clip;
        grad = inside ? dc : Scalar(0);
      }
    }
    vl += 0.5 * static_cast<double>(loss);
    half.grad_v(0, j) = scale * grad;
  }
  value_net_.backward(value_params_.data(), half.obs, half.value_cache, half.grad_v,
                      half.value_grad.data());
  half.value_loss = vl;
  half.value_seconds = std::chrono::duration<double>(clock::now() - policy_done).count();
}

void Trainer::synchronize(IterationStats& stats, double episode_return_sum) {
  // The normalisers: every rank's new data merged onto the agreed
  // statistics; the current observations are then normalised with them.
  if (config_.normalize_obs) {
    obs_sync_.synchronize(*comm_, obs_norm_.stats());
    obs_norm_.normalize(venv_.obs(), obs_now_, false);
  }
  if (config_.scale_reward) return_sync_.synchronize(*comm_, reward_scaler_.stats());
  double v[9] = {episode_return_sum,
                 static_cast<double>(stats.episodes),
                 stats.policy_loss,
                 stats.value_loss,
                 stats.approx_kl,
                 stats.clip_frac,
                 stats.explained_variance,
                 stats.critic_loss,
                 stats.critic_explained_variance};
  comm_->sum(v, 9);
  const double ranks = comm_->size();
  stats.episodes = static_cast<long>(v[1]);
  stats.episode_return_mean = stats.episodes > 0 ? v[0] / v[1] : std::nan("");
  stats.policy_loss = v[2] / ranks;
  stats.value_loss = v[3] / ranks;
  stats.approx_kl = v[4] / ranks;
  stats.clip_frac = v[5] / ranks;
  stats.explained_variance = v[6] / ranks;
  stats.critic_loss = v[7] / ranks;
  stats.critic_explained_variance = v[8] / ranks;
}

IterationStats Trainer::iterate() {
  POSA_REQUIRE(!done(), "the run is complete (" + std::to_string(iteration_) + " iterations)");
  const auto start = std::chrono::steady_clock::now();
  const double comm_start = comm_->seconds();
  IterationStats stats;
  collect_rollout(stats);
  Lap lap;
  compute_advantages();
  stats.explained_variance = explained_variance(returns_.array(), values_.array());
  compute_baselines(stats);
  lap.to(stats.times.advantages);
  update(stats);
  lap.to(stats.times.update);
  update_critic_and_partition(stats);
  if (comm_->size() > 1) {
    double return_sum = 0.0;
    for (double r : episode_returns_) return_sum += r;
    synchronize(stats, return_sum);
  }
  stats.times.communication = comm_->seconds() - comm_start;
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ++iteration_;
  total_steps_ += config_.global_batch_size();
  wall_s_ += seconds;
  stats.iteration = iteration_;
  stats.total_steps = total_steps_;
  stats.wall_s = wall_s_;
  stats.sps = static_cast<double>(config_.global_batch_size()) / seconds;
  // The partition the next rollout samples under.
  stats.subspaces = policy_.partition().num_blocks();
  stats.partition = policy_.partition().to_string();
  return stats;
}

std::vector<std::uint8_t> Trainer::local_state() const {
  io::ByteWriter w;
  w.put<std::uint8_t>(started_ ? 1 : 0);
  io::put_rng(w, rng_);
  w.put_matrix(obs_now_);
  reward_scaler_.save(w);
  w.put<std::int64_t>(replay_filled_);
  w.put_matrix(replay_obs_);
  w.put_matrix(replay_act_);
  w.put_matrix(replay_adv_);
  if (started_) venv_.save_state(w);
  return w.take();
}

void Trainer::load_local_state(const std::vector<std::uint8_t>& bytes, const std::string& what) {
  io::ByteReader r(bytes, what);
  started_ = r.get<std::uint8_t>() != 0;
  io::get_rng(r, rng_);
  obs_now_ = r.get_matrix<Scalar>(obs_now_.rows(), obs_now_.cols(), "observations");
  reward_scaler_.load(r);
  replay_filled_ = r.get<std::int64_t>();
  POSA_REQUIRE(replay_filled_ >= 0 && replay_filled_ <= config_.critic_replay,
               what + ": replay count out of range");
  replay_obs_ = r.get_matrix<Scalar>(replay_obs_.rows(), replay_obs_.cols(), "replay observations");
  replay_act_ = r.get_matrix<Scalar>(replay_act_.rows(), replay_act_.cols(), "replay actions");
  replay_adv_ = r.get_matrix<Scalar>(replay_adv_.rows(), 1, "replay advantages");
  if (started_) venv_.load_state(r);
  r.expect_end();
}

io::Checkpoint Trainer::checkpoint() const {
  io::Checkpoint ck;
  if (comm_->size() > 1) {
    // The ranks' own states, in sections rank1, rank2, ... (rank 0's are
    // the sections of a one-process run).
    auto all =
        comm_->gather_bytes(comm_->rank() == 0 ? std::vector<std::uint8_t>{} : local_state());
    for (size_t r = 1; r < all.size(); ++r) ck.set("rank" + std::to_string(r), std::move(all[r]));
    if (comm_->rank() != 0) return ck;
  }
  nlohmann::json cfg = config_;
  cfg["version"] = kVersion;
  const std::string text = cfg.dump();
  ck.set("config", {text.begin(), text.end()});
  {
    io::ByteWriter w;
    w.put<std::int64_t>(iteration_);
    w.put<std::int64_t>(total_steps_);
    w.put<double>(wall_s_);
    w.put<std::uint8_t>(started_ ? 1 : 0);
    io::put_rng(w, rng_);
    w.put_matrix(obs_now_);
    ck.set("progress", w.take());
  }
  {
    io::ByteWriter w;
    policy_.save(w);
    policy_adam_.save(w);
    ck.set("policy", w.take());
  }
  {
    io::ByteWriter w;
    value_net_.save(w, value_params_.data());
    value_adam_.save(w);
    ck.set("value", w.take());
  }
  if (critic_) {
    io::ByteWriter w;
    critic_->save(w, critic_params_.data());
    critic_adam_->save(w);
    w.put<std::int64_t>(replay_filled_);
    w.put_matrix(replay_obs_);
    w.put_matrix(replay_act_);
    w.put_matrix(replay_adv_);
    w.put<std::uint8_t>(learner_ ? 1 : 0);
    if (learner_) learner_->save(w);
    if (config_.critic_shrink) w.put<double>(baseline_scale_);
    ck.set("critic", w.take());
  }
  {
    io::ByteWriter w;
    obs_norm_.save(w);
    reward_scaler_.save(w);
    ck.set("normalizers", w.take());
  }
  {
    io::ByteWriter w;
    venv_.save_state(w);
    ck.set("environments", w.take());
  }
  return ck;
}

std::unique_ptr<Trainer> Trainer::from_checkpoint(const io::Checkpoint& ck,
                                                  dist::Communicator* comm) {
  comm = or_single(comm);
  const auto& cfg_bytes = ck.get("config");
  RunSpec config;
  try {
    from_json(nlohmann::json::parse(cfg_bytes.begin(), cfg_bytes.end()), config);
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string("checkpoint configuration is not valid JSON: ") + e.what());
  }
  POSA_REQUIRE(config.ranks == comm->size(),
               "the checkpoint is of a run on " + std::to_string(config.ranks) +
                   (config.ranks == 1 ? " process" : " ranks") + "; resume it with " +
                   (config.ranks == 1 ? std::string("one process (without mpirun)")
                                      : "mpirun -np " + std::to_string(config.ranks)) +
                   ", not " +
                   (comm->size() == 1 ? std::string("one process")
                                      : std::to_string(comm->size()) + " ranks"));
  auto t = std::make_unique<Trainer>(config, comm);
  {
    io::ByteReader r(ck.get("progress"), "checkpoint section 'progress'");
    t->iteration_ = r.get<std::int64_t>();
    t->total_steps_ = r.get<std::int64_t>();
    t->wall_s_ = r.get<double>();
    t->started_ = r.get<std::uint8_t>() != 0;
    io::get_rng(r, t->rng_);
    t->obs_now_ = r.get_matrix<Scalar>(t->obs_now_.rows(), t->obs_now_.cols(), "observations");
    r.expect_end();
  }
  {
    io::ByteReader r(ck.get("policy"), "checkpoint section 'policy'");
    t->policy_.load(r);
    t->policy_adam_.load(r);
    r.expect_end();
  }
  {
    io::ByteReader r(ck.get("value"), "checkpoint section 'value'");
    t->value_net_.load(r, t->value_params_.data());
    t->value_adam_.load(r);
    r.expect_end();
  }
  if (t->critic_) {
    io::ByteReader r(ck.get("critic"), "checkpoint section 'critic'");
    t->critic_->load(r, t->critic_params_.data());
    t->critic_adam_->load(r);
    t->replay_filled_ = r.get<std::int64_t>();
    POSA_REQUIRE(t->replay_filled_ >= 0 && t->replay_filled_ <= config.critic_replay,
                 "checkpoint section 'critic': replay count out of range");
    t->replay_obs_ = r.get_matrix<Scalar>(t->replay_obs_.rows(), t->replay_obs_.cols(),
                                          "critic replay observations");
    t->replay_act_ =
        r.get_matrix<Scalar>(t->replay_act_.rows(), t->replay_act_.cols(), "critic replay actions");
    t->replay_adv_ = r.get_matrix<Scalar>(t->replay_adv_.rows(), 1, "critic replay advantages");
    const bool has_learner = r.get<std::uint8_t>() != 0;
    POSA_REQUIRE(
        has_learner == (t->learner_ != nullptr),
        "checkpoint section 'critic': partition learner state does not match the configuration");
    if (t->learner_) t->learner_->load(r);
    if (config.critic_shrink) {
      t->baseline_scale_ = r.get<double>();
      POSA_REQUIRE(t->baseline_scale_ >= 0 && t->baseline_scale_ <= 1,
                   "checkpoint section 'critic': baseline scale out of [0, 1]");
    }
    r.expect_end();
  }
  {
    io::ByteReader r(ck.get("normalizers"), "checkpoint section 'normalizers'");
    t->obs_norm_.load(r);
    t->reward_scaler_.load(r);
    r.expect_end();
  }
  if (t->started_) {
    io::ByteReader r(ck.get("environments"), "checkpoint section 'environments'");
    t->venv_.load_state(r);
    r.expect_end();
  }
  if (comm->rank() > 0) {
    const std::string name = "rank" + std::to_string(comm->rank());
    t->load_local_state(ck.get(name), "checkpoint section '" + name + "'");
  }
  t->obs_sync_.agree(t->obs_norm_.stats());
  t->return_sync_.agree(t->reward_scaler_.stats());
  return t;
}

}  // namespace posa::algo
