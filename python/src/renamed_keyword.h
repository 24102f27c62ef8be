#pragma once

// A keyword argument renamed in the library's vocabulary (e.g. `top` -> `k`) keeps its old name
// for one release: given, it still works and warns (DeprecationWarning).

#include <pybind11/pybind11.h>

#include <cstdint>
#include <optional>
#include <string>

namespace vprfilter::python {

namespace py = pybind11;

// The DeprecationWarning for `old_name`, the old name of `name`, given to `function`. Raises
// (py::error_already_set) when warnings are errors (`-W error`).
inline void WarnDeprecatedKeyword(const std::string& function, const std::string& old_name,
                                  const std::string& name) {
  py::module_::import("warnings")
      .attr("warn")(function + ": keyword '" + old_name + "' is deprecated, use '" + name + "'",
                    py::handle(PyExc_DeprecationWarning), 2);
}

// The keyword `name` (`value`, else `default_value`), or `old_value` when the caller used
// `old_name`, with a DeprecationWarning; TypeError when both were given.
inline int64_t RenamedKeyword(const std::string& function, const std::string& name,
                              const std::optional<int64_t>& value, int64_t default_value,
                              const std::string& old_name,
                              const std::optional<int64_t>& old_value) {
  if (!old_value) return value.value_or(default_value);
  if (value) {
    throw py::type_error(function + ": give " + name + " (" + old_name +
                         " is its deprecated name), not both");
  }
  WarnDeprecatedKeyword(function, old_name, name);
  return *old_value;
}

}  // namespace vprfilter::python
