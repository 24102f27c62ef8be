#include "exec_graph_fusions.h"

#include <cmath>
#include <numbers>
#include <utility>

namespace vprfilter::internal {
namespace {

bool IsBinary(const LayerDef* layer, BinaryOp op, size_t inputs) {
  return layer != nullptr && layer->type == LayerType::kBinary &&
         std::get<BinaryParams>(layer->params).op == op && layer->inputs.size() == inputs;
}

// x (op) value for one constant value, x the layer's input.
bool IsBinaryByScalar(const LayerDef* layer, BinaryOp op, float value) {
  return IsBinary(layer, op, 1) && layer->blobs.size() == 1 && layer->blobs[0].size() == 1 &&
         !std::get<BinaryParams>(layer->params).constant_first &&
         layer->blobs[0].data()[0] == value;
}

bool IsUnary(const LayerDef* layer, UnaryOp op) {
  return layer != nullptr && layer->type == LayerType::kUnary &&
         std::get<UnaryParams>(layer->params).op == op;
}

// A sum of two computed tensors: kAdd when their shapes agree, else a broadcasting kBinary.
bool IsSumOfTwo(const LayerDef* layer) {
  return layer != nullptr && layer->inputs.size() == 2 &&
         (layer->type == LayerType::kAdd || IsBinary(layer, BinaryOp::kAdd, 2));
}

// The dims from the result of ReduceMean `mean` on: its axes as [axis, rank) of a tensor of
// `rank`, the reduced dims kept; -1 when they are not such a suffix.
int64_t SuffixAxis(const LayerDef& mean, size_t rank) {
  if (mean.type != LayerType::kReduce) return -1;
  const auto& p = std::get<ReduceParams>(mean.params);
  if (p.op != ReduceOp::kMean || !p.keep_dims || p.axes.empty()) return -1;
  const int64_t axis = static_cast<int64_t>(rank) - static_cast<int64_t>(p.axes.size());
  for (size_t i = 0; i < p.axes.size(); ++i) {
    if (p.axes[i] != axis + static_cast<int64_t>(i)) return -1;
  }
  return axis >= 1 ? axis : -1;
}

// x^3 as a Pow by 3 or as x * (x * x) in either order; the layers to remove in `chain`.
bool IsCube(FoldState& s, const std::string& name, const std::string& x,
            std::vector<LayerDef*>& chain) {
  if (LayerDef* pow = s.SoleProducer(name, 1);
      IsBinaryByScalar(pow, BinaryOp::kPow, 3.0f) && pow->inputs[0] == x) {
    chain.push_back(pow);
    return true;
  }
  LayerDef* cube = s.SoleProducer(name, 2);
  if (!IsBinary(cube, BinaryOp::kMul, 2)) return false;
  for (int side = 0; side < 2; ++side) {
    if (cube->inputs[1 - side] != x) continue;
    LayerDef* square = s.SoleProducer(cube->inputs[side], 2);
    if (IsBinary(square, BinaryOp::kMul, 2) && square->inputs[0] == x && square->inputs[1] == x) {
      chain.insert(chain.end(), {cube, square});
      return true;
    }
  }
  return false;
}

// `name` computes 1 + tanh(sqrt(2 / pi) * (x + 0.044715 * x^3)); the layers to remove in `chain`.
bool IsTanhBranch(FoldState& s, const std::string& name, const std::string& x,
                  std::vector<LayerDef*>& chain) {
  LayerDef* plus_one = s.SoleProducer(name, 1);
  if (plus_one == nullptr || !IsUniformAffine(*plus_one, 1.0f, 1.0f)) return false;
  LayerDef* tanh = s.SoleProducer(plus_one->inputs[0], 1);
  if (!IsUnary(tanh, UnaryOp::kTanh)) return false;
  LayerDef* scaled = s.SoleProducer(tanh->inputs[0], 1);
  if (scaled == nullptr ||
      !IsUniformAffine(*scaled, static_cast<float>(std::sqrt(2.0 / std::numbers::pi)), 0.0f)) {
    return false;
  }
  LayerDef* sum = s.SoleProducer(scaled->inputs[0], 2);
  if (!IsSumOfTwo(sum)) return false;
  for (int side = 0; side < 2; ++side) {
    if (sum->inputs[side] != x) continue;
    LayerDef* kappa = s.SoleProducer(sum->inputs[1 - side], 1);
    if (kappa == nullptr || !IsUniformAffine(*kappa, 0.044715f, 0.0f)) continue;
    std::vector<LayerDef*> cube;
    if (!IsCube(s, kappa->inputs[0], x, cube)) continue;
    chain.insert(chain.end(), {plus_one, tanh, scaled, sum, kappa});
    chain.insert(chain.end(), cube.begin(), cube.end());
    return true;
  }
  return false;
}

}  // namespace

LayerDef* FoldState::SoleProducer(const std::string& name, int inputs) {
  const auto it = position.find(name);
  if (it == position.end() || consumer_count[name] != 1) return nullptr;
  LayerDef* layer = &kept[it->second];
  return static_cast<int>(layer->inputs.size()) == inputs ? layer : nullptr;
}

void FoldState::Remove(LayerDef& gone, const std::string& into) {
  rename_folded(gone.name, into);
  position.erase(gone.name);
  gone.type = LayerType::kIdentity;  // marks the slot as removed
}

bool UniformAffine(const LayerDef& layer, float& scale, float& shift) {
  if (layer.type == LayerType::kChannelAffine) {
    const Tensor& a = layer.blobs.at(0);
    const Tensor& b = layer.blobs.at(1);
    for (int64_t c = 1; c < a.size(); ++c) {
      if (a.data()[c] != a.data()[0] || b.data()[c] != b.data()[0]) return false;
    }
    scale = a.data()[0];
    shift = b.data()[0];
    return true;
  }
  if (layer.type != LayerType::kBinary || layer.inputs.size() != 1 || layer.blobs.size() != 1 ||
      layer.blobs[0].size() != 1 || std::get<BinaryParams>(layer.params).constant_first) {
    return false;
  }
  const float v = layer.blobs[0].data()[0];
  switch (std::get<BinaryParams>(layer.params).op) {
    case BinaryOp::kMul:
      scale = v, shift = 0;
      return true;
    case BinaryOp::kDiv:
      scale = 1 / v, shift = 0;
      return true;
    case BinaryOp::kAdd:
      scale = 1, shift = v;
      return true;
    case BinaryOp::kSub:
      scale = 1, shift = -v;
      return true;
    default:
      return false;
  }
}

bool IsUniformAffine(const LayerDef& layer, float scale, float shift) {
  float a = 0, b = 0;
  return UniformAffine(layer, a, b) && std::abs(a - scale) <= 1e-6f * std::abs(scale) &&
         std::abs(b - shift) <= 1e-6f;
}

bool FuseLayerNorm(FoldState& s, LayerDef& node) {
  if (!IsBinary(&node, BinaryOp::kDiv, 2)) return false;
  const std::string& centred = node.inputs[0];
  LayerDef* root = s.SoleProducer(node.inputs[1], 1);
  if (!IsUnary(root, UnaryOp::kSqrt)) return false;
  LayerDef* plus_eps = s.SoleProducer(root->inputs[0], 1);
  float one = 0, eps = 0;
  if (plus_eps == nullptr || !UniformAffine(*plus_eps, one, eps) || one != 1.0f || eps < 0) {
    return false;
  }
  LayerDef* variance = s.SoleProducer(plus_eps->inputs[0], 1);
  if (variance == nullptr) return false;
  // The square of the centred input: a Pow by 2, or its product with itself.
  LayerDef* square = s.SoleProducer(variance->inputs[0], 1);
  int centred_readers = 2;
  if (!IsBinaryByScalar(square, BinaryOp::kPow, 2.0f) || square->inputs[0] != centred) {
    square = s.SoleProducer(variance->inputs[0], 2);
    if (!IsBinary(square, BinaryOp::kMul, 2) || square->inputs[0] != centred ||
        square->inputs[1] != centred) {
      return false;
    }
    centred_readers = 3;
  }
  const auto sub_at = s.position.find(centred);
  if (sub_at == s.position.end() || s.consumer_count[centred] != centred_readers) return false;
  LayerDef* sub = &s.kept[sub_at->second];
  if (!IsBinary(sub, BinaryOp::kSub, 2)) return false;
  const std::string x = sub->inputs[0];
  LayerDef* mean = s.SoleProducer(sub->inputs[1], 1);
  if (mean == nullptr || mean->inputs[0] != x) return false;
  // Both means over the same last dims, every intermediate of x's shape: no broadcast elsewhere.
  const Shape& shape = s.shape_of.at(x);
  const int64_t axis = SuffixAxis(*mean, shape.size());
  if (axis < 0 || SuffixAxis(*variance, shape.size()) != axis ||
      std::get<ReduceParams>(mean->params).axes != std::get<ReduceParams>(variance->params).axes ||
      s.shape_of.at(centred) != shape || s.shape_of.at(node.name) != shape) {
    return false;
  }
  for (LayerDef* gone : {mean, sub, square, variance, plus_eps, root}) s.Remove(*gone, node.name);
  int64_t normalised = 1;
  for (size_t d = static_cast<size_t>(axis); d < shape.size(); ++d) normalised *= shape[d];
  node.type = LayerType::kLayerNorm;
  node.params = LayerNormParams{axis, eps};
  node.inputs = {x};
  node.blobs.clear();
  node.blobs.emplace_back(Shape{normalised}, 1.0f);
  node.blobs.emplace_back(Shape{normalised}, 0.0f);
  node.source_type = "LayerNormalization";
  return true;
}

bool FoldAffineIntoLayerNorm(FoldState& s, const LayerDef& node) {
  if (node.inputs.size() != 1) return false;
  const auto at = s.position.find(node.inputs[0]);
  if (at == s.position.end() || s.consumer_count[node.inputs[0]] != 1) return false;
  LayerDef& norm = s.kept[at->second];
  if (norm.type != LayerType::kLayerNorm) return false;
  const Shape& shape = s.shape_of.at(norm.name);
  if (s.shape_of.at(node.name) != shape) return false;  // no broadcast to more dims
  const size_t rank = shape.size();
  const int64_t axis = std::get<LayerNormParams>(norm.params).axis < 0
                           ? std::get<LayerNormParams>(norm.params).axis + rank
                           : std::get<LayerNormParams>(norm.params).axis;
  const int64_t normalised = norm.blobs.at(0).size();
  std::vector<float> scale(static_cast<size_t>(normalised), 1.0f), shift(scale.size(), 0.0f);
  float a = 0, b = 0;
  if (node.type == LayerType::kChannelAffine) {
    // Per channel (dim 1) only when the channels are among the normalised dims' first.
    const bool uniform = UniformAffine(node, a, b);
    if (!uniform && axis != 1) return false;
    const int64_t per_channel = normalised / shape[1];
    for (int64_t i = 0; i < normalised; ++i) {
      const int64_t c = uniform ? 0 : i / per_channel;
      scale[i] = node.blobs[0].data()[c];
      shift[i] = node.blobs[1].data()[c];
    }
  } else if (node.type == LayerType::kBinary && node.blobs.size() == 1 &&
             !std::get<BinaryParams>(node.params).constant_first &&
             (std::get<BinaryParams>(node.params).op == BinaryOp::kMul ||
              std::get<BinaryParams>(node.params).op == BinaryOp::kAdd)) {
    // The constant varies over the normalised dims only (each of its dims 1 or the tensor's).
    const Tensor& c = node.blobs[0];
    if (static_cast<size_t>(c.rank()) > rank) return false;
    const size_t lead = rank - c.rank();
    Shape strides(rank, 0);
    int64_t stride = 1;
    for (size_t d = rank; d-- > lead;) {
      const int64_t dim = c.dim(static_cast<int>(d - lead));
      if (dim != 1 && (dim != shape[d] || static_cast<int64_t>(d) < axis)) return false;
      strides[d] = dim == 1 ? 0 : stride;
      stride *= dim;
    }
    const bool mul = std::get<BinaryParams>(node.params).op == BinaryOp::kMul;
    for (int64_t i = 0; i < normalised; ++i) {
      int64_t rest = i, offset = 0;
      for (size_t d = rank; d-- > static_cast<size_t>(axis);) {
        offset += (rest % shape[d]) * strides[d];
        rest /= shape[d];
      }
      (mul ? scale : shift)[i] = c.data()[offset];
    }
  } else {
    return false;
  }
  for (int64_t i = 0; i < normalised; ++i) {
    norm.blobs[0].data()[i] *= scale[i];
    norm.blobs[1].data()[i] = norm.blobs[1].data()[i] * scale[i] + shift[i];
  }
  const std::string old_name = norm.name;
  norm.name = node.name;
  s.position.erase(old_name);
  s.position[node.name] = at->second;
  s.rename_folded(old_name, node.name);
  return true;
}

bool FuseGeluTanh(FoldState& s, LayerDef& node) {
  std::vector<LayerDef*> chain;
  std::string x;
  if (node.inputs.size() == 1 && IsUniformAffine(node, 0.5f, 0.0f)) {
    // 0.5 * (x * (1 + tanh(...))): torch.onnx's gelu(approximate="tanh").
    LayerDef* product = s.SoleProducer(node.inputs[0], 2);
    if (!IsBinary(product, BinaryOp::kMul, 2)) return false;
    for (int side = 0; side < 2 && chain.empty(); ++side) {
      x = product->inputs[1 - side];
      if (IsTanhBranch(s, product->inputs[side], x, chain)) chain.push_back(product);
    }
  } else if (IsBinary(&node, BinaryOp::kMul, 2)) {
    // (0.5 * x) * (1 + tanh(...)): the formula written out in Python.
    for (int side = 0; side < 2 && chain.empty(); ++side) {
      LayerDef* half = s.SoleProducer(node.inputs[1 - side], 1);
      if (half == nullptr || !IsUniformAffine(*half, 0.5f, 0.0f)) continue;
      x = half->inputs[0];
      if (IsTanhBranch(s, node.inputs[side], x, chain)) chain.push_back(half);
    }
  }
  if (chain.empty()) return false;
  for (LayerDef* gone : chain) s.Remove(*gone, node.name);
  node.type = LayerType::kUnary;
  node.params = UnaryParams{UnaryOp::kGeluTanh};
  node.inputs = {x};
  node.blobs.clear();
  node.source_type = "Gelu";
  return true;
}

}  // namespace vprfilter::internal
