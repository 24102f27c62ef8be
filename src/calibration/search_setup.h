#pragma once

// Internal: the checks and layer facts every calibration method (the greedy search, the soft
// filter) starts from.

#include <cstdint>

#include "candidate_evaluators.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/network/network.h"

namespace vprfilter::internal {

// Error unless `images` holds a query, a reference and at least one negative (N x C x H x W).
void CheckSetImages(const Tensor& images);
// Error naming the FilterSearchOptions field: F or E not in the model, E before F, F without
// channels, or a non-finite weight up to E.
void ValidateLayers(const Network& network, const FilterSearchOptions& options);
// Token tensors: F's kept prefix tokens and E's patch grid (Errors name E and the layout).
TokenContext TokensOf(const Network& network, const FilterSearchOptions& options);
// C, the channels of F.
int64_t FilterChannels(const Network& network, const FilterSearchOptions& options);

}  // namespace vprfilter::internal
