// Reductions over some dims (never the batch), as one loop over outer x reduced x inner blocks
// that vectorises along the inner dims. oneDNN 2.6's reduction primitive takes its reference
// kernel for most of these (19 ms for ResNet-50's channel L2 norm at batch 16), and has no
// log-sum-exp.

#include "plan_builder.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace vprfilter::internal {
namespace {

// y[o][i] = op over r of x[o][r][i] (C order, shape outer x reduced x inner).
struct BlockReduction {
  ReduceOp op;
  int64_t outer, reduced, inner;
};

float Finish(ReduceOp op, double acc, int64_t count) {
  switch (op) {
    case ReduceOp::kMean:
      return static_cast<float>(acc / static_cast<double>(count));
    case ReduceOp::kL2:
      return static_cast<float>(std::sqrt(acc));
    default:
      return static_cast<float>(acc);
  }
}

// One tile of at most kTile inner positions of one outer index: the accumulators stay in
// registers or L1 while the reduced rows stream past.
constexpr int64_t kTile = 256;

void ReduceTile(const BlockReduction& b, const float* x, float* y, int64_t width) {
  const int64_t row = b.inner;
  if (b.op == ReduceOp::kLogSumExp) {
    float top[kTile];
    std::fill_n(top, width, -std::numeric_limits<float>::infinity());
    for (int64_t r = 0; r < b.reduced; ++r) {
      for (int64_t j = 0; j < width; ++j) top[j] = std::max(top[j], x[r * row + j]);
    }
    double sum[kTile] = {};
    for (int64_t r = 0; r < b.reduced; ++r) {
      for (int64_t j = 0; j < width; ++j) sum[j] += std::exp(x[r * row + j] - top[j]);
    }
    for (int64_t j = 0; j < width; ++j) {
      y[j] = std::isinf(top[j]) ? top[j] : top[j] + static_cast<float>(std::log(sum[j]));
    }
    return;
  }
  float acc[kTile];
  if (b.op == ReduceOp::kMax) {
    std::fill_n(acc, width, -std::numeric_limits<float>::infinity());
    for (int64_t r = 0; r < b.reduced; ++r) {
      for (int64_t j = 0; j < width; ++j) acc[j] = std::max(acc[j], x[r * row + j]);
    }
  } else {
    std::fill_n(acc, width, 0.0f);
    const bool squares = b.op == ReduceOp::kL2;
    for (int64_t r = 0; r < b.reduced; ++r) {
      const float* in = x + r * row;
      if (squares) {
        for (int64_t j = 0; j < width; ++j) acc[j] += in[j] * in[j];
      } else {
        for (int64_t j = 0; j < width; ++j) acc[j] += in[j];
      }
    }
  }
  for (int64_t j = 0; j < width; ++j) y[j] = Finish(b.op, acc[j], b.reduced);
}

// The reduced elements are contiguous (inner 1): one output per outer index.
float ReduceRow(const BlockReduction& b, const float* x) {
  const int64_t n = b.reduced;
  switch (b.op) {
    case ReduceOp::kMax:
    case ReduceOp::kLogSumExp: {
      float top = -std::numeric_limits<float>::infinity();
#pragma omp simd reduction(max : top)
      for (int64_t r = 0; r < n; ++r) top = std::max(top, x[r]);
      if (b.op == ReduceOp::kMax || std::isinf(top)) return top;
      double sum = 0;
      for (int64_t r = 0; r < n; ++r) sum += std::exp(x[r] - top);
      return top + static_cast<float>(std::log(sum));
    }
    case ReduceOp::kL2: {
      float acc = 0;
#pragma omp simd reduction(+ : acc)
      for (int64_t r = 0; r < n; ++r) acc += x[r] * x[r];
      return Finish(b.op, acc, n);
    }
    default: {
      float acc = 0;
#pragma omp simd reduction(+ : acc)
      for (int64_t r = 0; r < n; ++r) acc += x[r];
      return Finish(b.op, acc, n);
    }
  }
}

void RunBlockReduction(const BlockReduction& b, const float* x, float* y) {
  if (b.inner == 1) {
#pragma omp parallel for
    for (int64_t o = 0; o < b.outer; ++o) y[o] = ReduceRow(b, x + o * b.reduced);
    return;
  }
  const int64_t tiles = (b.inner + kTile - 1) / kTile;
#pragma omp parallel for
  for (int64_t t = 0; t < b.outer * tiles; ++t) {
    const int64_t o = t / tiles, i0 = (t % tiles) * kTile;
    ReduceTile(b, x + o * b.reduced * b.inner + i0, y + o * b.inner + i0,
               std::min(kTile, b.inner - i0));
  }
}

}  // namespace

// The result is plain with the reduced dims as 1s, or without them (a view) when keep_dims is off.
// Reduced dims that are not adjacent are first moved to the end by a reorder (rare: ONNX exports
// reduce over the channels, the tokens or the spatial grid).
int ExecutionPlan::Builder::Reduce(const LayerDef& node, int in, const Dims& out_dims) {
  const auto& p = std::get<ReduceParams>(node.params);
  int src = Plain(in);
  const Dims in_dims = plan_.values_[src].md.dims();
  const auto reduced_dim = [&](size_t d) {
    return std::find(p.axes.begin(), p.axes.end(), static_cast<int64_t>(d)) != p.axes.end();
  };
  BlockReduction b{p.op, 1, 1, 1};
  const bool adjacent = p.axes.back() - p.axes.front() + 1 == static_cast<int64_t>(p.axes.size());
  for (size_t d = 0; d < in_dims.size(); ++d) {
    const int64_t a = static_cast<int64_t>(d);
    if (reduced_dim(d)) {
      b.reduced *= in_dims[d];
    } else if (!adjacent || a < p.axes.front()) {
      b.outer *= in_dims[d];
    } else {
      b.inner *= in_dims[d];
    }
  }
  if (!adjacent) {
    // Strides that lay the data out with the kept dims first, then the reduced ones.
    Dims order;
    for (size_t d = 0; d < in_dims.size(); ++d) {
      if (!reduced_dim(d)) order.push_back(static_cast<int64_t>(d));
    }
    order.insert(order.end(), p.axes.begin(), p.axes.end());
    Dims strides(in_dims.size());
    int64_t stride = 1;
    for (size_t k = order.size(); k-- > 0;) {
      strides[order[k]] = stride;
      stride *= in_dims[order[k]];
    }
    const int moved = Reordered(src, memory::desc(in_dims, memory::data_type::f32, strides));
    if (src != in) ReleaseLater(src);
    src = moved;
  }
  const int out = NewValue(PlainDesc(out_dims));
  AddCustomStep([b](std::unordered_map<int, memory>& args) {
    RunBlockReduction(b, static_cast<const float*>(args.at(DNNL_ARG_SRC).get_data_handle()),
                      static_cast<float*>(args.at(DNNL_ARG_DST).get_data_handle()));
  }).value_args = {{DNNL_ARG_SRC, src}, {DNNL_ARG_DST, out}};
  if (src != in) ReleaseLater(src);
  return out;
}

}  // namespace vprfilter::internal
