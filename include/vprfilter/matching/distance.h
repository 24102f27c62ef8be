#pragma once

// The distances place matching can use. Every descriptor kind has one (DistanceFor): the CNN
// descriptors are compared by cosine distance (method.md §6), SeqSLAM's raw-pixel descriptors by
// the mean of absolute differences (docs/seqslam_pixels.md). Lower is closer for both, so the
// matching, the quality and every metric downstream are the same for either.

#include <cstdint>
#include <string>

#include "vprfilter/core/tensor.h"
#include "vprfilter/descriptors/pixel_descriptor.h"

namespace vprfilter {

enum class DistanceKind {
  kCosine,  // 1 - cos(q, r) (CosineDistances)
  kSad,     // sum_k |q_k - r_k| / D (SadDistances)
};
// "cosine" | "sad".
const char* ToString(DistanceKind kind);
// The inverse; Error naming the text otherwise.
DistanceKind DistanceKindFromString(const std::string& text);

// The distance a descriptor kind is compared with: cosine for CNN descriptors, SAD for
// seqslam-pixels.
DistanceKind DistanceFor(DescriptorKind kind);

// Mean absolute differences d(q, r) = sum_k |q_k - r_k| / D between every query (Q x D) and every
// reference (R x D): a Q x R matrix. OpenSeqSLAM's doDifferenceMatrix.m divides the same sum by
// the number of images of its first dataset instead of by D; the two differ by a constant factor
// that changes no ranking, no quality, no PR curve and no contrast-enhanced matrix. Summed in
// float32 (8 lanes, then the tail): exact for integer-valued descriptors such as seqslam-pixels
// (sums below 2^24), the same on every CPU. Parallel over queries (OpenMP).
Tensor SadDistances(const Tensor& queries, const Tensor& references);

// The same for raw row-major blocks: the nq x nr distances of queries (nq x d) against
// references (nr x d) written to out[i * ld + j].
void SadDistanceBlock(const float* queries, int64_t nq, const float* references, int64_t nr,
                      int64_t d, float* out, int64_t ld);

// CosineDistances or SadDistances by kind. `zero_norm_count` (cosine only) as CosineDistances.
Tensor Distances(DistanceKind kind, const Tensor& queries, const Tensor& references,
                 int64_t* zero_norm_count = nullptr);

}  // namespace vprfilter
