#pragma once

// The approximate index flags (docs/index.md) shared by build-database and match, bound to
// PlaceIndexOptions, and the search flags of localize and match, bound to IndexSearchOptions.

#include <CLI/CLI.hpp>

#include "option_binding.h"
#include "vprfilter/matching/place_index.h"

namespace vprfilter::cli {

inline void AddIndexFlags(CLI::App& command, PlaceIndexOptions& index) {
  AddBoundOption(command, "--index", index.factory, "PlaceIndexOptions::factory",
                 "FAISS index factory string, e.g. \"IVF4096,PQ32\" or \"HNSW32\" (docs/index.md); "
                 "empty: exact search");
  AddBoundOption(command, "--train-size", index.train_size, "PlaceIndexOptions::train_size",
                 "References sampled to train the index (all when fewer)");
  AddBoundOption(command, "--pca", index.pca_dim, "PlaceIndexOptions::pca_dim",
                 "PCA to this many dimensions before the index (0: none)");
}

inline void AddIndexSearchFlags(CLI::App& command, IndexSearchOptions& search) {
  AddBoundOption(command, "--nprobe", search.nprobe, "IndexSearchOptions::nprobe",
                 "IVF index: inverted lists visited per query (docs/index.md)");
  AddBoundOption(command, "--ef-search", search.ef_search, "IndexSearchOptions::ef_search",
                 "HNSW index: candidate list length of the graph search");
  AddBoundOption(command, "--far-lists", search.far_lists, "IndexSearchOptions::far_lists",
                 "IVF index: lists farthest from the query searched exactly for the quality's "
                 "largest distance");
}

}  // namespace vprfilter::cli
