#include "vprfilter/facade/calibrate.h"

#include <filesystem>

#include <fmt/format.h>

#include "vprfilter/calibration/calibration_plots.h"
#include "vprfilter/core/error.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter {
namespace {

const char* ScoreModeText(ScoreMode mode) {
  return mode == ScoreMode::kReference ? "reference" : "true";
}

std::vector<CalibrationSet> BuildSets(const CalibrateOptions& o, int64_t queries,
                                      int64_t references) {
  const std::optional<int64_t> tolerance =
      o.gt_tolerance >= 0 ? std::optional<int64_t>(o.gt_tolerance) : std::nullopt;
  if (!o.sets_csv.empty()) return ReadSetsCsv(o.sets_csv, queries, references, tolerance);
  CalibrationSetOptions s = o.sets;
  s.queries = Expand(ParseIndexRange(o.calib, "CalibrateOptions::calib"));
  if (!o.pairs_csv.empty()) s.references = ReadPairsCsv(o.pairs_csv);
  if (!o.negative_range.empty()) {
    s.negative_range = ParseIndexRange(o.negative_range, "CalibrateOptions::negative_range");
  }
  s.gt_tolerance = tolerance;
  return BuildCalibrationSets(s, queries, references);
}

}  // namespace

void CalibrateOptions::Check() const {
  if (model.model.empty())
    throw Error("CalibrateOptions::model.model (the model file) is required");
  if (query_dir.empty()) throw Error("CalibrateOptions::query_dir is required");
  if (reference_dir.empty()) throw Error("CalibrateOptions::reference_dir is required");
  if (search.filter_layer.empty()) throw Error("CalibrateOptions::search.filter_layer is required");
  if (search.extract_layer.empty()) {
    throw Error("CalibrateOptions::search.extract_layer is required");
  }
  if (out.empty()) throw Error("CalibrateOptions::out (the filter file) is required");
  if (calib.empty() == sets_csv.empty()) {
    throw Error(calib.empty() ? "give the calibration queries CalibrateOptions::calib (S:T:E) or "
                                "explicit sets CalibrateOptions::sets_csv"
                              : "CalibrateOptions::calib and CalibrateOptions::sets_csv exclude "
                                "each other");
  }
  if (!(vote_threshold >= 0 && vote_threshold <= 1)) {
    throw Error(
        fmt::format("CalibrateOptions::vote_threshold must be a fraction of the sets in "
                    "[0, 1], got {}",
                    vote_threshold));
  }
  if (cut == CutMode::kValidated && aggregate != AggregationMode::kVote) {
    throw Error(
        "CalibrateOptions::cut 'validated' cuts the per-set searches of "
        "CalibrateOptions::aggregate 'vote'; the joint search has no per-set cut");
  }
  if (num_threads < 0) {
    throw Error("CalibrateOptions::num_threads must be >= 0, got " + std::to_string(num_threads));
  }
  if (method == CalibrationMethod::kSoft) {
    if (aggregate != AggregationMode::kVote || cut != CutMode::kOwn) {
      throw Error(
          "CalibrateOptions::method 'soft' trains one filter on all sets: "
          "CalibrateOptions::aggregate and CalibrateOptions::cut are the greedy search's");
    }
    if (resume) {
      throw Error(
          "CalibrateOptions::method 'soft' keeps no checkpoint, so CalibrateOptions::resume has "
          "nothing to continue");
    }
    if (!plots_dir.empty()) {
      throw Error(
          "CalibrateOptions::plots_dir draws the greedy search's curves and votes; method 'soft' "
          "records its validation and training curves in the filter file instead");
    }
    soft.Check();
  } else if (!hard_out.empty()) {
    throw Error(
        "CalibrateOptions::hard_out is the soft-hard filter of CalibrateOptions::method 'soft'");
  }
}

nlohmann::json RecordedCalibrateOptions(const CalibrateOptions& o,
                                        const std::string& preprocessing) {
  nlohmann::json recorded = {{"model", o.model.model},
                             {"query", o.query_dir},
                             {"reference", o.reference_dir},
                             {"calib", o.calib},
                             {"pairs", o.pairs_csv},
                             {"sets", o.sets_csv},
                             {"hard_offset", o.sets.hard_offset},
                             {"negatives", o.sets.random_negatives},
                             {"neg_range", o.negative_range},
                             {"gt_tolerance", o.gt_tolerance},
                             {"seed", o.sets.seed},
                             {"batch_size", o.search.batch_size},
                             {"cap", o.search.cap},
                             {"score", ScoreModeText(o.search.score)},
                             {"vote", o.vote_threshold},
                             {"filter_layer", o.search.filter_layer},
                             {"extract_layer", o.search.extract_layer},
                             {"preprocessing", preprocessing}};
  RecordCalibrationModes(recorded, o.search, o.aggregate, o.cut);
  RecordSoftFilterOptions(recorded, o.method, o.soft);
  return recorded;
}

CalibrationRunResult CalibrateFilter(const CalibrateOptions& o) {
  o.Check();
  const std::vector<std::string> queries = ListImages(o.query_dir);
  const std::vector<std::string> references = ListImages(o.reference_dir);
  CalibrationRunOptions run;
  run.sets =
      BuildSets(o, static_cast<int64_t>(queries.size()), static_cast<int64_t>(references.size()));
  Model model = LoadModel(o.model, NetworkOptions{o.num_threads, o.precision});
  run.search = o.search;
  run.query_images = queries;
  run.reference_images = references;
  run.vote_threshold = o.vote_threshold;
  run.aggregate = o.aggregate;
  run.cut = o.cut;
  run.method = o.method;
  run.soft = o.soft;
  run.seed = o.sets.seed;
  run.options = RecordedCalibrateOptions(o, model.preprocessing.Describe());
  run.checkpoint_path = CheckpointPathFor(o.out);
  run.resume = o.resume;
  run.stop_after = o.stop_after;
  run.progress = o.progress;
  run.should_stop = o.should_stop;
  run.communicator = o.communicator;
  CalibrationRunResult result = RunCalibration(model, run);
  if (!result.complete || CommunicatorOrSingle(o.communicator).rank() != 0) return result;
  WriteCalibratedFilter(o.out, result.record);
  if (!o.hard_out.empty()) {
    WriteFeatureMapFilter(o.hard_out, HardFilterOfSoft(ReadFeatureMapFilter(o.out), o.out));
  }
  if (!o.plots_dir.empty() && !result.record.soft) {
    namespace fs = std::filesystem;
    fs::create_directories(o.plots_dir);
    for (size_t i = 0; i < result.record.sets.size(); ++i) {
      PlotSetCurve(result.record.sets[i],
                   (fs::path(o.plots_dir) / fmt::format("set_{:03d}.png", i)).string());
    }
    PlotVotes(result.record.votes, static_cast<int64_t>(result.record.sets.size()),
              o.vote_threshold, (fs::path(o.plots_dir) / "votes.png").string());
  }
  std::filesystem::remove(run.checkpoint_path);
  return result;
}

}  // namespace vprfilter
