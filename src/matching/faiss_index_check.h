#pragma once

// The structure of a FAISS index read from a file, checked before it is searched (internal).
//
// faiss::read_index trusts what it reads: list ids, graph neighbours, codebook and matrix sizes
// are used as offsets without being checked, so a corrupt database file would make FAISS (and
// the exact re-ranking behind it) read outside its arrays. Only the index kinds whose every such
// field can be checked are accepted (docs/index.md, "Index kinds"); PlaceIndex::Build refuses the
// others up front, so no database can be written that could not be loaded again.

#include <cstdint>
#include <string>
#include <vector>

namespace faiss {
struct Index;
}

namespace vprfilter::internal {

// Error unless `index` is of a kind the check covers: Flat, PQ and SQ codes; IVF with Flat, PQ
// or SQ lists; HNSW over Flat, PQ or SQ storage; any of these behind linear (PCA, OPQ, rotation),
// normalisation, centring or dimension-remapping transforms. `what` starts the message.
void CheckIndexKind(const faiss::Index& index, const std::string& what);

// The serialised index, before faiss::read_index reads it (faiss_stream_check.cc): the kinds
// above only, every stored count within the bytes that follow it, and the PQ and SQ parameters
// FAISS derives tables from in range (PQ codes of 1 to 8 bits per part). FAISS allocates what a
// count says before reading the data, so this comes first. Error naming the byte at fault.
void CheckIndexStream(const std::vector<uint8_t>& bytes, const std::string& what);

// CheckIndexKind, then every size and offset the index's search and add use: dimensions along
// the transform chain, codebooks and code sizes, every IVF list's ids (in [0, ntotal), ntotal in
// all) and codes, the HNSW graph's offsets, levels and neighbours. Error naming the part at
// fault otherwise. Read with faiss::IO_FLAG_SKIP_PRECOMPUTE_TABLE: the IVF-PQ table is computed
// from the codebooks this checks, so PrepareLoadedIndex computes it afterwards.
void CheckLoadedIndex(const faiss::Index& index, const std::string& what);

// What reading skipped (the IVF-PQ precomputed table), once CheckLoadedIndex passed.
void PrepareLoadedIndex(faiss::Index& index);

}  // namespace vprfilter::internal
