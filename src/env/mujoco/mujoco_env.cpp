#include "posa/env/mujoco/mujoco_env.hpp"

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"

namespace posa::env {

namespace {

// Set once, before main, by the program's own copy of the installed
// package's posa_package_models.cpp; empty otherwise.
std::string& package_model_dir() {
  static std::string dir;
  return dir;
}

}  // namespace

void set_package_model_dir(const char* dir) {
  package_model_dir() = dir;
}

std::string model_dir() {
  if (const char* dir = std::getenv("POSA_MODEL_DIR"); dir != nullptr && *dir != '\0') return dir;
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const std::filesystem::path beside =
        (exe.parent_path() / POSA_MODEL_DIR_FROM_BIN).lexically_normal();
    if (std::filesystem::is_directory(beside, ec)) return beside.string();
  }
  if (!package_model_dir().empty()) return package_model_dir();
  return POSA_INSTALLED_MODEL_DIR;
}

namespace {

// MuJoCo's message with its line breaks (and the spaces around them) as one space.
std::string one_line(const std::string& text) {
  std::string out;
  for (char c : text) {
    const bool space = c == '\n' || c == '\r' || c == ' ';
    if (!space || (!out.empty() && out.back() != ' ')) out += space ? ' ' : c;
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

}  // namespace

std::shared_ptr<const mjModel> load_model(const std::string& path) {
  static std::mutex mutex;
  static std::map<std::string, std::shared_ptr<const mjModel>> cache;
  std::lock_guard<std::mutex> lock(mutex);
  if (auto it = cache.find(path); it != cache.end()) return it->second;
  char error[1000] = "";
  mjModel* m = mj_loadXML(path.c_str(), nullptr, error, sizeof error);
  POSA_REQUIRE(m != nullptr, "cannot load MuJoCo model " + path + ": " + one_line(error));
  std::shared_ptr<const mjModel> model(
      m, [](const mjModel* p) { mj_deleteModel(const_cast<mjModel*>(p)); });
  cache[path] = model;
  return model;
}

MujocoEnv::MujocoEnv(MujocoTaskSpec spec)
    : spec_(std::move(spec)), model_(load_model(spec_.model_path)) {
  data_ = mj_makeData(model_.get());
  POSA_REQUIRE(data_ != nullptr, spec_.id + ": MuJoCo could not allocate its data");
  const int nu = model_->nu;
  low_.resize(nu);
  high_.resize(nu);
  ctrl_ = VectorD::Zero(nu);
  for (int j = 0; j < nu; ++j) {
    low_[j] = model_->actuator_ctrlrange[2 * j];
    high_[j] = model_->actuator_ctrlrange[2 * j + 1];
  }
}

MujocoEnv::~MujocoEnv() {
  mj_deleteData(data_);
}

void MujocoEnv::set_state(const Eigen::Ref<const VectorD>& qpos,
                          const Eigen::Ref<const VectorD>& qvel) {
  POSA_REQUIRE(qpos.size() == model_->nq && qvel.size() == model_->nv,
               spec_.id + ": state has the wrong size");
  Eigen::Map<VectorD>(data_->qpos, model_->nq) = qpos;
  Eigen::Map<VectorD>(data_->qvel, model_->nv) = qvel;
  mj_forward(model_.get(), data_);
}

void MujocoEnv::reset(std::uint64_t seed, std::span<double> obs) {
  rng_ = Rng(seed);
  mj_resetData(model_.get(), data_);
  const double c = spec_.reset_noise;
  // Written in place (no allocation: resets happen inside the step loop).
  for (int i = 0; i < model_->nq; ++i) data_->qpos[i] = model_->qpos0[i] + rng_.uniform(-c, c);
  for (int i = 0; i < model_->nv; ++i)
    data_->qvel[i] = spec_.gaussian_qvel_noise ? c * rng_.normal() : rng_.uniform(-c, c);
  mj_forward(model_.get(), data_);
  steps_ = 0;
  observe(obs);
}

StepResult MujocoEnv::step(std::span<const double> action, std::span<double> obs) {
  validate_and_clip(*this, action, {ctrl_.data(), static_cast<std::size_t>(ctrl_.size())});
  const double before = progress_marker();
  for (int j = 0; j < model_->nu; ++j) data_->ctrl[j] = ctrl_[j];
  for (int s = 0; s < spec_.frame_skip; ++s) mj_step(model_.get(), data_);
  // Contact forces (cfrc_ext) are only filled by this pass; tasks that
  // observe them (Humanoid) need it, the others skip its cost.
  if (spec_.needs_contact_forces) mj_rnePostConstraint(model_.get(), data_);
  ++steps_;
  StepResult r = evaluate(before, ctrl_);
  observe(obs);
  r.truncated = !r.terminated && steps_ >= spec_.horizon;
  return r;
}

}  // namespace posa::env

namespace posa::env {

// mjData's arrays all live in one buffer whose layout depends only on the
// model, so the buffer (with the simulation time) is the whole state,
// solver warm start and the kinematics of the last step included.
namespace {

// The bytes of mjData's buffer a resumed episode needs: MuJoCo 2.2 lays
// out first the state (qpos, qvel, act, qacc_warmstart, ctrl, applied
// forces, mocap, qacc, act_dot, userdata, sensordata), then the position
// stage's results (body poses, centres of mass, inertias, mass matrix),
// which a task reads before its next mj_step (the progress marker), then
// contacts, constraints, velocities and accelerations, which mj_step
// recomputes before they are read. So the bytes before `contact`. Not the
// whole buffer: its constraint arrays are megabytes per environment.
// (Checkpoints written before this rule saved the first mjModel::nbuffer
// bytes, which model-only assets such as textures lengthen, but which
// cover the same prefix for posa's models; they load the same way.)
std::size_t state_bytes(const mjData* d) {
  POSA_REQUIRE(static_cast<const void*>(d->qpos) == d->buffer &&
                   static_cast<const void*>(d->contact) > static_cast<const void*>(d->qM),
               "MuJoCo's mjData layout is not the one posa saves");
  return static_cast<std::size_t>(reinterpret_cast<const std::uint8_t*>(d->contact) -
                                  static_cast<const std::uint8_t*>(d->buffer));
}

}  // namespace

void MujocoEnv::save_state(io::ByteWriter& out) const {
  out.put_string(spec_.id);
  out.put<double>(data_->time);
  out.put<std::int32_t>(steps_);
  out.put_matrix(ctrl_);
  out.put_array(static_cast<const std::uint8_t*>(data_->buffer), state_bytes(data_));
}

void MujocoEnv::load_state(io::ByteReader& in) {
  const std::string id = in.get_string();
  POSA_REQUIRE(id == spec_.id, in.what() + ": saved state of " + id + ", expected " + spec_.id);
  const double time = in.get<double>();
  const auto steps = in.get<std::int32_t>();
  VectorD ctrl = in.get_matrix<double>(model_->nu, 1, "control");
  const std::vector<std::uint8_t> buffer = in.get_array<std::uint8_t>();
  POSA_REQUIRE(buffer.size() >= state_bytes(data_) &&
                   buffer.size() <= static_cast<std::size_t>(data_->nbuffer),
               in.what() + ": saved simulator state has the wrong size for " + spec_.id);
  std::memcpy(data_->buffer, buffer.data(), buffer.size());
  data_->time = time;
  steps_ = steps;
  ctrl_ = ctrl;
}

}  // namespace posa::env
