#pragma once

// CalibrateFilter: the whole calibration job behind `vprfilter calibrate` (method.md §4-5): list
// both folders, build the calibration sets, run the greedy search on every set with checkpoints,
// vote, and write the filter file (docs/filter_format.md) and optional plots. The CLI and Python
// call this one function, so the same options give the same file.

#include <cstdint>
#include <string>

#include "vprfilter/calibration/aggregation.h"
#include "vprfilter/calibration/calibration_run.h"
#include "vprfilter/calibration/calibration_set.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/model/model.h"

namespace vprfilter {

struct CalibrateOptions {
  ModelSource model;    // the network and its preprocessing (required)
  int num_threads = 0;  // forward-pass threads for this call; 0 = all cores
  // NetworkOptions::precision of the loaded network: the forward passes to the filter layer (and
  // to the extraction layer when they are the same). The exact search's evaluation of candidates
  // beyond the filter layer builds its own sub-networks (src/calibration), which stay f32.
  ComputePrecision precision = ComputePrecision::kFloat32;
  std::string query_dir;      // query image folder: the changed condition (required)
  std::string reference_dir;  // reference image folder: the database (required)
  // F, E, maps removed per iteration, cap, score mode, candidates per pass (F and E required).
  FilterSearchOptions search;
  // The calibration sets: query indices "S:T:E" (END included, 0-based) with the set options
  // below, or explicit sets from `sets_csv` (rows query,reference,neg1,...). Exactly one.
  std::string calib;
  std::string sets_csv;
  // CSV query,reference giving each calibration query's matching reference; empty: the same
  // index (frame-aligned traverses).
  std::string pairs_csv;
  // Reference frames "S:T:E" the random negatives are drawn from; empty: all.
  std::string negative_range;
  // hard_offset, random_negatives and seed are used from here (queries, references,
  // negative_range and gt_tolerance come from the fields of this struct).
  CalibrationSetOptions sets;
  // Ground-truth tolerance in frames when known (the hard offset must then be larger); -1:
  // unknown.
  int64_t gt_tolerance = -1;
  // Remove the maps selected by more than this fraction of the sets (aggregate vote).
  double vote_threshold = kDefaultVoteThreshold;
  // vote (the paper's): a search per set, then the vote; joint: one search on the sum of the
  // sets' objectives, whose selection is the filter.
  AggregationMode aggregate = AggregationMode::kVote;
  // own (the paper's): each set's best iteration on its own images; validated: the best mean
  // objective on the other sets' images (aggregate vote, at least 2 sets).
  CutMode cut = CutMode::kOwn;
  // greedy (the paper's): the search above; soft: the learned soft filter with `soft` (F, E,
  // objective and cap from `search`; no checkpoint, one process).
  CalibrationMethod method = CalibrationMethod::kGreedy;
  SoftFilterOptions soft;
  // Method soft, optional: also write the soft-hard filter (the weights thresholded at
  // soft.hard_threshold under search.cap) here.
  std::string hard_out;
  std::string out;          // the filter JSON (required); its checkpoint is written beside it
  std::string plots_dir;    // optional: set_NNN.png per set and votes.png
  bool resume = false;      // continue from the checkpoint beside `out`
  int64_t stop_after = -1;  // stop after this many sets in this call (-1: never), for tests
  CalibrationProgressCallback progress;  // per iteration and per set; empty: nothing reported
  // Asked between sets and greedy iterations (CalibrationRunOptions::should_stop); true stops the
  // job with CalibrationStopped, writing no filter and keeping the checkpoint for `resume`.
  // Empty (the default): never stops.
  StopCallback should_stop;
  // The ranks the sets are spread over (CalibrationRunOptions::communicator); null: this
  // process. Only rank 0 writes the filter, the plots and the checkpoint.
  Communicator* communicator = nullptr;

  // Error naming the field for a missing folder, layer or output, both or neither of calib and
  // sets_csv, a vote threshold outside [0, 1], cut validated with aggregate joint, num_threads <
  // 0, method soft with aggregate joint, cut validated or resume (or soft's own Check), or
  // hard_out without method soft.
  void Check() const;
};

// The options recorded in the filter file under "options", keyed as the CLI's flags are;
// "objective", "search", "aggregate" and "cut" only when they are not the defaults
// (RecordCalibrationModes).
nlohmann::json RecordedCalibrateOptions(const CalibrateOptions& options,
                                        const std::string& preprocessing);

// Runs the job. `complete` is false when stop_after stopped it (the checkpoint holds the sets);
// otherwise the filter (and plots) are written and the checkpoint removed.
CalibrationRunResult CalibrateFilter(const CalibrateOptions& options);

}  // namespace vprfilter
