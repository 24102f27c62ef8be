#pragma once

// Internal: the pieces of InputGradient's passes shared by its CNN layers (input_gradient.cc) and
// its transformer and head layers (input_gradient_transformer.cc).

#include <algorithm>
#include <cstring>
#include <functional>
#include <unordered_map>
#include <vector>

#include <dnnl.hpp>

#include "layer_geometry.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter::internal {

// One step of a pass: a oneDNN primitive with its arguments, or host loops.
struct GradientOp {
  dnnl::primitive primitive;  // empty if `custom` is set
  std::unordered_map<int, dnnl::memory> args;
  std::function<void()> custom;  // host loops for what oneDNN has no primitive for
  // Memories that `args` reach through views (constants reshaped for a primitive).
  std::vector<dnnl::memory> keep_alive;
};

// What a layer's forward and backward ops read and write. Every memory is float32 in the plain
// (C order) layout of its dims, batch first.
struct GradientLayerIo {
  std::vector<dnnl::memory> in;  // the inputs' values
  dnnl::memory out, out_diff;    // the output's value and d f / d output
  // Where input i's gradient term is written (overwritten, not added to): its own memory or a
  // temporary that the caller adds to it after the layer's backward ops.
  std::function<dnnl::memory(size_t)> in_diff;
};

// Appends the forward op of `node`, one of the transformer and head layers (matrix products,
// inner products, layer normalisation, softmax, and those of AddElementwiseGradientLayer), to
// `forward` and its backward ops to `backward`. False if `node`'s type is not one of them.
bool AddTransformerGradientLayer(const dnnl::engine& engine, const LayerDef& node,
                                 const GradientLayerIo& io, std::vector<GradientOp>& forward,
                                 std::vector<GradientOp>& backward);
// The same for element-wise unary and broadcast binary ops, transposition, reshapes, slices,
// reductions and constants (input_gradient_elementwise.cc).
bool AddElementwiseGradientLayer(const dnnl::engine& engine, const LayerDef& node,
                                 const GradientLayerIo& io, std::vector<GradientOp>& forward,
                                 std::vector<GradientOp>& backward);

// Host-loop helpers of both files; every memory float32 in the plain layout.
inline float* Data(const dnnl::memory& m) { return static_cast<float*>(m.get_data_handle()); }
inline Dims DimsOf(const dnnl::memory& m) { return m.get_desc().dims(); }
inline int64_t Count(const Dims& dims) {
  int64_t n = 1;
  for (int64_t d : dims) n *= d;
  return n;
}
inline Dims DimsOf(const Tensor& t) { return Dims(t.shape().begin(), t.shape().end()); }

inline dnnl::memory PlainMemory(const dnnl::engine& engine, const Dims& dims) {
  return dnnl::memory(PlainDesc(dims), engine);
}
inline dnnl::memory ConstantMemory(const dnnl::engine& engine, const Tensor& value) {
  dnnl::memory m = PlainMemory(engine, DimsOf(value));
  std::memcpy(Data(m), value.data(), static_cast<size_t>(value.size()) * sizeof(float));
  return m;
}

inline GradientOp Custom(std::function<void()> f) { return GradientOp{{}, {}, std::move(f), {}}; }

// Calls f(i, a, b) for every element i of a tensor of `dims` (C order), with a and b its offsets
// in two tensors of the same rank given by their strides (0 where an operand broadcasts).
template <typename F>
void ForEachElement(const Dims& dims, const Dims& sa, const Dims& sb, F f) {
  const size_t rank = dims.size();
  const int64_t inner = rank == 0 ? 1 : dims[rank - 1];
  const int64_t rows = Count(dims) / std::max<int64_t>(inner, 1);
  const int64_t ia = rank == 0 ? 0 : sa[rank - 1], ib = rank == 0 ? 0 : sb[rank - 1];
#pragma omp parallel for schedule(static)
  for (int64_t r = 0; r < rows; ++r) {
    int64_t a = 0, b = 0, rest = r;
    for (size_t d = rank - 1; d-- > 0;) {
      const int64_t idx = rest % dims[d];
      rest /= dims[d];
      a += idx * sa[d];
      b += idx * sb[d];
    }
    for (int64_t j = 0; j < inner; ++j) f(r * inner + j, a + j * ia, b + j * ib);
  }
}

// The strides of an operand of `dims` (padded to the output's rank) broadcast to `out`.
inline Dims BroadcastStrides(const Dims& dims, const Dims& out) {
  Dims strides = PlainStrides(dims);
  for (size_t d = 0; d < dims.size(); ++d) {
    if (dims[d] == 1 && out[d] != 1) strides[d] = 0;
  }
  return strides;
}

// dst (of `dims`, padded to the rank of full_dims) = full summed over the dims where it
// broadcasts.
inline void SumToShape(const float* full, const Dims& full_dims, float* dst, const Dims& dims) {
  const int64_t n = Count(dims), total = Count(full_dims);
  if (n == total) {
    std::memcpy(dst, full, static_cast<size_t>(n) * sizeof(float));
    return;
  }
  std::vector<double> sum(static_cast<size_t>(n), 0.0);
  const Dims strides = BroadcastStrides(dims, full_dims);
  const size_t rank = full_dims.size();
  for (int64_t i = 0; i < total; ++i) {  // serial: several i add to one element
    int64_t o = 0, rest = i;
    for (size_t d = rank; d-- > 0;) {
      o += (rest % full_dims[d]) * strides[d];
      rest /= full_dims[d];
    }
    sum[o] += full[i];
  }
  for (int64_t i = 0; i < n; ++i) dst[i] = static_cast<float>(sum[i]);
}

}  // namespace vprfilter::internal
