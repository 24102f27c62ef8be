#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/descriptors/descriptor_cache.h"
#include "vprfilter/model/model.h"

namespace vprfilter {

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
  int64_t hard_offset = 50, negatives = 4, batch_size = 4;
  uint64_t seed = 1;
  double cap = 0.5, vote = 0.66;
  std::vector<std::string> extraction_layers;  // "extraction_layers"
  std::vector<std::string> filter_layers;      // "filter_layers" (early layers; used before E)
  bool same_layer = true;                      // "same_layer": also F = E
  std::vector<int64_t> calibration_counts;     // "calibration_counts": sweep per extraction layer
  bool random_control = true;                  // "random_control": a random filter per early one
  uint64_t random_seed = 1;                    // "random_seed"
  int64_t describe_batch = 16;                 // "describe_batch"
};

ExperimentConfig ReadExperimentConfig(const std::string& path);

// One row of the results table.
struct ExperimentRow {
  std::string extraction_layer;
  std::string kind;          // "none" | "same-layer" | "early" | "random" | "calibration-count"
  std::string filter_layer;  // empty for "none"
  int64_t maps_removed = 0;
  int64_t calibration_sets = 0;
  nlohmann::json metrics;  // MetricsToJson of the evaluation on the test queries
};

// The row's configuration as the tables name it: "no filter", "early fire3/concat",
// "fire2/concat filter, 1 set", ...
std::string ConfigurationName(const ExperimentRow& row);

struct ExperimentOptions {
  std::string out_dir;
  DescriptorCacheOptions cache;
  bool quiet = false;
  NetworkOptions network;
};

struct ExperimentResult {
  std::vector<ExperimentRow> rows;  // per extraction layer: grid rows, then its sweep
  std::vector<std::string> files;   // tables and charts written, relative to out_dir
};

// Runs the grid, writes out_dir/results.{md,csv,json}, the bar charts (max_f1.png,
// max_f1_<E>.png, calibration_count.png), per filter a report in out_dir/reports/, and the
// calibrated filters in out_dir/filters/ (reused by a later run with the same options).
ExperimentResult RunExperiment(const ExperimentConfig& config, const ExperimentOptions& options);

}  // namespace vprfilter
