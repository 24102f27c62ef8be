#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <optional>
#include <utility>

#include "commands.h"
#include "interrupt.h"
#include "model_options.h"
#include "option_binding.h"
#include "parallel_cli.h"
#include "progress_output.h"
#include "test_hold.h"
#include "vprfilter/core/error.h"
#include "vprfilter/facade/calibrate.h"

namespace vprfilter::cli {
namespace {

// The flags write into the library's options, so that the defaults are the structs' own (and
// --help shows them).
struct CalibrateFlags {
  ModelFlags model;
  CalibrateOptions options;
  std::string score = ScoreModeName(FilterSearchOptions{}.score);
  std::string objective = ToString(FilterSearchOptions{}.objective);
  std::string search = ToString(FilterSearchOptions{}.search);
  std::string aggregate = ToString(CalibrateOptions{}.aggregate);
  std::string cut = ToString(CalibrateOptions{}.cut);
  std::string method = ToString(CalibrateOptions{}.method);
  bool quiet = false;
  bool keep_prefix_tokens = false;  // FilterSearchOptions::filter_prefix_tokens = false
};

void RunCalibrate(const CalibrateFlags& f) {
  CalibrateOptions o = f.options;
  o.model = f.model.ToSource();
  o.num_threads = f.model.threads;
  o.precision = ComputePrecisionFromString(f.model.precision);
  o.search.score = ParseScoreMode(f.score);
  o.search.objective = SearchObjectiveFromString(f.objective);
  o.search.search = SearchModeFromString(f.search);
  o.aggregate = AggregationModeFromString(f.aggregate);
  o.cut = CutModeFromString(f.cut);
  o.method = CalibrationMethodFromString(f.method);
  o.search.filter_prefix_tokens = !f.keep_prefix_tokens;
  if (!f.quiet) o.progress = PrintCalibrationProgress;
  o.progress = WithTestHold(std::move(o.progress));
  o.communicator = communicator();
  // The strategy warning is the same on every rank: rank 0 tells it.
  if (!o.communicator || o.communicator->rank() == 0) o.search.warning = PrintWarning;
  const ScopedInterruptHandler interrupt;
  o.should_stop = interrupt.should_stop();
  CalibrationRunResult result;
  try {
    result = CalibrateFilter(o);
  } catch (const CalibrationStopped& stopped) {
    if (o.method == CalibrationMethod::kSoft) {
      throw Interrupted(fmt::format(
          "interrupted ({}): soft calibration stopped; it keeps no checkpoint, so nothing was "
          "written (run the command again)",
          Interrupted::SignalName()));
    }
    // The checkpoint is complete; the same command with --resume continues from it.
    const std::string what = stopped.joint() ? "iterations" : "sets";
    const std::string kept =
        stopped.done() == 0
            ? fmt::format("no {} were finished", what)
            : fmt::format("the checkpoint {} holds {} of {} {}", stopped.checkpoint_path(),
                          stopped.done(), stopped.total(), what);
    throw Interrupted(fmt::format("interrupted ({}): calibration stopped, {}; continue with\n  {}",
                                  Interrupted::SignalName(), kept, CommandLineWith("--resume")));
  }
  if (!IsRootRank()) return;
  if (result.record.soft) {
    const SoftFilterResult& soft = *result.record.soft;
    const auto below = std::count_if(soft.weights.begin(), soft.weights.end(),
                                     [&](float w) { return w < soft.hard_threshold; });
    fmt::print(
        "calibrated a soft filter {} -> {} on {} sets: step size {}, penalty {}, {} steps "
        "(held-out gain {:.4f}); {} of {} weights below {}, the soft-hard filter removes {}; "
        "wrote {}{}\n",
        o.search.filter_layer, o.search.extract_layer, result.record.soft_sets.size(),
        soft.step_size, soft.penalty, soft.steps, soft.held_out_gain, below, result.record.channels,
        soft.hard_threshold, soft.hard_removed_channels.size(), o.out,
        o.hard_out.empty() ? "" : " and " + o.hard_out);
    return;
  }
  if (!result.complete) {
    fmt::print(stderr, "stopped after {} {} as asked; continue with --resume ({})\n", o.stop_after,
               o.aggregate == AggregationMode::kJoint ? "iteration(s)" : "set(s)",
               CheckpointPathFor(o.out));
    return;
  }
  const std::string search =
      o.search.search == SearchMode::kScreened ? fmt::format(", screened {}", o.search.screen) : "";
  fmt::print("calibrated {} -> {} on {} sets ({}{}): removes {} of {} maps; wrote {}\n",
             o.search.filter_layer, o.search.extract_layer, result.record.sets.size(),
             result.record.options.value("strategy", ""), search,
             result.record.removed_channels.size(), result.record.channels, o.out);
}

}  // namespace

void RegisterCalibrate(CLI::App& app) {
  auto* c = app.add_subcommand("calibrate",
                               "Learn which feature maps of an early layer to remove (greedy "
                               "triplet-loss search, docs/method.md §4-5)");
  auto f = std::make_shared<CalibrateFlags>();
  AddModelFlags(*c, f->model);
  AddBoundOption(*c, "--filter-layer", f->options.search.filter_layer,
                 "FilterSearchOptions::filter_layer", "Layer whose maps are removed (F)")
      ->required();
  AddBoundOption(*c, "--extract-layer", f->options.search.extract_layer,
                 "FilterSearchOptions::extract_layer",
                 "Layer the descriptors come from (E): F itself or a later layer")
      ->required();
  c->add_option("--query", f->options.query_dir, "Query image folder (the changed condition)")
      ->required();
  c->add_option("--reference", f->options.reference_dir, "Reference image folder (the database)")
      ->required();
  c->add_option("--calib", f->options.calib,
                "Calibration query indices S:T:E (E included), 0-based");
  BindFlag(*c, "--calib", "CalibrationSetOptions::queries");
  c->add_option("--pairs", f->options.pairs_csv,
                "CSV with header query,reference giving each query's matching reference "
                "(default: the same index, frame-aligned traverses)");
  BindFlag(*c, "--pairs", "CalibrationSetOptions::references");
  c->add_option("--sets", f->options.sets_csv,
                "Explicit sets: CSV without header, rows query,reference,neg1,neg2,...");
  BindFlag(*c, "--sets", "CalibrationRunOptions::sets");
  AddBoundOption(*c, "--hard-offset", f->options.sets.hard_offset,
                 "CalibrationSetOptions::hard_offset",
                 "Frames from the reference to the hard negative");
  AddBoundOption(*c, "--negatives", f->options.sets.random_negatives,
                 "CalibrationSetOptions::random_negatives", "Random negatives per set");
  c->add_option("--neg-range", f->options.negative_range,
                "Reference frames A:B the random negatives come from (default: all)");
  BindFlag(*c, "--neg-range", "CalibrationSetOptions::negative_range");
  c->add_option("--gt-tolerance", f->options.gt_tolerance,
                "Ground-truth tolerance in frames; --hard-offset must be larger");
  BindFlag(*c, "--gt-tolerance", "CalibrationSetOptions::gt_tolerance");
  BindFlag(*c, "--gt-tolerance", "ReadSetsCsv(gt_tolerance)");
  AddBoundOption(*c, "--seed", f->options.sets.seed, "CalibrationSetOptions::seed",
                 "Seed of the random negatives");
  BindFlag(*c, "--seed", "CalibrationRunOptions::seed");
  // The controller's own fields.
  for (const auto& [flag, field] : std::initializer_list<std::pair<const char*, const char*>>{
           {"--query", "CalibrateOptions::query_dir"},
           {"--reference", "CalibrateOptions::reference_dir"},
           {"--calib", "CalibrateOptions::calib"},
           {"--sets", "CalibrateOptions::sets_csv"},
           {"--pairs", "CalibrateOptions::pairs_csv"},
           {"--neg-range", "CalibrateOptions::negative_range"},
           {"--gt-tolerance", "CalibrateOptions::gt_tolerance"},
           {"--vote", "CalibrateOptions::vote_threshold"},
           {"--aggregate", "CalibrateOptions::aggregate"},
           {"--cut", "CalibrateOptions::cut"},
           {"--objective", "CalibrateOptions::search.objective"},
           {"--search", "CalibrateOptions::search.search"},
           {"--screen", "CalibrateOptions::search.screen"},
           {"--out", "CalibrateOptions::out"},
           {"--plots", "CalibrateOptions::plots_dir"},
           {"--filter-layer", "CalibrateOptions::search.filter_layer"},
           {"--method", "CalibrateOptions::method"},
           {"--hard-out", "CalibrateOptions::hard_out"},
           {"--extract-layer", "CalibrateOptions::search.extract_layer"}}) {
    BindFlag(*c, flag, field);
  }
  AddBoundOption(*c, "--batch-size", f->options.search.batch_size,
                 "FilterSearchOptions::batch_size",
                 "Maps removed per greedy iteration (1 = exact unbatched greedy)");
  AddBoundOption(*c, "--cap", f->options.search.cap, "FilterSearchOptions::cap",
                 "Most maps removed, as a fraction of F's channels");
  c->add_option("--score", f->score,
                "Which iteration to keep: true = best J of the stored selection, "
                "reference = best single-map value (the authors' code)")
      ->capture_default_str();
  BindFlag(*c, "--score", "FilterSearchOptions::score");
  c->add_option("--objective", f->objective,
                "Distance of the triplet objective: euclidean = of the raw descriptors (the "
                "paper's), cosine = of the L2-normalised descriptors (as matching ranks)")
      ->capture_default_str();
  BindFlag(*c, "--objective", "FilterSearchOptions::objective");
  c->add_option("--search", f->search,
                "How an iteration chooses: exact = every remaining map evaluated (the paper's), "
                "screened = a forward and a backward pass estimate every map's objective to "
                "first order and only the --screen best are evaluated exactly")
      ->capture_default_str();
  BindFlag(*c, "--search", "FilterSearchOptions::search");
  AddBoundOption(*c, "--screen", f->options.search.screen, "FilterSearchOptions::screen",
                 "--search screened: maps evaluated exactly per iteration");
  AddBoundOption(*c, "--vote", f->options.vote_threshold, "CalibrationRunOptions::vote_threshold",
                 "Remove the maps selected by more than this fraction of the sets");
  c->add_option("--aggregate", f->aggregate,
                "vote = a search per set, then --vote (the paper's); joint = one search on the "
                "sum of all sets' objectives, whose selection is the filter")
      ->capture_default_str();
  BindFlag(*c, "--aggregate", "CalibrationRunOptions::aggregate");
  c->add_option("--cut", f->cut,
                "Where a set's removal order is cut: own = its best iteration on its own images "
                "(the paper's), validated = the best mean objective on the other sets' images")
      ->capture_default_str();
  BindFlag(*c, "--cut", "CalibrationRunOptions::cut");
  AddBoundOption(*c, "--candidates-per-pass", f->options.search.candidates_per_pass,
                 "FilterSearchOptions::candidates_per_pass",
                 "Candidates stacked in one forward pass (memory vs speed)");
  c->add_flag("--keep-prefix-tokens", f->keep_prefix_tokens,
              "A token filter layer (a transformer block): leave the class and register tokens "
              "unfiltered, only the patch tokens lose the removed channels");
  BindFlag(*c, "--keep-prefix-tokens", "FilterSearchOptions::filter_prefix_tokens");
  c->add_option("--method", f->method,
                "greedy = the paper's search per set and vote (with --aggregate / --cut); soft = "
                "the learned soft filter: per-map weights trained by Adam on all sets, settings "
                "chosen by leave-one-set-out validation (docs/method.md)")
      ->capture_default_str();
  BindFlag(*c, "--method", "CalibrationRunOptions::method");
  AddBoundOption(*c, "--step-sizes", f->options.soft.step_sizes, "SoftFilterOptions::step_sizes",
                 "--method soft: Adam step sizes the validation tries");
  AddBoundOption(*c, "--penalties", f->options.soft.penalties, "SoftFilterOptions::penalties",
                 "--method soft: weights of the L1 budget term mean(1 - w) the validation tries");
  AddBoundOption(*c, "--max-steps", f->options.soft.max_steps, "SoftFilterOptions::max_steps",
                 "--method soft: Adam steps of each validation run (the most the filter gets)");
  AddBoundOption(*c, "--validation-interval", f->options.soft.validation_interval,
                 "SoftFilterOptions::validation_interval",
                 "--method soft: steps between held-out measurements");
  AddBoundOption(*c, "--initial-weight", f->options.soft.initial_weight,
                 "SoftFilterOptions::initial_weight", "--method soft: every weight at step 0");
  AddBoundOption(*c, "--initial-jitter", f->options.soft.initial_jitter,
                 "SoftFilterOptions::initial_jitter",
                 "--method soft: standard deviation of the seeded noise on the initial logits");
  AddBoundOption(*c, "--soft-seed", f->options.soft.seed, "SoftFilterOptions::seed",
                 "--method soft: seed of the initial noise, the minibatches and the folds");
  AddBoundOption(*c, "--max-folds", f->options.soft.max_folds, "SoftFilterOptions::max_folds",
                 "--method soft: leave-one-set-out up to this many sets, else this many folds");
  AddBoundOption(*c, "--hard-threshold", f->options.soft.hard_threshold,
                 "SoftFilterOptions::hard_threshold",
                 "--method soft: the soft-hard filter removes the maps weighted below this "
                 "(at most --cap of them)");
  AddBoundOption(*c, "--sets-per-pass", f->options.soft.sets_per_pass,
                 "SoftFilterOptions::sets_per_pass",
                 "--method soft: calibration sets stacked in one pass through F -> E");
  AddBoundOption(*c, "--sets-per-step", f->options.soft.sets_per_step,
                 "SoftFilterOptions::sets_per_step",
                 "--method soft: sets drawn for each Adam step (0: all)");
  c->add_option("--hard-out", f->options.hard_out,
                "--method soft: also write the soft-hard filter (the weights thresholded) here");
  c->add_option("--plots", f->options.plots_dir, "Folder for PNG plots (per set curves, votes)");
  c->add_option("--out", f->options.out, "Output filter JSON (docs/filter_format.md)")->required();
  c->add_flag("--resume", f->options.resume,
              "Continue an interrupted run from the checkpoint beside --out");
  BindFlag(*c, "--resume", "CalibrationRunOptions::resume");
  AddBoundOption(*c, "--stop-after", f->options.stop_after, "CalibrationRunOptions::stop_after",
                 "Stop after this many sets (--aggregate joint: iterations), keeping the "
                 "checkpoint (for testing --resume; -1: never)");
  c->add_flag("--quiet", f->quiet, "No progress output");
  c->callback([f]() { RunCalibrate(*f); });
}

}  // namespace vprfilter::cli
