// InputGradient's element-wise and tensor-shaping layers on N-D tensors in the plain layout, by
// host loops: unary functions, binary ops with numpy broadcasting (gradients summed over the
// broadcast dims), transposition, reshapes, slices, reductions and constants.

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <string>

#include "input_gradient_layers.h"
#include "layer_geometry.h"
#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

using dnnl::memory;

struct UnaryFunctions {
  float (*value)(float);
  float (*derivative)(float x, float y);  // d y / d x from x and y
};

UnaryFunctions Unary(const LayerDef& node) {
  constexpr float kSqrt2 = 1.41421356237f, kSqrt2OverPi = 0.79788456080f;
  constexpr float kInvSqrt2Pi = 0.39894228040f, kTwoOverSqrtPi = 1.12837916710f;
  const UnaryOp op = std::get<UnaryParams>(node.params).op;
  switch (op) {
    case UnaryOp::kGeluErf:
      return {[](float x) { return 0.5f * x * (1.0f + std::erf(x / kSqrt2)); },
              [](float x, float) {
                return 0.5f * (1.0f + std::erf(x / kSqrt2)) +
                       x * kInvSqrt2Pi * std::exp(-0.5f * x * x);
              }};
    case UnaryOp::kGeluTanh:
      return {[](float x) {
                return 0.5f * x * (1.0f + std::tanh(kSqrt2OverPi * (x + 0.044715f * x * x * x)));
              },
              [](float x, float) {
                const float t = std::tanh(kSqrt2OverPi * (x + 0.044715f * x * x * x));
                return 0.5f * (1.0f + t) +
                       0.5f * x * (1.0f - t * t) * kSqrt2OverPi * (1.0f + 3.0f * 0.044715f * x * x);
              }};
    case UnaryOp::kErf:
      return {[](float x) { return std::erf(x); },
              [](float x, float) { return kTwoOverSqrtPi * std::exp(-x * x); }};
    case UnaryOp::kSqrt:
      return {[](float x) { return std::sqrt(x); },
              [](float, float y) { return y > 0 ? 0.5f / y : 0.0f; }};
    case UnaryOp::kExp:
      return {[](float x) { return std::exp(x); }, [](float, float y) { return y; }};
    case UnaryOp::kLog:
      return {[](float x) { return std::log(x); }, [](float x, float) { return 1.0f / x; }};
    case UnaryOp::kAbs:
      return {[](float x) { return std::fabs(x); },
              [](float x, float) { return x > 0 ? 1.0f : (x < 0 ? -1.0f : 0.0f); }};
    case UnaryOp::kNeg:
      return {[](float x) { return -x; }, [](float, float) { return -1.0f; }};
    case UnaryOp::kSigmoid:
      return {[](float x) { return 1.0f / (1.0f + std::exp(-x)); },
              [](float, float y) { return y * (1.0f - y); }};
    case UnaryOp::kTanh:
      return {[](float x) { return std::tanh(x); }, [](float, float y) { return 1.0f - y * y; }};
    case UnaryOp::kReciprocal:
      return {[](float x) { return 1.0f / x; }, [](float, float y) { return -y * y; }};
  }
  throw Error("InputGradient: layer '" + node.name + "' (" + node.source_type +
              ") applies the element-wise function #" + std::to_string(static_cast<int>(op)) +
              ", which has no gradient here");
}

// f(a, b) and its partial derivatives.
struct BinaryFunctions {
  float (*value)(float, float);
  float (*da)(float, float);
  float (*db)(float, float);
};

BinaryFunctions Binary(const LayerDef& node) {
  const BinaryOp op = std::get<BinaryParams>(node.params).op;
  switch (op) {
    case BinaryOp::kAdd:
      return {[](float a, float b) { return a + b; }, [](float, float) { return 1.0f; },
              [](float, float) { return 1.0f; }};
    case BinaryOp::kSub:
      return {[](float a, float b) { return a - b; }, [](float, float) { return 1.0f; },
              [](float, float) { return -1.0f; }};
    case BinaryOp::kMul:
      return {[](float a, float b) { return a * b; }, [](float, float b) { return b; },
              [](float a, float) { return a; }};
    case BinaryOp::kDiv:
      return {[](float a, float b) { return a / b; }, [](float, float b) { return 1.0f / b; },
              [](float a, float b) { return -a / (b * b); }};
    case BinaryOp::kPow:
      return {[](float a, float b) { return std::pow(a, b); },
              [](float a, float b) { return b == 0 ? 0.0f : b * std::pow(a, b - 1.0f); },
              [](float a, float b) { return a > 0 ? std::pow(a, b) * std::log(a) : 0.0f; }};
    // A tie passes the gradient to the left operand.
    case BinaryOp::kMax:
      return {[](float a, float b) { return std::max(a, b); },
              [](float a, float b) { return a >= b ? 1.0f : 0.0f; },
              [](float a, float b) { return a >= b ? 0.0f : 1.0f; }};
    case BinaryOp::kMin:
      return {[](float a, float b) { return std::min(a, b); },
              [](float a, float b) { return a <= b ? 1.0f : 0.0f; },
              [](float a, float b) { return a <= b ? 0.0f : 1.0f; }};
  }
  throw Error("InputGradient: layer '" + node.name + "' (" + node.source_type +
              ") applies the binary op #" + std::to_string(static_cast<int>(op)) +
              ", which has no gradient here");
}

// Copies a tensor of `dims` read at strides `src_strides` from src + src_offset to dst at
// `dst_strides` (transpositions, slices and their gradients).
void StridedCopy(const Dims& dims, const float* src, const Dims& src_strides, float* dst,
                 const Dims& dst_strides) {
  ForEachElement(dims, src_strides, dst_strides,
                 [&](int64_t, int64_t s, int64_t d) { dst[d] = src[s]; });
}

void Zero(const memory& m) { std::memset(m.get_data_handle(), 0, m.get_desc().get_size()); }

}  // namespace

bool AddElementwiseGradientLayer(const dnnl::engine& engine, const LayerDef& node,
                                 const GradientLayerIo& io, std::vector<GradientOp>& forward,
                                 std::vector<GradientOp>& backward) {
  const memory out = io.out, dy = io.out_diff;
  const Dims out_dims = DimsOf(out);
  const int64_t count = Count(out_dims);
  switch (node.type) {
    case LayerType::kUnary: {
      const UnaryFunctions f = Unary(node);
      const memory x = io.in[0], dx = io.in_diff(0);
      forward.push_back(Custom([=] {
        const float* in = Data(x);
        float* y = Data(out);
#pragma omp parallel for schedule(static)
        for (int64_t i = 0; i < count; ++i) y[i] = f.value(in[i]);
      }));
      backward.push_back(Custom([=] {
        const float* in = Data(x);
        const float* y = Data(out);
        const float* g = Data(dy);
        float* d = Data(dx);
#pragma omp parallel for schedule(static)
        for (int64_t i = 0; i < count; ++i) d[i] = g[i] * f.derivative(in[i], y[i]);
      }));
      return true;
    }
    case LayerType::kBinary: {
      const BinaryFunctions f = Binary(node);
      const bool two = io.in.size() == 2;
      const bool constant_first = !two && std::get<BinaryParams>(node.params).constant_first;
      const memory constant = two ? memory() : ConstantMemory(engine, node.blobs.at(0));
      // The operands (left, right) and which of them are values with a gradient.
      const memory a = constant_first ? constant : io.in[0];
      const memory b = two ? io.in[1] : (constant_first ? io.in[0] : constant);
      const size_t rank = out_dims.size();
      const Dims ad = PaddedDims(DimsOf(a), rank), bd = PaddedDims(DimsOf(b), rank);
      if ((ad[0] != 1 && ad[0] != out_dims[0]) || (bd[0] != 1 && bd[0] != out_dims[0])) {
        throw Error("InputGradient: layer '" + node.name + "' (" + node.source_type +
                    "): its constant was exported for another batch size");
      }
      const Dims sa = BroadcastStrides(ad, out_dims), sb = BroadcastStrides(bd, out_dims);
      forward.push_back(Custom([=] {
        const float* pa = Data(a);
        const float* pb = Data(b);
        float* y = Data(out);
        ForEachElement(out_dims, sa, sb,
                       [&](int64_t i, int64_t ia, int64_t ib) { y[i] = f.value(pa[ia], pb[ib]); });
      }));
      // One operand's gradient: dy * df/d(operand), summed over the dims where it broadcasts.
      auto add_gradient = [&](const memory& target, const Dims& dims, bool left) {
        const bool full = Count(dims) == count;
        const memory term = full ? target : PlainMemory(engine, out_dims);
        backward.push_back(Custom([=] {
          const float* pa = Data(a);
          const float* pb = Data(b);
          const float* g = Data(dy);
          float* d = Data(term);
          ForEachElement(out_dims, sa, sb, [&](int64_t i, int64_t ia, int64_t ib) {
            d[i] = g[i] * (left ? f.da(pa[ia], pb[ib]) : f.db(pa[ia], pb[ib]));
          });
          if (!full) SumToShape(d, out_dims, Data(target), dims);
        }));
      };
      if (two) {
        add_gradient(io.in_diff(0), ad, true);
        add_gradient(io.in_diff(1), bd, false);
      } else {
        add_gradient(io.in_diff(0), constant_first ? bd : ad, !constant_first);
      }
      return true;
    }
    case LayerType::kTranspose: {
      const auto& perm = std::get<TransposeParams>(node.params).perm;
      const Dims in_strides = PlainStrides(DimsOf(io.in[0]));
      Dims strides(perm.size());
      for (size_t d = 0; d < perm.size(); ++d) strides[d] = in_strides[perm[d]];
      const Dims plain = PlainStrides(out_dims);
      const memory x = io.in[0], dx = io.in_diff(0);
      forward.push_back(Custom([=] { StridedCopy(out_dims, Data(x), strides, Data(out), plain); }));
      backward.push_back(
          Custom([=] { StridedCopy(out_dims, Data(dy), plain, Data(dx), strides); }));
      return true;
    }
    case LayerType::kReshape:
    case LayerType::kFlatten: {
      const memory x = io.in[0], dx = io.in_diff(0);
      const size_t bytes = static_cast<size_t>(count) * sizeof(float);
      forward.push_back(Custom([=] { std::memcpy(Data(out), Data(x), bytes); }));
      backward.push_back(Custom([=] { std::memcpy(Data(dx), Data(dy), bytes); }));
      return true;
    }
    case LayerType::kSlice: {
      const auto& p = std::get<SliceParams>(node.params);
      const Dims in_dims = DimsOf(io.in[0]);
      const Dims in_strides = PlainStrides(in_dims);
      // The window with the sliced dims kept (their size 1 if dropped: the same element order).
      Dims dims = in_dims, strides = in_strides;
      int64_t offset = 0;
      for (size_t i = 0; i < p.axes.size(); ++i) {
        const size_t d = static_cast<size_t>(p.axes[i]);
        dims[d] = p.counts[i];
        strides[d] = in_strides[d] * p.steps[i];
        offset += p.starts[i] * in_strides[d];
      }
      const Dims plain = PlainStrides(dims);
      const memory x = io.in[0], dx = io.in_diff(0);
      forward.push_back(
          Custom([=] { StridedCopy(dims, Data(x) + offset, strides, Data(out), plain); }));
      backward.push_back(Custom([=] {
        Zero(dx);
        StridedCopy(dims, Data(dy), plain, Data(dx) + offset, strides);
      }));
      return true;
    }
    case LayerType::kReduce: {
      const auto& p = std::get<ReduceParams>(node.params);
      const Dims in_dims = DimsOf(io.in[0]);
      const Dims in_strides = PlainStrides(in_dims);
      // Each output's first input element, and the offsets of its reduced box from there.
      Dims kept = in_dims, kept_strides = in_strides, box = in_dims, box_strides = in_strides;
      for (size_t d = 0; d < in_dims.size(); ++d) {
        const bool reduced =
            std::find(p.axes.begin(), p.axes.end(), static_cast<int64_t>(d)) != p.axes.end();
        (reduced ? kept : box)[d] = 1;
      }
      auto offsets = [](const Dims& dims, const Dims& strides) {
        std::vector<int64_t> out(static_cast<size_t>(Count(dims)));
        const Dims plain = PlainStrides(dims);
        ForEachElement(dims, strides, plain, [&](int64_t i, int64_t s, int64_t) { out[i] = s; });
        return out;
      };
      const auto bases = std::make_shared<std::vector<int64_t>>(offsets(kept, kept_strides));
      const auto cells = std::make_shared<std::vector<int64_t>>(offsets(box, box_strides));
      const auto argmax = std::make_shared<std::vector<int64_t>>(bases->size());
      const ReduceOp op = p.op;
      const memory x = io.in[0], dx = io.in_diff(0);
      const auto outputs = static_cast<int64_t>(bases->size());
      const auto size = static_cast<int64_t>(cells->size());
      forward.push_back(Custom([=] {
        const float* in = Data(x);
        float* y = Data(out);
#pragma omp parallel for schedule(static)
        for (int64_t o = 0; o < outputs; ++o) {
          const float* v = in + (*bases)[o];
          double acc = 0;
          if (op == ReduceOp::kMax) {
            int64_t best = 0;
            for (int64_t k = 1; k < size; ++k) {
              if (v[(*cells)[k]] > v[(*cells)[best]]) best = k;
            }
            (*argmax)[o] = best;
            acc = v[(*cells)[best]];
          } else if (op == ReduceOp::kLogSumExp) {
            float top = v[(*cells)[0]];
            for (int64_t k = 1; k < size; ++k) top = std::max(top, v[(*cells)[k]]);
            for (int64_t k = 0; k < size; ++k) acc += std::exp(v[(*cells)[k]] - top);
            acc = std::log(acc) + top;
          } else {
            for (int64_t k = 0; k < size; ++k) {
              const double e = v[(*cells)[k]];
              acc += op == ReduceOp::kL2 ? e * e : e;
            }
            if (op == ReduceOp::kMean) acc /= static_cast<double>(size);
            if (op == ReduceOp::kL2) acc = std::sqrt(acc);
          }
          y[o] = static_cast<float>(acc);
        }
      }));
      backward.push_back(Custom([=] {
        const float* in = Data(x);
        const float* y = Data(out);
        const float* g = Data(dy);
        float* d = Data(dx);
#pragma omp parallel for schedule(static)
        for (int64_t o = 0; o < outputs; ++o) {
          const float* v = in + (*bases)[o];
          float* dv = d + (*bases)[o];
          for (int64_t k = 0; k < size; ++k) {
            const int64_t c = (*cells)[k];
            float grad = g[o];
            switch (op) {
              case ReduceOp::kMean:
                grad /= static_cast<float>(size);
                break;
              case ReduceOp::kSum:
                break;
              case ReduceOp::kMax:
                grad = k == (*argmax)[o] ? grad : 0.0f;
                break;
              case ReduceOp::kL2:
                grad = y[o] > 0 ? grad * v[c] / y[o] : 0.0f;
                break;
              case ReduceOp::kLogSumExp:
                grad *= std::exp(v[c] - y[o]);
                break;
            }
            dv[c] = grad;
          }
        }
      }));
      return true;
    }
    case LayerType::kPad: {
      // Constant padding (negative pads crop): the part of the input inside the output is copied,
      // and its gradient is that part of the output's.
      const auto& p = std::get<PadParams>(node.params);
      const Dims in_dims = DimsOf(io.in[0]);
      const size_t rank = in_dims.size();
      const Dims in_strides = PlainStrides(in_dims), out_strides = PlainStrides(out_dims);
      Dims part = in_dims;
      int64_t in_offset = 0, out_offset = 0;
      for (size_t d = 0; d < rank; ++d) {
        const int64_t begin = p.pads[d], end = p.pads[d + rank];
        part[d] += std::min<int64_t>(begin, 0) + std::min<int64_t>(end, 0);
        in_offset += std::max<int64_t>(-begin, 0) * in_strides[d];
        out_offset += std::max<int64_t>(begin, 0) * out_strides[d];
      }
      const float value = p.value;
      const bool crops = Count(part) < Count(in_dims);
      const memory x = io.in[0], dx = io.in_diff(0);
      forward.push_back(Custom([=] {
        std::fill_n(Data(out), count, value);
        StridedCopy(part, Data(x) + in_offset, in_strides, Data(out) + out_offset, out_strides);
      }));
      backward.push_back(Custom([=] {
        if (crops) Zero(dx);
        StridedCopy(part, Data(dy) + out_offset, out_strides, Data(dx) + in_offset, in_strides);
      }));
      return true;
    }
    case LayerType::kConstant: {
      const memory value = ConstantMemory(engine, node.blobs.at(0));
      const size_t bytes = value.get_desc().get_size();
      forward.push_back(Custom([=] {
        for (int64_t n = 0; n < out_dims[0]; ++n) {
          std::memcpy(reinterpret_cast<char*>(out.get_data_handle()) + n * bytes, Data(value),
                      bytes);
        }
      }));
      return true;  // no input, no gradient to pass on
    }
    default:
      return false;
  }
}

}  // namespace vprfilter::internal
