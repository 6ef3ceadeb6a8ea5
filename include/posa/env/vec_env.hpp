#pragma once
// N environments stepped together on a thread pool, with auto-reset.
//
// Each environment has its own random stream (seed, index), from which it
// draws the seed of every episode, so results do not depend on the thread
// count. When an episode ends, its final observation is kept (to bootstrap
// a truncated episode) and the environment starts a new one at once; obs()
// then holds the new episode's first observation.

#include <cstdint>
#include <memory>
#include <vector>

#include "posa/core/rng.hpp"
#include "posa/core/thread_pool.hpp"
#include "posa/env/registry.hpp"

namespace posa::env {

struct FinishedEpisode {
  int env = 0;
  double episode_return = 0.0;  // undiscounted sum of raw rewards
  int length = 0;
  bool terminated = false;
};

// The most environments one VecEnv steps (the envs setting's bound too):
// each holds its own simulation, so memory grows with the count.
inline constexpr int kMaxEnvs = 4096;

class VecEnv {
 public:
  // Environment i draws from stream first_stream + i of the seed (workers
  // of one distributed run use disjoint streams). At most kMaxEnvs. Every
  // observation and reward an environment returns is checked finite: an
  // Error names the environment, the entry and the step, since a NaN
  // would enter the normaliser's statistics and spoil the run silently.
  VecEnv(const EnvFactory& factory, int num_envs, int num_threads, std::uint64_t seed,
         std::uint64_t first_stream = 0);

  [[nodiscard]] int num_envs() const { return static_cast<int>(envs_.size()); }
  [[nodiscard]] int num_threads() const { return pool_.num_threads(); }
  // The pool the environments step on, lent to other work between steps
  // (one pool per process keeps two spinning pools off the same cores).
  ThreadPool& pool() { return pool_; }
  [[nodiscard]] Index obs_dim() const { return obs_.rows(); }
  [[nodiscard]] Index act_dim() const { return envs_.front()->act_dim(); }
  [[nodiscard]] const Env& env(int i) const { return *envs_[static_cast<size_t>(i)]; }

  // Starts a fresh episode in every environment.
  void reset();
  // Steps every environment with its column of `actions` (act_dim x N).
  void step(const Eigen::Ref<const Matrix>& actions);

  [[nodiscard]] const MatrixD& obs() const { return obs_; }  // obs_dim x N
  [[nodiscard]] const VectorD& rewards() const { return rewards_; }
  [[nodiscard]] const std::vector<std::uint8_t>& terminated() const { return terminated_; }
  [[nodiscard]] const std::vector<std::uint8_t>& truncated() const { return truncated_; }
  // Column i: the last observation of the episode env i finished in the last
  // step (valid where terminated or truncated).
  [[nodiscard]] const MatrixD& final_obs() const { return final_obs_; }
  // Episodes that ended in the last step, in environment order.
  [[nodiscard]] const std::vector<FinishedEpisode>& finished() const { return finished_; }

  // Per-environment random streams, for checkpoints.
  [[nodiscard]] std::vector<Rng::State> rng_states() const;
  void set_rng_states(const std::vector<Rng::State>& states);

  // Everything a resumed run needs to continue bit-identically: random
  // streams, every environment's mid-episode state, current observations
  // and the running episode returns.
  void save_state(io::ByteWriter& out) const;
  void load_state(io::ByteReader& in);

 private:
  void step_one(int i);
  // An Error naming environment i and its first non-finite observation
  // entry, if its column of obs_ has one; `after` names the call.
  void check_observation(int i, const char* after) const;

  std::vector<std::unique_ptr<Env>> envs_;
  std::vector<Rng> rngs_;
  ThreadPool pool_;
  MatrixD obs_, final_obs_, actions_;
  VectorD rewards_, returns_;
  std::vector<int> lengths_;
  std::vector<std::uint8_t> terminated_, truncated_;
  std::vector<FinishedEpisode> finished_;
  std::function<void(int)> step_job_, reset_job_;
};

}  // namespace posa::env
