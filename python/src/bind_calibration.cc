// vprfilter.calibrate: the `vprfilter calibrate` command as a function, through the library's
// CalibrateFilter (include/vprfilter/facade/calibrate.h). The same arguments build the same sets,
// record the same options and write the same filter file (only the measured times differ).

#include <pybind11/stl.h>

#include <stdlib.h>

#include <filesystem>
#include <optional>

#include "bindings.h"
#include "model_source.h"
#include "numpy_convert.h"
#include "vprfilter/calibration/calibrated_filter.h"
#include "vprfilter/core/error.h"
#include "vprfilter/facade/calibrate.h"

namespace vprfilter::python {
namespace {

std::string OrEmpty(const std::optional<std::string>& value) { return value.value_or(""); }

// CalibrateOptions::quiet (library progress lines on stderr) is being replaced by a progress
// callback on another branch; this compiles with and without the field (without it, the library
// prints nothing anyway).
template <typename Options>
void SetQuiet(Options& options, bool quiet) {
  if constexpr (requires { options.quiet = quiet; }) options.quiet = quiet;
}

// Removes the temporary folder of a calibration without out= (the library always writes a file).
struct TemporaryDir {
  std::filesystem::path path;
  TemporaryDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "vprfilter-calibrate.XXXXXX");
    if (mkdtemp(pattern.data()) == nullptr) {
      throw Error("cannot create a temporary folder under " +
                  std::filesystem::temp_directory_path().string());
    }
    path = pattern;
  }
  ~TemporaryDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
};

// CalibrateFilter (the job `vprfilter calibrate` runs): the same options write the same file.
nlohmann::json RunCalibrate(CalibrateOptions options) {
  std::optional<TemporaryDir> scratch;
  if (options.out.empty()) {
    scratch.emplace();
    options.out = (scratch->path / "filter.json").string();
  }
  const CalibrationRunResult result = CalibrateFilter(options);
  if (!result.complete) throw Error("the calibration stopped before its last set");
  return CalibrationToJson(result.record);
}

}  // namespace

void BindCalibration(py::module_& m) {
  m.def(
      "calibrate",
      [](const std::string& model, const std::string& filter_layer,
         const std::string& extract_layer, const std::string& query, const std::string& reference,
         const std::optional<std::string>& calib, const std::optional<std::string>& pairs,
         const std::optional<std::string>& sets, int64_t hard_offset, int64_t negatives,
         const std::optional<std::string>& neg_range, const std::optional<int64_t>& gt_tolerance,
         uint64_t seed, int64_t batch_size, double cap, const std::string& score, double vote,
         int64_t candidates_per_pass, const std::optional<std::string>& out,
         const std::optional<std::string>& plots, bool resume, bool quiet, int threads,
         const py::object& weights, const py::object& size, const py::object& mean,
         const py::object& channel_order, const py::object& scale, const py::object& std,
         const py::object& resize, const py::object& crop) {
        if (gt_tolerance && *gt_tolerance < 0) throw py::value_error("gt_tolerance: must be >= 0");
        CalibrateOptions o;
        o.model =
            MakeModelSource(model, weights, size, mean, channel_order, scale, std, resize, crop);
        o.num_threads = threads;
        o.query_dir = query;
        o.reference_dir = reference;
        o.search.filter_layer = filter_layer;
        o.search.extract_layer = extract_layer;
        o.search.batch_size = batch_size;
        o.search.cap = cap;
        o.search.score = ParseScoreMode(score);
        o.search.candidates_per_pass = candidates_per_pass;
        o.calib = OrEmpty(calib);
        o.sets_csv = OrEmpty(sets);
        o.pairs_csv = OrEmpty(pairs);
        o.negative_range = OrEmpty(neg_range);
        o.sets.hard_offset = hard_offset;
        o.sets.random_negatives = negatives;
        o.sets.seed = seed;
        o.gt_tolerance = gt_tolerance.value_or(-1);
        o.vote_threshold = vote;
        o.out = OrEmpty(out);
        o.plots_dir = OrEmpty(plots);
        o.resume = resume;
        SetQuiet(o, quiet);
        nlohmann::json record;
        {
          py::gil_scoped_release release;
          record = RunCalibrate(std::move(o));
        }
        return JsonToPython(record);
      },
      py::arg("model"), py::arg("filter_layer"), py::arg("extract_layer"), py::arg("query"),
      py::arg("reference"), py::kw_only(), py::arg("calib") = py::none(),
      py::arg("pairs") = py::none(), py::arg("sets") = py::none(), py::arg("hard_offset") = 50,
      py::arg("negatives") = 4, py::arg("neg_range") = py::none(),
      py::arg("gt_tolerance") = py::none(), py::arg("seed") = 1, py::arg("batch_size") = 4,
      py::arg("cap") = 0.5, py::arg("score") = "true", py::arg("vote") = 0.66,
      py::arg("candidates_per_pass") = 32, py::arg("out") = py::none(),
      py::arg("plots") = py::none(), py::arg("resume") = false, py::arg("quiet") = true,
      py::arg("threads") = 0, py::arg("weights") = py::none(), py::arg("size") = py::none(),
      py::arg("mean") = py::none(), py::arg("channel_order") = py::none(),
      py::arg("scale") = py::none(), py::arg("std") = py::none(), py::arg("resize") = py::none(),
      py::arg("crop") = py::none(),
      R"doc(Calibrates a feature map filter, as `vprfilter calibrate` (same arguments, without the
leading dashes and with '_' for '-'): the greedy triplet-loss search on every calibration set,
then the vote (method.md sections 4-5). Returns the filter record as a dict (the filter file's
JSON); with out=PATH also writes that file exactly as the CLI does, with a checkpoint beside it
during the run (resume=True continues from it). quiet=False prints the CLI's progress lines on
stderr.)doc");
}

}  // namespace vprfilter::python
