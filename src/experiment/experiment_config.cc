#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <set>

#include "config_reader.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/experiment/experiment.h"
#include "vprfilter/preprocessing/preprocessing.h"
#include "vprfilter/sequence/sequence_json.h"

namespace vprfilter {

using internal::ConfigReader;
using nlohmann::json;

ExperimentConfig ReadExperimentConfig(const std::string& path) {
  const json doc = ReadJsonObject(path, "experiment config");
  ConfigReader r(doc, "experiment config " + path, std::filesystem::absolute(path).parent_path());
  ExperimentConfig c;
  c.config_path = path;
  c.name = r.Get<std::string>(doc, "name", "", std::filesystem::path(path).stem().string());
  c.model.model = r.Path("model", true);
  c.model.weights = r.Path("weights", false);
  const std::string resize = r.Get<std::string>(doc, "resize", "", "");
  if (!resize.empty()) c.model.resize = ParseResizeMethod(resize);
  c.reference_dir = r.Path("reference", true);
  c.query_dir = r.Path("query", true);
  c.gt_tolerance = r.Get<int64_t>(doc, "gt_tolerance", "", 0, true);
  c.window = r.Get<int64_t>(doc, "window", "", c.gt_tolerance);
  c.extraction_layers = r.Get<std::vector<std::string>>(doc, "extraction_layers", "", {}, true);
  c.filter_layers = r.Get<std::vector<std::string>>(doc, "filter_layers", "", {});
  c.same_layer = r.Get<bool>(doc, "same_layer", "", c.same_layer);
  c.calibration_counts = r.Get<std::vector<int64_t>>(doc, "calibration_counts", "", {});
  c.random_control = r.Get<bool>(doc, "random_control", "", c.random_control);
  c.random_seed = r.Get<uint64_t>(doc, "random_seed", "", c.random_seed);
  c.describe_batch = r.Get<int64_t>(doc, "describe_batch", "", c.describe_batch);
  for (const auto& [key, range] : {std::pair{"test_queries", &c.test_queries},
                                   std::pair{"test_references", &c.test_references}}) {
    const std::string text = r.Get<std::string>(doc, key, "", "");
    if (!text.empty()) *range = ParseIndexRange(text, r.where() + ": key '" + key + "'");
  }
  c.exclude_dark_below = r.Get<double>(doc, "exclude_dark_below", "", c.exclude_dark_below);
  if (!(c.exclude_dark_below >= 0 && c.exclude_dark_below <= 255)) {
    throw Error(r.where() + ": 'exclude_dark_below' must be a grey level in 0..255");
  }
  c.exclude_duplicates = r.Get<bool>(doc, "exclude_duplicates", "", c.exclude_duplicates);
  c.baselines = internal::ReadBaselines(r, doc);
  const json headline = r.Get<json>(doc, "headline", "", json::object());
  if (!headline.empty()) {
    c.headline_filter_layer = r.Get<std::string>(headline, "filter_layer", "headline.", "", true);
    c.headline_extraction_layer =
        r.Get<std::string>(headline, "extraction_layer", "headline.", "", true);
    r.RejectUnknown(headline, "headline.");
    const auto& e = c.extraction_layers;
    const auto& f = c.filter_layers;
    if (std::find(e.begin(), e.end(), c.headline_extraction_layer) == e.end()) {
      throw Error(r.where() + ": 'headline.extraction_layer' " + c.headline_extraction_layer +
                  " is not one of 'extraction_layers'");
    }
    const bool same = c.headline_filter_layer == c.headline_extraction_layer;
    if (same ? !c.same_layer : std::find(f.begin(), f.end(), c.headline_filter_layer) == f.end()) {
      throw Error(r.where() + ": 'headline.filter_layer' " + c.headline_filter_layer +
                  " is not one of 'filter_layers' (or the extraction layer with 'same_layer')");
    }
  }
  const json calibration = r.Get<json>(doc, "calibration", "", json::object(), true);
  // A list of indices, or a range "S:T:E" for the long lists of the Nordland protocol.
  const json queries = r.Get<json>(calibration, "queries", "calibration.", json(), true);
  if (queries.is_string()) {
    c.calibration_queries =
        Expand(ParseIndexRange(queries.get<std::string>(), r.where() + ": 'calibration.queries'"));
  } else {
    c.calibration_queries = r.Get<std::vector<int64_t>>(calibration, "queries", "calibration.", {});
  }
  const std::string negative_range =
      r.Get<std::string>(calibration, "negative_range", "calibration.", "");
  if (!negative_range.empty()) {
    c.negative_range =
        ParseIndexRange(negative_range, r.where() + ": 'calibration.negative_range'");
  }
  // The defaults are ExperimentConfig's own, which are the library options' defaults.
  c.hard_offset = r.Get<int64_t>(calibration, "hard_offset", "calibration.", c.hard_offset);
  c.negatives = r.Get<int64_t>(calibration, "negatives", "calibration.", c.negatives);
  c.seed = r.Get<uint64_t>(calibration, "seed", "calibration.", c.seed);
  c.batch_size = r.Get<int64_t>(calibration, "batch_size", "calibration.", c.batch_size);
  c.cap = r.Get<double>(calibration, "cap", "calibration.", c.cap);
  c.vote = r.Get<double>(calibration, "vote", "calibration.", c.vote);
  c.grid_sets = r.Get<int64_t>(calibration, "grid_sets", "calibration.", c.grid_sets);
  // The library's names; errors name the config key.
  auto mode = [&](const char* key, const char* fallback, const char* expected, auto parse) {
    const std::string text = r.Get<std::string>(calibration, key, "calibration.", fallback);
    try {
      return parse(text);
    } catch (const Error&) {
      throw Error(r.where() + ": 'calibration." + key + "' must be " + expected + ", got '" + text +
                  "'");
    }
  };
  c.objective = mode("objective", ToString(c.objective), "'euclidean' or 'cosine'",
                     SearchObjectiveFromString);
  c.search = mode("search", ToString(c.search), "'exact' or 'screened'", SearchModeFromString);
  c.screen = r.Get<int64_t>(calibration, "screen", "calibration.", c.screen);
  c.aggregate =
      mode("aggregate", ToString(c.aggregate), "'vote' or 'joint'", AggregationModeFromString);
  c.cut = mode("cut", ToString(c.cut), "'own' or 'validated'", CutModeFromString);
  c.method = mode("method", ToString(c.method), "'greedy' or 'soft'", CalibrationMethodFromString);
  const json soft = r.Get<json>(calibration, "soft", "calibration.", json::object());
  if (!soft.is_object()) throw Error(r.where() + ": key 'calibration.soft' must be an object");
  {
    SoftFilterOptions& o = c.soft;
    const char* prefix = "calibration.soft.";
    o.step_sizes = r.Get<std::vector<double>>(soft, "step_sizes", prefix, o.step_sizes);
    o.penalties = r.Get<std::vector<double>>(soft, "penalties", prefix, o.penalties);
    o.max_steps = r.Get<int64_t>(soft, "max_steps", prefix, o.max_steps);
    o.validation_interval =
        r.Get<int64_t>(soft, "validation_interval", prefix, o.validation_interval);
    o.initial_weight = r.Get<double>(soft, "initial_weight", prefix, o.initial_weight);
    o.initial_jitter = r.Get<double>(soft, "initial_jitter", prefix, o.initial_jitter);
    o.seed = r.Get<uint64_t>(soft, "seed", prefix, o.seed);
    o.max_folds = r.Get<int64_t>(soft, "max_folds", prefix, o.max_folds);
    o.hard_threshold = r.Get<double>(soft, "hard_threshold", prefix, o.hard_threshold);
    o.sets_per_pass = r.Get<int64_t>(soft, "sets_per_pass", prefix, o.sets_per_pass);
    o.sets_per_step = r.Get<int64_t>(soft, "sets_per_step", prefix, o.sets_per_step);
    try {
      o.Check();
    } catch (const Error& e) {
      throw Error(r.where() + ": 'calibration.soft': " + e.what());
    }
  }
  const json sequence = r.Get<json>(doc, "sequence", "", json());
  if (!sequence.is_null()) {
    const json list = sequence.is_array() ? sequence : json::array({sequence});
    for (size_t k = 0; k < list.size(); ++k) {
      c.sequences.push_back(SequenceOptionsFromJson(
          list[k],
          r.where() + ": 'sequence" + (sequence.is_array() ? fmt::format("[{}]'", k) : "'")));
    }
  }
  const json comparison = r.Get<json>(doc, "comparison", "", json::object());
  if (!comparison.is_object()) throw Error(r.where() + ": key 'comparison' must be an object");
  PairedBootstrapOptions& bootstrap = c.comparison;
  bootstrap.resamples = r.Get<int64_t>(comparison, "resamples", "comparison.", bootstrap.resamples);
  bootstrap.confidence =
      r.Get<double>(comparison, "confidence", "comparison.", bootstrap.confidence);
  bootstrap.seed = r.Get<uint64_t>(comparison, "seed", "comparison.", bootstrap.seed);
  try {
    bootstrap.Check();
  } catch (const Error& e) {
    throw Error(r.where() + ": 'comparison': " + e.what());
  }
  r.RejectUnknown(doc, "");
  r.RejectUnknown(calibration, "calibration.");
  r.RejectUnknown(soft, "calibration.soft.");
  r.RejectUnknown(comparison, "comparison.");
  if (c.extraction_layers.empty()) throw Error(r.where() + ": 'extraction_layers' is empty");
  if (c.calibration_queries.empty()) throw Error(r.where() + ": 'calibration.queries' is empty");
  const auto num_sets = static_cast<int64_t>(c.calibration_queries.size());
  if (c.grid_sets < 0 || c.grid_sets > num_sets) {
    throw Error(r.where() + ": 'calibration.grid_sets' " + std::to_string(c.grid_sets) +
                " is not in 0.." + std::to_string(num_sets) + " (0 = all)");
  }
  if (c.grid_sets != 0 && c.headline_filter_layer.empty()) {
    throw Error(r.where() + ": 'calibration.grid_sets' needs a 'headline' pair (it gets all sets)");
  }
  if (c.cut == CutMode::kValidated) {
    if (c.aggregate != AggregationMode::kVote) {
      throw Error(r.where() +
                  ": 'calibration.cut' 'validated' cuts the per-set searches of "
                  "'calibration.aggregate' 'vote'; the joint search has no per-set cut");
    }
    if (num_sets < 2 || c.grid_sets == 1) {
      throw Error(r.where() +
                  ": 'calibration.cut' 'validated' validates each set on the others "
                  "and needs at least 2 calibration sets for every pair (see "
                  "'calibration.queries', 'calibration.grid_sets')");
    }
  }
  if (c.method == CalibrationMethod::kSoft) {
    if (c.aggregate != AggregationMode::kVote || c.cut != CutMode::kOwn) {
      throw Error(r.where() +
                  ": 'calibration.method' 'soft' trains one filter on all sets; "
                  "'calibration.aggregate' and 'calibration.cut' are the greedy search's");
    }
    if (!c.calibration_counts.empty()) {
      throw Error(r.where() +
                  ": 'calibration_counts' re-votes greedy per-set results; with "
                  "'calibration.method' 'soft' run a config per count instead");
    }
    if (num_sets < 2 || c.grid_sets == 1) {
      throw Error(r.where() +
                  ": 'calibration.method' 'soft' validates on left-out sets and needs at least 2 "
                  "calibration sets for every pair");
    }
  }
  // The sweep re-votes the per-set results of the first n sets, which is the filter of n sets
  // only when each set's result does not depend on the others.
  if (!c.calibration_counts.empty() &&
      (c.aggregate != AggregationMode::kVote || c.cut != CutMode::kOwn)) {
    throw Error(r.where() +
                ": 'calibration_counts' re-votes the first n sets' own results and needs "
                "'calibration.aggregate' 'vote' and 'calibration.cut' 'own' (run a config per "
                "count instead)");
  }
  for (int64_t n : c.calibration_counts) {
    if (n < 1 || n > static_cast<int64_t>(c.calibration_queries.size())) {
      throw Error(r.where() + ": calibration count " + std::to_string(n) + " is not in 1.." +
                  std::to_string(c.calibration_queries.size()));
    }
  }
  return c;
}

}  // namespace vprfilter
