#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/calibration/aggregation.h"
#include "vprfilter/calibration/calibrated_filter.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/calibration/soft_filter.h"
#include "vprfilter/core/callbacks.h"
#include "vprfilter/model/model.h"
#include "vprfilter/parallel/communicator.h"

namespace vprfilter {

// How the sets' searches become one filter (method.md section 5).
enum class AggregationMode {
  kVote,   // a greedy search per set, then the vote rule (the paper's; default)
  kJoint,  // one greedy search on the sum of all sets' objectives; its selection is the filter
};
const char* ToString(AggregationMode mode);  // "vote" | "joint"
// Error naming CalibrationRunOptions::aggregate for anything else.
AggregationMode AggregationModeFromString(const std::string& text);

// Which calibration makes the filter.
enum class CalibrationMethod {
  kGreedy,  // the greedy search per set (or joint) and the vote (method.md sections 4-5; default)
  kSoft,    // the learned soft filter (method.md, "The learned soft filter")
};
const char* ToString(CalibrationMethod method);  // "greedy" | "soft"
// Error naming CalibrationRunOptions::method for anything else.
CalibrationMethod CalibrationMethodFromString(const std::string& text);

// Adds "method": "soft" and "soft": {every SoftFilterOptions field} to recorded options (a greedy
// run records nothing, as before the method existed).
void RecordSoftFilterOptions(nlohmann::json& options, CalibrationMethod method,
                             const SoftFilterOptions& soft);

// Where a set's removal order is cut (aggregate vote).
enum class CutMode {
  kOwn,        // at the iteration with the best score on the set's own images (the paper's)
  kValidated,  // at the iteration with the best mean J on the other sets' images (leave one out)
};
const char* ToString(CutMode mode);  // "own" | "validated"
// Error naming CalibrationRunOptions::cut for anything else.
CutMode CutModeFromString(const std::string& text);

// Adds "objective", "search" (with "screen"), "aggregate" and "cut" to recorded options, each
// only when it is not the paper's default, so that the paper's runs record (and match) the
// options they always did.
void RecordCalibrationModes(nlohmann::json& options, const FilterSearchOptions& search,
                            AggregationMode aggregate, CutMode cut);

// What a calibration run reports while it runs.
struct CalibrationProgress {
  enum class Event {
    kResumed,    // a checkpoint was read: `sets_done` of `sets` are done already
    kIteration,  // iteration `iteration` of `iterations` of set `set` is done
    kSetDone,    // set `set` is done (and checkpointed)
    kSoftStep,   // method soft: Adam step `iteration` of `iterations` is done, in `phase`
  };
  Event event = Event::kIteration;
  // Aggregate joint: the event is the one search over all sets; `set` is 0, kResumed has the
  // iterations done in `iteration` (and `sets_done` 0), and there is no kSetDone.
  bool joint = false;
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
  std::string phase;         // kSoftStep: SoftFilterProgress::phase
};
using CalibrationProgressCallback = std::function<void(const CalibrationProgress&)>;

// A whole calibration: the search on every set, votes, the final filter (method.md sections 4-5).
struct CalibrationRunOptions {
  FilterSearchOptions search;
  std::vector<CalibrationSet> sets;
  std::vector<std::string> query_images;          // natural-sorted query folder
  std::vector<std::string> reference_images;      // natural-sorted reference folder
  double vote_threshold = kDefaultVoteThreshold;  // remove channels with votes > threshold x sets
  // vote: per-set searches and the vote; joint: one search on the sum of the sets' objectives
  // (vote_threshold is then not used).
  AggregationMode aggregate = AggregationMode::kVote;
  // own: each set's own best iteration; validated: the best mean objective on the other sets
  // (needs aggregate vote and at least 2 sets). Costs, per set, one F -> E pass per iteration
  // over the other sets' images.
  CutMode cut = CutMode::kOwn;
  // greedy: the search of `search` with aggregate and cut; soft: TrainSoftFilter with `soft`
  // (F, E, objective, cap and tokens from `search`; aggregate, cut, the vote, checkpoints,
  // resume and stop_after do not apply; one process only).
  CalibrationMethod method = CalibrationMethod::kGreedy;
  SoftFilterOptions soft;
  uint64_t seed = 1;                                  // recorded in the filter (drew the negatives)
  nlohmann::json options = nlohmann::json::object();  // every option, recorded in the filter
  // A checkpoint is written here after every set (aggregate joint: after every iteration),
  // atomically; empty = none. It is removed once the run completes.
  std::string checkpoint_path;
  bool resume = false;  // continue from the checkpoint (Error if its options differ)
  // Stop after this many sets (aggregate joint: iterations) in this run (-1: never), for tests.
  int64_t stop_after = -1;
  CalibrationProgressCallback progress;  // empty: nothing is reported
  // Asked before every set and after every greedy iteration (aggregate joint: after that
  // iteration's checkpoint); true stops the run with CalibrationStopped. Aggregate vote checkpoints
  // whole sets, so the set in progress is dropped and a resumed run repeats it. Empty (the
  // default): never stops. Asked only in a single process (a communicator of one rank): ranks
  // stopping at different moments would leave the others waiting in a collective call.
  StopCallback should_stop;
  // The ranks the sets are spread over (docs/scaling.md); null: this process alone. Every rank
  // calls RunCalibration with the same options; in rounds of size() sets, rank r searches set
  // `first + r`, and rank 0 gathers the round's results, checkpoints them and reports kSetDone
  // (kIteration is each rank's own set). Only rank 0 reads and writes the checkpoint; the result
  // is complete on every rank, but only rank 0's holds the record. Aggregate joint is one search
  // over all sets and runs in one process only (Error on more ranks).
  Communicator* communicator = nullptr;
};

struct CalibrationRunResult {
  bool complete = false;     // false: stopped by stop_after; the checkpoint holds the sets
  CalibrationRecord record;  // the whole record when complete (rank 0 only in a parallel run)
};

// What RunCalibration throws when CalibrationRunOptions::should_stop asked it to stop. The
// checkpoint (if any) is complete: a run with the same options and resume continues from it.
class CalibrationStopped : public Stopped {
 public:
  // `done` of `total`: sets (aggregate joint: iterations) the checkpoint holds.
  CalibrationStopped(std::string checkpoint_path, bool joint, size_t done, size_t total);
  const std::string& checkpoint_path() const { return checkpoint_path_; }  // empty: none kept
  bool joint() const { return joint_; }
  size_t done() const { return done_; }
  size_t total() const { return total_; }

 private:
  std::string checkpoint_path_;
  bool joint_;
  size_t done_, total_;
};

CalibrationRunResult RunCalibration(Model& model, const CalibrationRunOptions& options);

// Path of the checkpoint beside an output filter file.
std::string CheckpointPathFor(const std::string& out);

}  // namespace vprfilter
