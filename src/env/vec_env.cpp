#include "posa/env/vec_env.hpp"

#include <cmath>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"

namespace posa::env {

VecEnv::VecEnv(const EnvFactory& factory, int num_envs, int num_threads, std::uint64_t seed,
               std::uint64_t first_stream)
    : pool_(num_threads) {
  POSA_REQUIRE(num_envs >= 1 && num_envs <= kMaxEnvs, "the number of environments must be 1.." +
                                                          std::to_string(kMaxEnvs) + ", got " +
                                                          std::to_string(num_envs));
  for (int i = 0; i < num_envs; ++i) {
    envs_.push_back(factory());
    rngs_.emplace_back(seed, first_stream + static_cast<std::uint64_t>(i));
  }
  const Index obs_dim = envs_.front()->obs_dim();
  obs_ = MatrixD::Zero(obs_dim, num_envs);
  final_obs_ = MatrixD::Zero(obs_dim, num_envs);
  actions_ = MatrixD::Zero(act_dim(), num_envs);
  rewards_ = VectorD::Zero(num_envs);
  returns_ = VectorD::Zero(num_envs);
  lengths_.assign(static_cast<size_t>(num_envs), 0);
  terminated_.assign(static_cast<size_t>(num_envs), 0);
  truncated_.assign(static_cast<size_t>(num_envs), 0);
  finished_.reserve(static_cast<size_t>(num_envs));
  step_job_ = [this](int i) { step_one(i); };
  reset_job_ = [this](int i) {
    const auto n = static_cast<std::size_t>(obs_.rows());
    envs_[static_cast<size_t>(i)]->reset(rngs_[static_cast<size_t>(i)].next_u64(),
                                         {obs_.col(i).data(), n});
    check_observation(i, "reset");
  };
}

void VecEnv::check_observation(int i, const char* after) const {
  const auto col = obs_.col(i);
  if (col.allFinite()) return;
  Index j = 0;
  while (std::isfinite(col[j])) ++j;
  throw Error(envs_[static_cast<size_t>(i)]->id() + " (environment " + std::to_string(i) +
              ") returned a non-finite observation[" + std::to_string(j) + "] (" +
              std::to_string(col[j]) + ") from " + after);
}

void VecEnv::reset() {
  pool_.run(num_envs(), reset_job_);
  returns_.setZero();
  std::fill(lengths_.begin(), lengths_.end(), 0);
  finished_.clear();
}

void VecEnv::step_one(int i) {
  const auto ii = static_cast<size_t>(i);
  const auto n = static_cast<std::size_t>(obs_.rows());
  const auto m = static_cast<std::size_t>(actions_.rows());
  Env& e = *envs_[ii];
  const StepResult r = e.step({actions_.col(i).data(), m}, {obs_.col(i).data(), n});
  POSA_REQUIRE(std::isfinite(r.reward), e.id() + " (environment " + std::to_string(i) +
                                            ") returned a non-finite reward (" +
                                            std::to_string(r.reward) + ") from step()");
  check_observation(i, "step()");
  rewards_[i] = r.reward;
  terminated_[ii] = r.terminated ? 1 : 0;
  truncated_[ii] = r.truncated ? 1 : 0;
  returns_[i] += r.reward;
  ++lengths_[ii];
  if (r.terminated || r.truncated) {
    final_obs_.col(i) = obs_.col(i);
    e.reset(rngs_[ii].next_u64(), {obs_.col(i).data(), n});
  }
}

void VecEnv::step(const Eigen::Ref<const Matrix>& actions) {
  POSA_REQUIRE(actions.rows() == act_dim() && actions.cols() == num_envs(),
               "VecEnv: actions have shape " + std::to_string(actions.rows()) + "x" +
                   std::to_string(actions.cols()) + ", expected " + std::to_string(act_dim()) +
                   "x" + std::to_string(num_envs()));
  actions_ = actions.cast<double>();
  pool_.run(num_envs(), step_job_);
  finished_.clear();
  for (int i = 0; i < num_envs(); ++i) {
    const auto ii = static_cast<size_t>(i);
    if (terminated_[ii] || truncated_[ii]) {
      finished_.push_back({i, returns_[i], lengths_[ii], terminated_[ii] != 0});
      returns_[i] = 0.0;
      lengths_[ii] = 0;
    }
  }
}

std::vector<Rng::State> VecEnv::rng_states() const {
  std::vector<Rng::State> out;
  for (const auto& r : rngs_) out.push_back(r.state());
  return out;
}

void VecEnv::set_rng_states(const std::vector<Rng::State>& states) {
  POSA_REQUIRE(states.size() == rngs_.size(), "VecEnv: " + std::to_string(states.size()) +
                                                  " random states for " +
                                                  std::to_string(rngs_.size()) + " environments");
  for (size_t i = 0; i < rngs_.size(); ++i) rngs_[i].set_state(states[i]);
}

void VecEnv::save_state(io::ByteWriter& out) const {
  out.put<std::int32_t>(num_envs());
  for (const auto& r : rngs_) io::put_rng(out, r);
  for (const auto& e : envs_) e->save_state(out);
  out.put_matrix(obs_);
  out.put_matrix(returns_);
  out.put_array(lengths_.data(), lengths_.size());
}

void VecEnv::load_state(io::ByteReader& in) {
  const auto n = in.get<std::int32_t>();
  POSA_REQUIRE(n == num_envs(), in.what() + ": saved state has " + std::to_string(n) +
                                    " environments, expected " + std::to_string(num_envs()));
  for (auto& r : rngs_) io::get_rng(in, r);
  for (auto& e : envs_) e->load_state(in);
  obs_ = in.get_matrix<double>(obs_.rows(), obs_.cols(), "observations");
  returns_ = in.get_matrix<double>(returns_.size(), 1, "episode returns");
  const std::vector<int> lengths = in.get_array<int>();
  POSA_REQUIRE(lengths.size() == lengths_.size(),
               in.what() + ": episode lengths have the wrong size");
  lengths_ = lengths;
}

}  // namespace posa::env
