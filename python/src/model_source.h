#pragma once

// The model arguments shared by the bindings that load a network, mirroring the CLI's model flags
// (tools/vprfilter/model_options.cc): model, weights, size, mean, channel_order, scale, std,
// resize, crop.

#include <pybind11/pybind11.h>

#include <string>

#include "vprfilter/model/model.h"

namespace vprfilter::python {

namespace py = pybind11;

// Python arguments (None = the model's default):
//   weights: str; size: "WxH" or (width, height); mean: (b, g, r) or a .npy/.binaryproto path;
//   channel_order: "bgr" | "rgb"; scale: float; std: 3 floats; resize: "lanczos" | "linear" |
//   "area"; crop: "T,B,L,R" or 4 ints; fast_decode: bool (False leaves the model's setting).
// TypeError/ValueError naming the argument for malformed values.
ModelSource MakeModelSource(const std::string& model, const py::object& weights,
                            const py::object& size, const py::object& mean,
                            const py::object& channel_order, const py::object& scale,
                            const py::object& std, const py::object& resize, const py::object& crop,
                            bool fast_decode);

}  // namespace vprfilter::python
