#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <optional>

#include "bindings.h"
#include "ground_truth_binding.h"
#include "numpy_convert.h"
#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/ground_truth_source.h"
#include "vprfilter/facade/evaluate_distances.h"

namespace vprfilter::python {
namespace {

template <typename T>
void CollectTrue(const py::buffer_info& info, std::vector<std::vector<int64_t>>& matches) {
  const auto* base = static_cast<const char*>(info.ptr);
  for (py::ssize_t r = 0; r < info.shape[0]; ++r) {
    for (py::ssize_t q = 0; q < info.shape[1]; ++q) {
      const T value = *reinterpret_cast<const T*>(base + r * info.strides[0] + q * info.strides[1]);
      if (value != T(0)) matches[q].push_back(r);
    }
  }
}

GroundTruth DenseToGroundTruth(const py::array& array, const std::string& argument) {
  const char kind = array.dtype().kind();
  if (kind != 'b' && kind != 'i' && kind != 'u') {
    throw py::type_error(argument +
                         ": expected a GroundTruth or a bool/integer numpy array "
                         "(references x queries, nonzero = true), got dtype " +
                         std::string(py::str(array.dtype())));
  }
  if (array.ndim() != 2) {
    throw py::value_error(argument + ": expected a 2-D array (references x queries), got " +
                          std::to_string(array.ndim()) + "-D with shape " + ShapeText(array));
  }
  const py::buffer_info info = array.request();
  std::vector<std::vector<int64_t>> matches(static_cast<size_t>(info.shape[1]));
  switch (info.itemsize) {
    case 1:
      CollectTrue<uint8_t>(info, matches);
      break;
    case 2:
      CollectTrue<uint16_t>(info, matches);
      break;
    case 4:
      CollectTrue<uint32_t>(info, matches);
      break;
    case 8:
      CollectTrue<uint64_t>(info, matches);
      break;
    default:
      throw py::type_error(argument + ": unsupported integer size " +
                           std::to_string(info.itemsize));
  }
  return GroundTruth(static_cast<int64_t>(info.shape[0]), matches);
}

// A relation built in memory (array, lists): no file to record; the default window is the
// library's.
RecordedGroundTruth Wrap(GroundTruth truth, nlohmann::json source, std::string what) {
  RecordedGroundTruth g;
  g.truth = std::move(truth);
  g.record = std::move(source);
  g.what = std::move(what);
  return g;
}

// A relation read from one of the library's sources; the protocol record and the default window
// come from GroundTruthSource, the shape-error prefix is the one GroundTruthSource::Load uses.
RecordedGroundTruth Wrap(GroundTruth truth, const GroundTruthSource& source, std::string what) {
  RecordedGroundTruth g;
  g.truth = std::move(truth);
  g.record = source.ToJson();
  g.default_window = DefaultQualityWindow(source);
  g.what = std::move(what);
  return g;
}

GroundTruthSource Source(GroundTruthKind kind, const std::string& file = "") {
  GroundTruthSource source;
  source.kind = kind;
  source.file = file;
  return source;
}

RecordedGroundTruth FromTolerance(int64_t num_references, int64_t num_queries, int64_t tolerance) {
  GroundTruthSource source = Source(GroundTruthKind::kFrameTolerance);
  source.tolerance = tolerance;
  source.Check();
  return Wrap(GroundTruth::FromFrameTolerance(num_references, num_queries, tolerance), source,
              "frame-tolerance ground truth");
}

RecordedGroundTruth FromGps(const std::string& reference_csv, const std::string& query_csv,
                            double radius_m) {
  GroundTruthSource source = Source(GroundTruthKind::kGps);
  source.reference_csv = reference_csv;
  source.query_csv = query_csv;
  source.radius_m = radius_m;
  source.Check();
  py::gil_scoped_release release;
  return Wrap(GroundTruth::FromGps(reference_csv, query_csv, radius_m), source,
              "GPS ground truth " + reference_csv + " " + query_csv + " (rows of the CSV files)");
}

py::object Evaluate(const py::object& distances, const py::object& ground_truth,
                    const std::optional<int64_t>& window,
                    const std::optional<std::string>& queries) {
  // Read in place; only the evaluated rows are copied, once.
  const auto all = RequireFloat32(distances, "distances", 2, "queries x references");
  const int64_t num_queries = all.shape(0), num_references = all.shape(1);
  const RecordedGroundTruth gt = GroundTruthFromPython(ground_truth, "ground_truth");
  EvaluationOptions options;
  options.window = window;
  options.queries = queries.value_or("");
  options.warning = [](const std::string& message) {
    py::gil_scoped_acquire gil;
    py::module_::import("warnings").attr("warn")(message);
  };
  const nlohmann::json sources = {
      {"distances", "numpy array " + ShapeToString({num_queries, num_references})}};
  nlohmann::json summary;
  {
    py::gil_scoped_release release;
    summary = EvaluateDistanceMatrix(all.data(), num_queries, num_references, gt, sources, options)
                  .summary;
  }
  return JsonToPython(summary);
}

}  // namespace

RecordedGroundTruth GroundTruthFromPython(const py::handle& obj, const std::string& argument) {
  if (py::isinstance<RecordedGroundTruth>(obj)) return obj.cast<RecordedGroundTruth>();
  if (py::isinstance<py::array>(obj)) {
    return Wrap(DenseToGroundTruth(py::reinterpret_borrow<py::array>(obj), argument),
                {{"source", "array"}}, argument + " (array)");
  }
  throw py::type_error(argument +
                       ": expected a vprfilter.GroundTruth or a 2-D bool/integer "
                       "numpy array (references x queries), got " +
                       std::string(py::str(py::type::handle_of(obj).attr("__name__"))));
}

void BindEvaluation(py::module_& m) {
  py::class_<RecordedGroundTruth>(
      m, "GroundTruth",
      "The references x queries 'same place' relation (method.md section "
      "8), stored sparsely.")
      .def(py::init([](const py::array& dense) {
             return Wrap(DenseToGroundTruth(dense, "dense"), {{"source", "array"}},
                         "ground_truth (array)");
           }),
           py::arg("dense"),
           "From a dense bool/integer array, references x queries, nonzero = true")
      .def(py::init([](int64_t num_references,
                       const std::vector<std::vector<int64_t>>& matches_per_query) {
             return Wrap(GroundTruth(num_references, matches_per_query), {{"source", "lists"}},
                         "ground_truth (lists)");
           }),
           py::arg("num_references"), py::arg("matches_per_query"),
           "From the list of true references of every query")
      .def_static("from_frame_tolerance", &FromTolerance, py::arg("num_references"),
                  py::arg("num_queries"), py::arg("tolerance"),
                  "Aligned traverses: reference k matches query q when |k - q| <= tolerance")
      .def_static("from_gps", &FromGps, py::arg("reference_csv"), py::arg("query_csv"),
                  py::arg("radius_m"),
                  "Positions in CSV files (lat,lon or easting,northing): match within radius_m "
                  "metres")
      .def_property_readonly("num_references",
                             [](const RecordedGroundTruth& g) { return g.truth.num_references(); })
      .def_property_readonly("num_queries",
                             [](const RecordedGroundTruth& g) { return g.truth.num_queries(); })
      .def_property_readonly("num_true",
                             [](const RecordedGroundTruth& g) { return g.truth.num_true(); })
      .def_property_readonly("shape",
                             [](const RecordedGroundTruth& g) {
                               return py::make_tuple(g.truth.num_references(),
                                                     g.truth.num_queries());
                             })
      .def_property_readonly(
          "source", [](const RecordedGroundTruth& g) { return JsonToPython(g.record); },
          "Where it came from, as recorded in summary.json's protocol.ground_truth")
      .def(
          "is_match",
          [](const RecordedGroundTruth& g, int64_t reference, int64_t query) {
            return g.truth.IsMatch(reference, query);
          },
          py::arg("reference"), py::arg("query"))
      .def(
          "matches",
          [](const RecordedGroundTruth& g, int64_t query) {
            if (query < 0 || query >= g.truth.num_queries()) {
              throw py::index_error("query " + std::to_string(query) + " outside 0.." +
                                    std::to_string(g.truth.num_queries() - 1));
            }
            const auto m = g.truth.Matches(query);
            return std::vector<int64_t>(m.begin(), m.end());
          },
          py::arg("query"), "Sorted true references of `query`")
      .def("queries_without_match",
           [](const RecordedGroundTruth& g) { return g.truth.QueriesWithoutMatch(); })
      .def(
          "select",
          [](const RecordedGroundTruth& g, const std::vector<int64_t>& query_indices) {
            RecordedGroundTruth selected = g;
            selected.truth = g.truth.Select(query_indices);
            return selected;
          },
          py::arg("query_indices"), "The relation restricted to these queries, in that order")
      .def(
          "to_dense",
          [](const RecordedGroundTruth& g) {
            const int64_t refs = g.truth.num_references(), qs = g.truth.num_queries();
            py::array_t<bool> dense({refs, qs});
            bool* data = dense.mutable_data();
            std::fill_n(data, refs * qs, false);
            for (int64_t q = 0; q < qs; ++q) {
              for (const int64_t r : g.truth.Matches(q)) data[r * qs + q] = true;
            }
            return dense;
          },
          "Dense bool array, references x queries")
      .def("__array__", [](const py::object& self) { return self.attr("to_dense")(); })
      .def("__repr__", [](const RecordedGroundTruth& g) {
        return "GroundTruth(" + g.truth.ShapeString() + ", " + std::to_string(g.truth.num_true()) +
               " true pairs)";
      });

  m.def(
      "read_mat_ground_truth",
      [](const std::string& path, const std::string& variable) {
        GroundTruthSource source = Source(GroundTruthKind::kMat, path);
        source.mat_variable = variable;
        py::gil_scoped_release release;
        return Wrap(ReadMatGroundTruth(path, variable), source, "ground-truth matrix " + path);
      },
      py::arg("path"), py::arg("variable") = "GPSMatrix",
      "A MATLAB .mat matrix (v5/v7.3, sparse or dense), references x queries");
  m.def(
      "read_npy_ground_truth",
      [](const std::string& path) {
        py::gil_scoped_release release;
        return Wrap(ReadNpyGroundTruth(path), Source(GroundTruthKind::kNpy, path),
                    "ground-truth array " + path);
      },
      py::arg("path"), "A plain 2-D .npy, references x queries, nonzero = true");
  m.def(
      "read_csv_ground_truth",
      [](const std::string& path, int64_t num_references, int64_t num_queries) {
        py::gil_scoped_release release;
        return Wrap(ReadCsvGroundTruth(path, num_references, num_queries),
                    Source(GroundTruthKind::kCsv, path), "ground-truth CSV " + path);
      },
      py::arg("path"), py::arg("num_references") = -1, py::arg("num_queries") = -1,
      "A CSV query,reference (pairs) or query,first,last (ranges); -1 infers a size");
  m.def("ground_truth_from_frame_tolerance", &FromTolerance, py::arg("num_references"),
        py::arg("num_queries"), py::arg("tolerance"));
  m.def("ground_truth_from_gps", &FromGps, py::arg("reference_csv"), py::arg("query_csv"),
        py::arg("radius_m"));

  // Static: pybind11 keeps the pointer.
  static const std::string evaluate_doc =
      "Evaluates a queries x references float32 cosine distance matrix against a ground truth "
      "(vprfilter.GroundTruth or a dense references x queries bool/int array). Returns the dict "
      "`vprfilter evaluate --out` writes as summary.json. window: the quality exclusion window "
      "(default: the frame tolerance of a from_frame_tolerance ground truth, else " +
      std::to_string(kAuthorsQualityWindow) +
      ", the authors' value); queries: 'S:T:E' evaluates only those queries.";
  m.def("evaluate", &Evaluate, py::arg("distances"), py::arg("ground_truth"),
        py::arg("window") = py::none(), py::arg("queries") = py::none(), evaluate_doc.c_str());
}

}  // namespace vprfilter::python
