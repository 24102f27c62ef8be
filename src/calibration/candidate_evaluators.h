#pragma once

// Internal: the ways of computing s_j = J(R + {j}) for filter candidates (see filter_search.h).

#include <memory>
#include <string>

#include "greedy_search.h"
#include "vprfilter/descriptors/descriptor.h"
#include "vprfilter/network/network.h"

namespace vprfilter::internal {

// Token tensors in the search: F's prefix tokens that keep their channels (a token F), and E's
// patch grid (a token E). Both empty for CNNs.
struct TokenContext {
  int64_t kept_tokens = 0;
  TokenGrid grid{};
};

// Everything an evaluator needs about one calibration set.
struct SetContext {
  Network* network = nullptr;  // the whole model
  std::string filter_layer, extract_layer;
  Tensor images;  // (K + 2) x 3 x H x W
  SearchObjective objective = SearchObjective::kEuclidean;
  TokenContext tokens{};
};

// Whole network per candidate (the reference for exactness).
std::unique_ptr<CandidateEvaluator> MakeNaiveEvaluator(const SetContext& context);
// F = E: from the unfiltered descriptors.
std::unique_ptr<CandidateEvaluator> MakeSameLayerEvaluator(const SetContext& context);

// Evaluators that keep sub-networks (and their plans) across calibration sets.
class StackedEvaluator : public CandidateEvaluator {
 public:
  // Activations of the filter layer for a new set.
  virtual void StartSet(const Tensor& filter_activations) = 0;
  // The layers from F to E (for evaluating one selection on many sets at once).
  virtual Network& Tail() = 0;
};
std::unique_ptr<StackedEvaluator> MakeTailEvaluator(
    const NetworkDef& def, const std::string& filter_layer, const std::string& extract_layer,
    int64_t candidates_per_pass, SearchObjective objective, const TokenContext& tokens);
// Null if the structure between F and E does not allow it; `reason` then says why.
std::unique_ptr<StackedEvaluator> MakeIncrementalEvaluator(
    const NetworkDef& def, const std::string& filter_layer, const std::string& extract_layer,
    int64_t candidates_per_pass, SearchObjective objective, const TokenContext& tokens,
    std::string& reason);

// Copies `activations` (n x C x ..., or a token tensor n x T x C) into `out` with the channels
// in `removed` and the extra channel `extra` (if >= 0) set to zero; in a token tensor the
// channels are the last axis and the first `kept_tokens` tokens keep them (as Network's
// ChannelZeroing does).
void CopyWithZeroedChannels(const Tensor& activations, const std::vector<int64_t>& removed,
                            int64_t extra, float* out, int64_t kept_tokens = 0);

// Passes of at most `max_pass` candidates; the last one is rounded up to a power of two (by
// repeating its last candidate) so that only a few batch sizes, and thus plans, ever occur.
std::vector<std::vector<int64_t>> CandidatePasses(const std::vector<int64_t>& candidates,
                                                  int64_t max_pass);

// Objectives of `passes` candidates from the extraction-layer output of a stacked batch
// (candidate g's images at rows g * n .. g * n + n - 1).
void StackedObjectives(SearchObjective objective, const Tensor& extract_output, int64_t images,
                       int64_t count, std::vector<double>& scores, const TokenGrid& grid);

}  // namespace vprfilter::internal
