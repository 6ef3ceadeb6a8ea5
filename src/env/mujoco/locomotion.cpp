#include "posa/env/mujoco/locomotion.hpp"

#include <algorithm>
#include <cmath>

#include "posa/core/error.hpp"

// Task definitions follow Gymnasium's MuJoCo v4 environments (reward
// weights, health ranges, observation layout, reset noise), as tabulated
// in docs/ENVIRONMENTS.md. With terminate_when_unhealthy (the v4 default) the
// healthy reward is paid on every step, the terminal one included.

namespace posa::env {
namespace {

double squared_norm(const VectorD& v) {
  return v.squaredNorm();
}

void copy(const mjtNum* src, int n, std::span<double>::iterator& out) {
  out = std::copy(src, src + n, out);
}

void copy_clipped(const mjtNum* src, int n, double bound, std::span<double>::iterator& out) {
  for (int i = 0; i < n; ++i) *out++ = std::clamp(src[i], -bound, bound);
}

bool inside(double v, double lo, double hi) {
  return lo < v && v < hi;
}

}  // namespace

StepResult LocomotionEnv::evaluate(double before, const VectorD& ctrl) const {
  const LocomotionTerms t = terms(before, ctrl);
  StepResult r;
  r.reward = t.forward + t.healthy - t.control;
  r.terminated = !is_healthy();
  return r;
}

// --- Hopper-v4 -------------------------------------------------------------

void PlanarEnv::observe(std::span<double> obs) const {
  auto out = obs.begin();
  copy(data()->qpos + 1, model()->nq - 1, out);
  copy_clipped(data()->qvel, model()->nv, 10.0, out);
}

double PlanarEnv::progress_marker() const {
  return data()->qpos[0];
}

HopperEnv::HopperEnv() : PlanarEnv({"Hopper-v4", "hopper.xml", 4, 5e-3, false, 11, 1000}) {}

bool HopperEnv::is_healthy() const {
  const mjtNum* q = data()->qpos;
  for (int i = 2; i < model()->nq; ++i)
    if (!inside(q[i], -100.0, 100.0)) return false;
  for (int i = 0; i < model()->nv; ++i)
    if (!inside(data()->qvel[i], -100.0, 100.0)) return false;
  return q[1] > 0.7 && inside(q[2], -0.2, 0.2);
}

LocomotionTerms HopperEnv::terms(double before, const VectorD& ctrl) const {
  return {velocity(before), 1.0, 1e-3 * squared_norm(ctrl)};
}

// --- Walker2d-v4 -----------------------------------------------------------

Walker2dEnv::Walker2dEnv() : PlanarEnv({"Walker2d-v4", "walker2d.xml", 4, 5e-3, false, 17, 1000}) {}

bool Walker2dEnv::is_healthy() const {
  const mjtNum* q = data()->qpos;
  return inside(q[1], 0.8, 2.0) && inside(q[2], -1.0, 1.0);
}

LocomotionTerms Walker2dEnv::terms(double before, const VectorD& ctrl) const {
  return {velocity(before), 1.0, 1e-3 * squared_norm(ctrl)};
}

// --- HalfCheetah-v4 --------------------------------------------------------

HalfCheetahEnv::HalfCheetahEnv()
    : LocomotionEnv({"HalfCheetah-v4", "half_cheetah.xml", 5, 0.1, true, 17, 1000}) {}

void HalfCheetahEnv::observe(std::span<double> obs) const {
  auto out = obs.begin();
  copy(data()->qpos + 1, model()->nq - 1, out);
  copy(data()->qvel, model()->nv, out);
}

double HalfCheetahEnv::progress_marker() const {
  return data()->qpos[0];
}

LocomotionTerms HalfCheetahEnv::terms(double before, const VectorD& ctrl) const {
  return {velocity(before), 0.0, 0.1 * squared_norm(ctrl)};
}

// --- Ant-v4 ----------------------------------------------------------------

AntEnv::AntEnv() : LocomotionEnv({"Ant-v4", "ant.xml", 5, 0.1, true, 27, 1000}) {
  torso_ = mj_name2id(model(), mjOBJ_BODY, "torso");
  POSA_REQUIRE(torso_ >= 0, "Ant-v4: the model has no body named 'torso'");
}

void AntEnv::observe(std::span<double> obs) const {
  auto out = obs.begin();
  copy(data()->qpos + 2, model()->nq - 2, out);
  copy(data()->qvel, model()->nv, out);
}

// The torso body's frame position, as the benchmark reads it after the
// step (from the last simulator step's kinematics).
double AntEnv::progress_marker() const {
  return data()->xpos[3 * torso_];
}

bool AntEnv::is_healthy() const {
  for (int i = 0; i < model()->nq; ++i)
    if (!std::isfinite(data()->qpos[i])) return false;
  for (int i = 0; i < model()->nv; ++i)
    if (!std::isfinite(data()->qvel[i])) return false;
  const double z = data()->qpos[2];
  return 0.2 <= z && z <= 1.0;
}

LocomotionTerms AntEnv::terms(double before, const VectorD& ctrl) const {
  return {velocity(before), 1.0, 0.5 * squared_norm(ctrl)};
}

// --- Humanoid-v4 -----------------------------------------------------------

HumanoidEnv::HumanoidEnv()
    : LocomotionEnv({"Humanoid-v4", "humanoid.xml", 5, 1e-2, false, 376, 1000, true}) {
  const mjModel* m = model();
  const Index expected = (m->nq - 2) + m->nv + 10 * m->nbody + 6 * m->nbody + m->nv + 6 * m->nbody;
  POSA_REQUIRE(expected == obs_dim(), "Humanoid-v4: the model gives " + std::to_string(expected) +
                                          " observations, expected 376");
}

void HumanoidEnv::observe(std::span<double> obs) const {
  const mjModel* m = model();
  const mjData* d = data();
  auto out = obs.begin();
  copy(d->qpos + 2, m->nq - 2, out);
  copy(d->qvel, m->nv, out);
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
  return inside(data()->qpos[2], 1.0, 2.0);
}

LocomotionTerms HumanoidEnv::terms(double before, const VectorD& ctrl) const {
  return {1.25 * velocity(before), 5.0, 0.1 * squared_norm(ctrl)};
}

// --- construction ------------------------------------------------------------

const std::vector<std::string>& locomotion_ids() {
  static const std::vector<std::string> ids{"Hopper-v4", "Walker2d-v4", "HalfCheetah-v4", "Ant-v4",
                                            "Humanoid-v4"};
  return ids;
}

std::unique_ptr<MujocoEnv> make_locomotion(const std::string& id) {
  if (id == "Hopper-v4") return std::make_unique<HopperEnv>();
  if (id == "Walker2d-v4") return std::make_unique<Walker2dEnv>();
  if (id == "HalfCheetah-v4") return std::make_unique<HalfCheetahEnv>();
  if (id == "Ant-v4") return std::make_unique<AntEnv>();
  if (id == "Humanoid-v4") return std::make_unique<HumanoidEnv>();
  return nullptr;
}

}  // namespace posa::env
