// Tile and Range. Both fold when their inputs are known; Tile of a computed tensor becomes a
// concatenation of the tensor with itself along each repeated axis (the batch never repeated),
// Range of anything not known at load time is refused.

#include <algorithm>
#include <cmath>
#include <utility>

#include "importers/onnx_internal.h"
#include "vprfilter/core/error.h"

namespace vprfilter::onnx_import {
namespace {

using Node = onnx::NodeProto;

// Tile's `repeats` (input 1) for a tensor of `rank`: one positive count per dim.
std::vector<int64_t> TileRepeats(ImportContext& ctx, const Node& node, size_t rank) {
  const ConstValue& repeats = ctx.ConstInput(node, 1);
  if (!repeats.is_int() || repeats.shape.size() != 1 ||
      repeats.size() != static_cast<int64_t>(rank)) {
    ctx.Fail(node, "expects 'repeats' of " + std::to_string(rank) +
                       " integers (one per dim), got shape " + ShapeToString(repeats.shape));
  }
  for (int64_t r : repeats.ints) {
    if (r == 0) ctx.Fail(node, "has a repeat of 0, which gives an empty tensor");
    if (r < 0) ctx.Fail(node, "has a negative repeat " + std::to_string(r));
  }
  return repeats.ints;
}

}  // namespace

ConstValue FoldTile(ImportContext& ctx, const Node& node) {
  const ConstValue& in = ctx.ConstInput(node, 0);
  const std::vector<int64_t> repeats = TileRepeats(ctx, node, in.shape.size());
  Shape shape = in.shape;
  for (size_t d = 0; d < shape.size(); ++d) shape[d] *= repeats[d];
  const int64_t count =
      CheckedNumElements(shape, ctx.path + ": " + ImportContext::Describe(node) + " output");
  ConstValue out;
  out.kind = in.kind;
  out.shape = shape;
  // Output position -> input position: each coordinate modulo the input's dim.
  Shape index(shape.size(), 0);
  for (int64_t i = 0; i < count; ++i) {
    int64_t offset = 0;
    for (size_t d = 0; d < shape.size(); ++d)
      offset = offset * in.shape[d] + index[d] % in.shape[d];
    if (in.is_int()) {
      out.ints.push_back(in.ints[offset]);
    } else {
      out.floats.push_back(in.floats[offset]);
    }
    for (int64_t d = static_cast<int64_t>(shape.size()) - 1; d >= 0; --d) {
      if (++index[d] < shape[d]) break;
      index[d] = 0;
    }
  }
  return out;
}

// start, start + delta, ... while before limit: ceil((limit - start) / delta) values, kept
// integer for integer inputs.
ConstValue FoldRange(ImportContext& ctx, const Node& node) {
  const ConstValue* in[3];
  for (int i = 0; i < 3; ++i) {
    in[i] = &ctx.ConstInput(node, i);
    if (in[i]->size() != 1) ctx.Fail(node, "expects scalar start, limit and delta");
  }
  const bool ints = in[0]->is_int() && in[1]->is_int() && in[2]->is_int();
  const double start = in[0]->AsDouble(0), limit = in[1]->AsDouble(0), delta = in[2]->AsDouble(0);
  if (delta == 0) ctx.Fail(node, "has delta 0");
  const double steps = std::ceil((limit - start) / delta);
  if (!std::isfinite(steps)) ctx.Fail(node, "has bounds that give no finite number of values");
  // Clamped before the conversion; CheckedNumElements refuses what is too long.
  const int64_t n = steps > 0 ? static_cast<int64_t>(std::min(steps, 1e18)) : 0;
  CheckedNumElements({n}, ctx.path + ": " + ImportContext::Describe(node) + " output");
  if (ints) {
    std::vector<int64_t> values;
    for (int64_t i = 0; i < n; ++i) values.push_back(in[0]->AsInt(0) + i * in[2]->AsInt(0));
    return MakeInts({n}, std::move(values));
  }
  // In float, as ONNX's reference accumulates: start + i * delta.
  std::vector<float> values;
  const float fstart = static_cast<float>(start), fdelta = static_cast<float>(delta);
  for (int64_t i = 0; i < n; ++i) values.push_back(fstart + static_cast<float>(i) * fdelta);
  return MakeFloats({n}, std::move(values));
}

void ConvertTile(ImportContext& ctx, const Node& node) {
  const ComputeTensor* x = &ctx.ComputeInput(node, 0);
  const std::vector<int64_t> repeats = TileRepeats(ctx, node, x->shape.size());
  if (repeats[0] != 1) {
    ctx.Fail(node, "repeats the batch dimension (repeats[0] = " + std::to_string(repeats[0]) +
                       "), which is not supported: the engine keeps one output per image");
  }
  size_t last = 0;  // the last repeated axis, whose concatenation is named after the output
  for (size_t d = 1; d < repeats.size(); ++d) {
    if (repeats[d] > 1) last = d;
  }
  if (last == 0) {
    LayerDef identity;
    identity.type = LayerType::kIdentity;
    EmitLayer(ctx, node, std::move(identity), {x});
    return;
  }
  for (size_t d = 1; d <= last; ++d) {
    if (repeats[d] == 1) continue;
    LayerDef concat;
    concat.type = LayerType::kConcat;
    concat.params = ConcatParams{static_cast<int64_t>(d)};
    const std::vector<const ComputeTensor*> copies(static_cast<size_t>(repeats[d]), x);
    if (d == last) {
      EmitLayer(ctx, node, std::move(concat), copies);
    } else {
      x = &EmitNamedLayer(ctx, node, node.output(0) + "/tile_axis" + std::to_string(d),
                          std::move(concat), copies);
    }
  }
}

}  // namespace vprfilter::onnx_import
