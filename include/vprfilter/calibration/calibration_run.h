#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/calibration/calibrated_filter.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/model/model.h"

namespace vprfilter {

// A whole calibration: the search on every set, votes, the final filter (method.md sections 4-5).
struct CalibrationRunOptions {
  SearchOptions search;
  std::vector<CalibrationSet> sets;
  std::vector<std::string> query_images;      // natural-sorted query folder
  std::vector<std::string> reference_images;  // natural-sorted reference folder
  double vote_threshold = 0.66;               // remove channels with votes > threshold x sets
  uint64_t seed = 1;                          // recorded in the filter (drew the negatives)
  nlohmann::json options = nlohmann::json::object();  // every option, recorded in the filter
  // A checkpoint is written here after every set (atomically); empty = none. It is removed once
  // the run completes.
  std::string checkpoint_path;
  bool resume = false;      // continue from the checkpoint (Error if its options differ)
  int64_t stop_after = -1;  // stop after this many sets in this run (-1: never), for tests
  bool quiet = false;       // no progress lines
};

struct CalibrationRunResult {
  bool complete = false;     // false: stopped by stop_after; the checkpoint holds the sets
  CalibrationRecord record;  // the whole record when complete
};

CalibrationRunResult RunCalibration(Model& model, const CalibrationRunOptions& options);

// Path of the checkpoint beside an output filter file.
std::string CheckpointPathFor(const std::string& out);

}  // namespace vprfilter
