#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <optional>

#include "bindings.h"
#include "ground_truth_binding.h"
#include "numpy_convert.h"
#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/ground_truth_source.h"
#include "vprfilter/evaluation/paired_comparison.h"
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

// The evaluation of `vprfilter evaluate --distances` on a matrix held by numpy (read in place;
// the library copies only the evaluated rows). The GIL is released while it runs.
DistanceEvaluation EvaluateArray(const py::array_t<float, py::array::c_style>& distances,
                                 const RecordedGroundTruth& truth,
                                 const std::optional<int64_t>& window,
                                 const std::optional<std::string>& queries) {
  const int64_t num_queries = distances.shape(0), num_references = distances.shape(1);
  EvaluationOptions options;
  options.window = window;
  options.queries = queries.value_or("");
  options.warning = [](const std::string& message) {
    py::gil_scoped_acquire gil;
    py::module_::import("warnings").attr("warn")(message);
  };
  const nlohmann::json sources = {
      {"distances", "numpy array " + ShapeToString({num_queries, num_references})}};
  const float* data = distances.data();
  py::gil_scoped_release release;
  return EvaluateDistanceMatrix(data, num_queries, num_references, truth, sources, options);
}

// What a paired comparison needs of an evaluation: per query, correct or not, and its quality.
QueryOutcomes OutcomesOf(const DistanceEvaluation& e, const RecordedGroundTruth& truth) {
  return QueryOutcomesOf(e.matches, truth.truth.Select(e.query_indices), e.query_indices);
}

py::object Evaluate(const py::object& distances, const py::object& ground_truth,
                    const std::optional<int64_t>& window,
                    const std::optional<std::string>& queries) {
  const auto all = RequireFloat32(distances, "distances", 2, "queries x references");
  const RecordedGroundTruth gt = GroundTruthFromPython(ground_truth, "ground_truth");
  const DistanceEvaluation e = EvaluateArray(all, gt, window, queries);
  nlohmann::json summary = e.summary;
  // Python only (the CLI has matches.csv): what a paired comparison of two methods needs.
  summary["per_query"] = QueryOutcomesToJson(OutcomesOf(e, gt));
  return JsonToPython(summary);
}

py::object Compare(const py::object& first, const py::object& second,
                   const py::object& ground_truth, const std::optional<int64_t>& window,
                   const std::optional<std::string>& queries, int64_t resamples, double confidence,
                   uint64_t seed) {
  const auto a = RequireFloat32(first, "distances_a", 2, "queries x references");
  const auto b = RequireFloat32(second, "distances_b", 2, "queries x references");
  if (a.shape(0) != b.shape(0) || a.shape(1) != b.shape(1)) {
    throw py::value_error(
        "distances_a and distances_b: the same queries x references expected, "
        "got " +
        ShapeText(a) + " and " + ShapeText(b));
  }
  const RecordedGroundTruth gt = GroundTruthFromPython(ground_truth, "ground_truth");
  PairedBootstrapOptions options;
  options.resamples = resamples;
  options.confidence = confidence;
  options.seed = seed;
  options.Check();
  const DistanceEvaluation evaluated_a = EvaluateArray(a, gt, window, queries);
  const DistanceEvaluation evaluated_b = EvaluateArray(b, gt, window, queries);
  nlohmann::json result;
  {
    py::gil_scoped_release release;
    result = PairedComparisonToJson(
        ComparePaired(OutcomesOf(evaluated_a, gt), OutcomesOf(evaluated_b, gt), options));
  }
  const nlohmann::json& protocol = evaluated_a.summary.at("protocol");
  result["protocol"] = {{"ground_truth", protocol.at("ground_truth")},
                        {"window", protocol.at("window")},
                        {"queries", protocol.at("queries")}};
  return JsonToPython(result);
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
      py::arg("path"), py::arg("variable") = std::string(kAuthorsMatVariable),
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
      ", the authors' value); queries: 'S:T:E' evaluates only those queries. Besides "
      "summary.json's keys, 'per_query' lists per evaluated query its index, whether its best "
      "match is correct, whether it has a true match, and its quality.";
  m.def("evaluate", &Evaluate, py::arg("distances"), py::arg("ground_truth"),
        py::arg("window") = py::none(), py::arg("queries") = py::none(), evaluate_doc.c_str());
  const PairedBootstrapOptions defaults;
  m.def("compare", &Compare, py::arg("distances_a"), py::arg("distances_b"),
        py::arg("ground_truth"), py::kw_only(), py::arg("window") = py::none(),
        py::arg("queries") = py::none(), py::arg("resamples") = defaults.resamples,
        py::arg("confidence") = defaults.confidence, py::arg("seed") = defaults.seed,
        "Compares method B (distances_b) with method A (distances_a), two queries x references "
        "float32 distance matrices over the same queries and references, on the queries and "
        "window `evaluate` would use (docs/metrics.md, 'Paired comparison'). Returns a dict: "
        "'a' and 'b' (recall_at_1, max_f1_paper, f1_floor, max_f1_at_floor), "
        "'delta_recall_at_1' and 'delta_max_f1_paper' (B - A: delta, lower, upper of the "
        "paired-bootstrap percentile interval, undefined_resamples), 'mcnemar' (b: queries only "
        "A gets right at R@1, c: only B, p_value: exact two-sided McNemar test), 'queries', "
        "'bootstrap' (resamples, confidence, seed) and 'protocol'.");
}

}  // namespace vprfilter::python
