#pragma once
// Options of the MuJoCo locomotion tasks, under Gymnasium v5's names: each
// task takes those of its v5 counterpart that fit posa's v4 semantics
// (docs/ENVIRONMENTS.md, "MuJoCo tasks"). The defaults are the v4 task
// definitions, so a task without options is the task as it always was.
//
// Syntax: key=value; a range is lo:hi (e.g. healthy_z_range=0.7:inf), with
// inf and -inf for no bound; a flag is true or false (or 1, 0).

#include <limits>
#include <string>

#include "posa/env/registry.hpp"

namespace posa::env {

// An interval of values; whether its ends are included is the task's rule.
struct Range {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
};

struct LocomotionOptions {
  // The MJCF model; empty: posa's own (locomotion_model_file) in model_dir().
  std::string xml_file;
  int frame_skip = 1;                  // simulator steps per env step: dt = frame_skip * timestep
  double forward_reward_weight = 1.0;  // forward = weight * velocity
  double ctrl_cost_weight = 0.0;       // control cost = weight * |u|^2, u the clipped control
  double contact_cost_weight = 0.0;    // Ant, Humanoid (locomotion.hpp); 0: v4's reward
  double healthy_reward = 0.0;         // per step (while healthy, unless terminating)
  Range healthy_z_range;
  Range healthy_angle_range;  // Hopper, Walker2d: the torso angle
  Range healthy_state_range;  // Hopper: qpos without x and z, and qvel
  double reset_noise_scale = 0.0;
  bool terminate_when_unhealthy = true;
};

// The defaults of a locomotion id (an Error for another id):
//   option                    Hopper     Walker2d  HalfCheetah  Ant      Humanoid
//   frame_skip                4          4         5            5        5
//   forward_reward_weight     1          1         1            1        1.25
//   ctrl_cost_weight          1e-3       1e-3      0.1          0.5      0.1
//   contact_cost_weight       -          -         -            0        0
//   healthy_reward            1          1         -            1        5
//   healthy_z_range           0.7:inf    0.8:2     -            0.2:1    1:2
//   healthy_angle_range       -0.2:0.2   -1:1      -            -        -
//   healthy_state_range       -100:100   -         -            -        -
//   reset_noise_scale         5e-3       5e-3      0.1          0.1      1e-2
//   terminate_when_unhealthy  true       true      -            true     true
// ("-": the task does not take the option). Every task takes xml_file.
LocomotionOptions default_locomotion_options(const std::string& id);
// The defaults of `id` with `args` applied. An Error for an option the task
// does not take (listing those it takes) and for a bad value (naming the
// option and the value).
LocomotionOptions parse_locomotion_options(const std::string& id, const EnvArgs& args);
// The options `id` takes, with their defaults (for `posa envs`).
std::string locomotion_options_help(const std::string& id);
// posa's own model of `id`, a file name in model_dir() (e.g. hopper.xml).
std::string locomotion_model_file(const std::string& id);

}  // namespace posa::env
