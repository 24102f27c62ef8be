#pragma once

// What the Describer, PlaceDatabase and Localizer bindings share (bind_facade.cc).

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <optional>
#include <string>
#include <vector>

#include "vprfilter/core/callbacks.h"
#include "vprfilter/facade/describer.h"

namespace vprfilter::python {

namespace py = pybind11;

// The pixel format of `rgb=` / `format=` (ValueError when they contradict each other).
PixelFormat FormatArgument(bool rgb, const std::optional<std::string>& format);

// A C-contiguous uint8 array of `ndim` dimensions whose last dimension is 3 (images).
py::array_t<uint8_t, py::array::c_style> RequireImages(const py::handle& obj,
                                                       const std::string& argument, int ndim);

// Whether `images` is a list of image paths rather than a uint8 array; TypeError naming
// `argument` for anything else (one str included: pass [path]).
bool IsPathList(const py::handle& images, const std::string& argument);
std::vector<std::string> PathList(const py::handle& images, const std::string& argument);

// The path a str or os.PathLike names, or nothing for any other object.
std::optional<std::string> PathArgument(const py::handle& value);

// A Python progress(done, total) callable as the library's callback; the GIL is taken for each
// call (the library calls it from the thread that runs the work, with the GIL released).
ProgressCallback WrapProgress(const py::object& progress, size_t total);

// Keeps the Python callable's last reference from being dropped without the GIL.
struct ProgressHolder {
  ProgressCallback callback;
  ~ProgressHolder();
};

// A warning callback that raises Python warnings (UserWarning) with the library's message.
WarningCallback PythonWarning();

}  // namespace vprfilter::python
