#pragma once

#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/calibration/calibration_run.h"
#include "vprfilter/calibration/calibration_set.h"
#include "vprfilter/core/callbacks.h"
#include "vprfilter/descriptors/descriptor_cache.h"
#include "vprfilter/descriptors/pixel_descriptor.h"
#include "vprfilter/evaluation/paired_comparison.h"
#include "vprfilter/matching/distance.h"
#include "vprfilter/model/model.h"
#include "vprfilter/parallel/communicator.h"
#include "vprfilter/sequence/seqslam.h"

namespace vprfilter {

// Where a comparison row's descriptors come from (config key "baselines", docs/experiment.md).
enum class BaselineSource {
  kModel,        // "model" + "layer": any other model card or file and layer, no filter
  kDescriptors,  // "reference_descriptors" + "query_descriptors": .npy computed elsewhere
  kPixels,       // "descriptor": "seqslam-pixels"
};

// A comparison row, evaluated under the grid's protocol (the same test queries, references,
// ground truth and window) after the grid's rows.
struct ExperimentBaseline {
  std::string name;  // "name": shown in the tables, charts and results.json (required, unique)
  BaselineSource source = BaselineSource::kModel;
  ModelSource model;  // kModel: "model" (card or file), "weights", "resize"
  std::string layer;  // kModel: "layer"
  // kDescriptors: float32 .npy or descriptor store manifests (.json, descriptor_store.h), one row
  // per image of the config's reference / query folder in the natural folder order (all images; the
  // experiment selects the test rows).
  std::string reference_descriptors, query_descriptors;
  // kDescriptors: "distance" (cosine | sad; default cosine). kModel: cosine; kPixels: sad.
  DistanceKind distance = DistanceKind::kCosine;
  PixelDescriptorOptions pixels;  // kPixels: "width", "height", "patch_size"
};

// The paper's experiment grid on one dataset (method.md section 9), read from a JSON config
// (docs/experiment.md documents every key and default).
struct ExperimentConfig {
  std::string name;
  std::string config_path;
  ModelSource model;                         // "model" (card or file), "weights", "resize"
  std::string reference_dir, query_dir;      // "reference", "query"
  int64_t gt_tolerance = 0;                  // "gt_tolerance": frame-aligned ground truth
  int64_t window = -1;                       // "window": quality window (default: the tolerance)
  std::vector<int64_t> calibration_queries;  // "calibration.queries" (excluded from the test)
  // "calibration.grid_sets": the first n calibration sets calibrate every pair except the
  // headline pair, which uses all of them (0 = all sets for every pair).
  int64_t grid_sets = 0;
  // "calibration.negative_range": reference frames the random negatives come from (default all).
  std::optional<IndexRange> negative_range;
  // "calibration.*": defaults of the library's calibration options.
  int64_t hard_offset = CalibrationSetOptions{}.hard_offset;
  int64_t negatives = CalibrationSetOptions{}.random_negatives;
  int64_t batch_size = FilterSearchOptions{}.batch_size;
  uint64_t seed = CalibrationSetOptions{}.seed;
  double cap = FilterSearchOptions{}.cap;
  double vote = kDefaultVoteThreshold;
  // "calibration.objective" / "aggregate" / "cut": the variants of docs/calibration.md (defaults:
  // the paper's). calibration_counts needs aggregate vote and cut own.
  SearchObjective objective = FilterSearchOptions{}.objective;
  // "calibration.search" / "screen": the gradient-screened search and its M (default: exact).
  SearchMode search = FilterSearchOptions{}.search;
  int64_t screen = FilterSearchOptions{}.screen;
  AggregationMode aggregate = CalibrationRunOptions{}.aggregate;
  CutMode cut = CalibrationRunOptions{}.cut;
  // "calibration.method" ("greedy" | "soft") and "calibration.soft": {SoftFilterOptions fields}:
  // with soft, every calibrated pair gives the rows soft, soft-random, soft-hard and random
  // instead of early / same-layer and random (calibration_counts needs greedy).
  CalibrationMethod method = CalibrationRunOptions{}.method;
  SoftFilterOptions soft;
  std::vector<std::string> extraction_layers;  // "extraction_layers"
  std::vector<std::string> filter_layers;      // "filter_layers" (early layers; used before E)
  bool same_layer = true;                      // "same_layer": also F = E
  std::vector<int64_t> calibration_counts;     // "calibration_counts": sweep per extraction layer
  bool random_control = true;                  // "random_control": a random filter per early one
  uint64_t random_seed = 1;                    // "random_seed"
  int64_t describe_batch = DescribeImagesOptions{}.batch_size;  // "describe_batch"
  // "headline": {"filter_layer", "extraction_layer"}: the pair calibrated on all sets and swept
  // by `calibration_counts` (empty: every pair uses all sets, the sweep runs per extraction layer).
  std::string headline_filter_layer, headline_extraction_layer;
  // The test set (docs/experiment.md, "Test set"). "test_queries" / "test_references": index
  // ranges "S:T:E" of the query and reference folders (absent: every query but the calibration
  // queries, every reference); the test queries must not include a calibration query.
  std::optional<IndexRange> test_queries, test_references;
  // "exclude_dark_below": drop test queries whose image or frame-aligned reference has a mean grey
  // level (0..255) below this (0 = keep all); a dark calibration query or reference is an error.
  double exclude_dark_below = 0;
  // "exclude_duplicates": drop test queries whose file or frame-aligned reference file is
  // byte-identical to another frame of its traverse (such frames name no single place).
  bool exclude_duplicates = false;
  // "baselines": comparison rows after the grid (ExperimentBaseline).
  std::vector<ExperimentBaseline> baselines;
  // "sequence": an object of SequenceOptions fields (docs/sequence.md), or a list of them. Each
  // adds a SeqSLAM twin after every row, on the same descriptors (docs/experiment.md).
  std::vector<SequenceOptions> sequences;
  // "comparison": {"resamples", "confidence", "seed"}: the paired bootstrap of every row's
  // comparison with its no-filter row and random control (docs/experiment.md, "Comparisons").
  PairedBootstrapOptions comparison;
};

ExperimentConfig ReadExperimentConfig(const std::string& path);

// What a row of the results table measures.
enum class ExperimentRowKind {
  kNone,              // no filter
  kSameLayer,         // a filter calibrated at the extraction layer itself (F = E)
  kEarly,             // a filter calibrated at an earlier layer F
  kRandom,            // the random control of an early filter (as many maps, drawn at random)
  kCalibrationCount,  // the early filter voted from the first n calibration sets
  kBaseline,          // a comparison row of "baselines" (ExperimentBaseline)
  kSoft,              // a soft filter (calibration.method soft) at F (F = E too, with same_layer)
  kSoftRandom,        // the random control of a soft filter: its weights permuted over channels
  kSoftHard,          // the soft filter thresholded into a hard filter (random control: kRandom)
};
// The names the tables, files and charts use: "none" | "same-layer" | "early" | "random" |
// "calibration-count" | "baseline" | "soft" | "soft-random" | "soft-hard".
const char* ToString(ExperimentRowKind kind);
// The inverse; Error naming the text for any other.
ExperimentRowKind ExperimentRowKindFromString(const std::string& text);

// One row of the results table.
struct ExperimentRow {
  std::string extraction_layer;  // kBaseline: the baseline's layer, empty without one
  ExperimentRowKind kind = ExperimentRowKind::kNone;
  std::string filter_layer;  // empty for kNone
  int64_t maps_removed = 0;
  int64_t calibration_sets = 0;
  std::string baseline;  // kBaseline: ExperimentBaseline::name
  // A sequence twin: the row's descriptors matched by SeqSLAM with these options.
  std::optional<SequenceOptions> sequence;
  nlohmann::json metrics;  // MetricsToJson of the evaluation on the test queries
  // Per evaluated test query (named by its query folder index): what the comparisons resample.
  QueryOutcomes outcomes;
  // The comparisons are made once every row is measured: ExperimentOptions::row_done sees them
  // empty, ExperimentResult::rows filled.
  // This row (B) against rows[no_filter_row] (A): the no-filter row of the same extraction layer
  // and matching (a baseline: of the headline's, else the first, extraction layer). Empty for
  // that row itself (docs/experiment.md, "Comparisons").
  std::optional<PairedComparison> vs_no_filter;
  int64_t no_filter_row = -1;
  // An early or soft-hard filter (B) against its random control rows[random_control_row] (A: the
  // random filter of the same layer and size, same matching), a soft filter against its permuted
  // weights (soft-random); empty for every other kind.
  std::optional<PairedComparison> vs_random_control;
  int64_t random_control_row = -1;
};

// The row's configuration as the tables name it: "no filter", "early fire3/concat",
// "fire2/concat filter, 1 set", ..., a baseline's name; a sequence twin adds " + SeqSLAM"
// (" + SeqSLAM causal" for the causal placement).
std::string ConfigurationName(const ExperimentRow& row);

// The results table as results.md and the `experiment` command show it: the column headers, one
// row of cells per ExperimentRow (numbers as printed, "-" where a row has no comparison), and the
// notes that explain the comparison columns and the "(= floor)" marker.
struct ExperimentTable {
  std::vector<std::string> headers;
  std::vector<std::vector<std::string>> cells;
  std::vector<std::string> notes;
};
ExperimentTable MakeExperimentTable(const ExperimentConfig& config,
                                    const std::vector<ExperimentRow>& rows);

// A descriptor pass of the experiment: `done` of `total` images of `what` ("references",
// "test queries") described at `layer` (a pixel baseline: its PixelDescriptorOptions::Describe()).
// Reported with done = 0 when the pass starts, then after every batch.
struct DescribeProgress {
  std::string what;
  std::string layer;
  size_t done = 0, total = 0;
};

// A calibration F -> E on `sets` sets starts (a filter reused from an earlier run is not one).
struct CalibrationStart {
  std::string filter_layer, extract_layer;
  size_t sets = 0;
};

// Every callback may be empty: nothing is reported then.
struct ExperimentOptions {
  std::string out_dir;  // required
  DescriptorCacheOptions cache;
  NetworkOptions network;
  std::function<void(const CalibrationStart&)> calibration_started;
  CalibrationProgressCallback calibration_progress;  // the progress of each calibration
  std::function<void(const DescribeProgress&)> describe_progress;
  std::function<void(const ExperimentRow&)> row_done;  // a row is measured (rows in order)
  // Asked between calibration sets and iterations (CalibrationRunOptions::should_stop), before
  // every row and after every described batch; true stops the run: CalibrationStopped during a
  // calibration, else Stopped. The same config and out_dir then continue it (finished filters
  // are reused, a stopped calibration resumes from its checkpoint, descriptors come from the
  // cache). Empty (the default): never stops. Asked only in a single process.
  StopCallback should_stop;
  // The ranks the calibration sets and the describing are spread over (docs/scaling.md); null:
  // this process. Every rank runs RunExperiment with the same config. Rank 0 matches, evaluates,
  // runs the baselines and writes every file; the other ranks read the filters rank 0 wrote, so
  // out_dir must be on a filesystem all ranks see. Only rank 0's result holds rows and files.
  Communicator* communicator = nullptr;
};

// The frames the grid is tested on, and why candidates were dropped (indices into the folders).
struct ExperimentTestSet {
  std::vector<int64_t> queries;             // ascending
  std::vector<int64_t> references;          // the test database, ascending
  std::vector<int64_t> excluded_dark;       // candidate test queries dropped by exclude_dark_below
  std::vector<int64_t> excluded_duplicate;  // ... by exclude_duplicates (and not dark)
};

// The test set `config` selects from folders of `num_queries` and `num_references` images with
// these files (the mean grey levels and contents are read only when an exclusion asks for them).
// Errors name the config key.
ExperimentTestSet SelectExperimentTestSet(const ExperimentConfig& config,
                                          const std::vector<std::string>& query_images,
                                          const std::vector<std::string>& reference_images);

struct ExperimentResult {
  ExperimentTestSet test_set;
  std::vector<ExperimentRow> rows;  // per extraction layer: grid rows, then its sweep; baselines
  std::vector<std::string> files;   // tables and charts written, relative to out_dir
};

// Runs the grid, writes out_dir/results.{md,csv,json}, the bar charts (max_f1.png,
// max_f1_<E>.png, calibration_count.png), per filter a report in out_dir/reports/, and the
// calibrated filters in out_dir/filters/ (reused by a later run with the same options).
ExperimentResult RunExperiment(const ExperimentConfig& config, const ExperimentOptions& options);

}  // namespace vprfilter
