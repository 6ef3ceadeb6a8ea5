#pragma once
// The environment interface. Physics and task maths run in double; the
// batched learner converts at the VecEnv boundary.

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "posa/core/types.hpp"
#include "posa/partition/partition.hpp"

namespace posa::io {
class ByteWriter;
class ByteReader;
}  // namespace posa::io

struct mjModel_;
struct mjData_;

namespace posa::env {

// What a renderer draws of a task: a MuJoCo model and the data of its
// current state (mjData is not const because MuJoCo's scene update writes
// derived quantities into it).
struct RenderView {
  const mjModel_* model = nullptr;
  mjData_* data = nullptr;
  double dt = 0.0;  // simulated seconds per environment step
};

struct StepResult {
  double reward = 0.0;
  bool terminated = false;  // the task ended (fell over): do not bootstrap
  bool truncated = false;   // time limit reached: bootstrap from the final observation
};

class Env {
 public:
  virtual ~Env() = default;

  [[nodiscard]] virtual std::string id() const = 0;
  [[nodiscard]] virtual Index obs_dim() const = 0;
  [[nodiscard]] virtual Index act_dim() const = 0;
  [[nodiscard]] virtual const VectorD& action_low() const = 0;
  [[nodiscard]] virtual const VectorD& action_high() const = 0;
  // Episode time limit in steps; step() reports truncated when it is reached.
  [[nodiscard]] virtual int horizon() const = 0;
  // The action blocks that truly interact, where the task knows them.
  [[nodiscard]] virtual std::optional<Partition> true_partition() const { return std::nullopt; }
  // For each block of true_partition(), in its order, the observation dims
  // that the block's agent (or copy) sees, where the task knows them: the
  // factored policy (the policy_factored setting) gives each block's mean
  // only these inputs.
  [[nodiscard]] virtual std::optional<std::vector<std::vector<int>>> observation_blocks() const {
    return std::nullopt;
  }
  // The discount the trainer uses unless told otherwise. Tasks whose actions
  // affect only their own step's reward (contextual bandits) say 0: any
  // other discount adds later steps' rewards, which the action cannot
  // change, to its advantage as pure noise.
  [[nodiscard]] virtual double default_discount() const { return 0.99; }
  // The MJCF file the task loads (MuJoCo tasks only; empty otherwise).
  [[nodiscard]] virtual std::string model_xml() const { return {}; }
  // The MuJoCo scenes showing the current state, one per simulated body of
  // the task (a composite: one per copy, drawn side by side); empty for a
  // task that cannot be rendered (no MuJoCo model).
  [[nodiscard]] virtual std::vector<RenderView> render_views() { return {}; }

  // Starts an episode; every random draw of the reset (and of the episode,
  // where the task has randomness) comes from `seed`. Writes obs_dim() values.
  virtual void reset(std::uint64_t seed, std::span<double> obs) = 0;

  // Advances one step with `action` (act_dim() values, clipped to the bounds
  // before use; a wrong size or a non-finite value is an Error). Writes the
  // next observation.
  virtual StepResult step(std::span<const double> action, std::span<double> obs) = 0;

  // Steps taken in the current episode.
  [[nodiscard]] virtual int elapsed_steps() const = 0;

  // The complete mid-episode state, so that a resumed run continues
  // bit-identically. The default says the task cannot.
  virtual void save_state(io::ByteWriter& out) const;
  virtual void load_state(io::ByteReader& in);
};

// Checks an action's size and finiteness (Error naming the environment and
// the offending dim), then writes it clipped to [low, high] into `clipped`.
void validate_and_clip(const Env& env, std::span<const double> action, std::span<double> clipped);

}  // namespace posa::env
