#pragma once
// A Python object with Gymnasium's Env methods as a posa environment, so
// that posa's trainer trains it: reset(seed=...) -> (obs, info),
// step(action) -> (obs, reward, terminated, truncated, info),
// observation_space.shape, action_space.shape/low/high. Every call holds
// the GIL (the trainer's threads take turns). Checkpoints pickle the object
// (a run of an object that cannot be pickled trains, but cannot resume).

#include "bindings.hpp"
#include "posa/env/env.hpp"

namespace posa::python {

class PythonEnv final : public env::Env {
 public:
  explicit PythonEnv(py::object env);  // with the GIL held
  ~PythonEnv() override;
  PythonEnv(const PythonEnv&) = delete;
  PythonEnv& operator=(const PythonEnv&) = delete;

  [[nodiscard]] std::string id() const override { return id_; }
  [[nodiscard]] Index obs_dim() const override { return obs_dim_; }
  [[nodiscard]] Index act_dim() const override { return low_.size(); }
  [[nodiscard]] const VectorD& action_low() const override { return low_; }
  [[nodiscard]] const VectorD& action_high() const override { return high_; }
  [[nodiscard]] int horizon() const override { return horizon_; }
  void reset(std::uint64_t seed, std::span<double> obs) override;
  env::StepResult step(std::span<const double> action, std::span<double> obs) override;
  [[nodiscard]] int elapsed_steps() const override { return steps_; }
  void save_state(io::ByteWriter& out) const override;
  void load_state(io::ByteReader& in) override;

 private:
  void copy_observation(const py::handle& value, std::span<double> obs) const;
  // step()'s reward as a number and its flags as bools; an Error naming
  // the value's type otherwise (not pybind11's cast error).
  double number_of(const py::handle& value, const char* what) const;
  bool flag_of(const py::handle& value, const char* what) const;

  py::object env_;
  std::string id_;
  Index obs_dim_ = 0;
  VectorD low_, high_;
  int horizon_ = 0;
  int steps_ = 0;
};

// A factory of PythonEnvs from a Python callable returning environments.
env::EnvFactory python_env_factory(py::object make);

}  // namespace posa::python
