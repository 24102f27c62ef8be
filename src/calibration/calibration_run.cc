#include "vprfilter/calibration/calibration_run.h"

#include <fmt/format.h>

#include <chrono>
#include <filesystem>

#include "vprfilter/calibration/aggregation.h"
#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/model/model_identity.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr const char* kCheckpointFormat = "vprfilter-calibration-checkpoint-1";

json SetIndices(const std::vector<CalibrationSet>& sets) {
  json all = json::array();
  for (const auto& s : sets) {
    json row = {s.query, s.reference};
    for (int64_t n : s.negatives) row.push_back(n);
    all.push_back(row);
  }
  return all;
}

// What must be equal for a checkpoint to be continued.
json RunIdentity(const CalibrationRunOptions& options, const std::string& weights_sha) {
  return {{"options", options.options},
          {"sets", SetIndices(options.sets)},
          {"weights_sha256", weights_sha}};
}

void WriteCheckpoint(const std::string& path, const json& identity,
                     const std::vector<SetResult>& done) {
  json results = json::array();
  for (const auto& r : done) results.push_back(SetResultToJson(r));
  WriteFileAtomically(
      path, json{{"format", kCheckpointFormat}, {"run", identity}, {"sets", results}}.dump(1));
}

std::vector<SetResult> ReadCheckpoint(const std::string& path, const json& identity) {
  const json doc = ReadJsonObject(path, "calibration checkpoint");
  if (doc.value("format", "") != kCheckpointFormat || !doc.contains("sets")) {
    throw Error("calibration checkpoint " + path + " is not a vprfilter checkpoint");
  }
  if (doc.at("run") != identity) {
    throw Error("calibration checkpoint " + path +
                " was written by a run with other options, "
                "calibration sets or weights; delete it or repeat that run's options");
  }
  return SetResultsFromJson(doc.at("sets"), "calibration checkpoint " + path);
}

Tensor SetImages(const CalibrationRunOptions& options, const CalibrationSet& set,
                 const PreprocessOptions& preprocessing) {
  std::vector<std::string> paths{options.query_images.at(set.query),
                                 options.reference_images.at(set.reference)};
  for (int64_t n : set.negatives) paths.push_back(options.reference_images.at(n));
  return LoadBatch(paths, preprocessing);
}

}  // namespace

std::string CheckpointPathFor(const std::string& out) { return out + ".checkpoint.json"; }

CalibrationRunResult RunCalibration(Model& model, const CalibrationRunOptions& options) {
  if (options.sets.empty()) throw Error("CalibrationRunOptions::sets is empty");
  // Checked before the search, which takes minutes, rather than at the vote after it.
  if (!(options.vote_threshold >= 0 && options.vote_threshold <= 1)) {
    throw Error(fmt::format(
        "CalibrationRunOptions::vote_threshold must be a fraction of the sets in [0, 1], got {}",
        options.vote_threshold));
  }
  const auto start = Clock::now();
  const ModelIdentity identity = IdentifyModel(model);
  const json run_identity = RunIdentity(options, WeightsSha256(identity));
  FilterSearch search(*model.network, options.search);

  std::vector<SetResult> done;
  const bool have_checkpoint =
      !options.checkpoint_path.empty() && std::filesystem::exists(options.checkpoint_path);
  if (options.resume && have_checkpoint) {
    done = ReadCheckpoint(options.checkpoint_path, run_identity);
    if (options.progress) {
      CalibrationProgress p;
      p.event = CalibrationProgress::Event::kResumed;
      p.sets = options.sets.size();
      p.sets_done = done.size();
      p.checkpoint_path = options.checkpoint_path;
      options.progress(p);
    }
  } else if (have_checkpoint) {
    throw Error("a checkpoint of an interrupted calibration exists: " + options.checkpoint_path +
                "; continue it with CalibrationRunOptions::resume, or delete it");
  }

  const size_t total = options.sets.size();
  const auto sets_start = Clock::now();
  int64_t run_here = 0;
  for (size_t i = done.size(); i < total; ++i) {
    if (options.stop_after >= 0 && run_here >= options.stop_after) {
      return CalibrationRunResult{false, {}};
    }
    const CalibrationSet& set = options.sets[i];
    const Tensor images = SetImages(options, set, model.preprocessing);
    CalibrationProgress p;
    p.set = i + 1;
    p.sets = total;
    p.query = set.query;
    p.reference = set.reference;
    // The ETA extrapolates the mean iteration time of the search so far.
    const auto search_start = Clock::now();
    auto iteration_start = search_start;
    SetResult result = search.Run(images, set, [&](int64_t k, int64_t iterations) {
      if (!options.progress) return;
      const auto now = Clock::now();
      p.event = CalibrationProgress::Event::kIteration;
      p.iteration = k;
      p.iterations = iterations;
      p.seconds = std::chrono::duration<double>(now - iteration_start).count();
      const double searched = std::chrono::duration<double>(now - search_start).count();
      p.eta_seconds = searched / k * (iterations - k);
      iteration_start = now;
      options.progress(p);
    });
    done.push_back(std::move(result));
    ++run_here;
    if (!options.checkpoint_path.empty()) {
      WriteCheckpoint(options.checkpoint_path, run_identity, done);
    }
    if (options.progress) {
      p.event = CalibrationProgress::Event::kSetDone;
      p.seconds = std::chrono::duration<double>(Clock::now() - sets_start).count();
      p.eta_seconds = p.seconds / run_here * (total - i - 1);
      p.maps_selected = done.back().selected_channels.size();
      options.progress(p);
    }
  }

  CalibrationRunResult out;
  out.complete = true;
  CalibrationRecord& record = out.record;
  record.model = identity;
  record.filter_layer = options.search.filter_layer;
  record.extract_layer = options.search.extract_layer;
  record.channels = search.channels();
  record.votes = CountVotes(done, record.channels);
  record.removed_channels =
      ChannelsAboveVote(record.votes, static_cast<int64_t>(done.size()), options.vote_threshold);
  record.sets = std::move(done);
  record.options = options.options;
  record.options["strategy"] = SearchStrategyName(search.strategy());
  record.seed = options.seed;
  double search_seconds = 0;
  for (const auto& s : record.sets) search_seconds += s.seconds;
  record.timings = {
      {"total_seconds", std::chrono::duration<double>(Clock::now() - start).count()},
      {"search_seconds", search_seconds},
      {"mean_seconds_per_set", search_seconds / static_cast<double>(record.sets.size())}};
  record.tool_version = ToolkitVersion();
  return out;
}

}  // namespace vprfilter
