#include "vprfilter/descriptors/descriptor.h"

#include <algorithm>
#include <cstring>
#include <limits>

#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

bool IsVectorShape(const Shape& s) {
  return s.size() == 2 || (s.size() == 4 && s[2] == 1 && s[3] == 1);
}

void CheckShape(const Shape& s, const TokenGrid& grid) {
  if (s.size() == 3) {
    if (grid.empty()) {
      throw Error("descriptor: layer output of shape " + ShapeToString(s) +
                  " is a token tensor (N x T x C); describing it needs the model's token_layout");
    }
    if (s[1] != grid.prefix_tokens + grid.rows * grid.cols || s[2] <= 0 || s[0] < 0) {
      throw Error("descriptor: token tensor of shape " + ShapeToString(s) + " does not hold " +
                  std::to_string(grid.prefix_tokens) + " prefix tokens and a " +
                  std::to_string(grid.rows) + " x " + std::to_string(grid.cols) + " patch grid");
    }
    return;
  }
  if (s.size() != 2 && s.size() != 4) {
    throw Error("descriptor: layer output of shape " + ShapeToString(s) +
                " is neither N x C x H x W (conv) nor N x C (fully connected)");
  }
  // A batch of 0 images is fine; channels and map sizes must not be empty.
  for (size_t k = 0; k < s.size(); ++k) {
    if (s[k] < 0 || (k > 0 && s[k] == 0)) {
      throw Error("descriptor: layer output of shape " + ShapeToString(s) + " has an empty map");
    }
  }
}

float RegionMax(const float* map, int64_t width, int64_t r0, int64_t r1, int64_t c0, int64_t c1) {
  float m = -std::numeric_limits<float>::infinity();
  for (int64_t r = r0; r < r1; ++r) {
    const float* row = map + r * width;
    for (int64_t c = c0; c < c1; ++c) m = std::max(m, row[c]);
  }
  return m;
}

// Row-major index within the map of the region's first maximum.
int64_t RegionArgMax(const float* map, int64_t width, int64_t r0, int64_t r1, int64_t c0,
                     int64_t c1) {
  int64_t best = r0 * width + c0;
  for (int64_t r = r0; r < r1; ++r) {
    for (int64_t c = c0; c < c1; ++c) {
      if (map[r * width + c] > map[best]) best = r * width + c;
    }
  }
  return best;
}

// The patch tokens of a token tensor N x T x C as maps N x C x rows x cols (the prefix tokens
// left out), so that the map code below describes them.
Tensor TokenMaps(const Tensor& tokens, const TokenGrid& grid) {
  const int64_t n = tokens.dim(0), t = tokens.dim(1), c = tokens.dim(2);
  const int64_t patches = grid.rows * grid.cols;
  Tensor maps({n, c, grid.rows, grid.cols});
  const float* in = tokens.data();
  float* out = maps.data();
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t p = 0; p < patches; ++p) {
      const float* token = in + (i * t + grid.prefix_tokens + p) * c;
      for (int64_t ch = 0; ch < c; ++ch) out[(i * c + ch) * patches + p] = token[ch];
    }
  }
  return maps;
}

Shape MapShape(const Shape& s, const TokenGrid& grid) {
  return s.size() == 3 ? Shape{s[0], s[2], grid.rows, grid.cols} : s;
}

}  // namespace

TokenGrid DescriptorTokenGrid(const Network& network, const std::string& layer,
                              const TokenLayout& tokens) {
  const Shape shape = network.OutputShape(layer);  // Error naming an unknown layer
  if (shape.size() != 3) return {};
  tokens.Check();
  const Shape input = network.def().input_shape;
  if (!tokens.IsTokenModel()) {
    throw Error("layer '" + layer + "' is a token tensor " + ShapeToString(shape) +
                " (N x T x C); describing it needs the model's token_layout (prefix_tokens, "
                "patch_size; docs/model_card.md), which the model has not got");
  }
  if (input.size() != 4) {
    throw Error("layer '" + layer + "' is a token tensor, but the model input " +
                ShapeToString(input) + " is not N x C x H x W: no patch grid (" +
                tokens.Describe() + ")");
  }
  TokenGrid grid{tokens.prefix_tokens, input[2] / tokens.patch_size, input[3] / tokens.patch_size};
  if (grid.rows < 1 || grid.cols < 1 || shape[1] - grid.prefix_tokens != grid.rows * grid.cols) {
    throw Error(
        "layer '" + layer + "' has " + std::to_string(shape[1]) + " tokens (" +
        ShapeToString(shape) + "), but the input " + ShapeToString(input) + " with " +
        tokens.Describe() + " gives " + std::to_string(grid.prefix_tokens) + " prefix tokens + a " +
        std::to_string(grid.rows) + " x " + std::to_string(grid.cols) +
        " patch grid = " + std::to_string(grid.prefix_tokens + grid.rows * grid.cols) + " tokens");
  }
  return grid;
}

int64_t DescriptorLength(const Shape& layer_shape, const TokenGrid& grid) {
  CheckShape(layer_shape, grid);
  const Shape s = MapShape(layer_shape, grid);
  return IsVectorShape(s) ? s[1] : 5 * s[1];
}

void ComputeDescriptorsInto(const Tensor& layer_output, float* out, const TokenGrid& grid) {
  if (layer_output.rank() == 3) {
    CheckShape(layer_output.shape(), grid);
    ComputeDescriptorsInto(TokenMaps(layer_output, grid), out);
    return;
  }
  const Shape& s = layer_output.shape();
  const int64_t length = DescriptorLength(s);
  const int64_t n = s[0];
  if (IsVectorShape(s)) {
    std::memcpy(out, layer_output.data(), static_cast<size_t>(n * length) * sizeof(float));
    return;
  }
  const int64_t channels = s[1], h = s[2], w = s[3];
  const int64_t h2 = (h + 1) / 2, w2 = (w + 1) / 2;  // ceil
  const float* in = layer_output.data();
  for (int64_t i = 0; i < n * channels; ++i) {
    const float* map = in + i * h * w;
    float* d = out + i * 5;
    d[1] = RegionMax(map, w, 0, h2, 0, w2);
    d[2] = RegionMax(map, w, 0, h2, w2 - 1, w);
    d[3] = RegionMax(map, w, h2 - 1, h, 0, w2);
    d[4] = RegionMax(map, w, h2 - 1, h, w2 - 1, w);
    // The quadrants cover the whole map, so its maximum is theirs.
    d[0] = std::max(std::max(d[1], d[2]), std::max(d[3], d[4]));
  }
}

Tensor ComputeDescriptors(const Tensor& layer_output, const TokenGrid& grid) {
  const int64_t length = DescriptorLength(layer_output.shape(), grid);
  Tensor out({layer_output.dim(0), length});
  ComputeDescriptorsInto(layer_output, out.data(), grid);
  return out;
}

Tensor DescriptorGradient(const Tensor& layer_output, const Tensor& descriptor_gradient,
                          const TokenGrid& grid) {
  if (layer_output.rank() == 3) {
    CheckShape(layer_output.shape(), grid);
    const Tensor maps = DescriptorGradient(TokenMaps(layer_output, grid), descriptor_gradient);
    // Back from C x rows x cols maps to the patch tokens; the prefix tokens stay zero.
    const int64_t n = layer_output.dim(0), t = layer_output.dim(1), c = layer_output.dim(2);
    const int64_t patches = grid.rows * grid.cols;
    Tensor gradient(layer_output.shape());
    for (int64_t i = 0; i < n; ++i) {
      for (int64_t p = 0; p < patches; ++p) {
        float* token = gradient.data() + (i * t + grid.prefix_tokens + p) * c;
        for (int64_t ch = 0; ch < c; ++ch) token[ch] = maps.data()[(i * c + ch) * patches + p];
      }
    }
    return gradient;
  }
  const Shape& s = layer_output.shape();
  const int64_t length = DescriptorLength(s);
  if (descriptor_gradient.shape() != Shape{s[0], length}) {
    throw Error("DescriptorGradient(descriptor_gradient) must be " + ShapeToString({s[0], length}) +
                " for a layer output of shape " + ShapeToString(s) + ", got " +
                ShapeToString(descriptor_gradient.shape()));
  }
  Tensor gradient(s);  // zeros
  if (IsVectorShape(s)) {
    std::memcpy(gradient.data(), descriptor_gradient.data(),
                static_cast<size_t>(gradient.size()) * sizeof(float));
    return gradient;
  }
  const int64_t channels = s[1], h = s[2], w = s[3];
  const int64_t h2 = (h + 1) / 2, w2 = (w + 1) / 2;
  const float* in = layer_output.data();
  for (int64_t i = 0; i < s[0] * channels; ++i) {
    const float* map = in + i * h * w;
    const float* d = descriptor_gradient.data() + i * 5;
    float* g = gradient.data() + i * h * w;
    g[RegionArgMax(map, w, 0, h, 0, w)] += d[0];
    g[RegionArgMax(map, w, 0, h2, 0, w2)] += d[1];
    g[RegionArgMax(map, w, 0, h2, w2 - 1, w)] += d[2];
    g[RegionArgMax(map, w, h2 - 1, h, 0, w2)] += d[3];
    g[RegionArgMax(map, w, h2 - 1, h, w2 - 1, w)] += d[4];
  }
  return gradient;
}

}  // namespace vprfilter
