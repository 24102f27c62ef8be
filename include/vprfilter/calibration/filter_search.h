#pragma once

#include <functional>
#include <string>

#include "vprfilter/calibration/calibration_types.h"
#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network.h"

namespace vprfilter {

enum class ScoreMode {
  kTrue,       // score(k) = J(R_{k+1}), the objective of the stored selection (default)
  kReference,  // score(k) = max_j s_j, the best single-map value (the authors' code)
};
ScoreMode ParseScoreMode(const std::string& text);  // "true" | "reference"
const char* ScoreModeName(ScoreMode mode);          // the inverse

// The greedy search of method.md section 4 for one calibration set.
struct SearchOptions {
  std::string filter_layer;   // F (required)
  std::string extract_layer;  // E (required): F itself or a later layer
  int64_t batch_size = 4;     // b, maps removed per iteration (1 = exact unbatched greedy)
  double cap = 0.5;           // the search removes at most floor(cap * C) maps
  ScoreMode score = ScoreMode::kTrue;
  int64_t candidates_per_pass = 32;  // candidates stacked along the batch in one forward pass
};

// How FilterSearch evaluates candidates (see FilterSearch).
enum class SearchStrategy { kSameLayer, kIncremental, kTail };
// "same-layer" | "incremental" | "tail", as filter files record it (options.strategy).
const char* SearchStrategyName(SearchStrategy strategy);

// Called after every iteration with (iterations done, iterations in all).
using IterationCallback = std::function<void(int64_t done, int64_t total)>;

// The fast exact search. Built once per network and options (creates the sub-networks), then run
// per calibration set. Depending on the structure between F and E it evaluates candidates
//  - kSameLayer: F = E, from the unfiltered descriptors directly;
//  - kIncremental: F -> per-channel layers (ReLU, pooling, ...) [-> LRN] -> convolution C1 -> E:
//    the chain and C1 once per iteration, and per candidate only C1's change from the few input
//    channels that differ, then the rest of the network for many candidates at once;
//  - kTail: otherwise, the layers from F to E for many candidates at once.
class FilterSearch {
 public:
  FilterSearch(Network& network, SearchOptions options);
  ~FilterSearch();
  FilterSearch(const FilterSearch&) = delete;
  FilterSearch& operator=(const FilterSearch&) = delete;

  // images: (K + 2) x 3 x H x W preprocessed: query, reference, then the K negatives.
  SetResult Run(const Tensor& images, const CalibrationSet& set,
                const IterationCallback& progress = {});

  SearchStrategy strategy() const;
  int64_t channels() const;    // C, the channels of F
  int64_t iterations() const;  // greedy iterations per set

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The naive reference: runs the whole network for every candidate. For tests and benchmarks.
SetResult NaiveFilterSearch(Network& network, const SearchOptions& options, const Tensor& images,
                            const CalibrationSet& set);

}  // namespace vprfilter
