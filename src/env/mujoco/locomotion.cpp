#include "posa/env/mujoco/locomotion.hpp"

#include <algorithm>
#include <cmath>

#include "posa/core/error.hpp"

// Task definitions follow Gymnasium's MuJoCo v4 environments (reward
// weights, health ranges, observation layout, reset noise), as tabulated
// in docs/ENVIRONMENTS.md; the options (locomotion_options.hpp) change
// weights, ranges, frame skip and model.

namespace posa::env {
namespace {

double squared_norm(const VectorD& v) {
  return v.squaredNorm();
}

void copy(const mjtNum* src, int n, std::span<double>::iterator& out) {
  out = std::copy(src, src + n, out);
}

// src[0, n) without [skip, skip + count).
void copy_without(const mjtNum* src, int n, int skip, int count, std::span<double>::iterator& out) {
  copy(src, skip, out);
  copy(src + skip + count, n - skip - count, out);
}

void copy_clipped(const mjtNum* src, int n, double bound, std::span<double>::iterator& out) {
  for (int i = 0; i < n; ++i) *out++ = std::clamp(src[i], -bound, bound);
}

bool inside(double v, const Range& r) {
  return r.lo < v && v < r.hi;
}

bool inside_closed(double v, const Range& r) {
  return r.lo <= v && v <= r.hi;
}

std::string in_model(const MujocoEnv& env) {
  return env.id() + ": model " + env.model_xml();
}

// The id of the named object of the model; an Error naming it if absent.
int named(const MujocoEnv& env, mjtObj type, const std::string& kind, const char* name) {
  const int id = mj_name2id(env.model(), type, name);
  POSA_REQUIRE(id >= 0, in_model(env) + " has no " + kind + " named '" + name + "'");
  return id;
}

// The qpos address of the named joint, which must be of `type`.
int joint_qpos(const MujocoEnv& env, const char* name, mjtJoint type) {
  const int j = named(env, mjOBJ_JOINT, "joint", name);
  const char* type_name = type == mjJNT_SLIDE ? "slide" : "hinge";
  POSA_REQUIRE(env.model()->jnt_type[j] == type,
               in_model(env) + ": joint '" + name + "' must be a " + type_name + " joint");
  return env.model()->jnt_qposadr[j];
}

// The qpos address of the free joint of `body`, its first joint.
int free_joint_qpos(const MujocoEnv& env, int body, const char* name) {
  const mjModel* m = env.model();
  const int j = m->body_jntadr[body];
  POSA_REQUIRE(m->body_jntnum[body] >= 1 && m->jnt_type[j] == mjJNT_FREE,
               in_model(env) + ": body '" + name + "' must have a free joint");
  return m->jnt_qposadr[j];
}

MujocoTaskSpec task_spec(const std::string& id, const LocomotionOptions& o, bool gaussian_qvel,
                         bool contact_forces) {
  return {.id = id,
          .model_path = resolve_model_file(id, o.xml_file, locomotion_model_file(id)),
          .frame_skip = o.frame_skip,
          .reset_noise = o.reset_noise_scale,
          .gaussian_qvel_noise = gaussian_qvel,
          .horizon = 1000,
          .needs_contact_forces = contact_forces};
}

}  // namespace

// --- every task ----------------------------------------------------------------

LocomotionEnv::LocomotionEnv(MujocoTaskSpec spec, LocomotionOptions options)
    : MujocoEnv(std::move(spec)), options_(std::move(options)) {
  POSA_REQUIRE(model()->nu > 0, in_model(*this) + " has no actuators");
}

LocomotionTerms LocomotionEnv::terms(double before, const VectorD& ctrl) const {
  const LocomotionOptions& o = options_;
  const bool paid = o.terminate_when_unhealthy || is_healthy();
  return {o.forward_reward_weight * velocity(before), paid ? o.healthy_reward : 0.0,
          o.ctrl_cost_weight * squared_norm(ctrl), contact_cost()};
}

StepResult LocomotionEnv::evaluate(double before, const VectorD& ctrl) const {
  const LocomotionTerms t = terms(before, ctrl);
  StepResult r;
  r.reward = t.forward + t.healthy - t.control - t.contact;
  r.terminated = options_.terminate_when_unhealthy && !is_healthy();
  return r;
}

// --- planar tasks --------------------------------------------------------------

PlanarEnv::PlanarEnv(MujocoTaskSpec spec, LocomotionOptions options, bool clip_velocity)
    : LocomotionEnv(std::move(spec), std::move(options)),
      x_(joint_qpos(*this, "rootx", mjJNT_SLIDE)),
      z_(joint_qpos(*this, "rootz", mjJNT_SLIDE)),
      angle_(joint_qpos(*this, "rooty", mjJNT_HINGE)),
      clip_velocity_(clip_velocity) {}

void PlanarEnv::observe(std::span<double> obs) const {
  auto out = obs.begin();
  copy_without(data()->qpos, model()->nq, x_, 1, out);
  if (clip_velocity_) {
    copy_clipped(data()->qvel, model()->nv, 10.0, out);
  } else {
    copy(data()->qvel, model()->nv, out);
  }
}

bool PlanarEnv::state_inside(const Range& r) const {
  for (int i = 0; i < model()->nq; ++i)
    if (i != x_ && i != z_ && !inside(data()->qpos[i], r)) return false;
  for (int i = 0; i < model()->nv; ++i)
    if (!inside(data()->qvel[i], r)) return false;
  return true;
}

HopperEnv::HopperEnv(const LocomotionOptions& options)
    : PlanarEnv(task_spec("Hopper-v4", options, false, false), options, true) {}

bool HopperEnv::is_healthy() const {
  const LocomotionOptions& o = options();
  return state_inside(o.healthy_state_range) && inside(height(), o.healthy_z_range) &&
         inside(angle(), o.healthy_angle_range);
}

Walker2dEnv::Walker2dEnv(const LocomotionOptions& options)
    : PlanarEnv(task_spec("Walker2d-v4", options, false, false), options, true) {}

bool Walker2dEnv::is_healthy() const {
  const LocomotionOptions& o = options();
  return inside(height(), o.healthy_z_range) && inside(angle(), o.healthy_angle_range);
}

HalfCheetahEnv::HalfCheetahEnv(const LocomotionOptions& options)
    : PlanarEnv(task_spec("HalfCheetah-v4", options, true, false), options, false) {}

// --- tasks on a free root ------------------------------------------------------

FreeRootEnv::FreeRootEnv(MujocoTaskSpec spec, LocomotionOptions options)
    : LocomotionEnv(std::move(spec), std::move(options)),
      torso_(named(*this, mjOBJ_BODY, "body", "torso")),
      root_(free_joint_qpos(*this, torso_, "torso")) {}

void FreeRootEnv::observe_joints(std::span<double>::iterator& out) const {
  copy_without(data()->qpos, model()->nq, root_, 2, out);
  copy(data()->qvel, model()->nv, out);
}

AntEnv::AntEnv(const LocomotionOptions& options)
    : FreeRootEnv(task_spec("Ant-v4", options, true, options.contact_cost_weight > 0.0), options) {}

void AntEnv::observe(std::span<double> obs) const {
  auto out = obs.begin();
  observe_joints(out);
}

// The torso body's frame position, as the benchmark reads it after the
// step (from the last simulator step's kinematics).
double AntEnv::progress_marker() const {
  return data()->xpos[3 * torso()];
}

bool AntEnv::is_healthy() const {
  for (int i = 0; i < model()->nq; ++i)
    if (!std::isfinite(data()->qpos[i])) return false;
  for (int i = 0; i < model()->nv; ++i)
    if (!std::isfinite(data()->qvel[i])) return false;
  return inside_closed(height(), options().healthy_z_range);
}

double AntEnv::contact_cost() const {
  const double w = options().contact_cost_weight;
  if (w == 0.0) return 0.0;
  double sum = 0.0;
  for (int i = 0; i < 6 * model()->nbody; ++i) {
    const double f = std::clamp(data()->cfrc_ext[i], -1.0, 1.0);
    sum += f * f;
  }
  return w * sum;
}

HumanoidEnv::HumanoidEnv(const LocomotionOptions& options)
    : FreeRootEnv(task_spec("Humanoid-v4", options, false, true), options) {}

Index HumanoidEnv::obs_dim() const {
  const mjModel* m = model();
  return (m->nq - 2) + m->nv + 10 * m->nbody + 6 * m->nbody + m->nv + 6 * m->nbody;
}

void HumanoidEnv::observe(std::span<double> obs) const {
  const mjModel* m = model();
  const mjData* d = data();
  auto out = obs.begin();
  observe_joints(out);
  copy(d->cinert, 10 * m->nbody, out);
  copy(d->cvel, 6 * m->nbody, out);
  copy(d->qfrc_actuator, m->nv, out);
  copy(d->cfrc_ext, 6 * m->nbody, out);
}

// x of the mass centre (body inertial frames weighted by mass).
double HumanoidEnv::progress_marker() const {
  const mjModel* m = model();
  double moment = 0.0;
  double mass = 0.0;
  for (int b = 0; b < m->nbody; ++b) {
    moment += m->body_mass[b] * data()->xipos[3 * b];
    mass += m->body_mass[b];
  }
  return moment / mass;
}

bool HumanoidEnv::is_healthy() const {
  return inside(height(), options().healthy_z_range);
}

double HumanoidEnv::contact_cost() const {
  const double w = options().contact_cost_weight;
  if (w == 0.0) return 0.0;
  double sum = 0.0;
  for (int i = 0; i < 6 * model()->nbody; ++i) sum += data()->cfrc_ext[i] * data()->cfrc_ext[i];
  return std::min(w * sum, 10.0);
}

// --- construction ------------------------------------------------------------

const std::vector<std::string>& locomotion_ids() {
  static const std::vector<std::string> ids{"Hopper-v4", "Walker2d-v4", "HalfCheetah-v4", "Ant-v4",
                                            "Humanoid-v4"};
  return ids;
}

std::unique_ptr<MujocoEnv> make_locomotion(const std::string& id, const EnvArgs& args) {
  if (std::find(locomotion_ids().begin(), locomotion_ids().end(), id) == locomotion_ids().end())
    return nullptr;
  const LocomotionOptions o = parse_locomotion_options(id, args);
  if (id == "Hopper-v4") return std::make_unique<HopperEnv>(o);
  if (id == "Walker2d-v4") return std::make_unique<Walker2dEnv>(o);
  if (id == "HalfCheetah-v4") return std::make_unique<HalfCheetahEnv>(o);
  if (id == "Ant-v4") return std::make_unique<AntEnv>(o);
  return std::make_unique<HumanoidEnv>(o);
}

}  // namespace posa::env
