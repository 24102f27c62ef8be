#include "numpy_convert.h"

#include <memory>

#include "vprfilter/core/error.h"

namespace vprfilter::python {

std::string ShapeText(const py::array& array) {
  std::string text = "(";
  for (py::ssize_t i = 0; i < array.ndim(); ++i) {
    if (i > 0) text += ", ";
    text += std::to_string(array.shape(i));
  }
  if (array.ndim() == 1) text += ",";
  return text + ")";
}

py::array_t<float, py::array::c_style> RequireFloat32(const py::handle& obj,
                                                      const std::string& argument, int ndim,
                                                      const std::string& what) {
  if (!py::isinstance<py::array>(obj)) {
    throw py::type_error(argument + ": expected a numpy.ndarray of float32 (" + what + "), got " +
                         std::string(py::str(py::type::handle_of(obj).attr("__name__"))));
  }
  const py::array array = py::reinterpret_borrow<py::array>(obj);
  if (!array.dtype().is(py::dtype::of<float>())) {
    throw py::type_error(argument + ": expected dtype float32, got " +
                         std::string(py::str(array.dtype())) +
                         " (convert with .astype(numpy.float32))");
  }
  if (array.ndim() != ndim) {
    throw py::value_error(argument + ": expected a " + std::to_string(ndim) + "-D array (" + what +
                          "), got " + std::to_string(array.ndim()) + "-D with shape " +
                          ShapeText(array));
  }
  if (!(array.flags() & py::array::c_style)) {
    throw py::value_error(argument + ": expected a C-contiguous array, got one with shape " +
                          ShapeText(array) +
                          " that is not C-contiguous (use numpy.ascontiguousarray)");
  }
  return py::reinterpret_borrow<py::array_t<float, py::array::c_style>>(array);
}

py::array_t<float> TensorToNumpy(Tensor&& tensor) {
  auto owner = std::make_unique<Tensor>(std::move(tensor));
  std::vector<py::ssize_t> shape(owner->shape().begin(), owner->shape().end());
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t stride = sizeof(float);
  for (size_t i = shape.size(); i-- > 0;) {
    strides[i] = stride;
    stride *= shape[i];
  }
  float* data = owner->data();
  py::capsule capsule(owner.get(), [](void* p) { delete static_cast<Tensor*>(p); });
  owner.release();
  return py::array_t<float>(shape, strides, data, capsule);
}

py::object JsonToPython(const nlohmann::json& value) {
  return py::module_::import("json").attr("loads")(value.dump());
}

py::object OrderedJsonToPython(const nlohmann::ordered_json& value) {
  return py::module_::import("json").attr("loads")(value.dump());
}

nlohmann::json PythonToJson(const py::handle& value, const std::string& argument) {
  std::string text;
  try {
    // numpy scalars (np.int64(5), np.bool_(True)) become their Python values through .item().
    const py::object item = py::module_::import("operator").attr("methodcaller")("item");
    text = py::str(py::module_::import("json").attr("dumps")(value, py::arg("default") = item));
  } catch (py::error_already_set& e) {
    throw py::type_error(argument + ": expected a JSON-serialisable value (" + e.what() + ")");
  }
  return nlohmann::json::parse(text);
}

}  // namespace vprfilter::python
