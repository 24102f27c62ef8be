#pragma once

// Top-only matching with the queries spread over the ranks (docs/scaling.md): every rank holds
// every reference and matches the queries it described; rank 0 gathers the matches in query
// order. Internal to the match pipeline.

#include <cstddef>

#include "vprfilter/facade/place_database.h"
#include "vprfilter/matching/place_index.h"
#include "vprfilter/matching/top_matches.h"
#include "vprfilter/parallel/communicator.h"

namespace vprfilter::internal {

// Gives the other ranks rank 0's index of `database` (built there), so every rank searches the
// same index: FAISS training depends on the thread count, so rebuilding it per rank could not
// promise the one-process answers.
void ShareIndex(Communicator& comm, PlaceDatabase& database);

// `local_queries`: this rank's block of the `total` queries, the blocks consecutive in rank order
// (BlockOfRank). Returns on rank 0 the matches of all `total` queries (QueryMatch::query numbered
// among them), elsewhere an empty result. Cosine or SAD, exact or through the index, as
// PlaceDatabase::Match; keep_distances is refused (the matrix would be split over the ranks).
TopMatchResult MatchOnRanks(Communicator& comm, const PlaceDatabase& database,
                            const Tensor& local_queries, size_t total,
                            const TopMatchOptions& options, const IndexSearchOptions& search);

}  // namespace vprfilter::internal
