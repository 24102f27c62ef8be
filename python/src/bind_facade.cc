// The facade (include/vprfilter/vprfilter.h): Describer here, PlaceDatabase in
// bind_place_database.cc, Localizer in bind_localizer.cc.
//   d = vprfilter.Describer('models/squeezenet_v1.0_caffe.json', layer='fire9/concat',
//                           filter='f.json')
//   X = d.describe(paths)          # or d.describe(images): uint8 N x H x W x 3 (BGR; rgb=True)
//   db = vprfilter.PlaceDatabase(X, names=paths, describer=d)
//   dist, idx = db.search(Q, k=5)
// Descriptors come back as float32 arrays that own the C++ buffer; images and descriptors go in
// without a copy when they are C-contiguous arrays of the right dtype.

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <memory>
#include <optional>

#include "bindings.h"
#include "facade_binding.h"
#include "model_source.h"
#include "numpy_convert.h"
#include "vprfilter/facade/describer.h"

namespace vprfilter::python {

PixelFormat FormatArgument(bool rgb, const std::optional<std::string>& format) {
  if (format) {
    const PixelFormat parsed = PixelFormatFromString(*format);
    if (rgb && parsed != PixelFormat::kRGB) {
      throw py::value_error("rgb=True and format='" + *format + "' contradict each other");
    }
    return parsed;
  }
  return rgb ? PixelFormat::kRGB : PixelFormat::kBGR;
}

// A C-contiguous uint8 array of `ndim` dimensions whose last dimension is 3 (images).
py::array_t<uint8_t, py::array::c_style> RequireImages(const py::handle& obj,
                                                       const std::string& argument, int ndim) {
  const std::string what = ndim == 4 ? "N x H x W x 3" : "H x W x 3";
  if (!py::isinstance<py::array>(obj)) {
    throw py::type_error(argument + ": expected a numpy.ndarray of uint8 (" + what + "), got " +
                         std::string(py::str(py::type::handle_of(obj).attr("__name__"))));
  }
  const py::array array = py::reinterpret_borrow<py::array>(obj);
  if (!array.dtype().is(py::dtype::of<uint8_t>())) {
    throw py::type_error(argument + ": expected dtype uint8 (8-bit pixels), got " +
                         std::string(py::str(array.dtype())));
  }
  if (array.ndim() != ndim || array.shape(ndim - 1) != 3) {
    throw py::value_error(
        argument + ": expected shape " + what + ", got " + ShapeText(array) +
        (ndim == 4 && array.ndim() == 3 ? " (one image: pass images[None])" : ""));
  }
  if (!(array.flags() & py::array::c_style)) {
    throw py::value_error(argument + ": expected a C-contiguous array, got one with shape " +
                          ShapeText(array) +
                          " that is not C-contiguous (use numpy.ascontiguousarray)");
  }
  return py::reinterpret_borrow<py::array_t<uint8_t, py::array::c_style>>(array);
}

// A Python progress(done, total) callable as the library's callback; the GIL is taken for each
// call (the library calls it from the thread that runs the work, with the GIL released).
ProgressCallback WrapProgress(const py::object& progress, size_t total) {
  if (progress.is_none()) return {};
  if (!PyCallable_Check(progress.ptr())) {
    throw py::type_error("progress: expected a callable progress(done, total)");
  }
  auto function = std::make_shared<py::object>(progress);
  return [function, total](size_t done) {
    py::gil_scoped_acquire gil;
    (*function)(done, total);
  };
}

ProgressHolder::~ProgressHolder() {
  if (callback) {
    py::gil_scoped_acquire gil;
    callback = nullptr;
  }
}

std::optional<std::string> PathArgument(const py::handle& value) {
  if (py::isinstance<py::str>(value) ||
      py::isinstance(value, py::module_::import("os").attr("PathLike"))) {
    return py::module_::import("os").attr("fspath")(value).cast<std::string>();
  }
  return std::nullopt;
}

bool IsPathList(const py::handle& images, const std::string& argument) {
  if (py::isinstance<py::array>(images)) return false;
  PathList(images, argument);  // TypeError for anything else
  return true;
}

std::vector<std::string> PathList(const py::handle& images, const std::string& argument) {
  const std::string expected = argument + ": expected a list of image paths or a uint8 array";
  if (py::isinstance<py::str>(images)) {
    throw py::type_error(expected + ", got one str (pass [path])");
  }
  try {
    return images.cast<std::vector<std::string>>();
  } catch (const py::cast_error&) {
    throw py::type_error(expected + ", got " +
                         std::string(py::str(py::type::handle_of(images).attr("__name__"))));
  }
}

WarningCallback PythonWarning() {
  return [](const std::string& message) {
    py::gil_scoped_acquire gil;
    py::module_::import("warnings").attr("warn")(message);
  };
}

namespace {

std::shared_ptr<Describer> MakeDescriber(const std::string& model, const std::string& layer,
                                         const py::object& filter, bool force, int batch_size,
                                         int threads, const std::optional<std::string>& cache_dir,
                                         bool cache, const py::object& weights,
                                         const py::object& size, const py::object& mean,
                                         const py::object& channel_order, const py::object& scale,
                                         const py::object& std, const py::object& resize,
                                         const py::object& crop, bool fast_decode,
                                         const std::string& precision) {
  DescriberOptions options;
  options.model = MakeModelSource(model, weights, size, mean, channel_order, scale, std, resize,
                                  crop, fast_decode);
  options.layer = layer;
  if (py::isinstance<FeatureMapFilter>(filter)) {
    options.filter = filter.cast<FeatureMapFilter>();
  } else if (!filter.is_none()) {
    if (!py::isinstance<py::str>(filter) &&
        !py::isinstance(filter, py::module_::import("os").attr("PathLike"))) {
      throw py::type_error("filter: expected a path or a vprfilter.FeatureMapFilter");
    }
    options.filter_path = py::str(filter).cast<std::string>();
  }
  options.force = force;
  options.batch_size = batch_size;
  options.num_threads = threads;
  options.precision = ComputePrecisionFromString(precision);
  options.cache.enabled = cache;
  if (cache_dir) options.cache.dir = *cache_dir;
  options.warning = PythonWarning();
  py::gil_scoped_release release;
  return std::make_shared<Describer>(std::move(options));
}

py::array_t<float> Describe(const Describer& d, const py::object& images, bool rgb,
                            const std::optional<std::string>& format, const py::object& progress) {
  if (py::isinstance<py::array>(images)) {
    const auto pixels = RequireImages(images, "images", 4);
    const PixelFormat pixel_format = FormatArgument(rgb, format);
    const int64_t n = pixels.shape(0);
    py::array_t<float> out({static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(d.dim())});
    ProgressHolder holder{WrapProgress(progress, static_cast<size_t>(n))};
    float* destination = out.mutable_data();
    {
      py::gil_scoped_release release;
      d.DescribePixels(pixels.data(), n, pixels.shape(1), pixels.shape(2), pixel_format,
                       destination, holder.callback);
    }
    return out;
  }
  const std::vector<std::string> paths = PathList(images, "images");
  if (rgb || format) {
    throw py::value_error("rgb/format apply to arrays only: image files are decoded as BGR");
  }
  ProgressHolder holder{WrapProgress(progress, paths.size())};
  Tensor descriptors;
  {
    py::gil_scoped_release release;
    descriptors = d.DescribeFiles(paths, holder.callback);
  }
  return TensorToNumpy(std::move(descriptors));
}

}  // namespace

void BindFacade(py::module_& m) {
  static const DescriberOptions kDefaults;
  py::class_<Describer, std::shared_ptr<Describer>>(
      m, "Describer",
      "Images in, place descriptors out: a model (card .json, .onnx or .prototxt with weights=), "
      "an extraction layer and an optional feature map filter.")
      .def(py::init(&MakeDescriber), py::arg("model"), py::kw_only(), py::arg("layer"),
           py::arg("filter") = py::none(), py::arg("force") = kDefaults.force,
           py::arg("batch_size") = kDefaults.batch_size, py::arg("threads") = kDefaults.num_threads,
           py::arg("cache_dir") = py::none(), py::arg("cache") = kDefaults.cache.enabled,
           py::arg("weights") = py::none(), py::arg("size") = py::none(),
           py::arg("mean") = py::none(), py::arg("channel_order") = py::none(),
           py::arg("scale") = py::none(), py::arg("std") = py::none(),
           py::arg("resize") = py::none(), py::arg("crop") = py::none(),
           py::arg("fast_decode") = false, py::arg("precision") = ToString(kDefaults.precision))
      .def("describe", &Describe, py::arg("images"), py::kw_only(), py::arg("rgb") = false,
           py::arg("format") = py::none(), py::arg("progress") = py::none(),
           "N x D float32 descriptors of a list of image files or of a uint8 array N x H x W x 3 "
           "(BGR unless rgb=True or format='rgb'). progress(done, total) is called after every "
           "batch.")
      .def_property_readonly("dim", &Describer::dim)
      .def_property_readonly("layer", &Describer::layer)
      .def_property_readonly("model_name", &Describer::model_name)
      .def_property_readonly("filter", &Describer::filter)
      .def_property_readonly("preprocessing",
                             [](const Describer& d) { return d.preprocessing().Describe(); })
      .def_property_readonly(
          "identity",
          [](const Describer& d) { return JsonToPython(DescriptorIdentityToJson(d.identity())); })
      .def("to_dict", [](const Describer& d) { return JsonToPython(d.ToJson()); })
      .def("__repr__", [](const Describer& d) {
        return "Describer(model='" + d.model_name() + "', layer='" + d.layer() +
               "', dim=" + std::to_string(d.dim()) + ")";
      });
}

}  // namespace vprfilter::python
