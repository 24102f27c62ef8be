#include "model_source.h"

#include <pybind11/stl.h>

#include <filesystem>
#include <vector>

namespace vprfilter::python {
namespace {

std::vector<float> ThreeFloats(const py::object& value, const std::string& argument) {
  std::vector<float> values;
  try {
    values = value.cast<std::vector<float>>();
  } catch (const py::cast_error&) {
    throw py::type_error(argument + ": expected 3 numbers, got " +
                         std::string(py::str(py::repr(value))));
  }
  if (values.size() != 3) {
    throw py::value_error(argument + ": expected 3 numbers, got " + std::to_string(values.size()));
  }
  return values;
}

}  // namespace

ModelSource MakeModelSource(const std::string& model, const py::object& weights,
                            const py::object& size, const py::object& mean,
                            const py::object& channel_order, const py::object& scale,
                            const py::object& std, const py::object& resize, const py::object& crop,
                            bool fast_decode) {
  ModelSource source;
  source.model = model;
  if (!weights.is_none()) source.weights = weights.cast<std::string>();
  if (!size.is_none()) {
    int width = 0, height = 0;
    if (py::isinstance<py::str>(size)) {
      const ImageSize wh = ParseImageSize(size.cast<std::string>(), "size");
      width = wh.width;
      height = wh.height;
    } else {
      std::vector<int> wh;
      try {
        wh = size.cast<std::vector<int>>();
      } catch (const py::cast_error&) {
        throw py::type_error("size: expected 'WxH' or (width, height), got " +
                             std::string(py::str(py::repr(size))));
      }
      if (wh.size() != 2) throw py::value_error("size: expected (width, height)");
      width = wh[0];
      height = wh[1];
    }
    if (width < 1 || height < 1) throw py::value_error("size: width and height must be positive");
    source.width = width;
    source.height = height;
  }
  if (!channel_order.is_none()) {
    source.channel_order =
        ChannelOrderFromString(channel_order.cast<std::string>(), "channel_order");
  }
  if (!mean.is_none()) {
    if (py::isinstance<py::str>(mean) ||
        py::isinstance(mean, py::module_::import("os").attr("PathLike"))) {
      source.mean = ReadChannelMeans(py::str(mean).cast<std::string>());
    } else {
      source.mean = ThreeFloats(mean, "mean");
    }
  }
  if (!scale.is_none()) source.scale = scale.cast<float>();
  if (!std.is_none()) source.std = ThreeFloats(std, "std");
  if (!resize.is_none()) source.resize = ParseResizeMethod(resize.cast<std::string>());
  if (!crop.is_none()) {
    if (py::isinstance<py::str>(crop)) {
      source.crop = ParseCrop(crop.cast<std::string>());
    } else {
      std::vector<int> c;
      try {
        c = crop.cast<std::vector<int>>();
      } catch (const py::cast_error&) {
        throw py::type_error("crop: expected 'T,B,L,R' or 4 ints");
      }
      if (c.size() != 4) throw py::value_error("crop: expected 4 ints (top, bottom, left, right)");
      source.crop = Crop{c[0], c[1], c[2], c[3]};
    }
  }
  if (fast_decode) source.fast_decode = true;
  return source;
}

}  // namespace vprfilter::python
