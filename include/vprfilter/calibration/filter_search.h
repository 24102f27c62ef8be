#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "vprfilter/calibration/calibration_types.h"
#include "vprfilter/core/callbacks.h"
#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network.h"
#include "vprfilter/network/token_layout.h"

namespace vprfilter {

enum class ScoreMode {
  kTrue,       // score(k) = J(R_{k+1}), the objective of the stored selection (default)
  kReference,  // score(k) = max_j s_j, the best single-map value (the authors' code)
};
ScoreMode ParseScoreMode(const std::string& text);  // "true" | "reference"
const char* ScoreModeName(ScoreMode mode);          // the inverse

// The distance d of the triplet objective J (method.md section 4).
enum class SearchObjective {
  kEuclidean,  // d = ||v(a) - v(b)||_2 of the raw descriptors (the paper's; default)
  // d = ||u(a) - u(b)||_2 of the L2-normalised descriptors u = v / ||v|| = sqrt(2 - 2 cos), the
  // distance matching ranks by; a zero descriptor is at sqrt(2) from every descriptor (cos 0, as
  // matching's cosine distance puts it at 1 from everything).
  kCosine,
};
const char* ToString(SearchObjective objective);  // "euclidean" | "cosine"
// Error naming FilterSearchOptions::objective for anything else.
SearchObjective SearchObjectiveFromString(const std::string& text);

// How each greedy iteration chooses among the remaining channels.
enum class SearchMode {
  kExact,  // s_j = J(R_k + {j}) of every remaining channel j (method.md section 4; default)
  // A forward and a backward pass from F to E give the first-order estimate of every s_j; the
  // FilterSearchOptions::screen best by the estimate are evaluated exactly and the iteration
  // removes the best batch_size of those (method.md, "Gradient-screened search").
  kScreened,
};
const char* ToString(SearchMode mode);  // "exact" | "screened"
// Error naming FilterSearchOptions::search for anything else.
SearchMode SearchModeFromString(const std::string& text);

// The greedy search of method.md section 4 for one calibration set.
struct FilterSearchOptions {
  std::string filter_layer;   // F (required)
  std::string extract_layer;  // E (required): F itself or a later layer
  int64_t batch_size = 4;     // b, maps removed per iteration (1 = exact unbatched greedy)
  double cap = 0.5;           // the search removes at most floor(cap * C) maps
  ScoreMode score = ScoreMode::kTrue;
  int64_t candidates_per_pass = 32;  // candidates stacked along the batch in one forward pass
  SearchObjective objective = SearchObjective::kEuclidean;  // d of J
  SearchMode search = SearchMode::kExact;
  // kScreened: candidates evaluated exactly per iteration (all of them when fewer remain; at
  // least batch_size).
  int64_t screen = 16;
  // The model's token layout (Model::token_layout; RunCalibration takes the model's when this is
  // empty): a token tensor E (N x T x C) is described over its patch grid, and in a token tensor F
  // the channels are the last axis.
  TokenLayout token_layout{};
  // Token F only: whether the prefix tokens (class, registers) lose the removed channels too
  // (true, the default, as FeatureMapFilter::filter_prefix_tokens) or keep them.
  bool filter_prefix_tokens = true;
  // Told once, when FilterSearch is built, if the exact search cannot update the first layer
  // after F linearly (strategy tail: F is read by a residual Add or a LayerNorm, ...) and
  // recomputes the layers from F to E for every candidate instead, with the reason. Empty: not
  // told.
  WarningCallback warning{};
};

// Called after every iteration with (iterations done, iterations in all).
using IterationCallback = std::function<void(int64_t done, int64_t total)>;

// The joint search (aggregate joint): one greedy search on sum_i J_i over the sets.
struct JointSearchResult {
  // The summed search (set empty): objective_unfiltered = sum_i J_i({}); per iteration objective
  // = sum_i J_i(R_{k+1}), positive/negative_distance the sums of the sets' distances, best_single
  // = max_j sum_i J_i(R_k + {j}); the selection by FilterSearchOptions::score on these.
  SetResult joint;
  // Per set i, along the joint removal order: J_i({}), J_i(R_{k+1}) and its distances,
  // best_single = max_j J_i(R_k + {j}); selected_channels, best_iteration and removal_order are
  // the joint's; seconds is the time spent on set i's evaluations.
  std::vector<SetResult> sets;
};

struct JointSearchHooks {
  IterationCallback progress;  // after every iteration
  // Continue after the iterations of this earlier state (one `checkpoint` gave) of the same
  // search; null: from the start.
  const JointSearchResult* resume = nullptr;
  // After every iteration, with the result so far (selection by the score so far).
  std::function<void(const JointSearchResult&)> checkpoint;
  // Stop after this many iterations in this call (-1: never): the result is then the state so
  // far, with fewer iterations than FilterSearch::iterations(). At least 1.
  int64_t stop_after = -1;
};

// How FilterSearch evaluates candidates (see FilterSearch).
enum class SearchStrategy { kSameLayer, kIncremental, kTail };
// "same-layer" | "incremental" | "tail", as filter files record it (options.strategy).
const char* SearchStrategyName(SearchStrategy strategy);

// The fast exact search. Built once per network and options (creates the sub-networks), then run
// per calibration set. Depending on the structure between F and E it evaluates candidates
//  - kSameLayer: F = E, from the unfiltered descriptors directly;
//  - kIncremental: F -> per-channel layers (ReLU, pooling, ...) [-> LRN] -> convolution C1 -> E:
//    the chain and C1 once per iteration, and per candidate only C1's change from the few input
//    channels that differ, then the rest of the network for many candidates at once;
//  - kTail: otherwise, the layers from F to E for many candidates at once.
class FilterSearch {
 public:
  FilterSearch(Network& network, FilterSearchOptions options);
  ~FilterSearch();
  FilterSearch(const FilterSearch&) = delete;
  FilterSearch& operator=(const FilterSearch&) = delete;

  // images: (K + 2) x 3 x H x W preprocessed: query, reference, then the K negatives.
  SetResult Run(const Tensor& images, const CalibrationSet& set,
                const IterationCallback& progress = {});

  // One greedy search on the sum of the sets' objectives (images[i]: set i's images, as for
  // Run), with the same batch size, cap and score rule. Keeps every set's activations of F.
  // Screened: the candidates are ranked by the sum of the sets' estimates (the sets' images
  // must then have the same count).
  JointSearchResult RunJoint(const std::vector<Tensor>& images,
                             const std::vector<CalibrationSet>& sets,
                             const JointSearchHooks& hooks = {});

  // F's output for a set's images: the input of SetObjectives.
  Tensor FilterActivations(const Tensor& images);
  // J(removed) of each set from its F activations. The sets' images are stacked along the batch
  // (candidates_per_pass sets per forward pass), so one selection costs one pass per that many
  // sets.
  std::vector<double> SetObjectives(const std::vector<int64_t>& removed,
                                    const std::vector<const Tensor*>& activations);
  // validation[k] = mean over `other_sets` (their F activations) of J(R_{k+1}), R_{k+1} the
  // prefix of result.removal_order after iteration k: the input of ApplyValidatedCut.
  std::vector<double> ValidationCurve(const SetResult& result,
                                      const std::vector<const Tensor*>& other_sets);

  SearchStrategy strategy() const;
  int64_t channels() const;    // C, the channels of F
  int64_t iterations() const;  // greedy iterations per set

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The naive reference: runs the whole network for every candidate. For tests and benchmarks.
SetResult NaiveFilterSearch(Network& network, const FilterSearchOptions& options,
                            const Tensor& images, const CalibrationSet& set);
JointSearchResult NaiveJointSearch(Network& network, const FilterSearchOptions& options,
                                   const std::vector<Tensor>& images,
                                   const std::vector<CalibrationSet>& sets);
std::vector<double> NaiveValidationCurve(Network& network, const FilterSearchOptions& options,
                                         const SetResult& result,
                                         const std::vector<Tensor>& other_images);

// Cut `validated` (method.md section 5): keeps result.removal_order up to the earliest iteration
// with the largest validation[k] (one value per iteration of result.curve), recording
// `validation` and the set's own choice in own_best_iteration.
void ApplyValidatedCut(SetResult& result, const std::vector<double>& validation);

}  // namespace vprfilter
