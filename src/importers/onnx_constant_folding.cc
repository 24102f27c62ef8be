// Load-time evaluation of ONNX ops whose inputs are all known: Constant nodes and the shape
// subgraphs exporters emit around Reshape (Shape -> Gather -> Unsqueeze -> Concat -> Reshape).
// Shape of an image tensor is known too, because every emitted layer's output shape is.
// These tensors are small, so clarity wins over speed: element positions are computed through
// explicit strides rather than specialized loops.

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <numeric>
#include <utility>

#include "importers/onnx_internal.h"
#include "vprfilter/core/error.h"

namespace vprfilter::onnx_import {
namespace {

using Node = onnx::NodeProto;
using Folder = std::function<ConstValue(ImportContext&, const Node&)>;

Shape Strides(const Shape& shape) {
  Shape strides(shape.size(), 1);
  for (int64_t d = static_cast<int64_t>(shape.size()) - 2; d >= 0; --d) {
    strides[d] = strides[d + 1] * shape[d + 1];
  }
  return strides;
}

// Calls f(index) for every multi-index of `shape` in C order.
template <typename F>
void ForEachIndex(const Shape& shape, F f) {
  if (NumElements(shape) == 0) return;
  std::vector<int64_t> index(shape.size(), 0);
  for (;;) {
    f(index);
    int64_t d = static_cast<int64_t>(shape.size()) - 1;
    for (; d >= 0; --d) {
      if (++index[d] < shape[d]) break;
      index[d] = 0;
    }
    if (d < 0) return;
  }
}

// out[i] = in[offsets[i]], keeping the kind.
ConstValue Take(const ConstValue& in, Shape shape, const std::vector<int64_t>& offsets) {
  ConstValue out;
  out.kind = in.kind;
  out.shape = std::move(shape);
  if (in.is_int()) {
    out.ints.reserve(offsets.size());
    for (int64_t o : offsets) out.ints.push_back(in.ints[o]);
  } else {
    out.floats.reserve(offsets.size());
    for (int64_t o : offsets) out.floats.push_back(in.floats[o]);
  }
  return out;
}

ConstValue WithShape(ConstValue value, Shape shape) {
  value.shape = std::move(shape);
  return value;
}

// "<path>: node 'n' (op 'T') output", what CheckedNumElements names: the shape of a folded value
// comes from the file (a ConstantOfShape of 1e12 zeros, a broadcast of two long vectors), so it is
// checked before the value is allocated.
std::string OutputWhat(const ImportContext& ctx, const Node& node) {
  return ctx.path + ": " + ImportContext::Describe(node) + " output";
}

std::vector<int64_t> IntValues(ImportContext& ctx, const Node& node, int index) {
  const ConstValue& v = ctx.ConstInput(node, index);
  if (!v.is_int()) ctx.Fail(node, "expects integer input " + std::to_string(index));
  return v.ints;
}

ConstValue FoldConstant(ImportContext& ctx, const Node& node) {
  if (node.attribute_size() != 1) ctx.Fail(node, "must have exactly one value attribute");
  const onnx::AttributeProto& a = node.attribute(0);
  if (a.name() == "value")
    return DecodeTensor(a.t(), ctx.path + ": " + ImportContext::Describe(node));
  if (a.name() == "value_float") return MakeFloats({}, {a.f()});
  if (a.name() == "value_int") return MakeInts({}, {a.i()});
  if (a.name() == "value_floats") {
    return MakeFloats({a.floats_size()}, std::vector<float>(a.floats().begin(), a.floats().end()));
  }
  if (a.name() == "value_ints") {
    return MakeInts({a.ints_size()}, std::vector<int64_t>(a.ints().begin(), a.ints().end()));
  }
  ctx.Fail(node, "has value attribute '" + a.name() + "', which is not supported");
}

ConstValue FoldIdentity(ImportContext& ctx, const Node& node) { return ctx.ConstInput(node, 0); }

ConstValue FoldCast(ImportContext& ctx, const Node& node) {
  const ConstValue& in = ctx.ConstInput(node, 0);
  using TP = onnx::TensorProto;
  const int64_t to = IntAttribute(ctx, node, "to", TP::UNDEFINED);
  switch (to) {
    case TP::FLOAT:
    case TP::DOUBLE:
    case TP::FLOAT16:
    case TP::BFLOAT16: {
      if (!in.is_int()) return in;
      return MakeFloats(in.shape, std::vector<float>(in.ints.begin(), in.ints.end()));
    }
    case TP::BOOL: {
      std::vector<int64_t> values(in.size());
      for (int64_t i = 0; i < in.size(); ++i) values[i] = in.AsDouble(i) != 0.0;
      return MakeInts(in.shape, std::move(values));
    }
    case TP::INT64:
    case TP::INT32:
    case TP::INT16:
    case TP::INT8:
    case TP::UINT64:
    case TP::UINT32:
    case TP::UINT16:
    case TP::UINT8: {
      std::vector<int64_t> values(in.size());
      for (int64_t i = 0; i < in.size(); ++i) values[i] = in.AsInt(i);  // truncates like C
      return MakeInts(in.shape, std::move(values));
    }
    default:
      ctx.Fail(node, "casts to type " + std::to_string(to) + ", which is not supported");
  }
}

// Numpy-style broadcasting of known tensors: the output shape and, for every output element, the
// element of each operand it reads (broadcast dimensions read the same element).
struct Broadcast {
  Shape shape;
  std::vector<std::vector<int64_t>> index;  // index[k][i]: operand k's element for output i
};

Broadcast BroadcastShapes(ImportContext& ctx, const Node& node, const std::vector<Shape>& in) {
  size_t rank = 0;
  for (const Shape& s : in) rank = std::max(rank, s.size());
  std::vector<Shape> aligned;
  for (const Shape& s : in) {
    Shape a(rank - s.size(), 1);
    a.insert(a.end(), s.begin(), s.end());
    aligned.push_back(std::move(a));
  }
  Broadcast b;
  b.shape.assign(rank, 1);
  for (size_t d = 0; d < rank; ++d) {
    for (const Shape& a : aligned) {
      if (a[d] == b.shape[d] || a[d] == 1) continue;
      if (b.shape[d] != 1) {
        std::string shapes;
        for (const Shape& s : in) shapes += (shapes.empty() ? "" : " and ") + ShapeToString(s);
        ctx.Fail(node, "cannot broadcast shapes " + shapes);
      }
      b.shape[d] = a[d];
    }
  }
  CheckedNumElements(b.shape, OutputWhat(ctx, node));
  for (const Shape& a : aligned) {
    Shape stride = Strides(a);
    for (size_t d = 0; d < rank; ++d) {
      if (a[d] == 1) stride[d] = 0;
    }
    std::vector<int64_t> index;
    ForEachIndex(b.shape, [&](const std::vector<int64_t>& at) {
      index.push_back(std::inner_product(at.begin(), at.end(), stride.begin(), int64_t{0}));
    });
    b.index.push_back(std::move(index));
  }
  return b;
}

ConstValue FoldArithmetic(ImportContext& ctx, const Node& node) {
  const ConstValue& a = ctx.ConstInput(node, 0);
  const ConstValue& b = ctx.ConstInput(node, 1);
  if (a.kind != b.kind) ctx.Fail(node, "mixes integer and floating-point inputs");
  const Broadcast at = BroadcastShapes(ctx, node, {a.shape, b.shape});
  const std::vector<int64_t>&ia = at.index[0], &ib = at.index[1];
  const std::string& op = node.op_type();
  if (a.is_int()) {
    std::vector<int64_t> out(ia.size());
    for (size_t i = 0; i < ia.size(); ++i) {
      const int64_t x = a.ints[ia[i]], y = b.ints[ib[i]];
      if (op == "Div" && y == 0) ctx.Fail(node, "divides an integer by zero");
      out[i] = op == "Add" ? x + y : op == "Sub" ? x - y : op == "Mul" ? x * y : x / y;
    }
    return MakeInts(at.shape, std::move(out));
  }
  std::vector<float> out(ia.size());
  for (size_t i = 0; i < ia.size(); ++i) {
    const float x = a.floats[ia[i]], y = b.floats[ib[i]];
    out[i] = op == "Add" ? x + y : op == "Sub" ? x - y : op == "Mul" ? x * y : x / y;
  }
  return MakeFloats(at.shape, std::move(out));
}

// Equal of two known tensors: a boolean tensor (kept as int64 0/1).
ConstValue FoldEqual(ImportContext& ctx, const Node& node) {
  const ConstValue& a = ctx.ConstInput(node, 0);
  const ConstValue& b = ctx.ConstInput(node, 1);
  const Broadcast at = BroadcastShapes(ctx, node, {a.shape, b.shape});
  std::vector<int64_t> out(at.index[0].size());
  for (size_t i = 0; i < out.size(); ++i) {
    out[i] = a.is_int() && b.is_int() ? a.ints[at.index[0][i]] == b.ints[at.index[1][i]]
                                      : a.AsDouble(at.index[0][i]) == b.AsDouble(at.index[1][i]);
  }
  return MakeInts(at.shape, std::move(out));
}

// Where(condition, x, y): x where the condition holds, else y, all three broadcast.
ConstValue FoldWhere(ImportContext& ctx, const Node& node) {
  const ConstValue& c = ctx.ConstInput(node, 0);
  const ConstValue& x = ctx.ConstInput(node, 1);
  const ConstValue& y = ctx.ConstInput(node, 2);
  if (x.kind != y.kind) ctx.Fail(node, "mixes integer and floating-point inputs");
  const Broadcast at = BroadcastShapes(ctx, node, {c.shape, x.shape, y.shape});
  const size_t n = at.index[0].size();
  if (x.is_int()) {
    std::vector<int64_t> out(n);
    for (size_t i = 0; i < n; ++i) {
      out[i] = c.AsInt(at.index[0][i]) != 0 ? x.ints[at.index[1][i]] : y.ints[at.index[2][i]];
    }
    return MakeInts(at.shape, std::move(out));
  }
  std::vector<float> out(n);
  for (size_t i = 0; i < n; ++i) {
    out[i] = c.AsInt(at.index[0][i]) != 0 ? x.floats[at.index[1][i]] : y.floats[at.index[2][i]];
  }
  return MakeFloats(at.shape, std::move(out));
}

// Element-wise functions of a known float tensor (GeM's 1 / p, a scale's square root).
ConstValue FoldUnary(ImportContext& ctx, const Node& node) {
  ConstValue v = ctx.ConstInput(node, 0);
  if (v.is_int()) ctx.Fail(node, "expects a floating-point input");
  const std::string& op = node.op_type();
  for (float& x : v.floats) {
    x = op == "Reciprocal" ? 1.0f / x
        : op == "Sqrt"     ? std::sqrt(x)
        : op == "Neg"      ? -x
        : op == "Exp"      ? std::exp(x)
        : op == "Log"      ? std::log(x)
                           : std::fabs(x);  // Abs
  }
  return v;
}

// Expand(input, shape): the input broadcast with a tensor of that shape.
ConstValue FoldExpand(ImportContext& ctx, const Node& node) {
  const ConstValue& in = ctx.ConstInput(node, 0);
  const Shape target = IntValues(ctx, node, 1);
  const Broadcast at = BroadcastShapes(ctx, node, {in.shape, target});
  if (in.is_int()) {
    std::vector<int64_t> out;
    for (int64_t i : at.index[0]) out.push_back(in.ints[i]);
    return MakeInts(at.shape, std::move(out));
  }
  std::vector<float> out;
  for (int64_t i : at.index[0]) out.push_back(in.floats[i]);
  return MakeFloats(at.shape, std::move(out));
}

ConstValue FoldGather(ImportContext& ctx, const Node& node) {
  const ConstValue& data = ctx.ConstInput(node, 0);
  const ConstValue& indices = ctx.ConstInput(node, 1);
  if (!indices.is_int()) ctx.Fail(node, "expects integer indices");
  const int64_t rank = static_cast<int64_t>(data.shape.size());
  if (rank == 0) ctx.Fail(node, "gathers from a scalar");
  const int64_t axis = NormalizeAxis(ctx, node, IntAttribute(ctx, node, "axis", 0), rank);
  const int64_t outer = NumElements(Shape(data.shape.begin(), data.shape.begin() + axis));
  const int64_t inner = NumElements(Shape(data.shape.begin() + axis + 1, data.shape.end()));
  const int64_t extent = data.shape[axis];
  Shape shape(data.shape.begin(), data.shape.begin() + axis);
  shape.insert(shape.end(), indices.shape.begin(), indices.shape.end());
  shape.insert(shape.end(), data.shape.begin() + axis + 1, data.shape.end());
  CheckedNumElements(shape, OutputWhat(ctx, node));
  std::vector<int64_t> offsets;
  for (int64_t o = 0; o < outer; ++o) {
    for (int64_t index : indices.ints) {
      const int64_t j = GatherIndex(ctx, node, index, extent);
      for (int64_t k = 0; k < inner; ++k) offsets.push_back((o * extent + j) * inner + k);
    }
  }
  return Take(data, std::move(shape), offsets);
}

ConstValue FoldConcat(ImportContext& ctx, const Node& node) {
  const ConstValue& first = ctx.ConstInput(node, 0);
  const int64_t rank = static_cast<int64_t>(first.shape.size());
  if (rank == 0) ctx.Fail(node, "concatenates scalars");
  const int64_t axis = NormalizeAxis(ctx, node, IntAttribute(ctx, node, "axis", 0), rank);
  Shape shape = first.shape;
  shape[axis] = 0;
  ConstValue out;
  out.kind = first.kind;
  for (int i = 0; i < node.input_size(); ++i) {
    const ConstValue& in = ctx.ConstInput(node, i);
    if (in.kind != first.kind) ctx.Fail(node, "mixes integer and floating-point inputs");
    Shape expected = first.shape;
    expected[axis] = in.shape.size() == first.shape.size() ? in.shape[axis] : -1;
    if (in.shape != expected) {
      ctx.Fail(node, "has inputs of shapes " + ShapeToString(first.shape) + " and " +
                         ShapeToString(in.shape) + " that differ outside axis " +
                         std::to_string(axis));
    }
    if (__builtin_add_overflow(shape[axis], in.shape[axis], &shape[axis])) {
      ctx.Fail(node,
               "has inputs whose sizes along axis " + std::to_string(axis) + " overflow int64");
    }
  }
  CheckedNumElements(shape, OutputWhat(ctx, node));
  const int64_t outer = NumElements(Shape(shape.begin(), shape.begin() + axis));
  for (int64_t o = 0; o < outer; ++o) {
    for (int i = 0; i < node.input_size(); ++i) {
      const ConstValue& in = ctx.ConstInput(node, i);
      const int64_t block = in.size() / std::max<int64_t>(outer, 1);
      if (in.is_int()) {
        out.ints.insert(out.ints.end(), in.ints.begin() + o * block,
                        in.ints.begin() + (o + 1) * block);
      } else {
        out.floats.insert(out.floats.end(), in.floats.begin() + o * block,
                          in.floats.begin() + (o + 1) * block);
      }
    }
  }
  out.shape = std::move(shape);
  return out;
}

}  // namespace

SliceWindow ResolveSlice(const ImportContext& ctx, const Node& node, const Shape& shape) {
  const int64_t rank = static_cast<int64_t>(shape.size());
  auto ints = [&](int index) {
    const ConstValue& v = ctx.ConstInput(node, index);
    if (!v.is_int()) ctx.Fail(node, "expects integer input " + std::to_string(index));
    return v.ints;
  };
  std::vector<int64_t> starts, ends, axes, steps;
  if (ctx.opset < 10) {
    starts = IntsAttribute(ctx, node, "starts", {});
    ends = IntsAttribute(ctx, node, "ends", {});
    axes = IntsAttribute(ctx, node, "axes", {});
  } else {
    starts = ints(1);
    ends = ints(2);
    if (HasInput(node, 3)) axes = ints(3);
    if (HasInput(node, 4)) steps = ints(4);
  }
  if (axes.empty()) {
    for (size_t i = 0; i < starts.size(); ++i) axes.push_back(static_cast<int64_t>(i));
  }
  if (steps.empty()) steps.assign(starts.size(), 1);
  if (ends.size() != starts.size() || axes.size() != starts.size() ||
      steps.size() != starts.size()) {
    ctx.Fail(node, "has starts, ends, axes and steps of different lengths");
  }
  SliceWindow window{Shape(rank, 0), Shape(rank, 1), shape};
  std::vector<bool> seen(rank, false);
  for (size_t i = 0; i < starts.size(); ++i) {
    const int64_t d = NormalizeAxis(ctx, node, axes[i], rank);
    if (seen[d]) ctx.Fail(node, "names axis " + std::to_string(d) + " twice");
    seen[d] = true;
    const int64_t dim = shape[d];
    if (steps[i] == 0) ctx.Fail(node, "has a zero step");
    // Clamping as in the ONNX reference: [0, dim] going forward, [-1, dim - 1] going backward.
    auto clamp = [&](int64_t v, int64_t lo, int64_t hi) {
      if (v < 0) v += dim;
      return std::clamp(v, lo, hi);
    };
    const bool forward = steps[i] > 0;
    const int64_t s = forward ? clamp(starts[i], 0, dim) : clamp(starts[i], 0, dim - 1);
    const int64_t e = forward ? clamp(ends[i], 0, dim) : clamp(ends[i], -1, dim - 1);
    // (span - 1) / step truncates towards zero, so a negative step never needs -step (which
    // overflows for INT64_MIN).
    const int64_t span = forward ? e - s : s - e;
    const int64_t quotient = (span - 1) / steps[i];
    const int64_t count = span <= 0 ? 0 : 1 + (forward ? quotient : -quotient);
    if (d == 0 && (s != 0 || steps[i] != 1 || ends[i] < std::numeric_limits<int32_t>::max())) {
      window.whole_batch = false;
    }
    window.begin[d] = s;
    window.step[d] = steps[i];
    window.shape[d] = count;
  }
  return window;
}

namespace {

ConstValue FoldSlice(ImportContext& ctx, const Node& node) {
  const ConstValue& data = ctx.ConstInput(node, 0);
  const int64_t rank = static_cast<int64_t>(data.shape.size());
  const SliceWindow window = ResolveSlice(ctx, node, data.shape);
  const Shape strides = Strides(data.shape);
  std::vector<int64_t> offsets;
  ForEachIndex(window.shape, [&](const std::vector<int64_t>& index) {
    int64_t offset = 0;
    for (int64_t d = 0; d < rank; ++d) {
      offset += (window.begin[d] + index[d] * window.step[d]) * strides[d];
    }
    offsets.push_back(offset);
  });
  return Take(data, window.shape, offsets);
}

ConstValue FoldTranspose(ImportContext& ctx, const Node& node) {
  const ConstValue& data = ctx.ConstInput(node, 0);
  const int64_t rank = static_cast<int64_t>(data.shape.size());
  std::vector<int64_t> reversed(rank);
  for (int64_t d = 0; d < rank; ++d) reversed[d] = rank - 1 - d;
  const std::vector<int64_t> perm = IntsAttribute(ctx, node, "perm", reversed);
  std::vector<int64_t> sorted = perm;
  std::sort(sorted.begin(), sorted.end());
  std::vector<int64_t> identity(rank);
  std::iota(identity.begin(), identity.end(), 0);
  if (sorted != identity) ctx.Fail(node, "has an invalid perm");
  const Shape in_strides = Strides(data.shape);
  Shape shape(rank);
  for (int64_t d = 0; d < rank; ++d) shape[d] = data.shape[perm[d]];
  std::vector<int64_t> offsets;
  ForEachIndex(shape, [&](const std::vector<int64_t>& index) {
    int64_t offset = 0;
    for (int64_t d = 0; d < rank; ++d) offset += index[d] * in_strides[perm[d]];
    offsets.push_back(offset);
  });
  return Take(data, std::move(shape), offsets);
}

ConstValue FoldReshape(ImportContext& ctx, const Node& node) {
  const ConstValue& data = ctx.ConstInput(node, 0);
  Shape shape = IntValues(ctx, node, 1);
  int64_t known = 1, infer = -1;
  for (size_t d = 0; d < shape.size(); ++d) {
    if (shape[d] == 0) {
      if (d >= data.shape.size()) ctx.Fail(node, "copies a dimension beyond the input rank");
      shape[d] = data.shape[d];
    }
    if (shape[d] == -1) {
      if (infer >= 0) ctx.Fail(node, "has more than one -1 in its target shape");
      infer = static_cast<int64_t>(d);
    } else if (shape[d] < 0 || __builtin_mul_overflow(known, shape[d], &known)) {
      ctx.Fail(node, "cannot reshape " + ShapeToString(data.shape) + " to " + ShapeToString(shape));
    }
  }
  if (infer >= 0 && known != 0) shape[infer] = data.size() / known;
  if (CheckedNumElements(shape, OutputWhat(ctx, node)) != data.size()) {
    ctx.Fail(node, "cannot reshape " + ShapeToString(data.shape) + " to " + ShapeToString(shape));
  }
  return WithShape(data, std::move(shape));
}

ConstValue FoldFlatten(ImportContext& ctx, const Node& node) {
  const ConstValue& data = ctx.ConstInput(node, 0);
  const int64_t rank = static_cast<int64_t>(data.shape.size());
  int64_t axis = IntAttribute(ctx, node, "axis", 1);
  if (axis < 0) axis += rank;
  if (axis < 0 || axis > rank) ctx.Fail(node, "has axis out of range");
  const int64_t outer = NumElements(Shape(data.shape.begin(), data.shape.begin() + axis));
  return WithShape(data, {outer, data.size() / std::max<int64_t>(outer, 1)});
}

ConstValue FoldSqueeze(ImportContext& ctx, const Node& node) {
  const ConstValue& data = ctx.ConstInput(node, 0);
  return WithShape(data, SqueezeShape(ctx, node, data.shape));
}

ConstValue FoldUnsqueeze(ImportContext& ctx, const Node& node) {
  const ConstValue& data = ctx.ConstInput(node, 0);
  return WithShape(data, UnsqueezeShape(ctx, node, data.shape));
}

ConstValue FoldConstantOfShape(ImportContext& ctx, const Node& node) {
  const Shape shape = IntValues(ctx, node, 0);
  ConstValue fill = MakeFloats({1}, {0.0f});
  if (const auto* a = FindAttribute(node, "value")) {
    fill = DecodeTensor(a->t(), ctx.path + ": " + ImportContext::Describe(node));
    if (fill.size() != 1) ctx.Fail(node, "has a value attribute with more than one element");
  }
  const size_t n = static_cast<size_t>(CheckedNumElements(shape, OutputWhat(ctx, node)));
  if (fill.is_int()) return MakeInts(shape, std::vector<int64_t>(n, fill.ints[0]));
  return MakeFloats(shape, std::vector<float>(n, fill.floats[0]));
}

const std::map<std::string, Folder>& Folders() {
  static const std::map<std::string, Folder> folders = {
      {"Constant", FoldConstant},
      {"Identity", FoldIdentity},
      {"Dropout", FoldIdentity},
      {"Cast", FoldCast},
      {"Add", FoldArithmetic},
      {"Sub", FoldArithmetic},
      {"Mul", FoldArithmetic},
      {"Div", FoldArithmetic},
      {"Gather", FoldGather},
      {"Concat", FoldConcat},
      {"Slice", FoldSlice},
      {"Transpose", FoldTranspose},
      {"Reshape", FoldReshape},
      {"Flatten", FoldFlatten},
      {"Squeeze", FoldSqueeze},
      {"Unsqueeze", FoldUnsqueeze},
      {"ConstantOfShape", FoldConstantOfShape},
      {"Equal", FoldEqual},
      {"Where", FoldWhere},
      {"Expand", FoldExpand},
      {"Reciprocal", FoldUnary},
      {"Sqrt", FoldUnary},
      {"Neg", FoldUnary},
      {"Exp", FoldUnary},
      {"Log", FoldUnary},
      {"Abs", FoldUnary},
      {"Resize", FoldResize},
      {"Tile", FoldTile},
      {"Range", FoldRange},
  };
  return folders;
}

}  // namespace

bool TryFoldNode(ImportContext& ctx, const onnx::NodeProto& node) {
  if (node.output_size() == 0) return false;
  if (node.op_type() == "Shape") {
    // The one op that is known when its input is an image tensor: every shape is known.
    if (!HasInput(node, 0)) return false;
    const std::string& in = node.input(0);
    Shape shape;
    if (ctx.batch_moving.count(in)) {
      const BatchMovingTranspose& t = ctx.batch_moving.at(in);
      for (int64_t d : t.perm) shape.push_back(t.source.shape[d]);
    } else if (ctx.IsCompute(in)) {
      shape = ctx.compute.at(in).shape;
    } else if (ctx.IsConstant(in)) {
      shape = ctx.constants.at(in).shape;
    } else {
      return false;
    }
    // Opset 15: the dims [start, end) only, negative counting from the end, clamped.
    const int64_t rank = static_cast<int64_t>(shape.size());
    auto clamp = [rank](int64_t v) { return std::clamp(v < 0 ? v + rank : v, int64_t{0}, rank); };
    const int64_t start = clamp(IntAttribute(ctx, node, "start", 0));
    const int64_t end = std::max(start, clamp(IntAttribute(ctx, node, "end", rank)));
    Shape dims(shape.begin() + start, shape.begin() + end);
    ctx.constants[node.output(0)] = MakeInts({static_cast<int64_t>(dims.size())}, dims);
    return true;
  }
  const auto it = Folders().find(node.op_type());
  if (it == Folders().end()) return false;
  for (int i = 0; i < node.input_size(); ++i) {
    if (HasInput(node, i) && !ctx.IsConstant(node.input(i))) return false;
  }
  ConstValue value = it->second(ctx, node);
  ctx.constants[node.output(0)] = std::move(value);
  return true;
}

}  // namespace vprfilter::onnx_import
