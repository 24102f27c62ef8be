// InputGradient's transformer and head layers on N-D tensors in the plain layout: matrix and
// inner products by oneDNN's matmul (forward and both backward products), everything else by host
// loops (accumulating in double where values are summed).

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

float* Data(const memory& m) { return static_cast<float*>(m.get_data_handle()); }
Dims DimsOf(const memory& m) { return m.get_desc().dims(); }
int64_t Count(const Dims& dims) {
  int64_t n = 1;
  for (int64_t d : dims) n *= d;
  return n;
}
Dims DimsOf(const Tensor& t) { return Dims(t.shape().begin(), t.shape().end()); }

memory PlainMemory(const dnnl::engine& engine, const Dims& dims) {
  return memory(PlainDesc(dims), engine);
}
memory ConstantMemory(const dnnl::engine& engine, const Tensor& value) {
  memory m = PlainMemory(engine, DimsOf(value));
  std::memcpy(Data(m), value.data(), static_cast<size_t>(value.size()) * sizeof(float));
  return m;
}

GradientOp Custom(std::function<void()> f) { return GradientOp{{}, {}, std::move(f), {}}; }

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
Dims BroadcastStrides(const Dims& dims, const Dims& out) {
  Dims strides = PlainStrides(dims);
  for (size_t d = 0; d < dims.size(); ++d) {
    if (dims[d] == 1 && out[d] != 1) strides[d] = 0;
  }
  return strides;
}

// dst (of `dims`, padded to the rank of full_dims) = full summed over the dims where it
// broadcasts.
void SumToShape(const float* full, const Dims& full_dims, float* dst, const Dims& dims) {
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

// A matmul op computing dst = a x b (oneDNN's batch broadcasting); a, b, dst plain memories.
GradientOp Product(const dnnl::engine& engine, const memory& a, const memory& b, const memory& dst,
                   const memory& bias = {}) {
  const memory::desc bias_md = bias ? bias.get_desc() : memory::desc();
  dnnl::matmul::desc desc(a.get_desc(), b.get_desc(), bias_md, dst.get_desc());
  dnnl::matmul::primitive_desc pd(desc, engine);
  GradientOp op{
      dnnl::matmul(pd), {{DNNL_ARG_SRC, a}, {DNNL_ARG_WEIGHTS, b}, {DNNL_ARG_DST, dst}}, {}, {}};
  if (bias) op.args[DNNL_ARG_BIAS] = bias;
  return op;
}

// m (dims ..., R, C) with its last two dims swapped, copied to a plain memory by a reorder op.
std::pair<GradientOp, memory> Transposed(const dnnl::engine& engine, const memory& m) {
  const Dims dims = DimsOf(m);
  const size_t r = dims.size();
  Dims t_dims = dims, strides = PlainStrides(dims);
  std::swap(t_dims[r - 1], t_dims[r - 2]);
  std::swap(strides[r - 1], strides[r - 2]);
  const memory view(memory::desc(t_dims, memory::data_type::f32, strides), engine,
                    m.get_data_handle());
  const memory plain = PlainMemory(engine, t_dims);
  return {GradientOp{
              dnnl::reorder(view, plain), {{DNNL_ARG_FROM, view}, {DNNL_ARG_TO, plain}}, {}, {m}},
          plain};
}

memory View(const dnnl::engine& engine, const memory& m, const Dims& dims) {
  return memory(PlainDesc(dims), engine, m.get_data_handle());
}

// The gradient of one operand of a product: `term` (the output's batch dims) goes to `target`
// (the operand's, padded), summed over the batch dims where the operand broadcasts.
void AddOperandGradient(const dnnl::engine& engine, const memory& lhs, const memory& rhs,
                        const memory& target, const Dims& target_padded,
                        std::vector<GradientOp>& backward) {
  // The product's dims: the operands' batch dims broadcast, then lhs rows x rhs columns.
  const Dims l = DimsOf(lhs), r = DimsOf(rhs);
  Dims term_dims = l;
  for (size_t d = 0; d + 2 < l.size(); ++d) term_dims[d] = std::max(l[d], r[d]);
  term_dims.back() = r.back();
  if (Count(term_dims) == Count(target_padded)) {
    backward.push_back(Product(engine, lhs, rhs, View(engine, target, term_dims)));
    return;
  }
  const memory term = PlainMemory(engine, term_dims);
  backward.push_back(Product(engine, lhs, rhs, term));
  backward.push_back(
      Custom([=] { SumToShape(Data(term), term_dims, Data(target), target_padded); }));
}

// y = a x b (+ bias, a view of `bias_owner`) for a value a and a value or constant b (rank-padded
// to y's rank); the gradients dA = dY x B^T and, for a value b, dB = A^T x dY.
void MatMulLayer(const dnnl::engine& engine, const memory& a_value, const Dims& a_dims,
                 const memory& b_value, const Dims& b_dims, bool b_is_value, const memory& bias,
                 const memory& bias_owner, const memory& out, const memory& out_diff,
                 const memory& a_target, const memory& b_target, std::vector<GradientOp>& forward,
                 std::vector<GradientOp>& backward) {
  const size_t rank = DimsOf(out).size();
  const Dims ap = PaddedDims(a_dims, rank), bp = PaddedDims(b_dims, rank);
  const memory a = View(engine, a_value, ap), b = View(engine, b_value, bp);
  forward.push_back(Product(engine, a, b, out, bias));
  forward.back().keep_alive = {b_value, bias_owner};
  // dA = dY x B^T; B^T of a constant once, of a value after each forward.
  auto [b_transpose, bt] = Transposed(engine, b);
  if (b_is_value) {
    backward.push_back(b_transpose);
  } else {
    dnnl::stream stream(engine);
    b_transpose.primitive.execute(stream, b_transpose.args);
    stream.wait();
  }
  AddOperandGradient(engine, out_diff, bt, View(engine, a_target, ap), ap, backward);
  if (!b_is_value) return;
  auto [a_transpose, at] = Transposed(engine, a);
  backward.push_back(a_transpose);
  AddOperandGradient(engine, at, out_diff, View(engine, b_target, bp), bp, backward);
}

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

bool AddTransformerGradientLayer(const dnnl::engine& engine, const LayerDef& node,
                                 const GradientLayerIo& io, std::vector<GradientOp>& forward,
                                 std::vector<GradientOp>& backward) {
  const memory out = io.out, dy = io.out_diff;
  const Dims out_dims = DimsOf(out);
  const int64_t count = Count(out_dims);
  switch (node.type) {
    case LayerType::kMatMul: {
      const bool two = io.in.size() == 2;
      const bool has_bias = std::get<MatMulParams>(node.params).has_bias;
      const memory b = two ? io.in[1] : ConstantMemory(engine, node.blobs.at(0));
      memory bias, bias_owner;
      if (has_bias) {
        const Tensor& t = node.blobs.at(two ? 0 : 1);
        bias_owner = ConstantMemory(engine, t);
        bias = View(engine, bias_owner, PaddedDims({t.size()}, out_dims.size()));
      }
      MatMulLayer(engine, io.in[0], DimsOf(io.in[0]), b, DimsOf(b), two, bias, bias_owner, out, dy,
                  io.in_diff(0), two ? io.in_diff(1) : memory(), forward, backward);
      return true;
    }
    case LayerType::kInnerProduct: {
      // x flattened from axis 1 (n x I) times W^T (I x O).
      const Tensor& w = node.blobs.at(0);
      const Dims x_dims{out_dims[0], Count(DimsOf(io.in[0])) / out_dims[0]};
      Tensor wt({w.dim(1), w.dim(0)});
      for (int64_t o = 0; o < w.dim(0); ++o) {
        for (int64_t i = 0; i < w.dim(1); ++i)
          wt.data()[i * w.dim(0) + o] = w.data()[o * w.dim(1) + i];
      }
      memory bias, bias_owner;
      if (std::get<InnerProductParams>(node.params).has_bias && node.blobs.size() > 1) {
        bias_owner = ConstantMemory(engine, node.blobs[1]);
        bias = View(engine, bias_owner, {1, w.dim(0)});
      }
      MatMulLayer(engine, View(engine, io.in[0], x_dims), x_dims, ConstantMemory(engine, wt),
                  DimsOf(wt), false, bias, bias_owner, out, dy, View(engine, io.in_diff(0), x_dims),
                  memory(), forward, backward);
      return true;
    }
    case LayerType::kLayerNorm: {
      const auto& p = std::get<LayerNormParams>(node.params);
      const int64_t rank = static_cast<int64_t>(out_dims.size());
      const int64_t axis = p.axis < 0 ? p.axis + rank : p.axis;
      int64_t inner = 1;
      for (int64_t d = axis; d < rank; ++d) inner *= out_dims[d];
      const int64_t rows = count / inner;
      const Tensor scale = node.blobs.at(0), shift = node.blobs.at(1);
      const float epsilon = p.epsilon;
      auto stats = std::make_shared<std::vector<float>>(2 * rows);  // mean, 1 / sigma per row
      const memory x = io.in[0], dx = io.in_diff(0);
      forward.push_back(Custom([=] {
        const float* in = Data(x);
        float* y = Data(out);
#pragma omp parallel for schedule(static)
        for (int64_t r = 0; r < rows; ++r) {
          const float* v = in + r * inner;
          double mean = 0, var = 0;
          for (int64_t i = 0; i < inner; ++i) mean += v[i];
          mean /= static_cast<double>(inner);
          for (int64_t i = 0; i < inner; ++i) var += (v[i] - mean) * (v[i] - mean);
          var /= static_cast<double>(inner);
          const double inv = 1.0 / std::sqrt(var + epsilon);
          (*stats)[2 * r] = static_cast<float>(mean);
          (*stats)[2 * r + 1] = static_cast<float>(inv);
          for (int64_t i = 0; i < inner; ++i) {
            y[r * inner + i] =
                static_cast<float>((v[i] - mean) * inv * scale.data()[i] + shift.data()[i]);
          }
        }
      }));
      backward.push_back(Custom([=] {
        const float* in = Data(x);
        const float* g = Data(dy);
        float* d = Data(dx);
#pragma omp parallel for schedule(static)
        for (int64_t r = 0; r < rows; ++r) {
          const double mean = (*stats)[2 * r], inv = (*stats)[2 * r + 1];
          double sum_g = 0, sum_gx = 0;  // means of g = dy * scale and of g * xhat
          for (int64_t i = 0; i < inner; ++i) {
            const double gi = static_cast<double>(g[r * inner + i]) * scale.data()[i];
            sum_g += gi;
            sum_gx += gi * (in[r * inner + i] - mean) * inv;
          }
          sum_g /= static_cast<double>(inner);
          sum_gx /= static_cast<double>(inner);
          for (int64_t i = 0; i < inner; ++i) {
            const double gi = static_cast<double>(g[r * inner + i]) * scale.data()[i];
            const double xhat = (in[r * inner + i] - mean) * inv;
            d[r * inner + i] = static_cast<float>(inv * (gi - sum_g - xhat * sum_gx));
          }
        }
      }));
      return true;
    }
    case LayerType::kSoftmax: {
      const auto& p = std::get<SoftmaxParams>(node.params);
      const int64_t rank = static_cast<int64_t>(out_dims.size());
      const int64_t axis = p.axis < 0 ? p.axis + rank : p.axis;
      int64_t outer = 1, length = out_dims[axis], inner = 1;
      for (int64_t d = 0; d < axis; ++d) outer *= out_dims[d];
      for (int64_t d = axis + 1; d < rank; ++d) inner *= out_dims[d];
      if (p.flatten_from_axis) {  // one softmax over all of dims [axis, rank)
        length *= inner;
        inner = 1;
      }
      const memory x = io.in[0], dx = io.in_diff(0);
      forward.push_back(Custom([=] {
        const float* in = Data(x);
        float* y = Data(out);
#pragma omp parallel for schedule(static)
        for (int64_t g = 0; g < outer * inner; ++g) {
          const int64_t base = (g / inner) * length * inner + g % inner;
          float top = in[base];
          for (int64_t k = 1; k < length; ++k) top = std::max(top, in[base + k * inner]);
          double sum = 0;
          for (int64_t k = 0; k < length; ++k) {
            sum += y[base + k * inner] = std::exp(in[base + k * inner] - top);
          }
          for (int64_t k = 0; k < length; ++k) {
            y[base + k * inner] = static_cast<float>(y[base + k * inner] / sum);
          }
        }
      }));
      backward.push_back(Custom([=] {
        const float* y = Data(out);
        const float* g = Data(dy);
        float* d = Data(dx);
#pragma omp parallel for schedule(static)
        for (int64_t s = 0; s < outer * inner; ++s) {
          const int64_t base = (s / inner) * length * inner + s % inner;
          double dot = 0;
          for (int64_t k = 0; k < length; ++k) {
            dot += static_cast<double>(g[base + k * inner]) * y[base + k * inner];
          }
          for (int64_t k = 0; k < length; ++k) {
            const int64_t i = base + k * inner;
            d[i] = static_cast<float>(y[i] * (g[i] - dot));
          }
        }
      }));
      return true;
    }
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
