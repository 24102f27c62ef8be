#include <fmt/format.h>

#include <filesystem>
#include <optional>

#include "commands.h"
#include "model_options.h"
#include "option_binding.h"
#include "progress_output.h"
#include "vprfilter/calibration/calibration_plots.h"
#include "vprfilter/calibration/calibration_run.h"
#include "vprfilter/calibration/calibration_set.h"
#include "vprfilter/core/error.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter::cli {
namespace {

// The flags write into the library's options where they map one to one, so that the defaults are
// the structs' own (and --help shows them).
struct CalibrateFlags {
  ModelFlags model;
  std::string query, reference, calib, pairs, sets, neg_range, out, plots;
  std::string score = ScoreModeName(SearchOptions{}.score);
  CalibrationSetOptions set_options;  // hard_offset, random_negatives, seed
  SearchOptions search;               // layers, batch_size, cap, candidates_per_pass
  CalibrationRunOptions run;          // vote_threshold, resume, stop_after
  int64_t gt_tolerance = -1;          // < 0: unknown
  bool quiet = false;
};

std::optional<int64_t> Tolerance(const CalibrateFlags& f) {
  return f.gt_tolerance >= 0 ? std::optional<int64_t>(f.gt_tolerance) : std::nullopt;
}

std::vector<CalibrationSet> BuildSets(const CalibrateFlags& f, int64_t queries,
                                      int64_t references) {
  if (!f.sets.empty()) {
    if (!f.calib.empty()) throw Error("--calib and --sets exclude each other");
    return ReadSetsCsv(f.sets, queries, references, Tolerance(f));
  }
  if (f.calib.empty()) throw Error("give the calibration queries with --calib S:T:E or --sets");
  CalibrationSetOptions o = f.set_options;
  o.queries = Expand(ParseIndexRange(f.calib, "--calib"));
  if (!f.pairs.empty()) o.references = ReadPairsCsv(f.pairs);
  if (!f.neg_range.empty()) o.negative_range = ParseIndexRange(f.neg_range, "--neg-range");
  o.gt_tolerance = Tolerance(f);
  return BuildCalibrationSets(o, queries, references);
}

nlohmann::json RecordedOptions(const CalibrateFlags& f) {
  return {{"model", f.model.model},
          {"query", f.query},
          {"reference", f.reference},
          {"calib", f.calib},
          {"pairs", f.pairs},
          {"sets", f.sets},
          {"hard_offset", f.set_options.hard_offset},
          {"negatives", f.set_options.random_negatives},
          {"neg_range", f.neg_range},
          {"gt_tolerance", f.gt_tolerance},
          {"seed", f.set_options.seed},
          {"batch_size", f.search.batch_size},
          {"cap", f.search.cap},
          {"score", f.score},
          {"vote", f.run.vote_threshold},
          {"filter_layer", f.search.filter_layer},
          {"extract_layer", f.search.extract_layer}};
}

void RunCalibrate(const CalibrateFlags& f) {
  if (f.out.empty()) throw Error("--out is required");
  const std::vector<std::string> queries = ListImages(f.query);
  const std::vector<std::string> references = ListImages(f.reference);
  CalibrationRunOptions run = f.run;
  run.sets =
      BuildSets(f, static_cast<int64_t>(queries.size()), static_cast<int64_t>(references.size()));
  Model model = LoadModel(f.model.ToSource(), NetworkOptions{f.model.threads});
  run.search = f.search;
  run.search.score = ParseScoreMode(f.score);
  run.query_images = queries;
  run.reference_images = references;
  run.seed = f.set_options.seed;  // recorded: it drew the negatives
  nlohmann::json recorded = RecordedOptions(f);
  recorded["preprocessing"] = model.preprocessing.Describe();
  run.options = recorded;
  run.checkpoint_path = CheckpointPathFor(f.out);
  if (!f.quiet) run.progress = PrintCalibrationProgress;

  const CalibrationRunResult result = RunCalibration(model, run);
  if (!result.complete) {
    fmt::print(stderr, "stopped after {} set(s) as asked; continue with --resume ({})\n",
               run.stop_after, run.checkpoint_path);
    return;
  }
  WriteCalibratedFilter(f.out, result.record);
  if (!f.plots.empty()) {
    std::filesystem::create_directories(f.plots);
    for (size_t i = 0; i < result.record.sets.size(); ++i) {
      PlotSetCurve(result.record.sets[i],
                   (std::filesystem::path(f.plots) / fmt::format("set_{:03d}.png", i)).string());
    }
    PlotVotes(result.record.votes, static_cast<int64_t>(result.record.sets.size()),
              run.vote_threshold, (std::filesystem::path(f.plots) / "votes.png").string());
  }
  std::filesystem::remove(run.checkpoint_path);
  fmt::print("calibrated {} -> {} on {} sets ({}): removes {} of {} maps; wrote {}\n",
             run.search.filter_layer, run.search.extract_layer, result.record.sets.size(),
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
  AddBoundOption(*c, "--filter-layer", f->search.filter_layer, "SearchOptions::filter_layer",
                 "Layer whose maps are removed (F)")
      ->required();
  AddBoundOption(*c, "--extract-layer", f->search.extract_layer, "SearchOptions::extract_layer",
                 "Layer the descriptors come from (E): F itself or a later layer")
      ->required();
  c->add_option("--query", f->query, "Query image folder (the changed condition)")->required();
  c->add_option("--reference", f->reference, "Reference image folder (the database)")->required();
  c->add_option("--calib", f->calib, "Calibration query indices S:T:E (E included), 0-based");
  BindFlag(*c, "--calib", "CalibrationSetOptions::queries");
  c->add_option("--pairs", f->pairs,
                "CSV with header query,reference giving each query's matching reference "
                "(default: the same index, frame-aligned traverses)");
  BindFlag(*c, "--pairs", "CalibrationSetOptions::references");
  c->add_option("--sets", f->sets,
                "Explicit sets: CSV without header, rows query,reference,neg1,neg2,...");
  BindFlag(*c, "--sets", "CalibrationRunOptions::sets");
  AddBoundOption(*c, "--hard-offset", f->set_options.hard_offset,
                 "CalibrationSetOptions::hard_offset",
                 "Frames from the reference to the hard negative");
  AddBoundOption(*c, "--negatives", f->set_options.random_negatives,
                 "CalibrationSetOptions::random_negatives", "Random negatives per set");
  c->add_option("--neg-range", f->neg_range,
                "Reference frames A:B the random negatives come from (default: all)");
  BindFlag(*c, "--neg-range", "CalibrationSetOptions::negative_range");
  c->add_option("--gt-tolerance", f->gt_tolerance,
                "Ground-truth tolerance in frames; --hard-offset must be larger");
  BindFlag(*c, "--gt-tolerance", "CalibrationSetOptions::gt_tolerance");
  BindFlag(*c, "--gt-tolerance", "ReadSetsCsv(gt_tolerance)");
  AddBoundOption(*c, "--seed", f->set_options.seed, "CalibrationSetOptions::seed",
                 "Seed of the random negatives");
  BindFlag(*c, "--seed", "CalibrationRunOptions::seed");
  AddBoundOption(*c, "--batch-size", f->search.batch_size, "SearchOptions::batch_size",
                 "Maps removed per greedy iteration (1 = exact unbatched greedy)");
  AddBoundOption(*c, "--cap", f->search.cap, "SearchOptions::cap",
                 "Most maps removed, as a fraction of F's channels");
  c->add_option("--score", f->score,
                "Which iteration to keep: true = best J of the stored selection, "
                "reference = best single-map value (the authors' code)")
      ->capture_default_str();
  BindFlag(*c, "--score", "SearchOptions::score");
  AddBoundOption(*c, "--vote", f->run.vote_threshold, "CalibrationRunOptions::vote_threshold",
                 "Remove the maps selected by more than this fraction of the sets");
  AddBoundOption(*c, "--candidates-per-pass", f->search.candidates_per_pass,
                 "SearchOptions::candidates_per_pass",
                 "Candidates stacked in one forward pass (memory vs speed)");
  c->add_option("--plots", f->plots, "Folder for PNG plots (per set curves, votes)");
  c->add_option("--out", f->out, "Output filter JSON (see docs/filter_format.md)")->required();
  c->add_flag("--resume", f->run.resume,
              "Continue an interrupted run from the checkpoint beside --out");
  BindFlag(*c, "--resume", "CalibrationRunOptions::resume");
  AddBoundOption(*c, "--stop-after", f->run.stop_after, "CalibrationRunOptions::stop_after",
                 "Stop after this many sets, keeping the checkpoint (for testing --resume; "
                 "-1: never)");
  c->add_flag("--quiet", f->quiet, "No progress output");
  c->callback([f]() { RunCalibrate(*f); });
}

}  // namespace vprfilter::cli
