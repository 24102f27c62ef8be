#pragma once

// A keyword argument renamed in the library's vocabulary (e.g. `top` -> `k`) keeps its old name
// for one release: given, it still works and warns (DeprecationWarning).

#include <pybind11/pybind11.h>

#include <cstdint>
#include <optional>
#include <string>

namespace vprfilter::python {

namespace py = pybind11;

// `value` of the keyword `name` (default `default_value`), or `old_value` when the caller used
// `old_name`, with a DeprecationWarning naming both; TypeError when both were given (`value` not
// at its default).
inline int64_t RenamedKeyword(const std::string& function, const std::string& name, int64_t value,
                              int64_t default_value, const std::string& old_name,
                              const std::optional<int64_t>& old_value) {
  if (!old_value) return value;
  if (value != default_value) {
    throw py::type_error(function + ": give " + name + " (" + old_name +
                         " is its deprecated name), not both");
  }
  py::module_::import("warnings")
      .attr("warn")(function + ": " + old_name + "= is deprecated, use " + name + "=",
                    py::handle(PyExc_DeprecationWarning), 2);
  return *old_value;
}

}  // namespace vprfilter::python
