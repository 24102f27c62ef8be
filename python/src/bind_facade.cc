// The facade (include/vprfilter/vprfilter.h): Describer, PlaceDatabase, Localizer.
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
#include "model_source.h"
#include "numpy_convert.h"
#include "sequence_binding.h"
#include "vprfilter/facade/describer.h"
#include "vprfilter/facade/localizer.h"
#include "vprfilter/facade/place_database.h"

namespace vprfilter::python {
namespace {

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

// Keeps the Python callable's last reference from being dropped without the GIL.
struct ProgressHolder {
  ProgressCallback callback;
  ~ProgressHolder() {
    if (callback) {
      py::gil_scoped_acquire gil;
      callback = nullptr;
    }
  }
};

std::shared_ptr<Describer> MakeDescriber(const std::string& model, const std::string& layer,
                                         const py::object& filter, bool force, int batch_size,
                                         int threads, const std::optional<std::string>& cache_dir,
                                         bool cache, const py::object& weights,
                                         const py::object& size, const py::object& mean,
                                         const py::object& channel_order, const py::object& scale,
                                         const py::object& std, const py::object& resize,
                                         const py::object& crop, bool fast_decode) {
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
  options.cache.enabled = cache;
  if (cache_dir) options.cache.dir = *cache_dir;
  options.warning = [](const std::string& message) {
    py::gil_scoped_acquire gil;
    py::module_::import("warnings").attr("warn")(message);
  };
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
  if (py::isinstance<py::str>(images)) {
    throw py::type_error(
        "images: expected a list of image paths or a uint8 array N x H x W x 3, "
        "got one str (pass [path])");
  }
  std::vector<std::string> paths;
  try {
    paths = images.cast<std::vector<std::string>>();
  } catch (const py::cast_error&) {
    throw py::type_error(
        "images: expected a list of image paths or a uint8 array N x H x W x 3, "
        "got " +
        std::string(py::str(py::type::handle_of(images).attr("__name__"))));
  }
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

py::dict LocalizationToDict(Localization&& l) {
  py::dict result;
  result["best"] = l.best;
  result["best_name"] = l.best_name;
  result["distance"] = l.distance;
  result["quality"] = l.quality;
  result["accepted"] = l.accepted;
  const auto k = static_cast<py::ssize_t>(l.top.size());
  result["top"] = VectorToNumpy(std::move(l.top), {k});
  result["top_distances"] = VectorToNumpy(std::move(l.top_distances), {k});
  if (l.sequence) {
    py::dict sequence = SequenceMatchToDict(*l.sequence);
    sequence["name"] = l.sequence_name;
    sequence["accepted"] = l.sequence_accepted;
    result["sequence"] = sequence;
  }
  return result;
}

py::list LocalizationsToList(std::vector<Localization>&& all) {
  py::list list;
  for (Localization& l : all) list.append(LocalizationToDict(std::move(l)));
  return list;
}

std::vector<std::string> Names(const py::object& names, int64_t count) {
  if (names.is_none()) return {};
  std::vector<std::string> result = names.cast<std::vector<std::string>>();
  if (static_cast<int64_t>(result.size()) != count) {
    throw py::value_error("names: expected " + std::to_string(count) +
                          " names (one per row), got " + std::to_string(result.size()));
  }
  return result;
}

void AddRows(PlaceDatabase& db, const py::object& descriptors, const py::object& names) {
  const auto rows = RequireFloat32(descriptors, "descriptors", 2, "N x D");
  if (rows.shape(1) != db.dim()) {
    throw py::value_error("descriptors: expected " + std::to_string(db.dim()) +
                          " columns (the database's dim), got shape " + ShapeText(rows));
  }
  const std::vector<std::string> list = Names(names, rows.shape(0));
  py::gil_scoped_release release;
  db.Add(rows.data(), rows.shape(0), list);
}

}  // namespace

void BindFacade(py::module_& m) {
  py::class_<Describer, std::shared_ptr<Describer>>(
      m, "Describer",
      "Images in, place descriptors out: a model (card .json, .onnx or .prototxt with weights=), "
      "an extraction layer and an optional feature map filter.")
      .def(py::init(&MakeDescriber), py::arg("model"), py::kw_only(), py::arg("layer"),
           py::arg("filter") = py::none(), py::arg("force") = false, py::arg("batch_size") = 16,
           py::arg("threads") = 0, py::arg("cache_dir") = py::none(), py::arg("cache") = true,
           py::arg("weights") = py::none(), py::arg("size") = py::none(),
           py::arg("mean") = py::none(), py::arg("channel_order") = py::none(),
           py::arg("scale") = py::none(), py::arg("std") = py::none(),
           py::arg("resize") = py::none(), py::arg("crop") = py::none(),
           py::arg("fast_decode") = false)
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

  py::class_<PlaceDatabase, std::shared_ptr<PlaceDatabase>>(
      m, "PlaceDatabase",
      "Reference descriptors with one name each; exact cosine search, or through an "
      "approximate FAISS index (build_index).")
      .def(py::init([](const py::object& descriptors, const py::object& names,
                       const std::shared_ptr<Describer>& describer,
                       const std::optional<int64_t>& dim) {
             DescriptorIdentity identity;
             if (describer) identity = describer->identity();
             int64_t columns = 0;
             if (!descriptors.is_none()) {
               columns = RequireFloat32(descriptors, "descriptors", 2, "N x D").shape(1);
             } else if (dim) {
               columns = *dim;
             } else if (describer) {
               columns = describer->dim();
             } else {
               throw py::type_error("PlaceDatabase: give descriptors, dim= or describer=");
             }
             auto db = std::make_shared<PlaceDatabase>(columns, identity);
             if (!descriptors.is_none()) AddRows(*db, descriptors, names);
             return db;
           }),
           py::arg("descriptors") = py::none(), py::kw_only(), py::arg("names") = py::none(),
           py::arg("describer") = nullptr, py::arg("dim") = py::none())
      .def("add", &AddRows, py::arg("descriptors"), py::arg("names") = py::none())
      .def(
          "build_index",
          [](PlaceDatabase& db, const std::string& factory, int64_t train_size, int64_t pca) {
            PlaceIndexOptions options;
            options.factory = factory;
            options.train_size = train_size;
            options.pca_dim = pca;
            py::gil_scoped_release release;
            db.BuildIndex(options);
          },
          py::arg("factory"), py::kw_only(), py::arg("train_size") = PlaceIndexOptions{}.train_size,
          py::arg("pca") = 0,
          "Builds an approximate FAISS index (factory string, e.g. 'IVF4096,PQ32' or 'HNSW32'; "
          "docs/index.md) over the references; search then uses it and save stores it.")
      .def_property_readonly("index",
                             [](const PlaceDatabase& db) -> py::object {
                               if (db.index() == nullptr) return py::none();
                               return JsonToPython(db.index()->info());
                             })
      .def(
          "search",
          [](const PlaceDatabase& db, const py::object& queries, int64_t k, int64_t window,
             const std::optional<int64_t>& block_size, bool return_quality, int64_t nprobe,
             int64_t ef_search, int64_t far_lists) -> py::object {
            const auto q = RequireFloat32(queries, "queries", 2, "N x D");
            if (q.shape(1) != db.dim()) {
              throw py::value_error("queries: expected " + std::to_string(db.dim()) +
                                    " columns (the database's dim), got shape " + ShapeText(q));
            }
            PlaceSearchOptions options;
            options.k = k;
            options.window = window;
            if (block_size) options.block_size = *block_size;
            options.index.nprobe = nprobe;
            options.index.ef_search = ef_search;
            options.index.far_lists = far_lists;
            PlaceSearchResult result;
            {
              py::gil_scoped_release release;
              result = db.Search(q.data(), q.shape(0), options);
            }
            const py::ssize_t n = result.num_queries, kk = result.k;
            py::object distances = VectorToNumpy(std::move(result.distances), {n, kk});
            py::object indices = VectorToNumpy(std::move(result.indices), {n, kk});
            if (!return_quality) return py::make_tuple(distances, indices);
            return py::make_tuple(distances, indices,
                                  VectorToNumpy(std::move(result.quality), {n}));
          },
          py::arg("queries"), py::kw_only(), py::arg("k") = 5, py::arg("window") = 10,
          py::arg("block_size") = py::none(), py::arg("return_quality") = false,
          py::arg("nprobe") = IndexSearchOptions{}.nprobe,
          py::arg("ef_search") = IndexSearchOptions{}.ef_search,
          py::arg("far_lists") = IndexSearchOptions{}.far_lists,
          "(distances float32 N x k, indices int64 N x k) of the k nearest references, nearest "
          "first; with return_quality=True also the paper's quality of each best match. With an "
          "index, nprobe (IVF), ef_search (HNSW) and far_lists (IVF, for the quality) are its "
          "search parameters.")
      .def(
          "save",
          [](const PlaceDatabase& db, const std::string& path) {
            py::gil_scoped_release release;
            db.Save(path);
          },
          py::arg("path"))
      .def_static(
          "load",
          [](const std::string& path) {
            py::gil_scoped_release release;
            return std::make_shared<PlaceDatabase>(PlaceDatabase::Load(path));
          },
          py::arg("path"))
      .def("__len__", &PlaceDatabase::size)
      .def_property_readonly("size", &PlaceDatabase::size)
      .def_property_readonly("dim", &PlaceDatabase::dim)
      .def_property_readonly("names", &PlaceDatabase::names)
      .def_property_readonly(
          "descriptors",
          [](const std::shared_ptr<PlaceDatabase>& db) {
            // A read-only view of the database's own buffer, keeping the database alive.
            py::array_t<float> view(
                {static_cast<py::ssize_t>(db->size()), static_cast<py::ssize_t>(db->dim())},
                db->descriptors(), py::cast(db));
            py::detail::array_proxy(view.ptr())->flags &=
                ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
            return view;
          },
          "size x dim float32, a read-only view of the database's memory (for a loaded "
          "database, of its memory-mapped file)")
      .def_property_readonly("identity",
                             [](const PlaceDatabase& db) {
                               return JsonToPython(DescriptorIdentityToJson(db.identity()));
                             })
      .def_property(
          "metadata", [](const PlaceDatabase& db) { return JsonToPython(db.metadata()); },
          [](PlaceDatabase& db, const py::object& value) {
            db.metadata() = PythonToJson(value, "metadata");
          });

  py::class_<Localizer, std::shared_ptr<Localizer>>(
      m, "Localizer", "Online place recognition of single frames against a PlaceDatabase.")
      .def(py::init([](std::shared_ptr<Describer> describer,
                       std::shared_ptr<PlaceDatabase> database, int64_t top_k, double min_quality,
                       int64_t window, const std::optional<py::dict>& sequence) {
             LocalizerOptions options;
             options.top_k = top_k;
             options.min_quality = min_quality;
             options.window = window;
             if (sequence) {
               options.sequence = SequenceOptionsFromPython(*sequence, SequencePlacement::kCausal);
             }
             return std::make_shared<Localizer>(std::move(describer), std::move(database), options);
           }),
           py::arg("describer"), py::arg("database"), py::kw_only(), py::arg("top_k") = 5,
           py::arg("min_quality") = 1.0, py::arg("window") = 10, py::arg("sequence") = py::none(),
           "sequence: a dict of sequence options (match_sequences' keywords; {} for the defaults) "
           "enables the causal sequence mode: every result gains a 'sequence' dict, the frame's "
           "match as the end of a sequence with the frames localized before it.")
      .def("reset_sequence", &Localizer::ResetSequence,
           "Sequence mode: forget the frames so far (the next one starts a new stream).")
      .def(
          "localize",
          [](const Localizer& l, const py::object& frame, bool rgb,
             const std::optional<std::string>& format) {
            Localization result;
            if (py::isinstance<py::str>(frame)) {
              const std::string path = frame.cast<std::string>();
              py::gil_scoped_release release;
              result = l.LocalizeFile(path);
            } else {
              const auto pixels = RequireImages(frame, "frame", 3);
              const cv::Mat mat(static_cast<int>(pixels.shape(0)),
                                static_cast<int>(pixels.shape(1)), CV_8UC3,
                                const_cast<uint8_t*>(pixels.data()));
              const PixelFormat pixel_format = FormatArgument(rgb, format);
              py::gil_scoped_release release;
              result = l.Localize(mat, pixel_format);
            }
            return LocalizationToDict(std::move(result));
          },
          py::arg("frame"), py::kw_only(), py::arg("rgb") = false, py::arg("format") = py::none(),
          "One frame (an image path or a uint8 H x W x 3 array): dict with best, best_name, "
          "distance, quality, accepted, top, top_distances.")
      .def(
          "localize_batch",
          [](const Localizer& l, const py::object& frames, bool rgb,
             const std::optional<std::string>& format) {
            const auto pixels = RequireImages(frames, "frames", 4);
            const PixelFormat pixel_format = FormatArgument(rgb, format);
            std::vector<cv::Mat> mats;
            const auto h = static_cast<int>(pixels.shape(1)), w = static_cast<int>(pixels.shape(2));
            for (py::ssize_t i = 0; i < pixels.shape(0); ++i) {
              mats.emplace_back(h, w, CV_8UC3,
                                const_cast<uint8_t*>(pixels.data()) + i * pixels.strides(0));
            }
            std::vector<Localization> results;
            {
              py::gil_scoped_release release;
              results = l.LocalizeBatch(mats, pixel_format);
            }
            return LocalizationsToList(std::move(results));
          },
          py::arg("frames"), py::kw_only(), py::arg("rgb") = false, py::arg("format") = py::none())
      .def(
          "localize_descriptors",
          [](const Localizer& l, const py::object& descriptors) {
            const auto d = RequireFloat32(descriptors, "descriptors", 2, "N x D");
            if (d.shape(1) != l.database().dim()) {
              throw py::value_error("descriptors: expected " + std::to_string(l.database().dim()) +
                                    " columns (the database's dim), got shape " + ShapeText(d));
            }
            std::vector<Localization> results;
            {
              py::gil_scoped_release release;
              results = l.LocalizeDescriptors(d.data(), d.shape(0));
            }
            return LocalizationsToList(std::move(results));
          },
          py::arg("descriptors"));
}

}  // namespace vprfilter::python
