#pragma once
// The Gymnasium v4 locomotion tasks (docs/ENVIRONMENTS.md, "MuJoCo tasks"):
// observation, reward, termination and reset of each, on posa's models or a
// user's (xml_file), with Gymnasium v5's options (locomotion_options.hpp).
//
// The parts of the model a task reads are found by name: the root joints
// rootx (slide), rootz (slide) and rooty (hinge) of the planar tasks, the
// body torso with a free joint of Ant and Humanoid. A model without them
// is an Error naming the task, the file and the part. Observation sizes
// follow from the model.

#include <memory>

#include "posa/env/mujoco/locomotion_options.hpp"
#include "posa/env/mujoco/mujoco_env.hpp"

namespace posa::env {

// Reward terms of the last step, for tests and logging.
struct LocomotionTerms {
  double forward = 0.0;  // forward_reward_weight * forward velocity
  double healthy = 0.0;  // healthy_reward, or 0 (see LocomotionEnv::terms)
  double control = 0.0;  // ctrl_cost_weight * |u|^2, subtracted
  double contact = 0.0;  // the task's contact cost, subtracted (0 unless weighted)
};

class LocomotionEnv : public MujocoEnv {
 public:
  LocomotionEnv(MujocoTaskSpec spec, LocomotionOptions options);
  [[nodiscard]] const LocomotionOptions& options() const { return options_; }
  [[nodiscard]] virtual bool is_healthy() const = 0;
  // The healthy reward is paid on every step while terminate_when_unhealthy
  // (the terminal step included, as in v4), else only on healthy steps.
  // Out of line: each term is rounded before the terms are added, as they
  // always were (an inlined, fused multiply-add could change the reward's
  // last bit).
  [[nodiscard, gnu::noinline]] LocomotionTerms terms(double before, const VectorD& ctrl) const;
  // reward = forward + healthy - control - contact; terminated when
  // unhealthy and terminate_when_unhealthy.
  StepResult evaluate(double before, const VectorD& ctrl) const override;

 protected:
  // The cost of the contact forces of the last step (0: none).
  [[nodiscard]] virtual double contact_cost() const { return 0.0; }

 private:
  LocomotionOptions options_;
};

// A robot moving in the x-z plane on the root joints rootx, rootz, rooty
// (Hopper, Walker2d, HalfCheetah): observations are qpos without rootx,
// then qvel (clipped to [-10, 10] where the task says); progress is rootx.
// obs = nq - 1 + nv.
class PlanarEnv : public LocomotionEnv {
 public:
  PlanarEnv(MujocoTaskSpec spec, LocomotionOptions options, bool clip_velocity);
  [[nodiscard]] Index obs_dim() const override { return model()->nq - 1 + model()->nv; }
  void observe(std::span<double> obs) const override;
  [[nodiscard]] double progress_marker() const override { return data()->qpos[x_]; }

 protected:
  [[nodiscard]] double height() const { return data()->qpos[z_]; }
  [[nodiscard]] double angle() const { return data()->qpos[angle_]; }
  // qpos but rootx and rootz, and qvel, all inside `r` (open interval).
  [[nodiscard]] bool state_inside(const Range& r) const;

 private:
  int x_ = 0, z_ = 0, angle_ = 0;  // qpos addresses of rootx, rootz, rooty
  bool clip_velocity_ = false;
};

// Hopper-v4: planar hopper, 3 actuators, 11 observations on posa's model.
// Healthy: height in healthy_z_range, angle in healthy_angle_range, the
// state in healthy_state_range (all open intervals).
class HopperEnv final : public PlanarEnv {
 public:
  explicit HopperEnv(const LocomotionOptions& options = default_locomotion_options("Hopper-v4"));
  [[nodiscard]] bool is_healthy() const override;
};

// Walker2d-v4: planar biped, 6 actuators, 17 observations. Healthy: height
// in healthy_z_range, angle in healthy_angle_range (open intervals).
class Walker2dEnv final : public PlanarEnv {
 public:
  explicit Walker2dEnv(
      const LocomotionOptions& options = default_locomotion_options("Walker2d-v4"));
  [[nodiscard]] bool is_healthy() const override;
};

// HalfCheetah-v4: planar cheetah, 6 actuators, 17 observations (velocities
// not clipped), no healthy reward, no termination.
class HalfCheetahEnv final : public PlanarEnv {
 public:
  explicit HalfCheetahEnv(
      const LocomotionOptions& options = default_locomotion_options("HalfCheetah-v4"));
  [[nodiscard]] bool is_healthy() const override { return true; }
};

// A robot whose root is the free joint of its body torso (Ant, Humanoid):
// observations start with qpos without the free joint's x and y.
class FreeRootEnv : public LocomotionEnv {
 public:
  FreeRootEnv(MujocoTaskSpec spec, LocomotionOptions options);

 protected:
  [[nodiscard]] int torso() const { return torso_; }
  [[nodiscard]] double height() const { return data()->qpos[root_ + 2]; }
  // Writes qpos without x and y, then qvel.
  void observe_joints(std::span<double>::iterator& out) const;

 private:
  int torso_ = -1;  // body id
  int root_ = 0;    // qpos address of the free joint
};

// Ant-v4: quadruped, 8 actuators, 27 observations (no contact forces):
// obs = nq - 2 + nv. Progress: the torso frame's x. Healthy: a finite state
// and height in healthy_z_range (closed). Contact cost (contact_cost_weight
// > 0): weight * sum of clip(cfrc_ext, -1, 1)^2, Gymnasium's Ant term.
class AntEnv final : public FreeRootEnv {
 public:
  explicit AntEnv(const LocomotionOptions& options = default_locomotion_options("Ant-v4"));
  [[nodiscard]] Index obs_dim() const override { return model()->nq - 2 + model()->nv; }
  void observe(std::span<double> obs) const override;
  [[nodiscard]] double progress_marker() const override;
  [[nodiscard]] bool is_healthy() const override;

 protected:
  [[nodiscard]] double contact_cost() const override;
};

// Humanoid-v4: 17 actuators, 376 observations on posa's model: qpos without
// x, y; qvel; cinert, cvel, qfrc_actuator, cfrc_ext of every body:
// obs = (nq - 2) + nv + 22 nbody + nv. Progress: x of the mass centre.
// Healthy: height in healthy_z_range (open). Contact cost
// (contact_cost_weight > 0): min(weight * sum of cfrc_ext^2, 10), Gymnasium's
// Humanoid term.
class HumanoidEnv final : public FreeRootEnv {
 public:
  explicit HumanoidEnv(
      const LocomotionOptions& options = default_locomotion_options("Humanoid-v4"));
  [[nodiscard]] Index obs_dim() const override;
  void observe(std::span<double> obs) const override;
  [[nodiscard]] double progress_marker() const override;
  [[nodiscard]] bool is_healthy() const override;

 protected:
  [[nodiscard]] double contact_cost() const override;
};

// The locomotion task of a Gymnasium v4 id with options `args`
// (parse_locomotion_options), or null if the id is not one.
std::unique_ptr<MujocoEnv> make_locomotion(const std::string& id, const EnvArgs& args = {});
// The ids make_locomotion knows.
const std::vector<std::string>& locomotion_ids();

}  // namespace posa::env
