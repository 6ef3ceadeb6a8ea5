#pragma once
// The state of a training run: exactly what a checkpoint holds, and
// nothing else (scratch buffers live in rollout.hpp). Every network is a
// model (architecture and parameters) with its Adam moments; the
// normalisers, the random stream, the critic's replay and the partition
// learner complete it. The stages (stages.hpp) read and write it; the
// specification (spec.hpp) never changes while it does.
//
// One serialisation, transfer_sections(), reads and writes it: the same
// code saves a checkpoint, loads it, and carries the part of the state that
// differs between the ranks of a distributed run.

#include <functional>
#include <optional>
#include <string>

#include "posa/algo/spec.hpp"
#include "posa/core/rng.hpp"
#include "posa/critic/wide_deep.hpp"
#include "posa/env/normalize.hpp"
#include "posa/env/vec_env.hpp"
#include "posa/estimator/preset.hpp"
#include "posa/io/bytes.hpp"
#include "posa/nn/adam.hpp"
#include "posa/nn/mlp.hpp"
#include "posa/partition/learner.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace posa::algo {

// The state-value network V(s): obs_dim -> 1; with RunSpec::time_input
// V(s, tau): obs_dim + 1 -> 1, tau the time left in the episode.
struct ValueModel {
  nn::Mlp net;
  Vector params;
  void save(io::ByteWriter& out) const { net.save(out, params.data()); }
  void load(io::ByteReader& in) { net.load(in, params.data()); }
};

// The wide & deep advantage critic Q(s, a); with time_input its state is
// [s; tau] (obs_dim + 1).
struct CriticModel {
  critic::WideDeepCritic net;
  Vector params;
  void save(io::ByteWriter& out) const { net.save(out, params.data()); }
  void load(io::ByteReader& in) { net.load(in, params.data()); }
};

// The critic's data: the last critic_replay batches, a ring of slots (the
// latest batch is fitted only after its baselines). Each batch's held-out
// samples go to the ring's last critic_replay * holdout columns, the rest
// to its first ones, so that both sets are contiguous.
struct CriticReplay {
  Matrix obs;       // obs_dim (+ 1 with time_input: [s; tau]) x critic_replay * batch
  Matrix act;       // act_dim x critic_replay * batch
  Vector adv;       // critic_replay * batch normalised advantages
  long filled = 0;  // batches in the ring, at most critic_replay
};

struct CriticState {
  CriticModel model;
  nn::Adam adam;
  CriticReplay replay;
  // c of this iteration's baselines c Q (RunSpec::critic_shrink), fitted on
  // the previous batch; 0 before the first.
  double baseline_scale = 0.0;
  // With critic_shrink_blocks, each action dim's c instead (c_i = c_k of
  // the block k that held i when it was fitted; a block's c is the mean of
  // its dims'), act_dim; 0 before the first batch.
  VectorD dim_scale;
};

struct TrainState {
  long iteration = 0;    // iterations done
  long total_steps = 0;  // environment steps of all ranks so far
  double wall_s = 0.0;   // training time so far, over all sessions of the run
  bool started = false;  // the environments have been reset
  Rng rng;               // this rank's actions, minibatches and held-out draws
  Matrix obs;            // the environments' current observations, normalised, obs_dim x envs
  // With kl_target, the policy's and value's learning rate of the next
  // iteration, adapted to the KL of the last (learning_rate at first);
  // unused otherwise.
  double learning_rate = 0.0;

  policy::GaussianPolicy policy;
  nn::Adam policy_adam;
  ValueModel value;
  nn::Adam value_adam;
  env::ObsNormalizer obs_norm;
  env::RewardScaler reward_scaler;
  // The advantage critic and the partition learner, where the estimator
  // uses them.
  std::optional<CriticState> critic;
  std::optional<partition::PartitionLearner> learner;
};

// The critic's architecture under the specification (critic_hidden for
// both its state network and its deep network, critic_fm, activation):
// the one definition training and the variance decomposition share.
critic::WideDeepConfig critic_config(const RunSpec& spec, Index obs_dim, Index act_dim);

// The input size of the value network and of the critic's state: the
// observation's, and one more for the time left with time_input.
inline Index value_input_dim(const RunSpec& spec, Index obs_dim) {
  return obs_dim + (spec.time_input ? 1 : 0);
}

// The time left in env's episode, (T - t) / T with T its episode limit
// (horizon) and t its elapsed steps, clamped to [0, 1] (a task that
// truncates late reads 0 past its limit).
Scalar time_left(const env::Env& env);

// A fresh state for a resolved specification: networks initialised from
// the seed (the same on every rank), rank `rank`'s random stream;
// `mean_factors` factor the policy's mean network (policy_factored).
TrainState initial_state(const RunSpec& spec, const estimator::EstimatorSpec& estimator,
                         Index obs_dim, Index act_dim, const Partition& partition, int rank,
                         std::vector<policy::MeanFactor> mean_factors = {});

// Reads (ByteReader) or writes (ByteWriter) the state's parts in one order.
class Transfer {
 public:
  explicit Transfer(io::ByteWriter& out) : out_(&out) {}
  explicit Transfer(io::ByteReader& in) : in_(&in) {}
  [[nodiscard]] bool saving() const { return out_ != nullptr; }

  void count(long& v);
  void seconds(double& v);
  void flag(bool& v);
  void rng(Rng& r);
  // A matrix of a known shape (`name` for the error of a mismatch).
  void matrix(Matrix& m, const char* name);
  void vector(Vector& v, const char* name);
  // Anything with save(ByteWriter&) const and load(ByteReader&).
  template <class T>
  void object(T& x) {
    if (saving()) {
      x.save(*out_);
    } else {
      x.load(*in_);
    }
  }
  [[nodiscard]] const std::string& what() const;

 private:
  io::ByteWriter* out_ = nullptr;
  io::ByteReader* in_ = nullptr;
};

// Calls section(name, body) for every checkpoint section of the state, in
// order; body(Transfer&) transfers the section's contents. `rank` selects
// the layout: rank 0 the whole state's sections (progress, policy, value,
// critic, normalizers, environments), another rank the one section of what
// differs between ranks ("rank<r>": the random stream, observations,
// reward scaler, critic replay and environments).
using SectionBody = std::function<void(Transfer&)>;
void transfer_sections(TrainState& state, const RunSpec& spec, env::VecEnv& envs, int rank,
                       const std::function<void(const std::string&, const SectionBody&)>& section);

}  // namespace posa::algo
