#pragma once
// The MuJoCo task base: loads an MJCF model (shared, read-only, between all
// environments of a task), applies clipped controls for `frame_skip`
// simulator steps, resets with noise, and leaves observation (and its size),
// reward and termination to the task.

#include <mujoco/mujoco.h>

#include <memory>
#include <string>

#include "posa/core/rng.hpp"
#include "posa/env/env.hpp"

namespace posa::env {

// The directory holding posa's MJCF files: $POSA_MODEL_DIR if set, else
// share/posa/models beside the running executable's bin/ directory (where
// the build tree and an installed posa both have them; a relocated
// installation still finds its own), else, for a program of a user's own
// that links an installed posa, that installation's (the package's
// posa_package_models.cpp, compiled into the program, tells it where its
// prefix is, however it was chosen: cmake --install --prefix, a moved
// prefix, the .deb), else the directory the build was configured to
// install to.
std::string model_dir();
// For posa_package_models.cpp: the models of the installation a program
// was built against.
void set_package_model_dir(const char* dir);
// Loads (once per path and process) and returns a compiled model; an Error
// carrying MuJoCo's message (on one line) if the file cannot be loaded.
std::shared_ptr<const mjModel> load_model(const std::string& path);
// The MJCF file task `task` loads: posa's `own_file` in model_dir() when
// `xml_file` is empty; else `xml_file` where it exists (an absolute path, or
// one relative to the working directory: returned absolute), else, for a
// bare file name, that file in model_dir(). An Error naming the task and
// the file when there is no such file.
std::string resolve_model_file(const std::string& task, const std::string& xml_file,
                               const std::string& own_file);

struct MujocoTaskSpec {
  std::string id;
  std::string model_path;  // the MJCF file (resolve_model_file)
  int frame_skip = 1;
  double reset_noise = 0.0;
  bool gaussian_qvel_noise = false;  // qvel += c N(0,1) instead of U(-c, c)
  int horizon = 1000;
  // Whether the task reads contact or actuator forces (cfrc_ext, cacc),
  // which only mj_rnePostConstraint fills; it costs ~10% of a step.
  bool needs_contact_forces = false;
};

class MujocoEnv : public Env {
 public:
  explicit MujocoEnv(MujocoTaskSpec spec);
  ~MujocoEnv() override;
  MujocoEnv(const MujocoEnv&) = delete;
  MujocoEnv& operator=(const MujocoEnv&) = delete;

  [[nodiscard]] std::string id() const override { return spec_.id; }
  [[nodiscard]] Index act_dim() const override { return model_->nu; }
  [[nodiscard]] const VectorD& action_low() const override { return low_; }
  [[nodiscard]] const VectorD& action_high() const override { return high_; }
  [[nodiscard]] int horizon() const override { return spec_.horizon; }
  [[nodiscard]] std::string model_xml() const override { return spec_.model_path; }
  [[nodiscard]] std::vector<RenderView> render_views() override {
    return {{model_.get(), data_, dt()}};
  }
  void reset(std::uint64_t seed, std::span<double> obs) override;
  StepResult step(std::span<const double> action, std::span<double> obs) override;
  [[nodiscard]] int elapsed_steps() const override { return steps_; }
  void save_state(io::ByteWriter& out) const override;
  void load_state(io::ByteReader& in) override;

  [[nodiscard]] const mjModel* model() const { return model_.get(); }
  [[nodiscard]] mjData* data() { return data_; }
  [[nodiscard]] const mjData* data() const { return data_; }
  // Environment step duration: frame_skip * timestep.
  [[nodiscard]] double dt() const { return spec_.frame_skip * model_->opt.timestep; }
  [[nodiscard]] int frame_skip() const { return spec_.frame_skip; }
  // The clipped control of the last step.
  [[nodiscard]] const VectorD& last_control() const { return ctrl_; }

  // Places the simulator in (qpos, qvel) and recomputes derived quantities
  // (tests use it to put the robot where a termination must fire).
  void set_state(const Eigen::Ref<const VectorD>& qpos, const Eigen::Ref<const VectorD>& qvel);

  // Task parts, public so that tests can recompute them from the simulator.
  virtual void observe(std::span<double> obs) const = 0;
  // Reward and termination of the step just simulated; `before` holds what
  // progress_marker() returned before the step.
  virtual StepResult evaluate(double before, const VectorD& ctrl) const = 0;
  // The quantity whose change per dt is the forward velocity.
  [[nodiscard]] virtual double progress_marker() const = 0;

 protected:
  // Forward velocity from a marker taken before the step.
  [[nodiscard]] double velocity(double before) const { return (progress_marker() - before) / dt(); }

 private:
  MujocoTaskSpec spec_;
  std::shared_ptr<const mjModel> model_;
  mjData* data_ = nullptr;
  VectorD low_, high_, ctrl_;
  Rng rng_;
  int steps_ = 0;
};

}  // namespace posa::env
