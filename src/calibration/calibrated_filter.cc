#include "vprfilter/calibration/calibrated_filter.h"

#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/filtering/feature_map_filter.h"

namespace vprfilter {
namespace {

using nlohmann::json;

const json& Field(const json& object, const char* key, const std::string& where) {
  const auto it = object.find(key);
  if (it == object.end()) throw Error(where + ": missing \"" + key + "\"");
  return *it;
}

double NumberField(const json& object, const char* key, const std::string& where) {
  const json& value = Field(object, key, where);
  if (!value.is_number()) {
    throw Error(where + ": \"" + key + "\" must be a number, got " + value.dump());
  }
  return value.get<double>();
}

int64_t IntegerField(const json& value, const std::string& where) {
  if (!value.is_number_integer()) throw Error(where + " must be an integer, got " + value.dump());
  return value.get<int64_t>();
}

std::vector<int64_t> IntegerArray(const json& object, const char* key, const std::string& where) {
  const json& value = Field(object, key, where);
  if (!value.is_array()) throw Error(where + ": \"" + key + "\" must be an array of integers");
  std::vector<int64_t> out;
  for (size_t i = 0; i < value.size(); ++i) {
    out.push_back(IntegerField(value[i], where + ": \"" + key + "\"[" + std::to_string(i) + "]"));
  }
  return out;
}

IterationRecord IterationFromJson(const json& doc, const std::string& where) {
  if (!doc.is_object()) throw Error(where + " must be an object");
  IterationRecord record;
  record.num_removed = IntegerField(Field(doc, "num_removed", where), where + ": \"num_removed\"");
  record.objective = NumberField(doc, "objective", where);
  record.positive_distance = NumberField(doc, "positive_distance", where);
  record.negative_distance = NumberField(doc, "negative_distance", where);
  record.best_single = NumberField(doc, "best_single", where);
  if (doc.contains("screen_ranks")) record.screen_ranks = IntegerArray(doc, "screen_ranks", where);
  return record;
}

// `with_indices`: a calibration set's result; otherwise the joint search's (no set).
SetResult SetResultFromJson(const json& doc, const std::string& where, bool with_indices) {
  if (!doc.is_object()) throw Error(where + " must be an object");
  SetResult result;
  if (with_indices) {
    const std::vector<int64_t> indices = IntegerArray(doc, "indices", where);
    if (indices.size() < 3) {
      throw Error(where + ": \"indices\" must hold query, reference and at least one negative");
    }
    result.set.query = indices[0];
    result.set.reference = indices[1];
    result.set.negatives.assign(indices.begin() + 2, indices.end());
  }
  result.objective_unfiltered = NumberField(doc, "objective_unfiltered", where);
  result.selected_channels = IntegerArray(doc, "selected_channels", where);
  result.best_iteration =
      IntegerField(Field(doc, "best_iteration", where), where + ": \"best_iteration\"");
  result.seconds = NumberField(doc, "seconds", where);
  const json& curve = Field(doc, "curve", where);
  if (!curve.is_array()) throw Error(where + ": \"curve\" must be an array");
  for (size_t k = 0; k < curve.size(); ++k) {
    const std::string at = where + ": \"curve\"[" + std::to_string(k) + "]";
    result.curve.push_back(IterationFromJson(curve[k], at));
    if (curve[k].contains("validation_objective")) {
      result.validation.push_back(NumberField(curve[k], "validation_objective", at));
    }
  }
  if (!result.validation.empty() && result.validation.size() != result.curve.size()) {
    throw Error(where +
                ": \"validation_objective\" must be in every record of \"curve\" or in "
                "none");
  }
  if (!result.curve.empty() &&
      (result.best_iteration < 0 ||
       result.best_iteration >= static_cast<int64_t>(result.curve.size()))) {
    throw Error(where + ": \"best_iteration\" " + std::to_string(result.best_iteration) +
                " is not an iteration of \"curve\"");
  }
  if (doc.contains("removal_order")) {
    result.removal_order = IntegerArray(doc, "removal_order", where);
  }
  if (doc.contains("own_best_iteration")) {
    result.own_best_iteration =
        IntegerField(doc.at("own_best_iteration"), where + ": \"own_best_iteration\"");
    result.validation_seconds = NumberField(doc, "validation_seconds", where);
  }
  return result;
}

}  // namespace

json SetResultToJson(const SetResult& result) {
  std::vector<int64_t> indices = {result.set.query, result.set.reference};
  indices.insert(indices.end(), result.set.negatives.begin(), result.set.negatives.end());
  json curve = json::array();
  for (size_t k = 0; k < result.curve.size(); ++k) {
    const IterationRecord& r = result.curve[k];
    json record = {{"num_removed", r.num_removed},
                   {"objective", r.objective},
                   {"positive_distance", r.positive_distance},
                   {"negative_distance", r.negative_distance},
                   {"best_single", r.best_single}};
    if (!r.screen_ranks.empty()) record["screen_ranks"] = r.screen_ranks;
    if (k < result.validation.size()) record["validation_objective"] = result.validation[k];
    curve.push_back(std::move(record));
  }
  json doc = {{"indices", indices},
              {"objective_unfiltered", result.objective_unfiltered},
              {"selected_channels", result.selected_channels},
              {"best_iteration", result.best_iteration},
              {"seconds", result.seconds},
              {"curve", curve}};
  // Only what the paper's options do not produce, so that their files stay as they were.
  if (!result.removal_order.empty()) doc["removal_order"] = result.removal_order;
  if (result.own_best_iteration >= 0) {
    doc["own_best_iteration"] = result.own_best_iteration;
    doc["validation_seconds"] = result.validation_seconds;
  }
  return doc;
}

json JointResultToJson(const SetResult& joint) {
  json doc = SetResultToJson(joint);
  doc.erase("indices");
  return doc;
}

SetResult JointResultFromJson(const json& doc, const std::string& where) {
  return SetResultFromJson(doc, where, false);
}

namespace {

// RecordCalibrationModes records a search that left the prefix tokens alone in the options.
bool PrefixTokensFiltered(const CalibrationRecord& record) {
  return !record.options.is_object() || record.options.value("filter_prefix_tokens", true);
}

}  // namespace

json SoftFilterResultToJson(const SoftFilterResult& r, const std::vector<CalibrationSet>& sets) {
  json validation = json::array();
  for (const SoftValidationRun& run : r.validation) {
    validation.push_back({{"step_size", run.step_size},
                          {"penalty", run.penalty},
                          {"steps", run.steps},
                          {"held_out_gain", run.held_out_gain}});
  }
  json curve = json::array();
  for (const SoftTrainingStep& step : r.curve) {
    curve.push_back({{"step", step.step},
                     {"loss", step.loss},
                     {"objective", step.objective},
                     {"budget", step.budget},
                     {"below_threshold", step.below_threshold}});
  }
  json indices = json::array();
  for (const CalibrationSet& set : sets) {
    std::vector<int64_t> row{set.query, set.reference};
    row.insert(row.end(), set.negatives.begin(), set.negatives.end());
    indices.push_back(row);
  }
  return {{"penalty_kind", "l1"},
          {"step_size", r.step_size},
          {"penalty", r.penalty},
          {"steps", r.steps},
          {"held_out_gain", r.held_out_gain},
          {"folds", r.folds},
          {"objective_unit", r.objective_unit},
          {"hard_threshold", r.hard_threshold},
          {"hard_removed_channels", r.hard_removed_channels},
          {"validation", validation},
          {"curve", curve},
          {"validation_seconds", r.validation_seconds},
          {"training_seconds", r.training_seconds},
          {"sets", indices}};
}

FeatureMapFilter HardFilterOfSoft(const FeatureMapFilter& soft, const std::string& where) {
  const auto record = soft.extra.find("soft");
  if (record == soft.extra.end() || !record->is_object() ||
      !record->contains("hard_removed_channels")) {
    throw Error(where + ": not a soft filter (no \"soft\" record with hard_removed_channels)");
  }
  FeatureMapFilter hard;
  hard.filter_layer = soft.filter_layer;
  hard.filter_prefix_tokens = soft.filter_prefix_tokens;
  try {
    hard.removed_channels = record->at("hard_removed_channels").get<std::vector<int64_t>>();
  } catch (const json::exception&) {
    throw Error(where + ": \"soft\".hard_removed_channels must be an array of channel indices");
  }
  hard.extra = soft.extra;
  hard.extra["soft_hard"] = true;  // says the weights were thresholded away
  return hard;
}

json CalibrationToJson(const CalibrationRecord& record) {
  json sets = json::array();
  for (const SetResult& result : record.sets) sets.push_back(SetResultToJson(result));
  json doc = {{"filter_layer", record.filter_layer},
              {"extract_layer", record.extract_layer},
              {"channels", record.channels},
              {"removed_channels", record.removed_channels},
              {"votes", record.votes},
              {"num_sets", record.sets.size()},
              {"sets", sets},
              {"options", record.options.is_null() ? json::object() : record.options},
              {"seed", record.seed},
              {"timings", record.timings.is_null() ? json::object() : record.timings},
              {"tool_version",
               record.tool_version.empty() ? std::string(ToolkitVersion()) : record.tool_version}};
  if (!record.model.files.empty()) doc["model"] = ModelIdentityToJson(record.model);
  if (record.joint) doc["joint"] = JointResultToJson(*record.joint);
  if (record.soft) {
    doc["channel_weights"] = record.soft->weights;
    doc["soft"] = SoftFilterResultToJson(*record.soft, record.soft_sets);
    doc["num_sets"] = record.soft_sets.size();
  }
  // As the filter file has it (WriteFeatureMapFilter): the record is that file's JSON.
  if (!PrefixTokensFiltered(record)) doc["filter_prefix_tokens"] = false;
  return doc;
}

void WriteCalibratedFilter(const std::string& path, const CalibrationRecord& record) {
  const std::string where = "cannot write calibrated filter " + path;
  if (record.channels < 1) throw Error(where + ": the filter layer's channel count is not set");
  if (!record.votes.empty() && static_cast<int64_t>(record.votes.size()) != record.channels) {
    throw Error(where + ": " + std::to_string(record.votes.size()) + " vote counts for " +
                std::to_string(record.channels) + " channels");
  }
  FeatureMapFilter filter;
  filter.filter_layer = record.filter_layer;
  filter.removed_channels = record.removed_channels;
  if (record.soft) filter.channel_weights = record.soft->weights;
  filter.filter_prefix_tokens = PrefixTokensFiltered(record);
  ValidateFilter(filter, record.channels);
  json doc = CalibrationToJson(record);
  doc.erase("filter_layer");
  doc.erase("removed_channels");
  doc.erase("channel_weights");
  doc.erase("filter_prefix_tokens");
  filter.extra = std::move(doc);
  WriteFeatureMapFilter(path, filter);
}

std::vector<SetResult> SetResultsFromJson(const json& doc, const std::string& where) {
  const json* sets = &doc;
  if (doc.is_object()) sets = &Field(doc, "sets", where);
  if (!sets->is_array()) throw Error(where + ": \"sets\" must be an array of set objects");
  std::vector<SetResult> results;
  for (size_t i = 0; i < sets->size(); ++i) {
    results.push_back(SetResultFromJson((*sets)[i], where + ": set " + std::to_string(i), true));
  }
  return results;
}

}  // namespace vprfilter
