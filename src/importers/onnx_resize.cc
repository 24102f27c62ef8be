// ONNX Resize evaluated at load time: the position embeddings of a ViT trained at one grid,
// interpolated to the grid of the input size (DINOv2's interpolate_pos_encoding). Every mode of
// opsets 10-18 is resolved here (nearest / linear / cubic, the coordinate transformations,
// exclude_outside, axes, sizes or scales); ROI-based tf_crop_and_resize and antialias are refused.
// The interpolation is separable, so it is applied one resized dim at a time, each output
// position a weighted sum of "taps" of the input (as the ONNX reference computes it).

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "importers/onnx_internal.h"

namespace vprfilter::onnx_import {
namespace {

using Node = onnx::NodeProto;

struct Taps {
  int64_t per_output = 0;      // taps per output position
  std::vector<int64_t> index;  // out_len x per_output input positions
  std::vector<double> weight;  // their weights
};

// Keys' cubic convolution kernel with coefficient a (-0.75 in PyTorch, -0.5 in TensorFlow).
double CubicWeight(double d, double a) {
  d = std::abs(d);
  if (d <= 1) return ((a + 2) * d - (a + 3)) * d * d + 1;
  if (d < 2) return ((a * d - 5 * a) * d + 8 * a) * d - 4 * a;
  return 0;
}

Taps MakeTaps(const ImportContext& ctx, const Node& node, int64_t in_len, int64_t out_len,
              double scale) {
  const std::string mode = StringAttribute(ctx, node, "mode", "nearest");
  const std::string coords =
      StringAttribute(ctx, node, "coordinate_transformation_mode", "half_pixel");
  const std::string nearest = StringAttribute(ctx, node, "nearest_mode", "round_prefer_floor");
  const double a = FloatAttribute(ctx, node, "cubic_coeff_a", -0.75f);
  const bool exclude_outside = IntAttribute(ctx, node, "exclude_outside", 0) != 0;
  auto source = [&](int64_t x) -> double {
    if (coords == "half_pixel") return (x + 0.5) / scale - 0.5;
    if (coords == "pytorch_half_pixel") return out_len > 1 ? (x + 0.5) / scale - 0.5 : 0.0;
    if (coords == "align_corners") {
      return out_len > 1 ? x * static_cast<double>(in_len - 1) / (out_len - 1) : 0.0;
    }
    if (coords == "asymmetric") return x / scale;
    if (coords == "tf_half_pixel_for_nn") return (x + 0.5) / scale;
    if (coords == "half_pixel_symmetric") {
      const double adjusted = out_len / scale;
      const double offset = in_len / 2.0 * (1 - adjusted / in_len);
      return offset + (x + 0.5) / scale - 0.5;
    }
    ctx.Fail(node, "has coordinate_transformation_mode '" + coords +
                       "'; expected half_pixel, half_pixel_symmetric, pytorch_half_pixel, "
                       "align_corners, asymmetric or tf_half_pixel_for_nn");
  };
  Taps taps;
  if (mode == "nearest") {
    taps.per_output = 1;
    for (int64_t x = 0; x < out_len; ++x) {
      const double s = source(x);
      double j = 0;
      if (nearest == "round_prefer_floor") {
        j = s == std::floor(s) + 0.5 ? std::floor(s) : std::round(s);
      } else if (nearest == "round_prefer_ceil") {
        j = std::round(s);
      } else if (nearest == "floor") {
        j = std::floor(s);
      } else if (nearest == "ceil") {
        j = std::ceil(s);
      } else {
        ctx.Fail(node, "has nearest_mode '" + nearest +
                           "'; expected round_prefer_floor, round_prefer_ceil, floor or ceil");
      }
      taps.index.push_back(std::clamp<int64_t>(static_cast<int64_t>(j), 0, in_len - 1));
      taps.weight.push_back(1.0);
    }
    return taps;
  }
  if (mode != "linear" && mode != "cubic") {
    ctx.Fail(node, "has mode '" + mode + "'; expected nearest, linear or cubic");
  }
  const bool cubic = mode == "cubic";
  taps.per_output = cubic ? 4 : 2;
  for (int64_t x = 0; x < out_len; ++x) {
    const double s = source(x);
    const double base = std::floor(s);
    const double t = s - base;
    double sum = 0;
    std::vector<double> w;
    std::vector<int64_t> at;
    for (int64_t k = cubic ? -1 : 0; k <= (cubic ? 2 : 1); ++k) {
      const int64_t j = static_cast<int64_t>(base) + k;
      double weight = cubic ? CubicWeight(t - k, a) : (k == 0 ? 1 - t : t);
      // Outside the input: the edge value (ONNX pads by replication), or no weight at all.
      if (exclude_outside && (j < 0 || j >= in_len)) weight = 0;
      w.push_back(weight);
      at.push_back(std::clamp<int64_t>(j, 0, in_len - 1));
      sum += weight;
    }
    for (size_t k = 0; k < w.size(); ++k) {
      taps.index.push_back(at[k]);
      taps.weight.push_back(exclude_outside && sum != 0 ? w[k] / sum : w[k]);
    }
  }
  return taps;
}

// Resizes dim `axis` of `values` (shape `shape`) to `taps`' output length.
std::vector<float> ResizeDim(const std::vector<float>& values, const Shape& shape, size_t axis,
                             const Taps& taps, int64_t out_len) {
  int64_t outer = 1, inner = 1;
  for (size_t d = 0; d < axis; ++d) outer *= shape[d];
  for (size_t d = axis + 1; d < shape.size(); ++d) inner *= shape[d];
  const int64_t in_len = shape[axis];
  std::vector<float> out(static_cast<size_t>(outer * out_len * inner));
  for (int64_t o = 0; o < outer; ++o) {
    for (int64_t x = 0; x < out_len; ++x) {
      for (int64_t i = 0; i < inner; ++i) {
        double sum = 0;
        for (int64_t k = 0; k < taps.per_output; ++k) {
          const int64_t j = taps.index[x * taps.per_output + k];
          sum += taps.weight[x * taps.per_output + k] * values[(o * in_len + j) * inner + i];
        }
        out[(o * out_len + x) * inner + i] = static_cast<float>(sum);
      }
    }
  }
  return out;
}

}  // namespace

ConstValue FoldResize(ImportContext& ctx, const Node& node) {
  const ConstValue& x = ctx.ConstInput(node, 0);
  if (x.is_int()) ctx.Fail(node, "resizes an integer tensor, which is not supported");
  const int64_t rank = static_cast<int64_t>(x.shape.size());
  if (StringAttribute(ctx, node, "coordinate_transformation_mode", "") == "tf_crop_and_resize") {
    ctx.Fail(node, "uses tf_crop_and_resize (a region of interest), which is not supported");
  }
  if (IntAttribute(ctx, node, "antialias", 0) != 0) {
    ctx.Fail(node, "has antialias 1, which is not supported");
  }
  if (StringAttribute(ctx, node, "keep_aspect_ratio_policy", "stretch") != "stretch") {
    ctx.Fail(node, "has a keep_aspect_ratio_policy other than stretch, which is not supported");
  }
  // Opset 10: (X, scales). 11 on: (X, roi, scales, sizes), exactly one of scales and sizes.
  const int scales_input = ctx.opset < 11 ? 1 : 2;
  const int sizes_input = ctx.opset < 11 ? -1 : 3;
  std::vector<int64_t> axes = IntsAttribute(ctx, node, "axes", {});
  if (axes.empty()) {
    for (int64_t d = 0; d < rank; ++d) axes.push_back(d);
  }
  for (int64_t& axis : axes) axis = NormalizeAxis(ctx, node, axis, rank);
  std::vector<double> scales(axes.size(), 1.0);
  Shape out_shape = x.shape;
  const bool has_sizes = sizes_input > 0 && HasInput(node, sizes_input) &&
                         ctx.ConstInput(node, sizes_input).size() > 0;
  if (has_sizes) {
    const ConstValue& sizes = ctx.ConstInput(node, sizes_input);
    if (!sizes.is_int() || sizes.size() != static_cast<int64_t>(axes.size())) {
      ctx.Fail(node, "has sizes of shape " + ShapeToString(sizes.shape) + "; expected " +
                         std::to_string(axes.size()) + " integers");
    }
    for (size_t i = 0; i < axes.size(); ++i) {
      out_shape[axes[i]] = sizes.ints[i];
      scales[i] = static_cast<double>(sizes.ints[i]) / x.shape[axes[i]];
    }
  } else {
    if (!HasInput(node, scales_input)) ctx.Fail(node, "has neither scales nor sizes");
    const ConstValue& given = ctx.ConstInput(node, scales_input);
    if (given.is_int() || given.size() != static_cast<int64_t>(axes.size())) {
      ctx.Fail(node, "has scales of shape " + ShapeToString(given.shape) + "; expected " +
                         std::to_string(axes.size()) + " floats");
    }
    for (size_t i = 0; i < axes.size(); ++i) {
      scales[i] = given.floats[i];
      if (!(scales[i] > 0)) ctx.Fail(node, "has a scale that is not positive");
      out_shape[axes[i]] = static_cast<int64_t>(std::floor(x.shape[axes[i]] * scales[i]));
    }
  }
  for (int64_t d : out_shape) {
    if (d <= 0) ctx.Fail(node, "gives an empty output " + ShapeToString(out_shape));
  }
  CheckedNumElements(out_shape, ctx.path + ": " + ImportContext::Describe(node) + " output");
  std::vector<float> values = x.floats;
  Shape shape = x.shape;
  for (size_t i = 0; i < axes.size(); ++i) {
    const size_t axis = static_cast<size_t>(axes[i]);
    if (out_shape[axis] == shape[axis] && scales[i] == 1.0) continue;
    const Taps taps = MakeTaps(ctx, node, shape[axis], out_shape[axis], scales[i]);
    values = ResizeDim(values, shape, axis, taps, out_shape[axis]);
    shape[axis] = out_shape[axis];
  }
  return MakeFloats(shape, std::move(values));
}

}  // namespace vprfilter::onnx_import
