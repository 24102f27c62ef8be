#pragma once

// The calibrated filter file: a feature map filter (filtering/feature_map_filter.h) whose extra
// keys record how it was made. Every key is documented in docs/filter_format.md.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/calibration/calibration_types.h"
#include "vprfilter/calibration/soft_filter.h"
#include "vprfilter/filtering/feature_map_filter.h"
#include "vprfilter/model/model_identity.h"

namespace vprfilter {

struct CalibrationRecord {
  ModelIdentity model;                    // omitted from the file when it has no files
  std::string filter_layer;               // F
  std::string extract_layer;              // E
  int64_t channels = 0;                   // C, the channels of F's output
  std::vector<int64_t> removed_channels;  // the final filter (ascending, from the vote rule)
  std::vector<int64_t> votes;             // C entries: sets whose selection removed channel j
  std::vector<SetResult> sets;            // one per calibration set, in calibration order
  std::optional<SetResult> joint;         // aggregate joint: the one search over all sets
  // Method soft (CalibrationMethod::kSoft): the training's result and the sets it trained on
  // (`sets`, `votes` and `removed_channels` are then empty; the weights are the filter).
  std::optional<SoftFilterResult> soft;
  std::vector<CalibrationSet> soft_sets;
  nlohmann::json options = nlohmann::json::object();  // every option of the run, by flag name
  uint64_t seed = 1;                                  // seed of the negatives' draws
  nlohmann::json timings = nlohmann::json::object();  // wall times in seconds, by phase
  std::string tool_version;                           // ToolkitVersion() when empty
};

// One set: {"indices": [q, r, n1, ...], "objective_unfiltered", "selected_channels",
// "best_iteration", "seconds", "curve": [{"num_removed", "objective", "positive_distance",
// "negative_distance", "best_single"}, ...]}, and only when they are set "removal_order" (when
// non-empty), "own_best_iteration" and "validation_seconds" (cut validated), and per iteration
// "validation_objective".
nlohmann::json SetResultToJson(const SetResult& result);

// The joint search's result (aggregate joint): SetResultToJson without "indices", and back
// (Error naming `where` and the key).
nlohmann::json JointResultToJson(const SetResult& joint);
SetResult JointResultFromJson(const nlohmann::json& doc, const std::string& where);

// The whole file as JSON (filter_layer and removed_channels at the top level, so that
// ReadFeatureMapFilter reads it as a filter).
nlohmann::json CalibrationToJson(const CalibrationRecord& record);

// Checks the record (channel indices below `channels`, votes of length `channels`) and writes it
// atomically. Error naming the file.
void WriteCalibratedFilter(const std::string& path, const CalibrationRecord& record);

// The soft training's record under the filter file's "soft" key (docs/filter_format.md), with
// `sets` as index lists [q, r, n1, ...].
nlohmann::json SoftFilterResultToJson(const SoftFilterResult& result,
                                      const std::vector<CalibrationSet>& sets);

// The soft-hard filter of a soft filter file's filter: its "soft" record's hard_removed_channels
// on the same layer, without weights, the soft file's other keys kept. Error naming `where` when
// `soft` has no "soft" record.
FeatureMapFilter HardFilterOfSoft(const FeatureMapFilter& soft, const std::string& where);

// Reads per-set results back (resume checkpoints, tools that inspect a filter). `doc` is either
// the array of sets or an object holding it under "sets" (a whole filter file). Every field of
// SetResultToJson is required; Error naming `where`, the set and the key otherwise. Files without
// full per-set results (such as one imported from MATLAB) are rejected.
std::vector<SetResult> SetResultsFromJson(const nlohmann::json& doc,
                                          const std::string& where = "calibration sets");

}  // namespace vprfilter
