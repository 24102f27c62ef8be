#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/calibration/aggregation.h"
#include "vprfilter/calibration/calibrated_filter.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/model/model.h"

namespace vprfilter {

// What a calibration run reports while it runs.
struct CalibrationProgress {
  enum class Event {
    kResumed,    // a checkpoint was read: `sets_done` of `sets` are done already
    kIteration,  // iteration `iteration` of `iterations` of set `set` is done
    kSetDone,    // set `set` is done (and checkpointed)
  };
  Event event = Event::kIteration;
  size_t set = 0;                         // 1-based index of the set (kIteration, kSetDone)
  size_t sets = 0;                        // sets in the whole run
  size_t sets_done = 0;                   // kResumed: sets read from the checkpoint
  std::string checkpoint_path;            // kResumed
  int64_t query = 0, reference = 0;       // the set's query and reference indices
  int64_t iteration = 0, iterations = 0;  // kIteration
  // kIteration: this iteration's own time; kSetDone: the time since this run's first set began.
  double seconds = 0;
  // Estimated time to the end of the set (kIteration) or of the run (kSetDone).
  double eta_seconds = 0;
  size_t maps_selected = 0;  // kSetDone: maps the set's search selected
};
using CalibrationProgressCallback = std::function<void(const CalibrationProgress&)>;

// A whole calibration: the search on every set, votes, the final filter (method.md sections 4-5).
struct CalibrationRunOptions {
  SearchOptions search;
  std::vector<CalibrationSet> sets;
  std::vector<std::string> query_images;          // natural-sorted query folder
  std::vector<std::string> reference_images;      // natural-sorted reference folder
  double vote_threshold = kDefaultVoteThreshold;  // remove channels with votes > threshold x sets
  uint64_t seed = 1;                              // recorded in the filter (drew the negatives)
  nlohmann::json options = nlohmann::json::object();  // every option, recorded in the filter
  // A checkpoint is written here after every set (atomically); empty = none. It is removed once
  // the run completes.
  std::string checkpoint_path;
  bool resume = false;      // continue from the checkpoint (Error if its options differ)
  int64_t stop_after = -1;  // stop after this many sets in this run (-1: never), for tests
  CalibrationProgressCallback progress;  // empty: nothing is reported
};

struct CalibrationRunResult {
  bool complete = false;     // false: stopped by stop_after; the checkpoint holds the sets
  CalibrationRecord record;  // the whole record when complete
};

CalibrationRunResult RunCalibration(Model& model, const CalibrationRunOptions& options);

// Path of the checkpoint beside an output filter file.
std::string CheckpointPathFor(const std::string& out);

}  // namespace vprfilter
