#include "posa/algo/trainer.hpp"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "posa/algo/saved_policy.hpp"
#include "posa/algo/task.hpp"
#include "posa/core/error.hpp"
#include "posa/env/registry.hpp"
#include "posa/io/bytes.hpp"
#include "posa/io/checkpoint.hpp"
#include "posa/version.hpp"

namespace posa::algo {
namespace {

using Clock = std::chrono::steady_clock;

dist::Communicator* or_single(dist::Communicator* comm) {
  return comm != nullptr ? comm : &dist::single_process();
}

RunSpec validated(RunSpec spec, const dist::Communicator& comm) {
  spec.ranks = comm.size();
  spec.env_plugin = absolute_paths(spec.env_plugin);
  spec.env_arg = absolute_file_options(spec.env_arg);
  spec.validate();
  return spec;
}

// The specification with the estimator's and the task's choices made, so
// that the run's config.json says exactly what ran.
RunSpec resolved(RunSpec spec, const env::VecEnv& envs) {
  const env::Env& task = envs.env(0);
  POSA_REQUIRE(!spec.time_input || task.horizon() >= 1,
               "time_input needs a task with an episode limit; " + task.id() +
                   " has none (its horizon is " + std::to_string(task.horizon()) + ")");
  if (!spec.gamma) spec.gamma = envs.env(0).default_discount();
  const estimator::EstimatorSpec e =
      estimator::resolve_estimator(spec.estimator, spec.subspaces, spec.baseline, spec.covariance,
                                   static_cast<int>(envs.act_dim()));
  spec.subspaces = e.subspaces;
  spec.baseline = e.baseline;
  spec.covariance = e.covariance;
  return spec;
}

estimator::EstimatorSpec estimator_of(const RunSpec& spec, Index act_dim) {
  return estimator::resolve_estimator(spec.estimator, spec.subspaces, spec.baseline,
                                      spec.covariance, static_cast<int>(act_dim));
}

// Parameters of a dense network in -> hidden... -> out, and its hidden units.
double layer_params(double in, const Sizes& hidden, double out) {
  double params = 0;
  for (const long h : hidden) {
    params += (in + 1) * static_cast<double>(h);
    in = static_cast<double>(h);
  }
  return params + (in + 1) * out;
}
double units(const Sizes& hidden) {
  double n = 0;
  for (const long h : hidden) n += static_cast<double>(h);
  return n;
}

std::string gigabytes(double bytes) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f GB", bytes / 1e9);
  return buf;
}

// The specification, once its run is known to fit in this machine's memory.
const RunSpec& fits_memory(const RunSpec& spec, const env::VecEnv& envs) {
  const MemoryEstimate m =
      estimate_memory(spec, estimator_of(spec, envs.act_dim()), envs.obs_dim(), envs.act_dim());
  const double physical =
      static_cast<double>(sysconf(_SC_PHYS_PAGES)) * static_cast<double>(sysconf(_SC_PAGESIZE));
  POSA_REQUIRE(physical <= 0 || m.total() <= physical,
               "this configuration needs about " + gigabytes(m.total()) + " of memory (rollout " +
                   gigabytes(m.rollout) + ", networks " + gigabytes(m.networks) + ", activations " +
                   gigabytes(m.activations) + ", critic replay " + gigabytes(m.replay) +
                   ") but this machine has " + gigabytes(physical) +
                   ": make steps_per_iteration, the hidden layers or critic_replay smaller");
  return spec;
}

// policy_factored: one factor per true block, with its observation dims.
std::vector<policy::MeanFactor> mean_factors(const RunSpec& spec, const env::Env& env) {
  if (!spec.policy_factored) return {};
  const auto partition = env.true_partition();
  const auto obs = env.observation_blocks();
  POSA_REQUIRE(partition.has_value() && obs.has_value(),
               "policy_factored needs a task that knows its blocks' observations; " + env.id() +
                   " does not (PointMass and the composites do)");
  POSA_REQUIRE(static_cast<int>(obs->size()) == partition->num_blocks(),
               env.id() + " gives " + std::to_string(obs->size()) + " observation blocks for " +
                   std::to_string(partition->num_blocks()) + " action blocks");
  std::vector<policy::MeanFactor> factors;
  for (int k = 0; k < partition->num_blocks(); ++k)
    factors.push_back(
        {(*obs)[static_cast<std::size_t>(k)], partition->blocks()[static_cast<std::size_t>(k)]});
  return factors;
}

TrainState first_state(const RunSpec& spec, const estimator::EstimatorSpec& e,
                       const env::VecEnv& envs, int rank) {
  const int m = static_cast<int>(envs.act_dim());
  const Partition p =
      estimator::initial_partition(e, m, envs.env(0).true_partition(), envs.env(0).id());
  return initial_state(spec, e, envs.obs_dim(), envs.act_dim(), p, rank,
                       mean_factors(spec, envs.env(0)));
}

void episode_stats(const RolloutBuffer& b, IterationStats& stats) {
  stats.episodes = static_cast<long>(b.episode_returns.size());
  double sum = 0.0;
  for (double r : b.episode_returns) sum += r;
  stats.episode_return_mean =
      b.episode_returns.empty() ? std::nan("") : sum / static_cast<double>(stats.episodes);
}

}  // namespace

MemoryEstimate estimate_memory(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                               Index obs_dim, Index act_dim) {
  const double o = static_cast<double>(obs_dim), a = static_cast<double>(act_dim);
  // The value network's and the critic's state input, and the rollout's
  // copy of it with the time input.
  const double ov = static_cast<double>(value_input_dim(spec, obs_dim));
  const double time_copy = spec.time_input ? ov + 1 : 0;
  const double batch = static_cast<double>(spec.steps_per_iteration) / spec.ranks;
  const double minibatch = batch / spec.minibatches;
  const bool critic = estimator.needs_critic();
  MemoryEstimate m;
  // Per sample: floats (observation, six of the action's size, four
  // scalars), five doubles, two flags and the permutation's index.
  m.rollout = batch * (4 * (o + 6 * a + 4 + time_copy) + 5 * 8 + 2 + 8);
  const double policy = layer_params(o, spec.policy_hidden, a) + a * a;
  const double value = layer_params(ov, spec.value_hidden, 1);
  const double critic_params = critic ? layer_params(ov, spec.critic_hidden, 1) +
                                            layer_params(ov + a, spec.critic_hidden, 1) +
                                            static_cast<double>(spec.critic_fm) * (ov + a + 1)
                                      : 0;
  // Parameters, gradient, two Adam moments and two half-minibatch gradients.
  m.networks = 4 * 6 * (policy + value + critic_params);
  // Forward and backward values of every hidden unit of a minibatch.
  m.activations =
      4 * 4 * minibatch * (units(spec.policy_hidden) + units(spec.value_hidden)) +
      (critic ? 4 * 4 * 2 * batch / spec.critic_minibatches * units(spec.critic_hidden) : 0);
  m.replay = critic ? 4 * spec.critic_replay * batch * (ov + a + 1) : 0;
  return m;
}

Trainer::Trainer(RunSpec spec, dist::Communicator* comm)
    : Trainer(validated(std::move(spec), *or_single(comm)), nullptr, or_single(comm), 0) {}

Trainer::Trainer(RunSpec spec, env::EnvFactory make_env, dist::Communicator* comm)
    : Trainer(validated(std::move(spec), *or_single(comm)), std::move(make_env), or_single(comm),
              0) {}

Trainer::Trainer(RunSpec&& spec, env::EnvFactory&& make_env, dist::Communicator* comm, int)
    : comm_(comm),
      envs_(make_env ? std::move(make_env) : task_factory(spec), spec.envs, spec.threads, spec.seed,
            static_cast<std::uint64_t>(comm_->rank()) * static_cast<std::uint64_t>(spec.envs)),
      spec_(fits_memory(resolved(std::move(spec), envs_), envs_)),
      estimator_(estimator_of(spec_, envs_.act_dim())),
      state_(first_state(spec_, estimator_, envs_, comm_->rank())),
      buffer_(make_rollout_buffer(spec_, envs_.obs_dim(), envs_.act_dim(),
                                  state_.policy.partition().num_blocks())),
      update_(make_update_workspace(spec_, state_, comm_->size())),
      obs_sync_(envs_.obs_dim()),
      return_sync_(1),
      workers_{envs_, *comm_, obs_sync_, return_sync_} {
  if (state_.critic) critic_ = std::make_unique<CriticWork>(spec_, *state_.critic, workers_);
}

const Vector& Trainer::critic_params() const {
  static const Vector none;
  return state_.critic ? state_.critic->model.params : none;
}

IterationStats Trainer::iterate() {
  POSA_REQUIRE(!done(), "the run is complete (" + std::to_string(iteration()) + " iterations)");
  const auto start = Clock::now();
  const double comm_start = comm_->seconds();
  IterationStats stats;
  PhaseTimes& times = stats.times;
  fit_blocks(buffer_, state_.policy.partition().num_blocks());
  collect(spec_, state_, buffer_, workers_, times);
  episode_stats(buffer_, stats);
  Lap lap;
  stats.explained_variance = compute_advantages(spec_, buffer_, *comm_);
  compute_baselines(spec_, estimator_, state_, buffer_, critic_.get(), *comm_, stats);
  lap.to(times.advantages);
  update_policy_value(spec_, estimator_, state_, buffer_, update_, workers_, stats);
  lap.to(times.update);
  if (critic_) {
    fit_critic(spec_, state_, buffer_, *critic_, stats);
    lap.to(times.critic_fit);
  }
  if (state_.learner) {
    update_partition(state_, buffer_, *critic_, *comm_);
    lap.to(times.partition);
  }
  if (comm_->size() > 1) synchronize(spec_, state_, buffer_, workers_, stats);
  // After the ranks' KL is averaged: the same next rate on every rank.
  adapt_learning_rate(spec_, state_, stats.approx_kl);
  times.communication = comm_->seconds() - comm_start;
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  ++state_.iteration;
  state_.total_steps += spec_.global_batch_size();
  state_.wall_s += seconds;
  stats.iteration = state_.iteration;
  stats.total_steps = state_.total_steps;
  stats.wall_s = state_.wall_s;
  stats.sps = static_cast<double>(spec_.global_batch_size()) / seconds;
  // The partition the next rollout samples under.
  stats.subspaces = state_.policy.partition().num_blocks();
  stats.partition = state_.policy.partition().to_string();
  return stats;
}

io::Checkpoint Trainer::checkpoint() const {
  io::Checkpoint ck;
  checkpoint(ck);
  return ck;
}

void Trainer::checkpoint(io::Checkpoint& ck) const {
  // The sections of the last checkpoint into `ck`, as memory to reuse.
  io::Checkpoint old = std::move(ck);
  ck = io::Checkpoint();
  // Saving only reads the state and the environments.
  auto& state = const_cast<TrainState&>(state_);
  auto& envs = const_cast<env::VecEnv&>(envs_);
  if (comm_->size() > 1) {
    // The ranks' own states, in sections rank1, rank2, ... (rank 0's are
    // the sections of a one-process run).
    std::vector<std::uint8_t> mine;
    if (comm_->rank() > 0)
      transfer_sections(state, spec_, envs, comm_->rank(),
                        [&](const std::string&, const auto& body) {
                          io::ByteWriter w;
                          Transfer t(w);
                          body(t);
                          mine = w.take();
                        });
    auto all = comm_->gather_bytes(std::move(mine));
    for (size_t r = 1; r < all.size(); ++r) ck.set("rank" + std::to_string(r), std::move(all[r]));
    if (comm_->rank() != 0) return;
  }
  nlohmann::json cfg = spec_;
  cfg["version"] = kVersion;
  const std::string text = cfg.dump();
  ck.set("config", {text.begin(), text.end()});
  // The task's action bounds, for a policy acting without its task (one
  // of the user's own, which posa cannot make again); Trainer::load does
  // not read them.
  io::ByteWriter bounds(old.take("action_bounds"));
  bounds.put_matrix(envs.env(0).action_low());
  bounds.put_matrix(envs.env(0).action_high());
  ck.set("action_bounds", bounds.take());
  transfer_sections(state, spec_, envs, 0, [&](const std::string& name, const auto& body) {
    io::ByteWriter w(old.take(name));
    Transfer t(w);
    body(t);
    ck.set(name, w.take());
  });
}

void Trainer::load(const io::Checkpoint& ck) {
  const auto read = [&](const std::string& name, const SectionBody& body) {
    io::ByteReader r(ck.get(name), "checkpoint section '" + name + "'");
    Transfer t(r);
    try {
      body(t);
    } catch (const Error& e) {
      // The value network's and the critic's sizes follow from settings
      // of the configuration; a mismatch names them.
      if (name != "value" && name != "critic") throw;
      throw Error(std::string(e.what()) + " (the configuration's time_input is " +
                  (spec_.time_input ? "true" : "false") +
                  "; it, the hidden sizes and the task set the network's sizes)");
    }
    r.expect_end();
  };
  transfer_sections(state_, spec_, envs_, 0, read);
  if (comm_->rank() > 0) transfer_sections(state_, spec_, envs_, comm_->rank(), read);
  obs_sync_.agree(state_.obs_norm.stats());
  return_sync_.agree(state_.reward_scaler.stats());
}

namespace {

// The run's specification as `amend` changes it, only where it may.
RunSpec amended(const RunSpec& run, const std::function<void(RunSpec&)>& amend) {
  RunSpec spec = run;
  if (!amend) return spec;
  amend(spec);
  for (const Setting& s : settings())
    POSA_REQUIRE(may_change_on_resume(s.name) || s.text(spec) == s.text(run),
                 std::string(s.name) + " differs from the run's config (" + s.text(run) +
                     "): a resumed run keeps its settings");
  return spec;
}

}  // namespace

std::unique_ptr<Trainer> Trainer::from_checkpoint(const io::Checkpoint& ck,
                                                  dist::Communicator* comm,
                                                  env::EnvFactory make_env,
                                                  const std::function<void(RunSpec&)>& amend) {
  comm = or_single(comm);
  const RunSpec spec = amended(read_spec(ck), amend);
  POSA_REQUIRE(spec.ranks == comm->size(),
               "the checkpoint is of a run on " + std::to_string(spec.ranks) +
                   (spec.ranks == 1 ? " process" : " ranks") + "; resume it with " +
                   (spec.ranks == 1 ? std::string("one process (without mpirun)")
                                    : "mpirun -np " + std::to_string(spec.ranks)) +
                   ", not " +
                   (comm->size() == 1 ? std::string("one process")
                                      : std::to_string(comm->size()) + " ranks"));
  auto t = std::make_unique<Trainer>(spec, std::move(make_env), comm);
  t->load(ck);
  // In whole iterations: a run of `steps` ends at the first whole
  // iteration at or past it, so a finished run has done more than `steps`
  // whenever they are not a multiple of the iteration's size.
  POSA_REQUIRE(t->iteration() <= t->spec().num_iterations(),
               "steps (" + std::to_string(t->spec().steps) + ") is fewer than the " +
                   std::to_string(t->total_steps()) + " steps the run has done");
  return t;
}

}  // namespace posa::algo
