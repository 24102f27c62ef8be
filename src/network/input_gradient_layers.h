#pragma once

// Internal: the pieces of InputGradient's passes shared by its CNN layers (input_gradient.cc) and
// its transformer and head layers (input_gradient_transformer.cc).

#include <functional>
#include <unordered_map>
#include <vector>

#include <dnnl.hpp>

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
// inner products, layer normalisation, softmax, element-wise unary and broadcast binary ops,
// transposition, reshapes, slices, reductions, constants), to `forward` and its backward ops to
// `backward`. False if `node`'s type is not one of them.
bool AddTransformerGradientLayer(const dnnl::engine& engine, const LayerDef& node,
                                 const GradientLayerIo& io, std::vector<GradientOp>& forward,
                                 std::vector<GradientOp>& backward);

}  // namespace vprfilter::internal
