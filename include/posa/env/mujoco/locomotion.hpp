#pragma once
// The Gymnasium v4 locomotion tasks (docs/ENVIRONMENTS.md, "MuJoCo tasks"):
// observation, reward, termination and reset of each, on posa's models.

#include <memory>

#include "posa/env/mujoco/mujoco_env.hpp"

namespace posa::env {

// Reward terms of the last step, for tests and logging.
struct LocomotionTerms {
  double forward = 0.0;  // weight * forward velocity
  double healthy = 0.0;
  double control = 0.0;  // the cost, subtracted
};

class LocomotionEnv : public MujocoEnv {
 public:
  using MujocoEnv::MujocoEnv;
  [[nodiscard]] virtual bool is_healthy() const = 0;
  [[nodiscard]] virtual LocomotionTerms terms(double before, const VectorD& ctrl) const = 0;
  StepResult evaluate(double before, const VectorD& ctrl) const override;
};

// Hopper-v4: planar hopper, 3 actuators, 11 observations.
// A robot moving in the x-z plane whose root is its first joints (Hopper,
// Walker2d): observations are qpos without the x position and qvel
// clipped to [-10, 10]; progress is the x position.
class PlanarEnv : public LocomotionEnv {
 public:
  using LocomotionEnv::LocomotionEnv;
  void observe(std::span<double> obs) const override;
  [[nodiscard]] double progress_marker() const override;
};

class HopperEnv final : public PlanarEnv {
 public:
  HopperEnv();
  [[nodiscard]] bool is_healthy() const override;
  [[nodiscard]] LocomotionTerms terms(double before, const VectorD& ctrl) const override;
};

// Walker2d-v4: planar biped, 6 actuators, 17 observations.
class Walker2dEnv final : public PlanarEnv {
 public:
  Walker2dEnv();
  [[nodiscard]] bool is_healthy() const override;
  [[nodiscard]] LocomotionTerms terms(double before, const VectorD& ctrl) const override;
};

// HalfCheetah-v4: planar cheetah, 6 actuators, 17 observations, no termination.
class HalfCheetahEnv final : public LocomotionEnv {
 public:
  HalfCheetahEnv();
  void observe(std::span<double> obs) const override;
  [[nodiscard]] double progress_marker() const override;
  [[nodiscard]] bool is_healthy() const override { return true; }
  [[nodiscard]] LocomotionTerms terms(double before, const VectorD& ctrl) const override;
};

// Ant-v4: quadruped, 8 actuators, 27 observations (no contact forces).
class AntEnv final : public LocomotionEnv {
 public:
  AntEnv();
  void observe(std::span<double> obs) const override;
  [[nodiscard]] double progress_marker() const override;
  [[nodiscard]] bool is_healthy() const override;
  [[nodiscard]] LocomotionTerms terms(double before, const VectorD& ctrl) const override;

 private:
  int torso_ = -1;
};

// Humanoid-v4: 17 actuators, 376 observations.
class HumanoidEnv final : public LocomotionEnv {
 public:
  HumanoidEnv();
  void observe(std::span<double> obs) const override;
  [[nodiscard]] double progress_marker() const override;
  [[nodiscard]] bool is_healthy() const override;
  [[nodiscard]] LocomotionTerms terms(double before, const VectorD& ctrl) const override;
};

// The locomotion task of a Gymnasium v4 id, or null if the id is not one.
std::unique_ptr<MujocoEnv> make_locomotion(const std::string& id);
// The ids make_locomotion knows.
const std::vector<std::string>& locomotion_ids();

}  // namespace posa::env
