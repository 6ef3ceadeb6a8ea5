#pragma once
// The synthetic quadratic task (docs/ENVIRONMENTS.md, "Synthetic quadratic task";
// the seed paper's synthetic setting): M action dims in K interacting
// blocks, reward r = -(a - W s)^T H (a - W s) / M with block-diagonal H
// under a hidden permutation of the dims.

#include <cstdint>
#include <memory>
#include <vector>

#include "posa/core/rng.hpp"
#include "posa/env/env.hpp"
#include "posa/env/registry.hpp"

namespace posa::env {

struct QuadraticSpec {
  int m = 4;                    // action dims (M >= 2K)
  int k = 2;                    // blocks (K >= 1)
  std::uint64_t task_seed = 0;  // fixes H, W, block sizes and permutation
  double coupling = 0.0;        // epsilon: cross-block coupling strength
  bool zero_state =
      false;  // the paper's variant: s = 0, a* = 0, H_k = 100 A A^T, contiguous blocks
  int horizon = 200;
  double bound = 5.0;  // actions clipped to [-bound, bound]
};

// From "Quadratic-m<M>-k<K>" plus options seed=, coupling=, state=normal|zero,
// horizon=, bound=. Options may also follow the id after a colon
// ("Quadratic-m6-k2:state=zero,seed=3"); `args` override those. Errors name
// the offending part.
QuadraticSpec parse_quadratic(const std::string& id, const EnvArgs& args);
// Documentation of the options for `posa envs`.
const char* quadratic_options_help();

// The fixed task: everything drawn from the task seed.
class QuadraticTask {
 public:
  // Validates the spec (Error naming the problem); an Error too if the
  // coupling makes H indefinite.
  explicit QuadraticTask(const QuadraticSpec& spec);
  // The task of `spec`, shared by every caller that asks for the same spec
  // while one holds it: the environments of a VecEnv read one H and one W
  // (2 m^2 doubles, 16 MB at m = 1000) instead of a copy each, which at
  // m = 1000 and 16 environments no longer fit in the cache. Thread-safe.
  static std::shared_ptr<const QuadraticTask> shared(const QuadraticSpec& spec);

  [[nodiscard]] const QuadraticSpec& spec() const { return spec_; }
  [[nodiscard]] int m() const { return spec_.m; }
  [[nodiscard]] const MatrixD& hessian() const { return h_; }     // H (m x m, SPD)
  [[nodiscard]] const MatrixD& target_map() const { return w_; }  // W (m x m)
  [[nodiscard]] const Partition& partition() const { return partition_; }

  // r(s, a) for an action already clipped to the bounds. Without coupling
  // H is block-diagonal and the quadratic form runs over the blocks,
  // O(m^2) for W s plus O(sum_k |B_k|^2) instead of 2 m^2.
  [[nodiscard]] double reward(const Eigen::Ref<const VectorD>& s,
                              const Eigen::Ref<const VectorD>& a) const;
  // The same into caller-owned buffers of size m (no allocation: the
  // environment calls this every step).
  [[nodiscard]] double reward(const Eigen::Ref<const VectorD>& s,
                              const Eigen::Ref<const VectorD>& a, VectorD& diff,
                              VectorD& h_diff) const;

  // E[r | s] for a ~ N(mu, L L^T), ignoring the action clip (exact when the
  // policy's mass outside the bounds is negligible):
  //   -((mu - W s)^T H (mu - W s) + tr(H L L^T)) / m
  [[nodiscard]] double expected_reward(const Eigen::Ref<const VectorD>& s,
                                       const Eigen::Ref<const VectorD>& mu,
                                       const Eigen::Ref<const MatrixD>& l) const;
  // Its gradients: d/dmu = -2 H (mu - W s) / m, d/dL = -2 H L / m (dense;
  // the caller keeps the entries its parameterisation has).
  void expected_reward_grad(const Eigen::Ref<const VectorD>& s, const Eigen::Ref<const VectorD>& mu,
                            const Eigen::Ref<const MatrixD>& l, VectorD& d_mu, MatrixD& d_l) const;

 private:
  QuadraticSpec spec_;
  MatrixD h_;
  MatrixD w_;
  Partition partition_;
  // H_k = H restricted to block k (|B_k| x |B_k|, the block's dim order);
  // empty when a coupling makes H dense.
  std::vector<MatrixD> block_h_;
};

class QuadraticEnv final : public Env {
 public:
  explicit QuadraticEnv(const QuadraticSpec& spec);

  // "Quadratic-m<M>-k<K>" with the non-default options appended, e.g.
  // "Quadratic-m6-k2:state=zero"; parse_quadratic() reads it back.
  [[nodiscard]] std::string id() const override;
  [[nodiscard]] Index obs_dim() const override { return task_->m(); }
  [[nodiscard]] Index act_dim() const override { return task_->m(); }
  [[nodiscard]] const VectorD& action_low() const override { return low_; }
  [[nodiscard]] const VectorD& action_high() const override { return high_; }
  [[nodiscard]] int horizon() const override { return task_->spec().horizon; }
  // A fresh state every step that no action influences: a contextual bandit.
  [[nodiscard]] double default_discount() const override { return 0.0; }
  [[nodiscard]] std::optional<Partition> true_partition() const override {
    return task_->partition();
  }
  void reset(std::uint64_t seed, std::span<double> obs) override;
  // An Error before the first reset() and after the episode's last step.
  StepResult step(std::span<const double> action, std::span<double> obs) override;
  [[nodiscard]] int elapsed_steps() const override { return steps_; }
  void save_state(io::ByteWriter& out) const override;
  void load_state(io::ByteReader& in) override;

  [[nodiscard]] const QuadraticTask& task() const { return *task_; }
  // The state the next action responds to.
  [[nodiscard]] const VectorD& state() const { return state_; }

 private:
  void draw_state();

  std::shared_ptr<const QuadraticTask> task_;
  VectorD low_, high_, state_, clipped_;
  VectorD diff_, h_diff_;  // reward scratch
  Rng rng_;
  int steps_ = 0;
  bool active_ = false;  // reset() called and the episode not yet truncated
};

}  // namespace posa::env
