// _posa.VecEnv: posa's C++ VecEnv (N environments on a thread pool) with
// numpy batches: observations (N, obs_dim) float64, actions (N, act_dim).
// Autoreset is same-step: an environment whose episode ended in a step is
// reset within it; obs holds the new episode's first observation and
// final_obs the last one of the episode that ended (NaN rows elsewhere).
// The GIL is released while the environments step.

#include "posa/env/vec_env.hpp"

#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include <chrono>
#include <limits>
#include <optional>

#include "bindings.hpp"
#include "posa/core/rng.hpp"

namespace posa::python {
namespace {

class PyVecEnv {
 public:
  PyVecEnv(const std::string& id, const py::dict& options, int num_envs, std::uint64_t seed,
           int threads)
      : factory_(with_value_errors([&] { return env::env_factory(id, task_options(options)); })),
        num_envs_(num_envs),
        threads_(threads) {
    if (num_envs < 1 || num_envs > env::kMaxEnvs)
      throw py::value_error("num_envs must be 1.." + std::to_string(env::kMaxEnvs) + ", got " +
                            std::to_string(num_envs) + " (each environment holds its own task)");
    if (threads < 1)
      throw py::value_error("threads must be at least 1, got " + std::to_string(threads));
    make(seed);
  }

  // A fresh episode everywhere; a seed restarts every environment's stream.
  py::array_t<double> reset(std::optional<std::uint64_t> seed) {
    if (seed) {
      make(*seed);
    } else {
      open().reset();
    }
    return rows(open().obs());
  }

  py::tuple step(const py::handle& actions) {
    env::VecEnv& v = open();
    const auto a = real_array(actions, "actions");
    if (a.ndim() != 2 || a.shape(0) != v.num_envs() || a.shape(1) != v.act_dim())
      throw py::value_error("actions have shape " + shape_text(a) + ", expected (" +
                            std::to_string(v.num_envs()) + ", " + std::to_string(v.act_dim()) +
                            ")");
    require_finite(a.data(), a.size(), "actions");
    // (N, m) row-major is the memory of an m x N column-major matrix.
    actions_ = Eigen::Map<const MatrixD>(a.data(), v.act_dim(), v.num_envs()).cast<Scalar>();
    {
      const py::gil_scoped_release unlocked;
      v.step(actions_);
    }
    return py::make_tuple(rows(v.obs()), rewards(v), flags(v.terminated()), flags(v.truncated()),
                          final_observations(v));
  }

  void close() { venv_.reset(); }
  [[nodiscard]] bool closed() const { return venv_ == nullptr; }
  env::VecEnv& open() const {
    if (!venv_) throw py::value_error("the vector environment is closed");
    return *venv_;
  }

 private:
  void make(std::uint64_t seed) {
    venv_ = std::make_unique<env::VecEnv>(factory_, num_envs_, threads_, seed);
    venv_->reset();
  }
  static py::array_t<double> rows(const MatrixD& columns) {
    py::array_t<double> out({columns.cols(), columns.rows()});
    std::copy(columns.data(), columns.data() + columns.size(), out.mutable_data());
    return out;
  }
  static py::array_t<double> rewards(const env::VecEnv& v) {
    py::array_t<double> out(v.num_envs());
    std::copy(v.rewards().data(), v.rewards().data() + v.num_envs(), out.mutable_data());
    return out;
  }
  static py::array_t<bool> flags(const std::vector<std::uint8_t>& f) {
    py::array_t<bool> out(static_cast<py::ssize_t>(f.size()));
    for (size_t i = 0; i < f.size(); ++i) out.mutable_data()[i] = f[i] != 0;
    return out;
  }
  static py::array_t<double> final_observations(const env::VecEnv& v) {
    py::array_t<double> out = rows(v.final_obs());
    double* data = out.mutable_data();
    for (int i = 0; i < v.num_envs(); ++i)
      if (v.terminated()[static_cast<size_t>(i)] == 0 && v.truncated()[static_cast<size_t>(i)] == 0)
        std::fill(data + i * v.obs_dim(), data + (i + 1) * v.obs_dim(),
                  std::numeric_limits<double>::quiet_NaN());
    return out;
  }

  env::EnvFactory factory_;
  int num_envs_, threads_;
  std::unique_ptr<env::VecEnv> venv_;
  Matrix actions_;
};

// Seconds for `steps` steps of a C++ VecEnv with uniform random actions
// drawn in C++: the reference rate of the stepping benchmark
// (python/bench/stepping.py).
double time_vec_env(const std::string& id, int num_envs, int threads, int steps,
                    std::uint64_t seed) {
  env::VecEnv v(with_value_errors([&] { return env::env_factory(id); }), num_envs, threads, seed);
  v.reset();
  Rng rng(seed, 0xBE);
  const VectorD& lo = v.env(0).action_low();
  const VectorD& hi = v.env(0).action_high();
  Matrix actions(v.act_dim(), num_envs);
  const py::gil_scoped_release unlocked;
  const auto start = std::chrono::steady_clock::now();
  for (int t = 0; t < steps; ++t) {
    for (Index j = 0; j < actions.cols(); ++j)
      for (Index i = 0; i < actions.rows(); ++i)
        actions(i, j) = static_cast<Scalar>(rng.uniform(lo[i], hi[i]));
    v.step(actions);
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

void bind_vec_env(py::module_& m) {
  m.def("time_vec_env", &time_vec_env, py::arg("id"), py::arg("num_envs"), py::arg("threads"),
        py::arg("steps"), py::arg("seed") = 0,
        "Seconds for `steps` C++ VecEnv steps with random actions drawn in C++.");
  py::class_<PyVecEnv>(m, "VecEnv", "posa's C++ VecEnv (see posa.make_vec).")
      .def(py::init<const std::string&, const py::dict&, int, std::uint64_t, int>(), py::arg("id"),
           py::arg("options"), py::arg("num_envs"), py::arg("seed"), py::arg("threads"))
      .def("reset", &PyVecEnv::reset, py::arg("seed") = py::none())
      .def("step", &PyVecEnv::step, py::arg("actions"),
           "(obs, rewards, terminated, truncated, final_obs), batched")
      .def("close", &PyVecEnv::close)
      .def_property_readonly("closed", &PyVecEnv::closed)
      .def_property_readonly("num_envs", [](const PyVecEnv& v) { return v.open().num_envs(); })
      .def_property_readonly("obs_dim", [](const PyVecEnv& v) { return v.open().obs_dim(); })
      .def_property_readonly("act_dim", [](const PyVecEnv& v) { return v.open().act_dim(); })
      .def_property_readonly("id", [](const PyVecEnv& v) { return v.open().env(0).id(); })
      .def_property_readonly("action_low",
                             [](const PyVecEnv& v) { return v.open().env(0).action_low(); })
      .def_property_readonly("action_high",
                             [](const PyVecEnv& v) { return v.open().env(0).action_high(); });
}

}  // namespace posa::python
