// InputGradient's transformer and head layers on N-D tensors in the plain layout: matrix and
// inner products by oneDNN's matmul (forward and both backward products), layer normalisation and
// softmax by host loops (accumulating in double); the rest in input_gradient_elementwise.cc.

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
    default:
      return AddElementwiseGradientLayer(engine, node, io, forward, backward);
  }
}

}  // namespace vprfilter::internal
