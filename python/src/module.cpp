// posa's Python extension (_posa); the posa package wraps it in Python
// (python/posa/__init__.py).

#include <pybind11/stl.h>

#include <cmath>

#include "bindings.hpp"
#include "posa/env/plugin.hpp"
#include "posa/version.hpp"

namespace posa::python {

env::EnvArgs task_options(const py::dict& options) {
  env::EnvArgs args;
  for (const auto& [key, value] : options) args[py::str(key)] = setting_text(value);
  return args;
}

std::string setting_text(const py::handle& value) {
  if (py::isinstance<py::bool_>(value)) return value.cast<bool>() ? "true" : "false";
  if (py::isinstance<py::list>(value) || py::isinstance<py::tuple>(value)) {
    std::string text;
    for (const auto& item : value) {
      if (!text.empty()) text += ',';
      text += setting_text(item);
    }
    return text;
  }
  if (value.is_none()) return "";
  return py::str(value);
}

py::array_t<double, py::array::c_style> real_array(const py::handle& value, const char* what) {
  const py::array a = py::array::ensure(value);
  if (!a) throw py::value_error(std::string(what) + " is not an array of numbers");
  const char kind = a.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u' && kind != 'b')
    throw py::value_error(std::string(what) + " has dtype " + std::string(py::str(a.dtype())) +
                          ", not a real number type");
  return py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
}

void require_finite(const double* a, py::ssize_t n, const char* what) {
  for (py::ssize_t i = 0; i < n; ++i)
    if (!std::isfinite(a[i]))
      throw py::value_error(std::string(what) + " holds a non-finite value at flat index " +
                            std::to_string(i));
}

}  // namespace posa::python

PYBIND11_MODULE(_posa, m) {
  namespace py = pybind11;
  using namespace posa::python;
  m.doc() = "posa's C++ core: environments, vector environments, saved policies, training";
  m.attr("__version__") = posa::kVersion;
  // Any other posa error: a RuntimeError with the same one-line message.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const posa::Error& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
    }
  });
  m.def(
      "list_envs",
      [] {
        py::list out;
        for (const auto& info : posa::env::list_envs())
          out.append(py::dict(py::arg("id") = info.id, py::arg("description") = info.description,
                              py::arg("options") = info.options, py::arg("source") = info.source));
        return out;
      },
      "Every registered environment id: dicts of id, description, options, source.");
  m.def(
      "load_env_plugin",
      [](const std::string& path) { with_value_errors([&] { posa::env::load_env_plugin(path); }); },
      py::arg("path"), "Loads a shared library that registers tasks (posa/env/plugin.hpp).");
  bind_env(m);
  bind_vec_env(m);
  bind_policy(m);
  bind_train(m);
}
