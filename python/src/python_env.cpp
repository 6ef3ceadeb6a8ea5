#include "python_env.hpp"

#include <climits>

#include "posa/io/bytes.hpp"

namespace posa::python {
namespace {

Index flat_size(const py::handle& space, const std::string& what) {
  if (!py::hasattr(space, "shape")) throw Error(what + " has no shape");
  Index n = 1;
  for (const auto& d : space.attr("shape")) n *= d.cast<Index>();
  return n;
}

VectorD bound(const py::handle& space, const char* name, Index n, const std::string& what) {
  const auto a =
      py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(space.attr(name));
  if (!a || a.size() != n)
    throw Error(what + "." + name + " does not have " + std::to_string(n) + " values");
  return Eigen::Map<const VectorD>(a.data(), n);
}

// Gymnasium's time limit where the object has one (spec.max_episode_steps,
// or a horizon attribute); posa only reports it, the object truncates.
int horizon_of(const py::handle& env) {
  if (py::hasattr(env, "horizon")) return env.attr("horizon").cast<int>();
  if (py::hasattr(env, "spec") && !env.attr("spec").is_none() &&
      py::hasattr(env.attr("spec"), "max_episode_steps") &&
      !env.attr("spec").attr("max_episode_steps").is_none())
    return env.attr("spec").attr("max_episode_steps").cast<int>();
  return INT_MAX;
}

}  // namespace

PythonEnv::PythonEnv(py::object env) : env_(std::move(env)) {
  id_ = py::hasattr(env_, "id") ? std::string(py::str(env_.attr("id")))
                                : std::string(py::str(env_.attr("__class__").attr("__name__")));
  for (const char* method : {"reset", "step"})
    if (!py::hasattr(env_, method))
      throw Error("Python environment " + id_ + " has no " + method + "()");
  const py::object act = env_.attr("action_space");
  obs_dim_ = flat_size(env_.attr("observation_space"), id_ + ".observation_space");
  const Index m = flat_size(act, id_ + ".action_space");
  low_ = bound(act, "low", m, id_ + ".action_space");
  high_ = bound(act, "high", m, id_ + ".action_space");
  horizon_ = horizon_of(env_);
}

PythonEnv::~PythonEnv() {
  const py::gil_scoped_acquire gil;
  env_ = py::object();
}

void PythonEnv::copy_observation(const py::handle& value, std::span<double> obs) const {
  const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(value);
  if (!a || a.size() != obs_dim_)
    throw Error("Python environment " + id_ + " returned an observation of " +
                std::to_string(a ? a.size() : 0) + " values, its observation_space has " +
                std::to_string(obs_dim_));
  std::copy(a.data(), a.data() + obs_dim_, obs.begin());
}

void PythonEnv::reset(std::uint64_t seed, std::span<double> obs) {
  const py::gil_scoped_acquire gil;
  // Gymnasium seeds take non-negative integers; 63 bits keep them in int64.
  const py::tuple result = env_.attr("reset")(py::arg("seed") = seed >> 1);
  copy_observation(result[0], obs);
  steps_ = 0;
}

env::StepResult PythonEnv::step(std::span<const double> action, std::span<double> obs) {
  const py::gil_scoped_acquire gil;
  py::array_t<double> clipped(act_dim());
  env::validate_and_clip(*this, action, {clipped.mutable_data(), static_cast<size_t>(act_dim())});
  const py::tuple r = env_.attr("step")(clipped);
  if (r.size() != 5)
    throw Error("Python environment " + id_ +
                ": step() must return (obs, reward, terminated, truncated, info)");
  copy_observation(r[0], obs);
  ++steps_;
  return {number_of(r[1], "reward"), flag_of(r[2], "terminated"), flag_of(r[3], "truncated")};
}

double PythonEnv::number_of(const py::handle& value, const char* what) const {
  // Python's and numpy's numbers; not text, which float() would parse.
  if (!py::isinstance<py::str>(value) && !py::isinstance<py::bytes>(value)) {
    const double v = PyFloat_AsDouble(value.ptr());
    if (!(v == -1.0 && PyErr_Occurred() != nullptr)) return v;
    PyErr_Clear();
  }
  throw Error("Python environment " + id_ + ": step() returned a " + what + " of type " +
              std::string(py::str(value.get_type().attr("__name__"))) + ", expected a number");
}

bool PythonEnv::flag_of(const py::handle& value, const char* what) const {
  if (py::isinstance<py::bool_>(value) || py::isinstance<py::int_>(value) ||
      py::hasattr(value, "dtype"))  // numpy.bool_ and 0-d arrays
    return py::bool_(py::reinterpret_borrow<py::object>(value));
  throw Error("Python environment " + id_ + ": step() returned " + what + " of type " +
              std::string(py::str(value.get_type().attr("__name__"))) + ", expected a bool");
}

void PythonEnv::save_state(io::ByteWriter& out) const {
  const py::gil_scoped_acquire gil;
  out.put<std::int32_t>(steps_);
  try {
    const py::bytes pickled = py::module_::import("pickle").attr("dumps")(env_);
    out.put<std::uint8_t>(1);
    out.put_string(std::string(pickled));
  } catch (const py::error_already_set& e) {
    out.put<std::uint8_t>(0);
    out.put_string(e.what());
  }
}

void PythonEnv::load_state(io::ByteReader& in) {
  const py::gil_scoped_acquire gil;
  steps_ = in.get<std::int32_t>();
  const bool pickled = in.get<std::uint8_t>() != 0;
  const std::string data = in.get_string();
  if (!pickled)
    throw Error("Python environment " + id_ +
                " could not be pickled when the checkpoint was written (" +
                data.substr(0, data.find('\n')) + "), so its run cannot resume");
  env_ = py::module_::import("pickle").attr("loads")(py::bytes(data));
}

env::EnvFactory python_env_factory(py::object make) {
  // Released with the GIL held, whichever thread drops the last copy.
  std::shared_ptr<py::object> shared(new py::object(std::move(make)), [](py::object* o) {
    const py::gil_scoped_acquire gil;
    delete o;
  });
  return [shared]() -> std::unique_ptr<env::Env> {
    const py::gil_scoped_acquire gil;
    return std::make_unique<PythonEnv>((*shared)());
  };
}

}  // namespace posa::python
