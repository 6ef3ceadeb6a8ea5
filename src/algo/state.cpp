#include "posa/algo/state.hpp"

#include <algorithm>
#include <cmath>

#include "posa/core/error.hpp"

namespace posa::algo {
namespace {

// Random streams of a run (rank r's VecEnv uses streams r N .. r N + N - 1
// of the seed). Every rank initialises the networks from the same stream;
// rank r samples actions and minibatches from kTrainStream + 16 r.
constexpr std::uint64_t kInitStream = 0xF0000001;
constexpr std::uint64_t kTrainStream = 0xF0000002;
constexpr std::uint64_t kTrainStreamPerRank = 16;

std::vector<Index> to_index(const Sizes& v) {
  return {v.begin(), v.end()};
}

policy::GaussianPolicyConfig policy_config(const RunSpec& spec, Index obs_dim, Index act_dim,
                                           policy::Covariance covariance) {
  policy::GaussianPolicyConfig p;
  p.obs_dim = obs_dim;
  p.act_dim = act_dim;
  p.hidden = to_index(spec.policy_hidden);
  p.activation = spec.activation;
  p.covariance = covariance;
  p.init_log_std = spec.init_log_std;
  return p;
}

CriticState initial_critic(const RunSpec& spec, Index obs_dim, Index act_dim, Rng& init) {
  critic::WideDeepCritic net(critic_config(spec, obs_dim, act_dim));
  const Index size = net.num_params();
  Vector params = Vector::Zero(size);
  net.init(params.data(), init);
  const Index slots = static_cast<Index>(spec.critic_replay) * spec.batch_size();
  return CriticState{.model = {std::move(net), std::move(params)},
                     .adam = nn::Adam(size, {.epsilon = spec.adam_epsilon,
                                             .weight_decay = spec.critic_weight_decay}),
                     .replay = {.obs = Matrix::Zero(obs_dim, slots),
                                .act = Matrix::Zero(act_dim, slots),
                                .adv = Vector::Zero(slots),
                                .filled = 0},
                     .baseline_scale = 0.0,
                     .dim_scale = VectorD::Zero(act_dim)};
}

partition::LearnerConfig learner_config(const RunSpec& spec,
                                        const estimator::EstimatorSpec& estimator) {
  partition::LearnerConfig l;
  l.subspaces = estimator.fixed_k;
  l.method = spec.partition_method;
  l.auto_rule = spec.partition_auto_rule;
  l.tau = spec.partition_tau;
  l.smoothing = spec.partition_smoothing;
  l.warmup = spec.partition_warmup;
  l.patience = spec.partition_patience;
  return l;
}

}  // namespace

critic::WideDeepConfig critic_config(const RunSpec& spec, Index obs_dim, Index act_dim) {
  critic::WideDeepConfig c;
  c.obs_dim = obs_dim;
  c.act_dim = act_dim;
  c.state_hidden = to_index(spec.critic_hidden);
  c.deep_hidden = to_index(spec.critic_hidden);
  c.n_fm = spec.critic_fm;
  c.activation = spec.activation;
  return c;
}

Scalar time_left(const env::Env& env) {
  const double limit = env.horizon();
  return static_cast<Scalar>(std::clamp((limit - env.elapsed_steps()) / limit, 0.0, 1.0));
}

TrainState initial_state(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                         Index obs_dim, Index act_dim, const Partition& partition, int rank,
                         std::vector<policy::MeanFactor> mean_factors) {
  policy::GaussianPolicyConfig policy = policy_config(spec, obs_dim, act_dim, estimator.covariance);
  policy.mean_factors = std::move(mean_factors);
  POSA_REQUIRE(spec.gamma.has_value(), "initial_state needs a resolved specification (gamma)");
  const auto r = static_cast<std::uint64_t>(rank);
  const Index value_dim = value_input_dim(spec, obs_dim);
  nn::Mlp value_net(value_dim, to_index(spec.value_hidden), 1, spec.activation);
  const Index value_size = value_net.num_params();
  TrainState s{.rng = Rng(spec.seed, kTrainStream + kTrainStreamPerRank * r),
               .obs = Matrix::Zero(obs_dim, spec.envs),
               .learning_rate = spec.learning_rate,
               .policy = policy::GaussianPolicy(policy, partition),
               .policy_adam = nn::Adam(0),
               .value = {std::move(value_net), Vector::Zero(value_size)},
               .value_adam = nn::Adam(value_size, {.epsilon = spec.adam_epsilon}),
               .obs_norm = env::ObsNormalizer(obs_dim, spec.obs_clip),
               .reward_scaler = env::RewardScaler(spec.envs, *spec.gamma, spec.reward_clip),
               .critic = std::nullopt,
               .learner = std::nullopt};
  s.policy_adam = nn::Adam(s.policy.num_params(), {.epsilon = spec.adam_epsilon});
  Rng init(spec.seed, kInitStream);
  s.policy.init(init);
  s.value.net.init_orthogonal(s.value.params.data(), init, std::sqrt(2.0f), 1.0f);
  if (estimator.needs_critic()) s.critic = initial_critic(spec, value_dim, act_dim, init);
  if (estimator.source == estimator::PartitionSource::kLearned)
    s.learner.emplace(static_cast<int>(act_dim), learner_config(spec, estimator));
  return s;
}

void Transfer::count(long& v) {
  if (saving()) {
    out_->put<std::int64_t>(v);
  } else {
    v = in_->get<std::int64_t>();
  }
}

void Transfer::seconds(double& v) {
  if (saving()) {
    out_->put<double>(v);
  } else {
    v = in_->get<double>();
  }
}

void Transfer::flag(bool& v) {
  if (saving()) {
    out_->put<std::uint8_t>(v ? 1 : 0);
  } else {
    v = in_->get<std::uint8_t>() != 0;
  }
}

void Transfer::rng(Rng& r) {
  if (saving()) {
    io::put_rng(*out_, r);
  } else {
    io::get_rng(*in_, r);
  }
}

void Transfer::matrix(Matrix& m, const char* name) {
  if (saving()) {
    out_->put_matrix(m);
  } else {
    m = in_->get_matrix<Scalar>(m.rows(), m.cols(), name);
  }
}

void Transfer::vector(Vector& v, const char* name) {
  if (saving()) {
    out_->put_matrix(v);
  } else {
    v = in_->get_matrix<Scalar>(v.rows(), 1, name);
  }
}

const std::string& Transfer::what() const {
  static const std::string saving_what = "checkpoint";
  return saving() ? saving_what : in_->what();
}

namespace {

// The policy's Adam state as checkpoints keep it: its moments in the
// policy's m x m covariance layout (GaussianPolicy::full_layout), the
// layout of the parameters' own record, so that a checkpoint does not
// depend on which covariance entries the running build stores.
struct PolicyOptimizer {
  const policy::GaussianPolicy& policy;
  nn::Adam& adam;

  void save(io::ByteWriter& out) const {
    nn::Adam full(0, adam.config());
    full.set_state(adam.steps(), policy.full_layout(adam.first_moment()),
                   policy.full_layout(adam.second_moment()));
    full.save(out);
  }
  // After the policy's own load, which sets its partition.
  void load(io::ByteReader& in) {
    const Index m = policy.act_dim();
    nn::Adam full(policy.mean_network().num_params() + m * m, adam.config());
    full.load(in);
    adam.set_state(full.steps(), policy.compact_layout(full.first_moment()),
                   policy.compact_layout(full.second_moment()));
  }
};

void transfer_replay(Transfer& t, CriticReplay& replay, const RunSpec& spec) {
  t.count(replay.filled);
  POSA_REQUIRE(replay.filled >= 0 && replay.filled <= spec.critic_replay,
               t.what() + ": replay count out of range");
  t.matrix(replay.obs, "critic replay observations");
  t.matrix(replay.act, "critic replay actions");
  t.vector(replay.adv, "critic replay advantages");
}

void transfer_critic(Transfer& t, TrainState& s, const RunSpec& spec) {
  CriticState& c = *s.critic;
  t.object(c.model);
  t.object(c.adam);
  transfer_replay(t, c.replay, spec);
  bool has_learner = s.learner.has_value();
  t.flag(has_learner);
  POSA_REQUIRE(has_learner == s.learner.has_value(),
               t.what() + ": partition learner state does not match the configuration");
  if (s.learner) t.object(*s.learner);
  // Written since the shrunk baselines exist (a run without them has none).
  if (spec.critic_shrink) {
    t.seconds(c.baseline_scale);
    POSA_REQUIRE(c.baseline_scale >= 0 && c.baseline_scale <= 1,
                 t.what() + ": baseline scale out of [0, 1]");
  }
  if (spec.critic_shrink_blocks) {
    for (Index i = 0; i < c.dim_scale.size(); ++i) {
      t.seconds(c.dim_scale[i]);
      POSA_REQUIRE(c.dim_scale[i] >= 0 && c.dim_scale[i] <= 1,
                   t.what() + ": a block's baseline scale is out of [0, 1]");
    }
  }
}

// VecEnv's state functions have other names.
struct EnvStates {
  env::VecEnv& envs;
  void save(io::ByteWriter& out) const { envs.save_state(out); }
  void load(io::ByteReader& in) { envs.load_state(in); }
};

// Rank r > 0's own part: what its environments, random stream and
// critic data made of the run.
void transfer_rank(Transfer& t, TrainState& s, const RunSpec& spec, EnvStates& envs) {
  t.flag(s.started);
  t.rng(s.rng);
  t.matrix(s.obs, "observations");
  t.object(s.reward_scaler);
  CriticReplay none;  // a run without a critic has an empty replay
  transfer_replay(t, s.critic ? s.critic->replay : none, spec);
  if (s.started) t.object(envs);
}

}  // namespace

void transfer_sections(TrainState& s, const RunSpec& spec, env::VecEnv& envs, int rank,
                       const std::function<void(const std::string&, const SectionBody&)>& section) {
  EnvStates env_states{envs};
  if (rank > 0) {
    section("rank" + std::to_string(rank),
            [&](Transfer& t) { transfer_rank(t, s, spec, env_states); });
    return;
  }
  section("progress", [&](Transfer& t) {
    t.count(s.iteration);
    t.count(s.total_steps);
    t.seconds(s.wall_s);
    t.flag(s.started);
    t.rng(s.rng);
    t.matrix(s.obs, "observations");
    // Written since the KL-targeted rate exists, and only by runs with it.
    if (spec.kl_target) {
      t.seconds(s.learning_rate);
      POSA_REQUIRE(s.learning_rate >= spec.lr_min && s.learning_rate <= spec.lr_max,
                   t.what() + ": adapted learning rate out of [lr_min, lr_max]");
    }
  });
  section("policy", [&](Transfer& t) {
    t.object(s.policy);
    PolicyOptimizer optimizer{s.policy, s.policy_adam};
    t.object(optimizer);
  });
  section("value", [&](Transfer& t) {
    t.object(s.value);
    t.object(s.value_adam);
  });
  if (s.critic) section("critic", [&](Transfer& t) { transfer_critic(t, s, spec); });
  section("normalizers", [&](Transfer& t) {
    t.object(s.obs_norm);
    t.object(s.reward_scaler);
  });
  if (s.started) section("environments", [&](Transfer& t) { t.object(env_states); });
}

}  // namespace posa::algo
