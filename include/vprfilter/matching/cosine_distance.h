#pragma once

#include <cstdint>
#include <vector>

#include "vprfilter/core/tensor.h"

namespace vprfilter {

// Cosine distances d = 1 - cos(q, r) between every query (rows of `queries`, Q x D) and every
// reference (R x D): a Q x R matrix (method.md section 6; no prior normalisation). Computed as one
// matrix product with oneDNN's sgemm. A zero-norm descriptor has distance 1 to everything;
// `zero_norm_count`, if given, receives how many such descriptors there were.
// 1 / ||row|| for every row of `rows` (N x D), 0 for a zero-norm row (counted in `zero_norms`).
std::vector<float> InverseRowNorms(const Tensor& rows, int64_t& zero_norms);
// The same for n row-major rows of length d.
std::vector<float> InverseRowNorms(const float* rows, int64_t n, int64_t d, int64_t& zero_norms);

Tensor CosineDistances(const Tensor& queries, const Tensor& references,
                       int64_t* zero_norm_count = nullptr);

}  // namespace vprfilter
