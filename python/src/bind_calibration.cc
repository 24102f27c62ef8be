// vprfilter.calibrate: the `vprfilter calibrate` command (tools/vprfilter/command_calibrate.cc)
// as a function. The same arguments build the same sets, record the same options and write the
// same filter file (only the measured times differ).

#include <pybind11/stl.h>

#include <filesystem>
#include <optional>

#include "bindings.h"
#include "model_source.h"
#include "numpy_convert.h"
#include "vprfilter/calibration/calibration_plots.h"
#include "vprfilter/calibration/calibration_run.h"
#include "vprfilter/calibration/calibration_set.h"
#include "vprfilter/core/error.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter::python {
namespace {

struct CalibrateArgs {
  std::string model, filter_layer, extract_layer, query, reference;
  std::string calib, pairs, sets, neg_range, out, score = "true", plots;
  int64_t hard_offset = 50, negatives = 4, batch_size = 4, candidates = 32, gt_tolerance = -1;
  uint64_t seed = 1;
  double cap = 0.5, vote = 0.66;
  bool resume = false, quiet = true;
  int threads = 0;
};

std::string OrEmpty(const std::optional<std::string>& value) { return value.value_or(""); }

// As BuildSets in command_calibrate.cc, with the Python argument names in the messages.
std::vector<CalibrationSet> BuildSets(const CalibrateArgs& a, int64_t queries, int64_t references) {
  const std::optional<int64_t> tolerance =
      a.gt_tolerance >= 0 ? std::optional<int64_t>(a.gt_tolerance) : std::nullopt;
  if (!a.sets.empty()) {
    if (!a.calib.empty()) throw Error("calib and sets exclude each other");
    return ReadSetsCsv(a.sets, queries, references, tolerance);
  }
  if (a.calib.empty()) throw Error("give the calibration queries with calib='S:T:E' or sets=");
  CalibrationSetOptions o;
  o.queries = Expand(ParseIndexRange(a.calib, "calib"));
  if (!a.pairs.empty()) o.references = ReadPairsCsv(a.pairs);
  o.hard_offset = a.hard_offset;
  o.random_negatives = a.negatives;
  if (!a.neg_range.empty()) o.negative_range = ParseIndexRange(a.neg_range, "neg_range");
  o.seed = a.seed;
  o.gt_tolerance = tolerance;
  return BuildCalibrationSets(o, queries, references);
}

// The options the CLI records in the filter file, under the CLI's flag names and with its
// defaults ("" for an absent path, -1 for no tolerance), so both files are the same.
nlohmann::json RecordedOptions(const CalibrateArgs& a) {
  return {{"model", a.model},
          {"query", a.query},
          {"reference", a.reference},
          {"calib", a.calib},
          {"pairs", a.pairs},
          {"sets", a.sets},
          {"hard_offset", a.hard_offset},
          {"negatives", a.negatives},
          {"neg_range", a.neg_range},
          {"gt_tolerance", a.gt_tolerance},
          {"seed", a.seed},
          {"batch_size", a.batch_size},
          {"cap", a.cap},
          {"score", a.score},
          {"vote", a.vote},
          {"filter_layer", a.filter_layer},
          {"extract_layer", a.extract_layer}};
}

// CalibrationRunOptions::quiet (library progress lines on stderr) is being replaced by a progress
// callback on another branch; this compiles with and without the field (without it, the library
// prints nothing anyway).
template <typename Options>
void SetQuiet(Options& run, bool quiet) {
  if constexpr (requires { run.quiet = quiet; }) run.quiet = quiet;
}

nlohmann::json RunCalibrate(const CalibrateArgs& a, const ModelSource& source) {
  const std::vector<std::string> queries = ListImages(a.query);
  const std::vector<std::string> references = ListImages(a.reference);
  CalibrationRunOptions run;
  run.sets =
      BuildSets(a, static_cast<int64_t>(queries.size()), static_cast<int64_t>(references.size()));
  Model model = LoadModel(source, NetworkOptions{a.threads});
  run.search.filter_layer = a.filter_layer;
  run.search.extract_layer = a.extract_layer;
  run.search.batch_size = a.batch_size;
  run.search.cap = a.cap;
  run.search.score = ParseScoreMode(a.score);
  run.search.candidates_per_pass = a.candidates;
  run.query_images = queries;
  run.reference_images = references;
  run.vote_threshold = a.vote;
  run.seed = a.seed;
  nlohmann::json recorded = RecordedOptions(a);
  recorded["preprocessing"] = model.preprocessing.Describe();
  run.options = recorded;
  if (!a.out.empty()) run.checkpoint_path = CheckpointPathFor(a.out);
  run.resume = a.resume;
  SetQuiet(run, a.quiet);

  const CalibrationRunResult result = RunCalibration(model, run);
  if (!result.complete) throw Error("the calibration stopped before its last set");
  if (!a.out.empty()) WriteCalibratedFilter(a.out, result.record);
  if (!a.plots.empty()) {
    std::filesystem::create_directories(a.plots);
    for (size_t i = 0; i < result.record.sets.size(); ++i) {
      char name[32];
      std::snprintf(name, sizeof(name), "set_%03zu.png", i);
      PlotSetCurve(result.record.sets[i], (std::filesystem::path(a.plots) / name).string());
    }
    PlotVotes(result.record.votes, static_cast<int64_t>(result.record.sets.size()), a.vote,
              (std::filesystem::path(a.plots) / "votes.png").string());
  }
  if (!run.checkpoint_path.empty()) std::filesystem::remove(run.checkpoint_path);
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
        CalibrateArgs a;
        a.model = model;
        a.filter_layer = filter_layer;
        a.extract_layer = extract_layer;
        a.query = query;
        a.reference = reference;
        a.calib = OrEmpty(calib);
        a.pairs = OrEmpty(pairs);
        a.sets = OrEmpty(sets);
        a.neg_range = OrEmpty(neg_range);
        a.out = OrEmpty(out);
        a.plots = OrEmpty(plots);
        a.score = score;
        a.hard_offset = hard_offset;
        a.negatives = negatives;
        a.batch_size = batch_size;
        a.candidates = candidates_per_pass;
        a.gt_tolerance = gt_tolerance.value_or(-1);
        a.seed = seed;
        a.cap = cap;
        a.vote = vote;
        a.resume = resume;
        a.quiet = quiet;
        a.threads = threads;
        const ModelSource source =
            MakeModelSource(model, weights, size, mean, channel_order, scale, std, resize, crop);
        nlohmann::json record;
        {
          py::gil_scoped_release release;
          record = RunCalibrate(a, source);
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
