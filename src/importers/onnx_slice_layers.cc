// Slices of tensors computed from the image: Slice, Gather with constant indices that are a
// scalar or evenly spaced, Split, and the Gathers that resolve a Transpose moving the batch
// dimension (see BatchMovingTranspose). All become kSlice layers; the batch is never sliced.

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include "importers/onnx_internal.h"

namespace vprfilter::onnx_import {
namespace {

using Node = onnx::NodeProto;

LayerDef SliceLayer(SliceParams params) {
  LayerDef layer;
  layer.type = LayerType::kSlice;
  layer.params = std::move(params);
  return layer;
}

// q, k, v = qkv[0], qkv[1], qkv[2] of qkv = x.permute(perm) with perm[0] != 0: the slice of x's
// dim perm[0], then the rest of the permutation, which must keep the batch first.
void GatherFromBatchMoving(ImportContext& ctx, const Node& node, const BatchMovingTranspose& t,
                           const ConstValue& indices) {
  const int64_t rank = static_cast<int64_t>(t.perm.size());
  if (NormalizeAxis(ctx, node, IntAttribute(ctx, node, "axis", 0), rank) != 0 ||
      !indices.shape.empty()) {
    ctx.Fail(node, "reads the output of a Transpose that moves the batch dimension (perm " +
                       ShapeToString(t.perm) +
                       "); only a Gather on its axis 0 with a constant scalar index is supported");
  }
  const int64_t axis = t.perm[0];
  const int64_t j = GatherIndex(ctx, node, indices.ints.at(0), t.source.shape[axis]);
  std::vector<int64_t> rest;
  bool identity = true;
  for (int64_t d = 1; d < rank; ++d) {
    rest.push_back(t.perm[d] > axis ? t.perm[d] - 1 : t.perm[d]);
    identity = identity && rest.back() == d - 1;
  }
  if (rest.empty() || rest[0] != 0) {
    ctx.Fail(node, "gathers from a Transpose (perm " + ShapeToString(t.perm) +
                       ") that leaves the batch dimension away from the front");
  }
  LayerDef slice = SliceLayer(SliceParams{{axis}, {j}, {1}, {1}, true});
  if (identity) {
    EmitLayer(ctx, node, std::move(slice), {&t.source});
    return;
  }
  const ComputeTensor& sliced =
      EmitNamedLayer(ctx, node, node.output(0) + "::slice", std::move(slice), {&t.source});
  LayerDef transpose;
  transpose.type = LayerType::kTranspose;
  transpose.params = TransposeParams{std::move(rest)};
  EmitLayer(ctx, node, std::move(transpose), {&sliced});
}

}  // namespace

void ConvertSlice(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  const SliceWindow window = ResolveSlice(ctx, node, x.shape);
  if (!window.whole_batch) ctx.Fail(node, "slices the batch dimension, which is not supported");
  SliceParams params;
  for (size_t d = 1; d < x.shape.size(); ++d) {
    if (window.begin[d] == 0 && window.step[d] == 1 && window.shape[d] == x.shape[d]) continue;
    if (window.shape[d] == 0) {
      ctx.Fail(node, "gives an empty tensor (dim " + std::to_string(d) + " of " +
                         ShapeToString(x.shape) + "), which is not supported");
    }
    params.axes.push_back(static_cast<int64_t>(d));
    params.starts.push_back(window.begin[d]);
    params.steps.push_back(window.step[d]);
    params.counts.push_back(window.shape[d]);
  }
  if (params.axes.empty()) {
    LayerDef identity;
    identity.type = LayerType::kIdentity;
    EmitLayer(ctx, node, std::move(identity), {&x});
    return;
  }
  EmitLayer(ctx, node, SliceLayer(std::move(params)), {&x});
}

void ConvertGather(ImportContext& ctx, const Node& node) {
  const ConstValue& indices = ctx.ConstInput(node, 1);
  if (!indices.is_int()) ctx.Fail(node, "expects integer indices");
  const auto moved = ctx.batch_moving.find(node.input(0));
  if (moved != ctx.batch_moving.end()) {
    GatherFromBatchMoving(ctx, node, moved->second, indices);
    return;
  }
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  const int64_t rank = static_cast<int64_t>(x.shape.size());
  const int64_t axis = NormalizeAxis(ctx, node, IntAttribute(ctx, node, "axis", 0), rank);
  if (axis == 0) ctx.Fail(node, "gathers along the batch dimension, which is not supported");
  const int64_t dim = x.shape[axis];
  if (indices.shape.empty()) {
    const int64_t j = GatherIndex(ctx, node, indices.ints.at(0), dim);
    EmitLayer(ctx, node, SliceLayer(SliceParams{{axis}, {j}, {1}, {1}, true}), {&x});
    return;
  }
  // A 1-D list of evenly spaced indices is a strided slice; anything else would need a gather.
  const int64_t count = indices.size();
  if (indices.shape.size() != 1 || count == 0) {
    ctx.Fail(node, "has indices of shape " + ShapeToString(indices.shape) +
                       "; only a scalar or a non-empty 1-D list is supported");
  }
  std::vector<int64_t> js;
  for (int64_t i = 0; i < count; ++i) js.push_back(GatherIndex(ctx, node, indices.ints[i], dim));
  const int64_t step = count > 1 ? js[1] - js[0] : 1;
  for (int64_t i = 1; i < count; ++i) {
    if (step == 0 || js[i] - js[i - 1] != step) {
      ctx.Fail(node, "gathers indices " + ShapeToString(indices.ints) +
                         ", which are not evenly spaced; only those are supported");
    }
  }
  EmitLayer(ctx, node, SliceLayer(SliceParams{{axis}, {js[0]}, {step}, {count}, false}), {&x});
}

void ConvertSplit(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  const int64_t rank = static_cast<int64_t>(x.shape.size());
  const int64_t axis = NormalizeAxis(ctx, node, IntAttribute(ctx, node, "axis", 0), rank);
  if (axis == 0) ctx.Fail(node, "splits the batch dimension, which is not supported");
  const int64_t dim = x.shape[axis];
  const int64_t parts = node.output_size();
  std::vector<int64_t> sizes;
  if (ctx.opset >= 13 && HasInput(node, 1)) {
    const ConstValue& given = ctx.ConstInput(node, 1);
    if (!given.is_int()) ctx.Fail(node, "expects integer split sizes");
    sizes = given.ints;
  } else if (ctx.opset < 13) {
    sizes = IntsAttribute(ctx, node, "split", {});
  }
  if (sizes.empty()) {  // equal parts, the last one smaller when they do not divide (opset 18)
    const int64_t n = IntAttribute(ctx, node, "num_outputs", parts);
    if (n != parts) {
      ctx.Fail(node, "has num_outputs " + std::to_string(n) + " but " + std::to_string(parts) +
                         " outputs");
    }
    const int64_t each = (dim + parts - 1) / parts;
    if (ctx.opset < 18 && dim % parts != 0) {
      ctx.Fail(node, "splits a dim of " + std::to_string(dim) + " into " + std::to_string(parts) +
                         " equal parts, which do not divide it");
    }
    for (int64_t i = 0; i < parts; ++i) sizes.push_back(std::min(each, dim - i * each));
  }
  int64_t total = 0;
  for (int64_t s : sizes) {
    if (s <= 0)
      ctx.Fail(node, "has a split size " + std::to_string(s) + "; sizes must be positive");
    total += s;
  }
  if (static_cast<int64_t>(sizes.size()) != parts || total != dim) {
    ctx.Fail(node, "has split sizes " + ShapeToString(sizes) + " for " + std::to_string(parts) +
                       " outputs of a dim of " + std::to_string(dim));
  }
  int64_t offset = 0;
  for (int64_t i = 0; i < parts; ++i) {
    if (!node.output(i).empty()) {
      EmitNamedLayer(ctx, node, node.output(i),
                     SliceLayer(SliceParams{{axis}, {offset}, {1}, {sizes[i]}, false}), {&x});
    }
    offset += sizes[i];
  }
}

}  // namespace vprfilter::onnx_import
