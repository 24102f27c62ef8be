// vprfilter.match: the `vprfilter match` command as a function, through the library's
// RunMatchPipeline (include/vprfilter/facade/match_pipeline.h): the same arguments write the same
// files, and the function also returns what it computed.

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <fmt/format.h>

#include <algorithm>
#include <optional>

#include "bindings.h"
#include "model_source.h"
#include "numpy_convert.h"
#include "renamed_keyword.h"
#include "sequence_binding.h"
#include "vprfilter/facade/match_pipeline.h"

namespace vprfilter::python {
namespace {

// seqslam-pixels takes no model arguments; pixel_size / patch_size only go with it.
void SetDescriptor(MatchPipelineOptions& o, const std::string& descriptor,
                   const std::optional<std::pair<int, int>>& pixel_size,
                   const std::optional<int>& patch_size, bool model_arguments_given) {
  o.descriptor = DescriptorKindFromString(descriptor);
  if (o.descriptor == DescriptorKind::kCnn) {
    if (pixel_size || patch_size) {
      throw py::value_error("pixel_size and patch_size need descriptor='seqslam-pixels'");
    }
    return;
  }
  if (model_arguments_given) {
    throw py::value_error(
        "descriptor='seqslam-pixels' takes no model, layer, filter, weights or preprocessing "
        "arguments");
  }
  if (pixel_size) {
    o.pixels.width = pixel_size->first;
    o.pixels.height = pixel_size->second;
  }
  if (patch_size) o.pixels.patch_size = *patch_size;
}

// `k` columns as match_sequences gives them: at most one per reference.
py::dict SequenceResultToDict(const SequenceEvaluation& evaluation, int64_t k,
                              int64_t num_references) {
  py::dict d = SequenceMatchColumns(evaluation.matches, std::min(k, num_references));
  d["summary"] = JsonToPython(evaluation.summary);
  d["evaluated"] = evaluation.evaluated;
  d["unmatched"] = evaluation.unmatched;
  return d;
}

// vprfilter.match: the arguments translated into MatchPipelineOptions, the pipeline run without the
// GIL, and its result as a dict.
py::dict MatchPython(
    const std::optional<std::string>& model, const std::optional<std::string>& layer,
    const std::string& reference, const std::string& query, const std::string& out,
    const py::object& filter, bool force, const std::optional<int64_t>& gt_tolerance,
    const std::optional<std::string>& gt_matrix, const std::optional<std::string>& gt_npy,
    const std::optional<std::string>& gt_csv,
    const std::optional<std::pair<std::string, std::string>>& gt_gps,
    const std::optional<double>& radius, const std::optional<int64_t>& window,
    const std::optional<std::string>& queries, const std::optional<int64_t>& k, bool top_only,
    bool report, int batch_size, int threads, bool cache,
    const std::optional<std::string>& cache_dir, const py::object& weights, const py::object& size,
    const py::object& mean, const py::object& channel_order, const py::object& scale,
    const py::object& std, const py::object& resize, const py::object& crop, bool fast_decode,
    const std::string& descriptor, const std::optional<std::pair<int, int>>& pixel_size,
    const std::optional<int>& patch_size, const std::optional<py::dict>& sequence,
    const std::optional<int64_t>& top) {
  MatchPipelineOptions o;
  bool model_arguments_given = model || layer || !filter.is_none();
  for (const py::object* a :
       {&weights, &size, &mean, &channel_order, &scale, &std, &resize, &crop}) {
    model_arguments_given = model_arguments_given || !a->is_none();
  }
  model_arguments_given = model_arguments_given || fast_decode;
  SetDescriptor(o, descriptor, pixel_size, patch_size, model_arguments_given);
  if (model) {
    o.describer.model = MakeModelSource(*model, weights, size, mean, channel_order, scale, std,
                                        resize, crop, fast_decode);
  }
  o.describer.layer = layer.value_or("");
  if (!filter.is_none()) {
    if (py::isinstance<FeatureMapFilter>(filter)) {
      o.describer.filter = filter.cast<FeatureMapFilter>();
    } else {
      o.describer.filter_path = py::str(filter).cast<std::string>();
    }
  }
  o.describer.force = force;
  o.describer.batch_size = batch_size;
  o.describer.num_threads = threads;
  o.describer.cache.enabled = cache;
  if (cache_dir) o.describer.cache.dir = *cache_dir;
  o.reference_dir = reference;
  o.query_dir = query;
  o.out_dir = out;
  o.ground_truth = GroundTruthSpec{.tolerance = gt_tolerance,
                                   .matrix = gt_matrix,
                                   .npy = gt_npy,
                                   .csv = gt_csv,
                                   .gps = gt_gps,
                                   .radius_m = radius}
                       .ToSource();
  o.window = window;
  o.queries = queries.value_or("");
  o.k = RenamedKeyword("match", "k", k, MatchPipelineOptions{}.k, "top", top);
  o.top_only = top_only;
  o.report = report;
  if (sequence) o.sequence = SequenceOptionsFromPython(*sequence, SequencePlacement::kOriginal);
  const auto warn = [](const std::string& message) {
    py::gil_scoped_acquire gil;
    py::module_::import("warnings").attr("warn")(message);
  };
  o.warning = warn;
  o.describer.warning = warn;
  o.describer.cache.warning = warn;
  MatchPipelineResult result;
  {
    py::gil_scoped_release release;
    result = RunMatchPipeline(o);
  }
  const auto& matches = result.matches.matches;
  const int64_t n = static_cast<int64_t>(matches.size());
  const int64_t listed = n > 0 ? static_cast<int64_t>(matches[0].top.size()) : 0;
  py::array_t<int64_t> best(n), top_indices({n, listed});
  py::array_t<float> distance(n);
  py::array_t<double> quality(n);
  for (int64_t i = 0; i < n; ++i) {
    best.mutable_at(i) = matches[i].best;
    distance.mutable_at(i) = matches[i].distance;
    quality.mutable_at(i) = matches[i].quality;
    for (int64_t j = 0; j < listed; ++j) top_indices.mutable_at(i, j) = matches[i].top[j];
  }
  py::dict out_dict;
  out_dict["summary"] = JsonToPython(result.summary);
  out_dict["query_indices"] = result.query_indices;
  out_dict["best"] = best;
  out_dict["distance"] = distance;
  out_dict["quality"] = quality;
  out_dict["top"] = top_indices;
  out_dict["distances"] = top_only ? py::object(py::none())
                                   : py::object(TensorToNumpy(std::move(result.matches.distances)));
  out_dict["sequence"] =
      result.sequence
          ? py::object(SequenceResultToDict(*result.sequence, o.k,
                                            static_cast<int64_t>(result.reference_images.size())))
          : py::object(py::none());
  return out_dict;
}

}  // namespace

void BindMatch(py::module_& m) {
  static const MatchPipelineOptions kDefaults;
  static const std::string doc = fmt::format(
      R"doc(Describes a reference and a query folder, matches every query and, with a ground truth,
evaluates: `vprfilter match` as a function (the same arguments without the leading dashes, '_'
for '-'; gt_gps is a (reference_csv, query_csv) pair; pixel_size a (width, height) pair).
descriptor='seqslam-pixels' takes model=None, layer=None. sequence: a dict of sequence options
(match_sequences' keywords; {{}} for OpenSeqSLAM's defaults) also matches sequences, as
--sequence. Writes the same files into `out` and returns a dict: summary (what summary.json
holds), query_indices, best, distance, quality (one per evaluated query), top (queries x k
nearest references; k defaults to {}), distances (the queries x references matrix; None with
top_only) and sequence (None without; else match_sequences' columns, one per query of
query_indices, with summary, evaluated and unmatched: the original query indices evaluated and
those without a sequence match).)doc",
      kDefaults.k);
  m.def("match", &MatchPython, py::arg("model"), py::arg("layer"), py::arg("reference"),
        py::arg("query"), py::arg("out"), py::kw_only(), py::arg("filter") = py::none(),
        py::arg("force") = kDefaults.describer.force, py::arg("gt_tolerance") = py::none(),
        py::arg("gt_matrix") = py::none(), py::arg("gt_npy") = py::none(),
        py::arg("gt_csv") = py::none(), py::arg("gt_gps") = py::none(),
        py::arg("radius") = py::none(), py::arg("window") = py::none(),
        py::arg("queries") = py::none(), py::arg("k") = py::none(),
        py::arg("top_only") = kDefaults.top_only, py::arg("report") = kDefaults.report,
        py::arg("batch_size") = kDefaults.describer.batch_size,
        py::arg("threads") = kDefaults.describer.num_threads,
        py::arg("cache") = kDefaults.describer.cache.enabled, py::arg("cache_dir") = py::none(),
        py::arg("weights") = py::none(), py::arg("size") = py::none(), py::arg("mean") = py::none(),
        py::arg("channel_order") = py::none(), py::arg("scale") = py::none(),
        py::arg("std") = py::none(), py::arg("resize") = py::none(), py::arg("crop") = py::none(),
        py::arg("fast_decode") = false, py::arg("descriptor") = ToString(kDefaults.descriptor),
        py::arg("pixel_size") = py::none(), py::arg("patch_size") = py::none(),
        py::arg("sequence") = py::none(), py::arg("top") = py::none(), doc.c_str());
}

}  // namespace vprfilter::python
