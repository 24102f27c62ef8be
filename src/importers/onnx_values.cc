// Known values, attributes and the import context shared by the ONNX importer's parts.

#include <bit>
#include <cmath>
#include <cstring>
#include <utility>

#include "importers/onnx_internal.h"
#include "vprfilter/core/error.h"

namespace vprfilter::onnx_import {
namespace {

// Raw tensor data is little-endian by the ONNX spec; memcpy is only right on such a host.
static_assert(std::endian::native == std::endian::little,
              "the ONNX importer assumes little-endian");

float HalfToFloat(uint16_t h) {
  const uint32_t sign = (h >> 15) & 1u, exponent = (h >> 10) & 0x1fu, mantissa = h & 0x3ffu;
  float magnitude;
  if (exponent == 0) {
    magnitude = std::ldexp(static_cast<float>(mantissa), -24);  // zero or subnormal
  } else if (exponent == 31) {
    magnitude = mantissa ? std::nanf("") : INFINITY;
  } else {
    magnitude = std::ldexp(static_cast<float>(mantissa | 0x400u), static_cast<int>(exponent) - 25);
  }
  return sign ? -magnitude : magnitude;
}

template <typename T>
std::vector<T> FromRaw(const std::string& raw, int64_t count, const std::string& what) {
  if (static_cast<int64_t>(raw.size()) != count * static_cast<int64_t>(sizeof(T))) {
    throw Error(what + ": raw data holds " + std::to_string(raw.size()) + " bytes, expected " +
                std::to_string(count) + " elements of " + std::to_string(sizeof(T)) + " bytes");
  }
  std::vector<T> out(static_cast<size_t>(count));
  if (count > 0) std::memcpy(out.data(), raw.data(), raw.size());
  return out;
}

template <typename Out, typename In>
std::vector<Out> Convert(const In& in) {
  return std::vector<Out>(in.begin(), in.end());
}

void CheckCount(size_t got, int64_t count, const std::string& what) {
  if (static_cast<int64_t>(got) != count) {
    throw Error(what + ": holds " + std::to_string(got) + " values, its shape needs " +
                std::to_string(count));
  }
}

}  // namespace

double ConstValue::AsDouble(int64_t i) const {
  return is_int() ? static_cast<double>(ints[i]) : static_cast<double>(floats[i]);
}

int64_t ConstValue::AsInt(int64_t i) const {
  return is_int() ? ints[i] : static_cast<int64_t>(floats[i]);
}

ConstValue MakeInts(Shape shape, std::vector<int64_t> values) {
  ConstValue v;
  v.kind = ConstValue::Kind::kInt64;
  v.shape = std::move(shape);
  v.ints = std::move(values);
  return v;
}

ConstValue MakeFloats(Shape shape, std::vector<float> values) {
  ConstValue v;
  v.kind = ConstValue::Kind::kFloat;
  v.shape = std::move(shape);
  v.floats = std::move(values);
  return v;
}

ConstValue DecodeTensor(const onnx::TensorProto& t, const std::string& what) {
  if (t.data_location() == onnx::TensorProto::EXTERNAL) {
    throw Error(what +
                ": external tensor data is not supported (save the model with the weights "
                "inside the .onnx file)");
  }
  Shape shape(t.dims().begin(), t.dims().end());
  // Negative, overflowing or absurd dims are refused before any data is decoded or allocated;
  // then the data must hold exactly that many elements.
  const int64_t n = CheckedNumElements(shape, what);
  const bool raw = t.has_raw_data();
  const std::string& bytes = t.raw_data();
  using TP = onnx::TensorProto;
  switch (t.data_type()) {
    case TP::FLOAT:
      if (raw) return MakeFloats(shape, FromRaw<float>(bytes, n, what));
      CheckCount(t.float_data_size(), n, what);
      return MakeFloats(shape, Convert<float>(t.float_data()));
    case TP::DOUBLE:
      if (raw) return MakeFloats(shape, Convert<float>(FromRaw<double>(bytes, n, what)));
      CheckCount(t.double_data_size(), n, what);
      return MakeFloats(shape, Convert<float>(t.double_data()));
    case TP::FLOAT16: {
      // Stored as raw bytes or as the bit patterns in int32_data.
      std::vector<uint16_t> bits =
          raw ? FromRaw<uint16_t>(bytes, n, what) : Convert<uint16_t>(t.int32_data());
      CheckCount(bits.size(), n, what);
      std::vector<float> values(bits.size());
      for (size_t i = 0; i < bits.size(); ++i) values[i] = HalfToFloat(bits[i]);
      return MakeFloats(shape, std::move(values));
    }
    case TP::INT64:
      if (raw) return MakeInts(shape, FromRaw<int64_t>(bytes, n, what));
      CheckCount(t.int64_data_size(), n, what);
      return MakeInts(shape, Convert<int64_t>(t.int64_data()));
    case TP::UINT64:
    case TP::UINT32:
      if (raw) {
        return MakeInts(shape, t.data_type() == TP::UINT64
                                   ? Convert<int64_t>(FromRaw<uint64_t>(bytes, n, what))
                                   : Convert<int64_t>(FromRaw<uint32_t>(bytes, n, what)));
      }
      CheckCount(t.uint64_data_size(), n, what);
      return MakeInts(shape, Convert<int64_t>(t.uint64_data()));
    case TP::INT32:
    case TP::INT16:
    case TP::INT8:
    case TP::UINT16:
    case TP::UINT8:
    case TP::BOOL: {
      if (!raw) {
        CheckCount(t.int32_data_size(), n, what);
        return MakeInts(shape, Convert<int64_t>(t.int32_data()));
      }
      switch (t.data_type()) {
        case TP::INT32:
          return MakeInts(shape, Convert<int64_t>(FromRaw<int32_t>(bytes, n, what)));
        case TP::INT16:
          return MakeInts(shape, Convert<int64_t>(FromRaw<int16_t>(bytes, n, what)));
        case TP::INT8:
          return MakeInts(shape, Convert<int64_t>(FromRaw<int8_t>(bytes, n, what)));
        case TP::UINT16:
          return MakeInts(shape, Convert<int64_t>(FromRaw<uint16_t>(bytes, n, what)));
        default:  // UINT8 and BOOL are one byte each
          return MakeInts(shape, Convert<int64_t>(FromRaw<uint8_t>(bytes, n, what)));
      }
    }
    default:
      throw Error(what + ": tensor data type " + std::to_string(t.data_type()) +
                  " is not supported (expected a float or integer type)");
  }
}

std::string ImportContext::Describe(const onnx::NodeProto& node) {
  const std::string& name =
      !node.name().empty() ? node.name() : (node.output_size() > 0 ? node.output(0) : "");
  return "node '" + name + "' (op '" + node.op_type() + "')";
}

void ImportContext::Fail(const onnx::NodeProto& node, const std::string& what) const {
  throw Error(path + ": " + Describe(node) + " " + what);
}

const ConstValue& ImportContext::ConstInput(const onnx::NodeProto& node, int index) const {
  if (!HasInput(node, index)) Fail(node, "lacks input " + std::to_string(index));
  auto it = constants.find(node.input(index));
  if (it == constants.end()) {
    Fail(node, "needs input " + std::to_string(index) + " ('" + node.input(index) +
                   "') to be known at load time (an initializer or constant), but it is " +
                   (IsCompute(node.input(index)) ? "computed from the image" : "not produced"));
  }
  return it->second;
}

const ComputeTensor& ImportContext::ComputeInput(const onnx::NodeProto& node, int index) const {
  if (!HasInput(node, index)) Fail(node, "lacks input " + std::to_string(index));
  auto it = compute.find(node.input(index));
  if (it == compute.end() && batch_moving.count(node.input(index))) {
    const BatchMovingTranspose& t = batch_moving.at(node.input(index));
    Fail(node, "reads '" + node.input(index) +
                   "', the output of a Transpose that moves the batch " + "dimension (perm " +
                   ShapeToString(t.perm) +
                   "); only a Gather on its axis 0 with a constant scalar index may read it");
  }
  if (it == compute.end()) {
    Fail(node, "expects input " + std::to_string(index) + " ('" + node.input(index) + "') " +
                   (IsConstant(node.input(index))
                        ? "to be computed from the image, but it is a constant"
                        : "to be produced by an earlier node, but no node produces it"));
  }
  return it->second;
}

bool HasInput(const onnx::NodeProto& node, int index) {
  return index < node.input_size() && !node.input(index).empty();
}

const onnx::AttributeProto* FindAttribute(const onnx::NodeProto& node, const std::string& name) {
  for (const auto& a : node.attribute()) {
    if (a.name() == name) return &a;
  }
  return nullptr;
}

namespace {

const onnx::AttributeProto* TypedAttribute(const ImportContext& ctx, const onnx::NodeProto& node,
                                           const std::string& name,
                                           onnx::AttributeProto::AttributeType type,
                                           const char* type_name) {
  const onnx::AttributeProto* a = FindAttribute(node, name);
  // Old exporters leave `type` unset (UNDEFINED); trust the field that is filled in then.
  if (a != nullptr && a->type() != type && a->type() != onnx::AttributeProto::UNDEFINED) {
    ctx.Fail(node, "has attribute '" + name + "' of the wrong type (expected " + type_name + ")");
  }
  return a;
}

}  // namespace

int64_t IntAttribute(const ImportContext& ctx, const onnx::NodeProto& node, const std::string& name,
                     int64_t fallback) {
  const auto* a = TypedAttribute(ctx, node, name, onnx::AttributeProto::INT, "int");
  return a ? a->i() : fallback;
}

float FloatAttribute(const ImportContext& ctx, const onnx::NodeProto& node, const std::string& name,
                     float fallback) {
  const auto* a = TypedAttribute(ctx, node, name, onnx::AttributeProto::FLOAT, "float");
  return a ? a->f() : fallback;
}

std::string StringAttribute(const ImportContext& ctx, const onnx::NodeProto& node,
                            const std::string& name, const std::string& fallback) {
  const auto* a = TypedAttribute(ctx, node, name, onnx::AttributeProto::STRING, "string");
  return a ? a->s() : fallback;
}

std::vector<int64_t> IntsAttribute(const ImportContext& ctx, const onnx::NodeProto& node,
                                   const std::string& name, const std::vector<int64_t>& fallback) {
  const auto* a = TypedAttribute(ctx, node, name, onnx::AttributeProto::INTS, "ints");
  return a ? std::vector<int64_t>(a->ints().begin(), a->ints().end()) : fallback;
}

int64_t NormalizeAxis(const ImportContext& ctx, const onnx::NodeProto& node, int64_t axis,
                      int64_t rank) {
  const int64_t normalized = axis < 0 ? axis + rank : axis;
  if (normalized < 0 || normalized >= rank) {
    ctx.Fail(node, "has axis " + std::to_string(axis) + ", out of range for rank " +
                       std::to_string(rank));
  }
  return normalized;
}

std::vector<int64_t> SqueezeAxes(const ImportContext& ctx, const onnx::NodeProto& node) {
  if (ctx.opset >= 13) {
    if (!HasInput(node, 1)) return {};
    const ConstValue& axes = ctx.ConstInput(node, 1);
    if (!axes.is_int()) ctx.Fail(node, "expects integer axes");
    return axes.ints;
  }
  return IntsAttribute(ctx, node, "axes", {});
}

Shape SqueezeShape(const ImportContext& ctx, const onnx::NodeProto& node, const Shape& in) {
  const int64_t rank = static_cast<int64_t>(in.size());
  std::vector<bool> drop(in.size(), false);
  const std::vector<int64_t> axes = SqueezeAxes(ctx, node);
  if (axes.empty()) {
    for (size_t d = 0; d < in.size(); ++d) drop[d] = in[d] == 1;
  }
  for (int64_t axis : axes) {
    const int64_t d = NormalizeAxis(ctx, node, axis, rank);
    if (in[d] != 1) {
      ctx.Fail(node, "squeezes axis " + std::to_string(axis) + " of size " + std::to_string(in[d]) +
                         " (input " + ShapeToString(in) + ")");
    }
    drop[d] = true;
  }
  Shape out;
  for (size_t d = 0; d < in.size(); ++d) {
    if (!drop[d]) out.push_back(in[d]);
  }
  return out;
}

Shape UnsqueezeShape(const ImportContext& ctx, const onnx::NodeProto& node, const Shape& in) {
  const std::vector<int64_t> axes = SqueezeAxes(ctx, node);
  if (axes.empty()) ctx.Fail(node, "has no axes");
  const int64_t rank = static_cast<int64_t>(in.size() + axes.size());
  std::vector<bool> inserted(static_cast<size_t>(rank), false);
  for (int64_t axis : axes) {
    const int64_t d = NormalizeAxis(ctx, node, axis, rank);
    if (inserted[d]) ctx.Fail(node, "repeats axis " + std::to_string(axis));
    inserted[d] = true;
  }
  Shape out;
  size_t next = 0;
  for (int64_t d = 0; d < rank; ++d) out.push_back(inserted[d] ? 1 : in[next++]);
  return out;
}

}  // namespace vprfilter::onnx_import
