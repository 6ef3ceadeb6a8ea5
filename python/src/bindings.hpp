#pragma once
// The pieces of the _posa extension module, one file each; module.cpp
// puts them together. Shapes follow numpy's row-major convention: a
// batch is (N, dim), which is exactly the memory of posa's column-major
// dim x N matrices, so batches cross without reordering.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>

#include "posa/core/error.hpp"
#include "posa/env/registry.hpp"

namespace posa::python {

namespace py = pybind11;

// Runs `f`, turning a posa::Error into ValueError: for calls whose
// arguments are the user's (ids, options, settings, paths).
template <class F>
auto with_value_errors(F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const Error& e) {
    throw py::value_error(e.what());
  }
}

// Keyword options as task options (values as text: 3 -> "3", True -> "true").
env::EnvArgs task_options(const py::dict& options);
std::string setting_text(const py::handle& value);

// A real-valued array converted to float64 (C order), else a ValueError
// naming `what` and the dtype.
py::array_t<double, py::array::c_style> real_array(const py::handle& value, const char* what);
// "(3,)", "(16, 3)": numpy's way of writing a shape.
std::string shape_text(const py::array& a);
// A ValueError naming the first non-finite entry of `a`.
void require_finite(const double* a, py::ssize_t n, const char* what);

void bind_env(py::module_& m);
void bind_vec_env(py::module_& m);
void bind_policy(py::module_& m);
void bind_train(py::module_& m);

}  // namespace posa::python
