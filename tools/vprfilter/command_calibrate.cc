#include <fmt/format.h>

#include <filesystem>

#include "commands.h"
#include "model_options.h"
#include "vprfilter/calibration/calibration_plots.h"
#include "vprfilter/calibration/calibration_run.h"
#include "vprfilter/calibration/calibration_set.h"
#include "vprfilter/core/error.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter::cli {
namespace {

struct CalibrateFlags {
  ModelFlags model;
  std::string filter_layer, extract_layer, query, reference, calib, pairs, sets, neg_range, out;
  std::string score = "true", plots;
  int64_t hard_offset = 50, negatives = 4, batch_size = 4, stop_after = -1, candidates = 32;
  int64_t gt_tolerance = -1;
  uint64_t seed = 1;
  double cap = 0.5, vote = 0.66;
  bool resume = false, quiet = false;
};

std::vector<CalibrationSet> BuildSets(const CalibrateFlags& f, int64_t queries,
                                      int64_t references) {
  const std::optional<int64_t> tolerance =
      f.gt_tolerance >= 0 ? std::optional<int64_t>(f.gt_tolerance) : std::nullopt;
  if (!f.sets.empty()) {
    if (!f.calib.empty()) throw Error("--calib and --sets exclude each other");
    return ReadSetsCsv(f.sets, queries, references, tolerance);
  }
  if (f.calib.empty()) throw Error("give the calibration queries with --calib S:T:E or --sets");
  CalibrationSetOptions o;
  o.queries = Expand(ParseIndexRange(f.calib, "--calib"));
  if (!f.pairs.empty()) o.references = ReadPairsCsv(f.pairs);
  o.hard_offset = f.hard_offset;
  o.random_negatives = f.negatives;
  if (!f.neg_range.empty()) o.negative_range = ParseIndexRange(f.neg_range, "--neg-range");
  o.seed = f.seed;
  o.gt_tolerance = tolerance;
  return BuildCalibrationSets(o, queries, references);
}

nlohmann::json RecordedOptions(const CalibrateFlags& f) {
  return {{"model", f.model.model},
          {"query", f.query},
          {"reference", f.reference},
          {"calib", f.calib},
          {"pairs", f.pairs},
          {"sets", f.sets},
          {"hard_offset", f.hard_offset},
          {"negatives", f.negatives},
          {"neg_range", f.neg_range},
          {"gt_tolerance", f.gt_tolerance},
          {"seed", f.seed},
          {"batch_size", f.batch_size},
          {"cap", f.cap},
          {"score", f.score},
          {"vote", f.vote},
          {"filter_layer", f.filter_layer},
          {"extract_layer", f.extract_layer}};
}

void RunCalibrate(const CalibrateFlags& f) {
  if (f.out.empty()) throw Error("--out is required");
  const std::vector<std::string> queries = ListImages(f.query);
  const std::vector<std::string> references = ListImages(f.reference);
  CalibrationRunOptions run;
  run.sets =
      BuildSets(f, static_cast<int64_t>(queries.size()), static_cast<int64_t>(references.size()));
  Model model = LoadModel(f.model.ToSource(), NetworkOptions{f.model.threads});
  run.search.filter_layer = f.filter_layer;
  run.search.extract_layer = f.extract_layer;
  run.search.batch_size = f.batch_size;
  run.search.cap = f.cap;
  run.search.score = ParseScoreMode(f.score);
  run.search.candidates_per_pass = f.candidates;
  run.query_images = queries;
  run.reference_images = references;
  run.vote_threshold = f.vote;
  run.seed = f.seed;
  nlohmann::json recorded = RecordedOptions(f);
  recorded["preprocessing"] = model.preprocessing.Describe();
  run.options = recorded;
  run.checkpoint_path = CheckpointPathFor(f.out);
  run.resume = f.resume;
  run.stop_after = f.stop_after;
  run.quiet = f.quiet;

  const CalibrationRunResult result = RunCalibration(model, run);
  if (!result.complete) {
    fmt::print(stderr, "stopped after {} set(s) as asked; continue with --resume ({})\n",
               f.stop_after, run.checkpoint_path);
    return;
  }
  WriteCalibratedFilter(f.out, result.record);
  if (!f.plots.empty()) {
    std::filesystem::create_directories(f.plots);
    for (size_t i = 0; i < result.record.sets.size(); ++i) {
      PlotSetCurve(result.record.sets[i],
                   (std::filesystem::path(f.plots) / fmt::format("set_{:03d}.png", i)).string());
    }
    PlotVotes(result.record.votes, static_cast<int64_t>(result.record.sets.size()), f.vote,
              (std::filesystem::path(f.plots) / "votes.png").string());
  }
  std::filesystem::remove(run.checkpoint_path);
  fmt::print("calibrated {} -> {} on {} sets ({}): removes {} of {} maps; wrote {}\n",
             f.filter_layer, f.extract_layer, result.record.sets.size(),
             result.record.options.value("strategy", ""), result.record.removed_channels.size(),
             result.record.channels, f.out);
}

}  // namespace

void RegisterCalibrate(CLI::App& app) {
  auto* c = app.add_subcommand("calibrate",
                               "Learn which feature maps of an early layer to remove (greedy "
                               "triplet-loss search, method.md §4-5)");
  auto f = std::make_shared<CalibrateFlags>();
  AddModelFlags(*c, f->model);
  c->add_option("--filter-layer", f->filter_layer, "Layer whose maps are removed (F)")->required();
  c->add_option("--extract-layer", f->extract_layer,
                "Layer the descriptors come from (E): F itself or a later layer")
      ->required();
  c->add_option("--query", f->query, "Query image folder (the changed condition)")->required();
  c->add_option("--reference", f->reference, "Reference image folder (the database)")->required();
  c->add_option("--calib", f->calib, "Calibration query indices S:T:E (E included), 0-based");
  c->add_option("--pairs", f->pairs,
                "CSV with header query,reference giving each query's matching reference "
                "(default: the same index, frame-aligned traverses)");
  c->add_option("--sets", f->sets,
                "Explicit sets: CSV without header, rows query,reference,neg1,neg2,...");
  c->add_option("--hard-offset", f->hard_offset,
                "Frames from the reference to the hard negative (default 50)");
  c->add_option("--negatives", f->negatives, "Random negatives per set (default 4)");
  c->add_option("--neg-range", f->neg_range,
                "Reference frames A:B the random negatives come from (default: all)");
  c->add_option("--gt-tolerance", f->gt_tolerance,
                "Ground-truth tolerance in frames; --hard-offset must be larger");
  c->add_option("--seed", f->seed, "Seed of the random negatives (default 1)");
  c->add_option("--batch-size", f->batch_size,
                "Maps removed per greedy iteration (default 4; 1 = exact unbatched greedy)");
  c->add_option("--cap", f->cap, "Most maps removed, as a fraction of F's channels (default 0.5)");
  c->add_option("--score", f->score,
                "Which iteration to keep: true = best J of the stored selection (default), "
                "reference = best single-map value (the authors' code)");
  c->add_option("--vote", f->vote,
                "Remove the maps selected by more than this fraction of the sets (default 0.66)");
  c->add_option("--candidates-per-pass", f->candidates,
                "Candidates stacked in one forward pass (default 32; memory vs speed)");
  c->add_option("--plots", f->plots, "Folder for PNG plots (per set curves, votes)");
  c->add_option("--out", f->out, "Output filter JSON (see docs/filter_format.md)")->required();
  c->add_flag("--resume", f->resume,
              "Continue an interrupted run from the checkpoint beside --out");
  c->add_option("--stop-after", f->stop_after,
                "Stop after this many sets, keeping the checkpoint (for testing --resume)");
  c->add_flag("--quiet", f->quiet, "No progress output");
  c->callback([f]() { RunCalibrate(*f); });
}

}  // namespace vprfilter::cli
