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

const char* EventName(CalibrationProgress::Event event) {
  switch (event) {
    case CalibrationProgress::Event::kResumed:
      return "resumed";
    case CalibrationProgress::Event::kIteration:
      return "iteration";
    case CalibrationProgress::Event::kSetDone:
      return "set_done";
  }
  return "iteration";
}

// A Python progress(event: dict) callable as the library's callback; the GIL is taken for each
// call (the search runs with the GIL released). The last reference is dropped under the GIL.
struct CalibrationProgressHolder {
  std::shared_ptr<py::object> function;
  explicit CalibrationProgressHolder(const py::object& progress) {
    if (progress.is_none()) return;
    if (!PyCallable_Check(progress.ptr())) {
      throw py::type_error("progress: expected a callable progress(event: dict)");
    }
    function = std::make_shared<py::object>(progress);
  }
  ~CalibrationProgressHolder() {
    if (function) {
      py::gil_scoped_acquire gil;
      function.reset();
    }
  }
  CalibrationProgressCallback Callback() const {
    if (!function) return {};
    return [f = function](const CalibrationProgress& p) {
      py::gil_scoped_acquire gil;
      py::dict event;
      event["event"] = EventName(p.event);
      event["joint"] = p.joint;
      event["set"] = p.set;
      event["sets"] = p.sets;
      event["sets_done"] = p.sets_done;
      event["query"] = p.query;
      event["reference"] = p.reference;
      event["iteration"] = p.iteration;
      event["iterations"] = p.iterations;
      event["seconds"] = p.seconds;
      event["eta_seconds"] = p.eta_seconds;
      event["maps_selected"] = p.maps_selected;
      (*f)(event);
    };
  }
};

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
  // The defaults are the library's (one place for each).
  static const CalibrateOptions kDefaults;
  m.def(
      "calibrate",
      [](const std::string& model, const std::string& filter_layer,
         const std::string& extract_layer, const std::string& query, const std::string& reference,
         const std::optional<std::string>& calib, const std::optional<std::string>& pairs,
         const std::optional<std::string>& sets, int64_t hard_offset, int64_t negatives,
         const std::optional<std::string>& neg_range, const std::optional<int64_t>& gt_tolerance,
         uint64_t seed, int64_t batch_size, double cap, const std::string& score, double vote,
         const std::string& objective, const std::string& search, int64_t screen,
         const std::string& aggregate, const std::string& cut, int64_t candidates_per_pass,
         const std::optional<std::string>& out, const std::optional<std::string>& plots,
         bool resume, const py::object& progress, int threads, const py::object& weights,
         const py::object& size, const py::object& mean, const py::object& channel_order,
         const py::object& scale, const py::object& std, const py::object& resize,
         const py::object& crop, bool fast_decode) {
        if (gt_tolerance && *gt_tolerance < 0) throw py::value_error("gt_tolerance: must be >= 0");
        CalibrateOptions o;
        o.model = MakeModelSource(model, weights, size, mean, channel_order, scale, std, resize,
                                  crop, fast_decode);
        o.num_threads = threads;
        o.query_dir = query;
        o.reference_dir = reference;
        o.search.filter_layer = filter_layer;
        o.search.extract_layer = extract_layer;
        o.search.batch_size = batch_size;
        o.search.cap = cap;
        o.search.score = ParseScoreMode(score);
        o.search.objective = SearchObjectiveFromString(objective);
        o.search.search = SearchModeFromString(search);
        o.search.screen = screen;
        o.aggregate = AggregationModeFromString(aggregate);
        o.cut = CutModeFromString(cut);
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
        const CalibrationProgressHolder holder(progress);
        o.progress = holder.Callback();
        nlohmann::json record;
        {
          py::gil_scoped_release release;
          record = RunCalibrate(std::move(o));
        }
        return JsonToPython(record);
      },
      py::arg("model"), py::arg("filter_layer"), py::arg("extract_layer"), py::arg("query"),
      py::arg("reference"), py::kw_only(), py::arg("calib") = py::none(),
      py::arg("pairs") = py::none(), py::arg("sets") = py::none(),
      py::arg("hard_offset") = kDefaults.sets.hard_offset,
      py::arg("negatives") = kDefaults.sets.random_negatives, py::arg("neg_range") = py::none(),
      py::arg("gt_tolerance") = py::none(), py::arg("seed") = kDefaults.sets.seed,
      py::arg("batch_size") = kDefaults.search.batch_size, py::arg("cap") = kDefaults.search.cap,
      py::arg("score") = ScoreModeName(kDefaults.search.score),
      py::arg("vote") = kDefaults.vote_threshold,
      py::arg("objective") = ToString(kDefaults.search.objective),
      py::arg("search") = ToString(kDefaults.search.search),
      py::arg("screen") = kDefaults.search.screen,
      py::arg("aggregate") = ToString(kDefaults.aggregate),
      py::arg("cut") = ToString(kDefaults.cut),
      py::arg("candidates_per_pass") = kDefaults.search.candidates_per_pass,
      py::arg("out") = py::none(), py::arg("plots") = py::none(),
      py::arg("resume") = kDefaults.resume, py::arg("progress") = py::none(),
      py::arg("threads") = kDefaults.num_threads, py::arg("weights") = py::none(),
      py::arg("size") = py::none(), py::arg("mean") = py::none(),
      py::arg("channel_order") = py::none(), py::arg("scale") = py::none(),
      py::arg("std") = py::none(), py::arg("resize") = py::none(), py::arg("crop") = py::none(),
      py::arg("fast_decode") = false,
      R"doc(Calibrates a feature map filter, as `vprfilter calibrate` (same arguments, without the
leading dashes and with '_' for '-'): the greedy triplet-loss search on every calibration set,
then the vote (method.md sections 4-5; objective='cosine', search='screened' with screen=M,
aggregate='joint' and cut='validated' are the variants of docs/calibration.md). Returns the
filter record as a dict (the filter file's JSON); with out=PATH also writes that file exactly as the CLI does, with a checkpoint beside it
during the run (resume=True continues from it). progress, if given, is called with a dict per
greedy iteration and per set: event ('resumed', 'iteration' or 'set_done'), joint (True for the
one search of aggregate='joint': set is then 0), set, sets, sets_done, query, reference,
iteration, iterations, seconds, eta_seconds, maps_selected.)doc");
}

}  // namespace vprfilter::python
