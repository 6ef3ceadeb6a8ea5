// _posa.Env: one posa environment. The Python class posa.Env wraps it
// with Gymnasium's reset/step signatures, spaces and seeding.

#include <pybind11/stl.h>

#include <optional>

#include "bindings.hpp"

namespace posa::python {

std::string shape_text(const py::array& a) {
  std::string s;
  for (py::ssize_t i = 0; i < a.ndim(); ++i) {
    if (i > 0) s += ", ";
    s += std::to_string(a.shape(i));
  }
  return "(" + s + (a.ndim() == 1 ? ",)" : ")");
}

namespace {

class PyEnv {
  using Env = env::Env;

 public:
  PyEnv(const std::string& id, const py::dict& options)
      : env_(with_value_errors([&] { return env::make_env(id, task_options(options)); })),
        obs_(static_cast<size_t>(env_->obs_dim())) {}

  py::array_t<double> reset(std::uint64_t seed) {
    Env& e = open();
    e.reset(seed, obs_);
    running_ = true;
    return observation();
  }

  py::tuple step(const py::handle& action) {
    Env& e = open();
    if (!running_)
      throw py::value_error(e.id() + ": step() before reset(), or after the episode ended; " +
                            "call reset()");
    const auto a = real_array(action, "action");
    if (a.ndim() != 1 || a.shape(0) != e.act_dim())
      throw py::value_error(e.id() + ": action has shape " + shape_text(a) + ", expected (" +
                            std::to_string(e.act_dim()) + ",)");
    require_finite(a.data(), a.size(), "action");
    const env::StepResult r = e.step({a.data(), static_cast<size_t>(a.size())}, obs_);
    running_ = !(r.terminated || r.truncated);
    return py::make_tuple(observation(), r.reward, r.terminated, r.truncated);
  }

  void close() { env_.reset(); }
  [[nodiscard]] bool closed() const { return env_ == nullptr; }
  Env& open() const {
    if (!env_) throw py::value_error("the environment is closed");
    return *env_;
  }
  [[nodiscard]] std::optional<std::vector<std::vector<int>>> true_partition() const {
    const auto p = open().true_partition();
    if (!p) return std::nullopt;
    return p->blocks();
  }

 private:
  py::array_t<double> observation() const {
    py::array_t<double> out(static_cast<py::ssize_t>(obs_.size()));
    std::copy(obs_.begin(), obs_.end(), out.mutable_data());
    return out;
  }

  std::unique_ptr<Env> env_;
  std::vector<double> obs_;
  bool running_ = false;
};

py::array_t<double> vector_array(const VectorD& v) {
  py::array_t<double> out(v.size());
  std::copy(v.data(), v.data() + v.size(), out.mutable_data());
  return out;
}

}  // namespace

void bind_env(py::module_& m) {
  py::class_<PyEnv>(m, "Env", "One posa environment (see posa.make for the Gymnasium-style class).")
      .def(py::init<const std::string&, const py::dict&>(), py::arg("id"), py::arg("options"))
      .def("reset", &PyEnv::reset, py::arg("seed"),
           "Starts an episode whose every random draw comes from seed; returns the observation.")
      .def("step", &PyEnv::step, py::arg("action"),
           "Steps with action (act_dim,): (obs, reward, terminated, truncated).")
      .def("close", &PyEnv::close)
      .def_property_readonly("closed", &PyEnv::closed)
      .def_property_readonly("id", [](const PyEnv& e) { return e.open().id(); })
      .def_property_readonly("obs_dim", [](const PyEnv& e) { return e.open().obs_dim(); })
      .def_property_readonly("act_dim", [](const PyEnv& e) { return e.open().act_dim(); })
      .def_property_readonly("horizon", [](const PyEnv& e) { return e.open().horizon(); })
      .def_property_readonly("elapsed_steps",
                             [](const PyEnv& e) { return e.open().elapsed_steps(); })
      .def_property_readonly("action_low",
                             [](const PyEnv& e) { return vector_array(e.open().action_low()); })
      .def_property_readonly("action_high",
                             [](const PyEnv& e) { return vector_array(e.open().action_high()); })
      .def_property_readonly("default_discount",
                             [](const PyEnv& e) { return e.open().default_discount(); })
      .def_property_readonly("true_partition", &PyEnv::true_partition);
}

}  // namespace posa::python
