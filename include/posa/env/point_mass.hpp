#pragma once
// The many-agent point-mass task (docs/ENVIRONMENTS.md, "Many-agent point
// mass"; after Wu et al. 2018's multi-agent tasks): N planar agents, each
// with its own 2-d action, its own goal and its own exit.
//
// Agent i has position p_i and goal g_i, both drawn uniformly from
// [-1, 1]^2 at reset (g_i drawn again while |g_i - p_i| <= tol). Each step
// every agent still in the task moves by
//   c_i = clip(a_i, -1, 1) (per dim),  v_i = c_i / max(1, |c_i|),
//   p_i <- p_i + dt v_i                           (dt = 0.1, |v_i| <= 1),
// then exits if |p_i - g_i| <= tol (tol = 0.1): it stops moving, earns
// nothing and does not collide for the rest of the episode. The reward is
//   r = (1/N) sum_{i active after the move} r_i,
//   r_i = -|p_i - g_i| - collision * sum_{j active, j != i, |p_i - p_j| < radius}
//                                        (1 - |p_i - p_j| / radius).
// The episode terminates when every agent has exited and is truncated at
// the horizon otherwise. Observation: 5 values per agent, in agent order,
// (p_x, p_y, g_x - p_x, g_y - p_y, exited), so obs_dim = 5N, act_dim = 2N,
// and agent i's action dims {2i, 2i+1} are one block of the true partition.
// A step costs O(N) with collision = 0 and O(N^2) (all active pairs)
// otherwise; it does not allocate.

#include <cstdint>
#include <string>
#include <vector>

#include "posa/env/env.hpp"
#include "posa/env/registry.hpp"

namespace posa::env {

struct PointMassSpec {
  int agents = 1;          // N (1 <= N <= 1000)
  double collision = 0.0;  // penalty coefficient for close pairs (>= 0; 0: independent agents)
  double radius = 0.2;     // pairs closer than this are penalised (> 0)
  int horizon = 50;        // steps
  static constexpr double kDt = 0.1;         // seconds per step (= max distance per step)
  static constexpr double kTolerance = 0.1;  // goal radius: an agent this close exits
};

// From "PointMass-n<N>" plus options collision=, radius=, horizon=. Options
// may also follow the id after a colon ("PointMass-n20:collision=1"); `args`
// override those. Errors name the offending part.
PointMassSpec parse_point_mass(const std::string& id, const EnvArgs& args);
// Documentation of the options for `posa envs`.
const char* point_mass_options_help();

class PointMassEnv final : public Env {
 public:
  explicit PointMassEnv(const PointMassSpec& spec);

  // "PointMass-n<N>" with the non-default options appended, e.g.
  // "PointMass-n20:collision=1"; parse_point_mass() reads it back.
  [[nodiscard]] std::string id() const override;
  [[nodiscard]] Index obs_dim() const override { return 5 * static_cast<Index>(spec_.agents); }
  [[nodiscard]] Index act_dim() const override { return 2 * static_cast<Index>(spec_.agents); }
  [[nodiscard]] const VectorD& action_low() const override { return low_; }
  [[nodiscard]] const VectorD& action_high() const override { return high_; }
  [[nodiscard]] int horizon() const override { return spec_.horizon; }
  // One block {2i, 2i+1} per agent.
  [[nodiscard]] std::optional<Partition> true_partition() const override;
  // Agent i's block sees its own five values, {5i, ..., 5i + 4}.
  [[nodiscard]] std::optional<std::vector<std::vector<int>>> observation_blocks() const override;
  void reset(std::uint64_t seed, std::span<double> obs) override;
  // An Error before the first reset() and after the episode's last step.
  StepResult step(std::span<const double> action, std::span<double> obs) override;
  [[nodiscard]] int elapsed_steps() const override { return steps_; }
  void save_state(io::ByteWriter& out) const override;
  void load_state(io::ByteReader& in) override;

  [[nodiscard]] const PointMassSpec& spec() const { return spec_; }
  // Positions and goals as 2 x N matrices (column i: agent i), and which
  // agents have exited.
  [[nodiscard]] const MatrixD& positions() const { return pos_; }
  [[nodiscard]] const MatrixD& goals() const { return goal_; }
  [[nodiscard]] bool exited(int agent) const { return exited_[static_cast<size_t>(agent)] != 0; }

 private:
  void write_obs(std::span<double> obs) const;
  // The collision term of r_i (the sum over close active pairs, unscaled).
  void add_collision_penalties();

  PointMassSpec spec_;
  VectorD low_, high_, clipped_;
  MatrixD pos_, goal_;                // 2 x N
  VectorD penalty_;                   // per-agent collision sums (scratch)
  std::vector<std::uint8_t> exited_;  // 1 once the agent has reached its goal
  int remaining_ = 0;                 // agents not yet exited
  int steps_ = 0;
  bool active_ = false;  // reset() called and the episode not yet ended
};

}  // namespace posa::env
