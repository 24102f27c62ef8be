#include "vprfilter/calibration/calibration_run.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <optional>
#include <utility>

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

// What must be equal for a checkpoint to be continued. `recorded`: the options with the modes
// (RecordCalibrationModes), so that a run with another objective, aggregation or cut never
// continues this one's checkpoint, whatever its caller records.
json RunIdentity(const json& recorded, const CalibrationRunOptions& options,
                 const std::string& weights_sha) {
  return {
      {"options", recorded}, {"sets", SetIndices(options.sets)}, {"weights_sha256", weights_sha}};
}

// `joint`: the joint search's state (aggregate joint), whose `sets` are its per-set records.
void WriteCheckpoint(const std::string& path, const json& identity,
                     const std::vector<SetResult>& done, const SetResult* joint = nullptr) {
  json results = json::array();
  for (const auto& r : done) results.push_back(SetResultToJson(r));
  json doc{{"format", kCheckpointFormat}, {"run", identity}, {"sets", results}};
  if (joint) doc["joint"] = JointResultToJson(*joint);
  WriteFileAtomically(path, doc.dump(1));
}

json ReadCheckpoint(const std::string& path, const json& identity) {
  json doc = ReadJsonObject(path, "calibration checkpoint");
  if (doc.value("format", "") != kCheckpointFormat || !doc.contains("sets")) {
    throw Error("calibration checkpoint " + path + " is not a vprfilter checkpoint");
  }
  if (doc.at("run") != identity) {
    throw Error("calibration checkpoint " + path +
                " was written by a run with other options, "
                "calibration sets or weights; delete it or repeat that run's options");
  }
  return doc;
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

namespace {

std::string StoppedMessage(const std::string& checkpoint_path, bool joint, size_t done,
                           size_t total) {
  const std::string what = joint ? "iterations of the joint search" : "sets";
  if (checkpoint_path.empty()) {
    return fmt::format(
        "calibration stopped as CalibrationRunOptions::should_stop asked, after {} of {} {}; no "
        "checkpoint was kept (CalibrationRunOptions::checkpoint_path is empty)",
        done, total, what);
  }
  return fmt::format(
      "calibration stopped as CalibrationRunOptions::should_stop asked; the checkpoint {} holds {} "
      "of {} {}: continue with CalibrationRunOptions::resume",
      checkpoint_path, done, total, what);
}

}  // namespace

CalibrationStopped::CalibrationStopped(std::string checkpoint_path, bool joint, size_t done,
                                       size_t total)
    : Stopped(StoppedMessage(checkpoint_path, joint, done, total)),
      checkpoint_path_(std::move(checkpoint_path)),
      joint_(joint),
      done_(done),
      total_(total) {}

namespace {

void CheckRunOptions(const CalibrationRunOptions& options) {
  if (options.sets.empty()) throw Error("CalibrationRunOptions::sets is empty");
  // Checked before the search, which takes minutes, rather than at the vote after it.
  if (!(options.vote_threshold >= 0 && options.vote_threshold <= 1)) {
    throw Error(fmt::format(
        "CalibrationRunOptions::vote_threshold must be a fraction of the sets in [0, 1], got {}",
        options.vote_threshold));
  }
  if (options.cut == CutMode::kValidated) {
    if (options.aggregate != AggregationMode::kVote) {
      throw Error(
          "CalibrationRunOptions::cut 'validated' cuts the per-set searches of "
          "CalibrationRunOptions::aggregate 'vote'; the joint search has no per-set cut");
    }
    if (options.sets.size() < 2) {
      throw Error(
          "CalibrationRunOptions::cut 'validated' validates each set on the other sets and "
          "needs at least 2 calibration sets, got 1");
    }
  }
}

// The record's common part, from the sets' results.
CalibrationRecord MakeRecord(const ModelIdentity& identity, const CalibrationRunOptions& options,
                             const FilterSearch& search, const json& recorded,
                             std::vector<SetResult> sets) {
  CalibrationRecord record;
  record.model = identity;
  record.filter_layer = options.search.filter_layer;
  record.extract_layer = options.search.extract_layer;
  record.channels = search.channels();
  record.votes = CountVotes(sets, record.channels);
  record.sets = std::move(sets);
  record.options = recorded;
  record.options["strategy"] = SearchStrategyName(search.strategy());
  record.seed = options.seed;
  record.tool_version = ToolkitVersion();
  return record;
}

// Aggregate joint: one search over all sets, checkpointed after every iteration.
CalibrationRunResult RunJointCalibration(Model& model, const CalibrationRunOptions& options,
                                         const ModelIdentity& identity, const json& recorded,
                                         const json& run_identity, FilterSearch& search,
                                         bool from_checkpoint, Clock::time_point start) {
  const size_t total = options.sets.size();
  std::vector<Tensor> images;
  for (const CalibrationSet& set : options.sets) {
    images.push_back(SetImages(options, set, model.preprocessing));
  }
  JointSearchResult state;
  JointSearchHooks hooks;
  if (from_checkpoint) {
    const json doc = ReadCheckpoint(options.checkpoint_path, run_identity);
    const std::string where = "calibration checkpoint " + options.checkpoint_path;
    if (!doc.contains("joint")) throw Error(where + ": missing \"joint\"");
    state.joint = JointResultFromJson(doc.at("joint"), where + ": joint");
    state.sets = SetResultsFromJson(doc.at("sets"), where);
    for (SetResult& r : state.sets) r.removal_order = state.joint.removal_order;
    hooks.resume = &state;
    if (options.progress) {
      CalibrationProgress p;
      p.event = CalibrationProgress::Event::kResumed;
      p.joint = true;
      p.sets = total;
      p.iteration = static_cast<int64_t>(state.joint.curve.size());
      p.iterations = search.iterations();
      p.checkpoint_path = options.checkpoint_path;
      options.progress(p);
    }
  }
  // The per-set records hold the joint's removal order once, under "joint".
  auto without_order = [](std::vector<SetResult> sets) {
    for (SetResult& r : sets) r.removal_order.clear();
    return sets;
  };
  if (!options.checkpoint_path.empty()) {
    hooks.checkpoint = [&](const JointSearchResult& so_far) {
      WriteCheckpoint(options.checkpoint_path, run_identity, without_order(so_far.sets),
                      &so_far.joint);
    };
  }
  const auto search_start = Clock::now();
  auto iteration_start = search_start;
  const int64_t resumed_at = hooks.resume ? static_cast<int64_t>(state.joint.curve.size()) : 0;
  // Called after the iteration's checkpoint; after the last iteration the run completes instead.
  const auto stop_if_asked = [&](int64_t k, int64_t iterations) {
    if (k < iterations && StopRequested(options.should_stop)) {
      throw CalibrationStopped(options.checkpoint_path, true, static_cast<size_t>(k),
                               static_cast<size_t>(iterations));
    }
  };
  hooks.progress = [&](int64_t k, int64_t iterations) {
    if (!options.progress) return stop_if_asked(k, iterations);
    const auto now = Clock::now();
    CalibrationProgress p;
    p.event = CalibrationProgress::Event::kIteration;
    p.joint = true;
    p.sets = total;
    p.iteration = k;
    p.iterations = iterations;
    p.seconds = std::chrono::duration<double>(now - iteration_start).count();
    const double searched = std::chrono::duration<double>(now - search_start).count();
    p.eta_seconds = searched / static_cast<double>(k - resumed_at) * (iterations - k);
    iteration_start = now;
    options.progress(p);
    stop_if_asked(k, iterations);
  };
  hooks.stop_after = options.stop_after;
  JointSearchResult result = search.RunJoint(images, options.sets, hooks);
  if (static_cast<int64_t>(result.joint.curve.size()) < search.iterations()) {
    return CalibrationRunResult{false, {}};
  }
  CalibrationRunResult out;
  out.complete = true;
  out.record =
      MakeRecord(identity, options, search, recorded, without_order(std::move(result.sets)));
  // The joint selection is the filter: no vote.
  out.record.removed_channels = result.joint.selected_channels;
  std::sort(out.record.removed_channels.begin(), out.record.removed_channels.end());
  out.record.joint = std::move(result.joint);
  out.record.timings = {
      {"total_seconds", std::chrono::duration<double>(Clock::now() - start).count()},
      {"search_seconds", out.record.joint->seconds},
      {"mean_seconds_per_set", out.record.joint->seconds / static_cast<double>(total)}};
  return out;
}

// Method soft: TrainSoftFilter on every set's images, in one process.
CalibrationRunResult RunSoftCalibration(Model& model, const CalibrationRunOptions& options,
                                        const ModelIdentity& identity, const json& recorded,
                                        Clock::time_point start) {
  if (CommunicatorOrSingle(options.communicator).size() > 1) {
    throw Error(
        "CalibrationRunOptions::method 'soft' trains on all sets at once and runs in one process "
        "only; start it without mpirun");
  }
  FilterSearchOptions search = options.search;
  if (!search.token_layout.IsTokenModel()) search.token_layout = model.token_layout;
  std::vector<Tensor> images;
  for (const CalibrationSet& set : options.sets) {
    images.push_back(SetImages(options, set, model.preprocessing));
  }
  SoftFilterHooks hooks;
  const auto step_start = Clock::now();
  if (options.progress) {
    hooks.progress = [&](const SoftFilterProgress& s) {
      CalibrationProgress p;
      p.event = CalibrationProgress::Event::kSoftStep;
      p.sets = options.sets.size();
      p.iteration = s.done;
      p.iterations = s.total;
      p.phase = s.phase;
      p.seconds = std::chrono::duration<double>(Clock::now() - step_start).count();
      p.eta_seconds =
          p.seconds / static_cast<double>(s.done) * static_cast<double>(s.total - s.done);
      options.progress(p);
    };
  }
  hooks.should_stop = options.should_stop;  // one process (checked above)
  SoftFilterResult soft;
  try {
    soft = TrainSoftFilter(*model.network, search, options.soft, images, hooks);
  } catch (const Stopped&) {
    // Nothing is kept: the training is one piece (no checkpoint).
    throw CalibrationStopped("", false, 0, options.sets.size());
  }
  CalibrationRunResult out;
  out.complete = true;
  CalibrationRecord& record = out.record;
  record.model = identity;
  record.filter_layer = search.filter_layer;
  record.extract_layer = search.extract_layer;
  record.channels = static_cast<int64_t>(soft.weights.size());
  record.options = recorded;
  record.seed = options.seed;
  record.tool_version = ToolkitVersion();
  record.soft_sets = options.sets;
  record.timings = {{"total_seconds", std::chrono::duration<double>(Clock::now() - start).count()},
                    {"validation_seconds", soft.validation_seconds},
                    {"training_seconds", soft.training_seconds}};
  record.soft = std::move(soft);
  return out;
}

}  // namespace

void RecordCalibrationModes(json& options, const FilterSearchOptions& search,
                            AggregationMode aggregate, CutMode cut) {
  if (search.objective != SearchObjective::kEuclidean) {
    options["objective"] = ToString(search.objective);
  }
  if (search.search != SearchMode::kExact) {
    options["search"] = ToString(search.search);
    options["screen"] = search.screen;
  }
  if (aggregate != AggregationMode::kVote) options["aggregate"] = ToString(aggregate);
  if (cut != CutMode::kOwn) options["cut"] = ToString(cut);
  // The filter file then says so too (WriteCalibratedFilter), so it is applied the same way.
  if (!search.filter_prefix_tokens) options["filter_prefix_tokens"] = false;
}

const char* ToString(CalibrationMethod method) {
  return method == CalibrationMethod::kSoft ? "soft" : "greedy";
}

CalibrationMethod CalibrationMethodFromString(const std::string& text) {
  if (text == "greedy") return CalibrationMethod::kGreedy;
  if (text == "soft") return CalibrationMethod::kSoft;
  throw Error("CalibrationRunOptions::method '" + text + "': expected 'greedy' or 'soft'");
}

void RecordSoftFilterOptions(json& options, CalibrationMethod method,
                             const SoftFilterOptions& soft) {
  if (method != CalibrationMethod::kSoft) return;
  options["method"] = ToString(method);
  options["soft"] = {{"step_sizes", soft.step_sizes},
                     {"penalties", soft.penalties},
                     {"max_steps", soft.max_steps},
                     {"validation_interval", soft.validation_interval},
                     {"initial_weight", soft.initial_weight},
                     {"initial_jitter", soft.initial_jitter},
                     {"seed", soft.seed},
                     {"max_folds", soft.max_folds},
                     {"hard_threshold", soft.hard_threshold},
                     {"sets_per_pass", soft.sets_per_pass},
                     {"sets_per_step", soft.sets_per_step}};
}

const char* ToString(AggregationMode mode) {
  return mode == AggregationMode::kJoint ? "joint" : "vote";
}

AggregationMode AggregationModeFromString(const std::string& text) {
  if (text == "vote") return AggregationMode::kVote;
  if (text == "joint") return AggregationMode::kJoint;
  throw Error("CalibrationRunOptions::aggregate '" + text + "': expected 'vote' or 'joint'");
}

const char* ToString(CutMode mode) { return mode == CutMode::kValidated ? "validated" : "own"; }

CutMode CutModeFromString(const std::string& text) {
  if (text == "own") return CutMode::kOwn;
  if (text == "validated") return CutMode::kValidated;
  throw Error("CalibrationRunOptions::cut '" + text + "': expected 'own' or 'validated'");
}

CalibrationRunResult RunCalibration(Model& model, const CalibrationRunOptions& options) {
  CheckRunOptions(options);
  const auto start = Clock::now();
  const ModelIdentity identity = IdentifyModel(model);
  json recorded = options.options;
  RecordCalibrationModes(recorded, options.search, options.aggregate, options.cut);
  if (options.method == CalibrationMethod::kSoft) {
    RecordSoftFilterOptions(recorded, options.method, options.soft);
    return RunSoftCalibration(model, options, identity, recorded, start);
  }
  const json run_identity = RunIdentity(recorded, options, WeightsSha256(identity));
  FilterSearchOptions search_options = options.search;
  if (!search_options.token_layout.IsTokenModel()) search_options.token_layout = model.token_layout;
  FilterSearch search(*model.network, search_options);

  Communicator& comm = CommunicatorOrSingle(options.communicator);
  // Only rank 0 (which writes it) looks at the checkpoint.
  const bool have_checkpoint = comm.rank() == 0 && !options.checkpoint_path.empty() &&
                               std::filesystem::exists(options.checkpoint_path);
  if (have_checkpoint && !options.resume) {
    throw Error("a checkpoint of an interrupted calibration exists: " + options.checkpoint_path +
                "; continue it with CalibrationRunOptions::resume, or delete it");
  }
  if (options.aggregate == AggregationMode::kJoint) {
    if (comm.size() > 1) {
      throw Error(
          "CalibrationRunOptions::aggregate 'joint' is one search over all sets and runs in one "
          "process only for now; start it without mpirun (or use aggregate 'vote')");
    }
    if (options.stop_after == 0) return CalibrationRunResult{false, {}};
    return RunJointCalibration(model, options, identity, recorded, run_identity, search,
                               options.resume && have_checkpoint, start);
  }

  std::vector<SetResult> done;
  // Only rank 0 reads the checkpoint; the others need to know how many sets it holds.
  if (comm.rank() == 0 && options.resume && have_checkpoint) {
    const json doc = ReadCheckpoint(options.checkpoint_path, run_identity);
    done = SetResultsFromJson(doc.at("sets"), "calibration checkpoint " + options.checkpoint_path);
    if (options.progress) {
      CalibrationProgress p;
      p.event = CalibrationProgress::Event::kResumed;
      p.sets = options.sets.size();
      p.sets_done = done.size();
      p.checkpoint_path = options.checkpoint_path;
      options.progress(p);
    }
  }
  size_t first = done.size();
  if (comm.size() > 1) first = std::stoull(comm.Broadcast(std::to_string(first)));

  const size_t total = options.sets.size();
  // should_stop is asked in one process only (CalibrationRunOptions::should_stop).
  const bool single = comm.size() == 1;
  // Cut validated: every set's F activations, for validating the others' removal orders.
  std::vector<Tensor> activations;
  if (options.cut == CutMode::kValidated && first < total) {
    for (const CalibrationSet& set : options.sets) {
      activations.push_back(search.FilterActivations(SetImages(options, set, model.preprocessing)));
    }
  }
  // The search (and cut) of set i, reporting its iterations.
  const auto run_set = [&](size_t i) {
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
      if (options.progress) {
        const auto now = Clock::now();
        p.event = CalibrationProgress::Event::kIteration;
        p.iteration = k;
        p.iterations = iterations;
        p.seconds = std::chrono::duration<double>(now - iteration_start).count();
        const double searched = std::chrono::duration<double>(now - search_start).count();
        p.eta_seconds = searched / k * (iterations - k);
        iteration_start = now;
        options.progress(p);
      }
      // Stops without waiting for the set's end (the set in progress is not checkpointed); its
      // last iteration lets the set complete and be checkpointed instead.
      if (single && k < iterations && StopRequested(options.should_stop)) {
        throw CalibrationStopped(options.checkpoint_path, false, done.size(), total);
      }
    });
    if (options.cut == CutMode::kValidated) {
      const auto validation_start = Clock::now();
      std::vector<const Tensor*> others;
      for (size_t m = 0; m < total; ++m) {
        if (m != i) others.push_back(&activations[m]);
      }
      ApplyValidatedCut(result, search.ValidationCurve(result, others));
      result.validation_seconds =
          std::chrono::duration<double>(Clock::now() - validation_start).count();
    } else {
      result.removal_order.clear();  // the selection is the search's own: files stay as they were
    }
    return result;
  };
  const auto sets_start = Clock::now();
  const size_t ranks = static_cast<size_t>(comm.size());
  int64_t run_here = 0, rounds = 0;
  // In rounds of one set per rank, so that the checkpoint always holds the first sets in order
  // (the same file, whatever the number of ranks, and --resume with any number of ranks).
  for (size_t i = first; i < total;) {
    if (options.stop_after >= 0 && run_here >= options.stop_after) {
      return CalibrationRunResult{false, {}};
    }
    if (single && StopRequested(options.should_stop)) {
      throw CalibrationStopped(options.checkpoint_path, false, done.size(), total);
    }
    size_t round = std::min(ranks, total - i);
    if (options.stop_after >= 0) {
      round = std::min(round, static_cast<size_t>(options.stop_after - run_here));
    }
    const size_t mine = static_cast<size_t>(comm.rank());
    std::optional<SetResult> result;
    if (mine < round) result = run_set(i + mine);
    std::vector<SetResult> finished;
    if (ranks == 1) {
      finished.push_back(std::move(*result));
    } else {
      const std::vector<std::string> parts =
          comm.Gather(result ? SetResultToJson(*result).dump() : std::string());
      if (comm.rank() == 0) {
        finished.push_back(std::move(*result));
        for (size_t r = 1; r < round; ++r) {
          finished.push_back(SetResultsFromJson(json::array({json::parse(parts.at(r))}),
                                                "calibration set from rank " + std::to_string(r))
                                 .at(0));
        }
      }
    }
    ++rounds;
    for (size_t k = 0; k < round; ++k) {
      if (comm.rank() == 0) done.push_back(std::move(finished[k]));
      ++run_here;
    }
    i += round;
    if (comm.rank() != 0) continue;
    if (!options.checkpoint_path.empty()) {
      WriteCheckpoint(options.checkpoint_path, run_identity, done);
    }
    if (options.progress) {
      const double seconds = std::chrono::duration<double>(Clock::now() - sets_start).count();
      const size_t rounds_left = (total - i + ranks - 1) / ranks;
      for (size_t k = 0; k < round; ++k) {
        const size_t index = i - round + k;
        CalibrationProgress p;
        p.event = CalibrationProgress::Event::kSetDone;
        p.set = index + 1;
        p.sets = total;
        p.query = options.sets[index].query;
        p.reference = options.sets[index].reference;
        p.seconds = seconds;
        p.eta_seconds = seconds / static_cast<double>(rounds) * static_cast<double>(rounds_left);
        p.maps_selected = done[index].selected_channels.size();
        options.progress(p);
      }
    }
  }
  if (comm.rank() != 0) return CalibrationRunResult{true, {}};

  CalibrationRunResult out;
  out.complete = true;
  out.record = MakeRecord(identity, options, search, recorded, std::move(done));
  CalibrationRecord& record = out.record;
  record.removed_channels = ChannelsAboveVote(
      record.votes, static_cast<int64_t>(record.sets.size()), options.vote_threshold);
  double search_seconds = 0, validation_seconds = 0;
  for (const auto& s : record.sets) {
    search_seconds += s.seconds;
    validation_seconds += s.validation_seconds;
  }
  record.timings = {
      {"total_seconds", std::chrono::duration<double>(Clock::now() - start).count()},
      {"search_seconds", search_seconds},
      {"mean_seconds_per_set", search_seconds / static_cast<double>(record.sets.size())}};
  if (options.cut == CutMode::kValidated) record.timings["validation_seconds"] = validation_seconds;
  if (comm.size() > 1) record.timings["ranks"] = comm.size();
  return out;
}

}  // namespace vprfilter
