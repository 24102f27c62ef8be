#pragma once

// Conversions between numpy arrays, Python objects and the library's types, with the argument
// checks every binding shares. Errors name the Python argument and say what was expected:
// TypeError for a wrong type or dtype, ValueError for a wrong ndim, shape or memory layout.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/tensor.h"

namespace vprfilter::python {

namespace py = pybind11;

// `obj` as a float32, C-contiguous array of `ndim` dimensions, without a copy. TypeError if it is
// not a numpy.ndarray or not float32, ValueError for another ndim or a non-C-contiguous layout.
// `what` describes the expected shape, e.g. "queries x references".
py::array_t<float, py::array::c_style> RequireFloat32(const py::handle& obj,
                                                      const std::string& argument, int ndim,
                                                      const std::string& what);

// A float32 numpy array that owns `tensor`'s buffer (moved, never copied) through a capsule.
py::array_t<float> TensorToNumpy(Tensor&& tensor);

// JSON <-> Python (dict, list, str, int, float, bool, None) through the json module, so NaN and
// the number formats are exactly what the library writes into its files.
py::object JsonToPython(const nlohmann::json& value);
// The same keeping the object keys' order (dicts in the order the library wrote them).
py::object OrderedJsonToPython(const nlohmann::ordered_json& value);
nlohmann::json PythonToJson(const py::handle& value, const std::string& argument);

// A numpy array that owns `values` (moved, never copied) through a capsule.
template <typename T>
py::array_t<T> VectorToNumpy(std::vector<T>&& values, std::vector<py::ssize_t> shape) {
  auto owner = std::make_unique<std::vector<T>>(std::move(values));
  T* data = owner->data();
  py::capsule capsule(owner.get(), [](void* p) { delete static_cast<std::vector<T>*>(p); });
  owner.release();
  return py::array_t<T>(shape, data, capsule);
}

// "(3, 4)" for an error message.
std::string ShapeText(const py::array& array);

}  // namespace vprfilter::python
