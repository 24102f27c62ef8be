// vprfilter.calibrate: the `vprfilter calibrate` command as a function, through the library's
// CalibrateFilter (include/vprfilter/facade/calibrate.h). The same arguments build the same sets,
// record the same options and write the same filter file (only the measured times differ).

#include <pybind11/stl.h>

#include <stdlib.h>

#include <atomic>
#include <filesystem>
#include <optional>

#include <fmt/format.h>

#include "bindings.h"
#include "model_source.h"
#include "numpy_convert.h"
#include "vprfilter/calibration/calibrated_filter.h"
#include "vprfilter/calibration/calibration_run.h"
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
    case CalibrationProgress::Event::kSoftStep:
      return "soft_step";
  }
  return "iteration";
}

// The Python side of the library's callbacks: progress(event: dict), should_stop() and Ctrl-C.
// Each call takes the GIL (the search runs with it released). A KeyboardInterrupt (Ctrl-C seen by
// PyErr_CheckSignals, or raised inside either callable) is not let through the C++ search: it is
// recorded, the stop check then says stop, the search ends after a complete checkpoint, and the
// binding raises KeyboardInterrupt itself. The last references are dropped under the GIL.
class CalibrationCallbacks {
 public:
  CalibrationCallbacks(const py::object& progress, const py::object& should_stop)
      : progress_(Callable(progress, "progress: expected a callable progress(event: dict)")),
        should_stop_(
            Callable(should_stop, "should_stop: expected a callable should_stop() -> bool")) {}
  ~CalibrationCallbacks() {
    py::gil_scoped_acquire gil;
    progress_.reset();
    should_stop_.reset();
  }
  CalibrationCallbacks(const CalibrationCallbacks&) = delete;
  CalibrationCallbacks& operator=(const CalibrationCallbacks&) = delete;

  bool interrupted() const { return interrupted_->load(); }

  CalibrationProgressCallback Progress() const {
    if (!progress_) return {};
    return [f = progress_, interrupted = interrupted_](const CalibrationProgress& p) {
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
      event["phase"] = p.phase;
      try {
        (*f)(event);
      } catch (py::error_already_set& e) {
        if (!e.matches(PyExc_KeyboardInterrupt)) throw;
        interrupted->store(true);
      }
    };
  }

  // Always set: Ctrl-C stops a calibration even without should_stop.
  StopCallback ShouldStop() const {
    return [f = should_stop_, interrupted = interrupted_] {
      py::gil_scoped_acquire gil;
      if (interrupted->load()) return true;
      try {
        if (f && static_cast<bool>(py::bool_((*f)()))) return true;
        // Python's SIGINT handler only runs when asked for: here, between search steps.
        if (PyErr_CheckSignals() != 0) throw py::error_already_set();
      } catch (py::error_already_set& e) {
        if (!e.matches(PyExc_KeyboardInterrupt)) throw;
        interrupted->store(true);
        return true;
      }
      return false;
    };
  }

 private:
  static std::shared_ptr<py::object> Callable(const py::object& value, const char* expected) {
    if (value.is_none()) return nullptr;
    if (!PyCallable_Check(value.ptr())) throw py::type_error(expected);
    return std::make_shared<py::object>(value);
  }

  std::shared_ptr<py::object> progress_, should_stop_;
  std::shared_ptr<std::atomic<bool>> interrupted_ = std::make_shared<std::atomic<bool>>(false);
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

// What KeyboardInterrupt says when Ctrl-C stopped a calibration (`stopped`) or came too late to.
std::string InterruptMessage(const CalibrationStopped* stopped, bool kept_files) {
  if (stopped == nullptr) {
    return kept_files ? "KeyboardInterrupt after the calibration had finished: the filter file "
                        "is written"
                      : "KeyboardInterrupt after the calibration had finished (no out=: the "
                        "filter was not kept)";
  }
  const std::string what = stopped->joint() ? "iterations" : "sets";
  if (!kept_files) {
    return fmt::format(
        "calibration stopped on KeyboardInterrupt after {} of {} {}; nothing was kept (without "
        "out= there is no checkpoint to resume from)",
        stopped->done(), stopped->total(), what);
  }
  return fmt::format(
      "calibration stopped on KeyboardInterrupt; the checkpoint {} holds {} of {} {}: the same "
      "call with resume=True continues",
      stopped->checkpoint_path(), stopped->done(), stopped->total(), what);
}

// CalibrateFilter (the job `vprfilter calibrate` runs): the same options write the same file.
// Called with the GIL held and releases it for the search; a stop that Ctrl-C asked for is
// raised as KeyboardInterrupt once the GIL is back.
nlohmann::json RunCalibrate(CalibrateOptions options, const CalibrationCallbacks& callbacks) {
  std::optional<TemporaryDir> scratch;
  const bool kept_files = !options.out.empty();
  if (!kept_files) {
    scratch.emplace();
    options.out = (scratch->path / "filter.json").string();
  }
  std::optional<std::string> interrupt;
  nlohmann::json record;
  {
    py::gil_scoped_release release;
    try {
      const CalibrationRunResult result = CalibrateFilter(options);
      if (!result.complete) throw Error("the calibration stopped before its last set");
      record = CalibrationToJson(result.record);
      if (callbacks.interrupted()) interrupt = InterruptMessage(nullptr, kept_files);
    } catch (const CalibrationStopped& stopped) {
      if (!callbacks.interrupted()) throw;  // should_stop() asked: vprfilter.Stopped
      interrupt = InterruptMessage(&stopped, kept_files);
    }
  }
  if (interrupt) {
    PyErr_SetString(PyExc_KeyboardInterrupt, interrupt->c_str());
    throw py::error_already_set();
  }
  return record;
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
         const std::string& aggregate, const std::string& cut, const std::string& method,
         const std::vector<double>& step_sizes, const std::vector<double>& penalties,
         int64_t max_steps, int64_t validation_interval, double initial_weight,
         double initial_jitter, uint64_t soft_seed, int64_t max_folds, double hard_threshold,
         int64_t sets_per_pass, int64_t sets_per_step, const std::optional<std::string>& hard_out,
         int64_t candidates_per_pass, bool keep_prefix_tokens,
         const std::optional<std::string>& out, const std::optional<std::string>& plots,
         bool resume, const py::object& progress, const py::object& should_stop, int threads,
         const py::object& weights, const py::object& size, const py::object& mean,
         const py::object& channel_order, const py::object& scale, const py::object& std,
         const py::object& resize, const py::object& crop, bool fast_decode) {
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
        o.method = CalibrationMethodFromString(method);
        o.soft.step_sizes = step_sizes;
        o.soft.penalties = penalties;
        o.soft.max_steps = max_steps;
        o.soft.validation_interval = validation_interval;
        o.soft.initial_weight = initial_weight;
        o.soft.initial_jitter = initial_jitter;
        o.soft.seed = soft_seed;
        o.soft.max_folds = max_folds;
        o.soft.hard_threshold = hard_threshold;
        o.soft.sets_per_pass = sets_per_pass;
        o.soft.sets_per_step = sets_per_step;
        o.hard_out = OrEmpty(hard_out);
        o.search.candidates_per_pass = candidates_per_pass;
        o.search.filter_prefix_tokens = !keep_prefix_tokens;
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
        const CalibrationCallbacks callbacks(progress, should_stop);
        o.progress = callbacks.Progress();
        o.should_stop = callbacks.ShouldStop();
        return JsonToPython(RunCalibrate(std::move(o), callbacks));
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
      py::arg("cut") = ToString(kDefaults.cut), py::arg("method") = ToString(kDefaults.method),
      py::arg("step_sizes") = kDefaults.soft.step_sizes,
      py::arg("penalties") = kDefaults.soft.penalties,
      py::arg("max_steps") = kDefaults.soft.max_steps,
      py::arg("validation_interval") = kDefaults.soft.validation_interval,
      py::arg("initial_weight") = kDefaults.soft.initial_weight,
      py::arg("initial_jitter") = kDefaults.soft.initial_jitter,
      py::arg("soft_seed") = kDefaults.soft.seed, py::arg("max_folds") = kDefaults.soft.max_folds,
      py::arg("hard_threshold") = kDefaults.soft.hard_threshold,
      py::arg("sets_per_pass") = kDefaults.soft.sets_per_pass,
      py::arg("sets_per_step") = kDefaults.soft.sets_per_step, py::arg("hard_out") = py::none(),
      py::arg("candidates_per_pass") = kDefaults.search.candidates_per_pass,
      py::arg("keep_prefix_tokens") = !kDefaults.search.filter_prefix_tokens,
      py::arg("out") = py::none(), py::arg("plots") = py::none(),
      py::arg("resume") = kDefaults.resume, py::arg("progress") = py::none(),
      py::arg("should_stop") = py::none(), py::arg("threads") = kDefaults.num_threads,
      py::arg("weights") = py::none(), py::arg("size") = py::none(), py::arg("mean") = py::none(),
      py::arg("channel_order") = py::none(), py::arg("scale") = py::none(),
      py::arg("std") = py::none(), py::arg("resize") = py::none(), py::arg("crop") = py::none(),
      py::arg("fast_decode") = false,
      R"doc(Calibrates a feature map filter, as `vprfilter calibrate` (same arguments, without the
leading dashes and with '_' for '-'): the greedy triplet-loss search on every calibration set,
then the vote (method.md sections 4-5; objective='cosine', search='screened' with screen=M,
aggregate='joint' and cut='validated' are the variants of docs/calibration.md), or with
method='soft' the learned soft filter (per-map weights trained by Adam on all sets, step_sizes,
penalties and the number of steps chosen by leave-one-set-out validation; hard_out=PATH also
writes its thresholded hard filter; progress events 'soft_step' with phase). Returns the
filter record as a dict (the filter file's JSON); with out=PATH also writes that file exactly as the CLI does, with a checkpoint beside it
during the run (resume=True continues from it). progress, if given, is called with a dict per
greedy iteration and per set: event ('resumed', 'iteration' or 'set_done'), joint (True for the
one search of aggregate='joint': set is then 0), set, sets, sets_done, query, reference,
iteration, iterations, seconds, eta_seconds, maps_selected. should_stop, if given, is called
without arguments before every set and after every greedy iteration but a search's last; when it
returns True the run stops after a complete checkpoint and raises vprfilter.Stopped (with out=,
resume=True continues). Ctrl-C stops the same way and raises KeyboardInterrupt, whose message
names the checkpoint.)doc");
}

}  // namespace vprfilter::python
