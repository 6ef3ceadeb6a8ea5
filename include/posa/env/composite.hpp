#pragma once
// `Nx-<id>`: N copies of a task side by side (docs/ENVIRONMENTS.md,
// "Composite tasks"). Observations and actions concatenate and rewards
// add. By default the episode ends when any copy terminates: the copies
// share their fate, so the true action-value couples every copy's
// actions through the shared termination. With `independent` (the task
// option independent=true) each copy that terminates is reset at once, on
// its own, with a seed of the composite's stream (seed, 0xC1), and the
// composite runs to its horizon: its return is every copy's reward summed
// over the horizon, its Q the sum of the copies' Q, and so its action
// blocks are truly separate. The action blocks are known (one per copy,
// refined by the copy's own blocks where it has them), which makes
// composites the test bed for partition learning on real physics.

#include <memory>
#include <vector>

#include "posa/core/rng.hpp"
#include "posa/env/env.hpp"

namespace posa::env {

class CompositeEnv final : public Env {
 public:
  explicit CompositeEnv(std::vector<std::unique_ptr<Env>> copies, bool independent = false);

  [[nodiscard]] std::string id() const override;
  [[nodiscard]] Index obs_dim() const override { return obs_dim_; }
  [[nodiscard]] Index act_dim() const override { return act_dim_; }
  [[nodiscard]] const VectorD& action_low() const override { return low_; }
  [[nodiscard]] const VectorD& action_high() const override { return high_; }
  [[nodiscard]] int horizon() const override { return copies_.front()->horizon(); }
  [[nodiscard]] double default_discount() const override {
    return copies_.front()->default_discount();
  }
  [[nodiscard]] std::optional<Partition> true_partition() const override { return partition_; }
  // Each copy's blocks see the copy's observation: its own observation
  // blocks, shifted, or its whole slice when the copy is one block; none
  // when a copy has several blocks but no observation blocks.
  [[nodiscard]] std::optional<std::vector<std::vector<int>>> observation_blocks() const override;
  [[nodiscard]] std::string model_xml() const override { return copies_.front()->model_xml(); }
  // The copies' views in copy order.
  [[nodiscard]] std::vector<RenderView> render_views() override;
  void reset(std::uint64_t seed, std::span<double> obs) override;
  StepResult step(std::span<const double> action, std::span<double> obs) override;
  [[nodiscard]] int elapsed_steps() const override { return steps_; }
  void save_state(io::ByteWriter& out) const override;
  void load_state(io::ByteReader& in) override;

  [[nodiscard]] int num_copies() const { return static_cast<int>(copies_.size()); }
  [[nodiscard]] bool independent() const { return independent_; }
  // With independent copies: the copies' episodes that ended (and were
  // reset) inside the current composite episode.
  [[nodiscard]] int copy_resets() const { return copy_resets_; }
  [[nodiscard]] const Env& copy(int i) const { return *copies_[static_cast<size_t>(i)]; }
  Env& copy(int i) { return *copies_[static_cast<size_t>(i)]; }

 private:
  std::vector<std::unique_ptr<Env>> copies_;
  Index obs_dim_ = 0, act_dim_ = 0;
  VectorD low_, high_, clipped_;
  Partition partition_;
  bool independent_ = false;
  Rng reset_seeds_;  // independent copies: the seeds of their own resets
  int steps_ = 0, copy_resets_ = 0;
};

}  // namespace posa::env
