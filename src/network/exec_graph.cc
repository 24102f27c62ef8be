#include "exec_graph.h"

#include <cmath>
#include <set>

#include "exec_graph_fusions.h"
#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

bool IsAffineFoldTarget(const LayerDef& layer) {
  return layer.type == LayerType::kConvolution || layer.type == LayerType::kInnerProduct ||
         layer.type == LayerType::kChannelAffine;
}

// producer := affine(producer): scale the output channels and shift them.
void FoldAffineInto(LayerDef& producer, const LayerDef& affine) {
  const Tensor& scale = affine.blobs.at(0);
  const Tensor& shift = affine.blobs.at(1);
  if (producer.type == LayerType::kChannelAffine) {
    for (int64_t c = 0; c < scale.size(); ++c) {
      producer.blobs[0].data()[c] *= scale.data()[c];
      producer.blobs[1].data()[c] = producer.blobs[1].data()[c] * scale.data()[c] + shift.data()[c];
    }
    return;
  }
  Tensor& weights = producer.blobs.at(0);
  const int64_t out_channels = weights.dim(0);
  if (scale.size() != out_channels) {
    throw Error("layer '" + affine.name + "': " + std::to_string(scale.size()) +
                " channels do not match the " + std::to_string(out_channels) + " outputs of '" +
                producer.name + "'");
  }
  const int64_t per_output = weights.size() / out_channels;
  for (int64_t o = 0; o < out_channels; ++o) {
    float* w = weights.data() + o * per_output;
    for (int64_t i = 0; i < per_output; ++i) w[i] *= scale.data()[o];
  }
  if (producer.blobs.size() < 2) producer.blobs.emplace_back(Shape{out_channels}, 0.0f);
  Tensor& bias = producer.blobs[1];
  for (int64_t o = 0; o < out_channels; ++o) {
    bias.data()[o] = bias.data()[o] * scale.data()[o] + shift.data()[o];
  }
  if (producer.type == LayerType::kConvolution) {
    std::get<ConvolutionParams>(producer.params).has_bias = true;
  } else {
    std::get<InnerProductParams>(producer.params).has_bias = true;
  }
}

bool IsSpatialZeroPad(const LayerDef& pad) {
  const auto& p = std::get<PadParams>(pad.params);
  return p.value == 0.0f && p.pads.size() == 8 && p.pads[0] == 0 && p.pads[1] == 0 &&
         p.pads[4] == 0 && p.pads[5] == 0 && p.pads[2] >= 0 && p.pads[3] >= 0 && p.pads[6] >= 0 &&
         p.pads[7] >= 0;
}

// A one-input kBinary multiplication by a vector over the last dim (a ViT's layer scale).
bool IsLastDimScale(const LayerDef& layer) {
  if (layer.type != LayerType::kBinary || layer.inputs.size() != 1 || layer.blobs.size() != 1 ||
      std::get<BinaryParams>(layer.params).op != BinaryOp::kMul) {
    return false;
  }
  const Shape& shape = layer.blobs[0].shape();
  for (size_t d = 0; d + 1 < shape.size(); ++d) {
    if (shape[d] != 1) return false;
  }
  return !shape.empty();
}

// producer := producer * scale over its output columns (x W + b) * s = x (W s) + b s.
void FoldScaleIntoMatMul(LayerDef& producer, const Tensor& scale) {
  const int64_t n = scale.size();
  Tensor& weights = producer.blobs.at(0);
  for (int64_t i = 0; i < weights.size(); ++i) weights.data()[i] *= scale.data()[i % n];
  if (std::get<MatMulParams>(producer.params).has_bias) {
    Tensor& bias = producer.blobs.at(1);
    for (int64_t i = 0; i < n; ++i) bias.data()[i] *= scale.data()[i];
  }
}

}  // namespace

int ExecGraph::Resolve(const std::string& name) const {
  auto it = names.find(name);
  if (it == names.end()) {
    throw Error("layer '" + name + "' is not in the model (run `vprfilter info` to list layers)");
  }
  if (!it->second.folded_into.empty()) {
    throw Error("tensor '" + name + "' was folded into '" + it->second.folded_into +
                "' at load time (batch norm, scale, pad, layer scale, LayerNorm or GELU folding); "
                "ask for '" +
                it->second.folded_into + "' instead");
  }
  return it->second.node;
}

ExecGraph BuildExecGraph(const NetworkDef& def) {
  // Validates the definition, with messages naming layers; the shapes guard the folds below.
  const std::vector<Shape> def_shapes = InferShapes(def, def.input_shape);
  std::map<std::string, Shape> shape_of{{def.input_name, def_shapes[0]}};
  for (size_t i = 0; i < def.layers.size(); ++i) shape_of[def.layers[i].name] = def_shapes[i + 1];

  // 1. Aliases: Dropout and Identity read through to their input.
  std::map<std::string, std::string> canonical{{def.input_name, def.input_name}};
  std::vector<LayerDef> nodes;
  for (const LayerDef& layer : def.layers) {
    LayerDef node = layer;
    for (std::string& in : node.inputs) in = canonical.at(in);
    if (node.type == LayerType::kDropout || node.type == LayerType::kIdentity) {
      canonical[layer.name] = node.inputs.at(0);
      continue;
    }
    canonical[layer.name] = layer.name;
    nodes.push_back(std::move(node));
  }

  std::map<std::string, int> consumer_count;
  for (const LayerDef& node : nodes) {
    for (const std::string& in : node.inputs) ++consumer_count[in];
  }

  // 2. Folding. A folded producer takes the name of the layer folded into it.
  std::map<std::string, std::string> folded;  // original name -> name now holding its successor
  std::map<std::string, size_t> position;     // name -> index in `kept`
  std::vector<LayerDef> kept;
  auto rename_folded = [&](const std::string& from, const std::string& to) {
    folded[from] = to;
    for (auto& [name, target] : folded) {
      if (target == from) target = to;
    }
  };
  FoldState state{kept, position, consumer_count, shape_of, rename_folded};
  for (LayerDef& node : nodes) {
    // Decomposed LayerNorm and tanh GELU (exec_graph_fusions.cc): several ops become one layer.
    if (FoldAffineIntoLayerNorm(state, node)) continue;
    if (FuseLayerNorm(state, node) || FuseGeluTanh(state, node)) {
      position[node.name] = kept.size();
      kept.push_back(std::move(node));
      continue;
    }
    if (node.type == LayerType::kChannelAffine) {
      auto it = position.find(node.inputs.at(0));
      if (it != position.end() && IsAffineFoldTarget(kept[it->second]) &&
          consumer_count[node.inputs[0]] == 1) {
        const size_t slot = it->second;  // `it` dies with the erase below
        LayerDef& producer = kept[slot];
        const std::string old_name = producer.name;
        FoldAffineInto(producer, node);
        producer.name = node.name;
        position.erase(old_name);
        position[node.name] = slot;
        rename_folded(old_name, node.name);
        continue;
      }
    }
    // A layer scale after a matrix product with constant weights: folded into the weights.
    if (IsLastDimScale(node)) {
      auto it = position.find(node.inputs.at(0));
      if (it != position.end() && kept[it->second].type == LayerType::kMatMul &&
          kept[it->second].inputs.size() == 1 && consumer_count[node.inputs[0]] == 1 &&
          kept[it->second].blobs.at(0).shape().back() == node.blobs[0].size() &&
          shape_of.at(node.name) == shape_of.at(node.inputs[0])) {  // no broadcast to more dims
        const size_t slot = it->second;
        LayerDef& producer = kept[slot];
        const std::string old_name = producer.name;
        FoldScaleIntoMatMul(producer, node.blobs[0]);
        producer.name = node.name;
        position.erase(old_name);
        position[node.name] = slot;
        rename_folded(old_name, node.name);
        continue;
      }
    }
    // The exact GELU as exporters write it, 0.5 * (x * (1 + erf(x / sqrt(2)))): one layer.
    if (IsUniformAffine(node, 0.5f, 0.0f) && node.inputs.size() == 1) {
      auto producer = [&](const std::string& name, int inputs) -> LayerDef* {
        auto it = position.find(name);
        if (it == position.end() || consumer_count[name] != 1) return nullptr;
        LayerDef* layer = &kept[it->second];
        return static_cast<int>(layer->inputs.size()) == inputs ? layer : nullptr;
      };
      LayerDef* product = producer(node.inputs.at(0), 2);
      if (product != nullptr && product->type == LayerType::kBinary &&
          std::get<BinaryParams>(product->params).op == BinaryOp::kMul) {
        for (int side = 0; side < 2; ++side) {
          const std::string& x = product->inputs[1 - side];
          LayerDef* plus_one = producer(product->inputs[side], 1);
          if (plus_one == nullptr || !IsUniformAffine(*plus_one, 1.0f, 1.0f)) continue;
          LayerDef* erf = producer(plus_one->inputs[0], 1);
          if (erf == nullptr || erf->type != LayerType::kUnary ||
              std::get<UnaryParams>(erf->params).op != UnaryOp::kErf) {
            continue;
          }
          LayerDef* scaled = producer(erf->inputs[0], 1);
          if (scaled == nullptr || scaled->inputs[0] != x ||
              !IsUniformAffine(*scaled, std::sqrt(0.5f), 0.0f)) {
            continue;
          }
          for (LayerDef* gone : {scaled, erf, plus_one, product}) {
            rename_folded(gone->name, node.name);
            position.erase(gone->name);
            gone->type = LayerType::kIdentity;  // marks the slot as removed
          }
          node.type = LayerType::kUnary;
          node.params = UnaryParams{UnaryOp::kGeluErf};
          node.inputs = {x};
          node.blobs.clear();
          node.source_type = "Gelu";
          break;
        }
      }
    }
    if (node.type == LayerType::kConvolution) {
      auto it = position.find(node.inputs.at(0));
      if (it != position.end() && kept[it->second].type == LayerType::kPad &&
          IsSpatialZeroPad(kept[it->second]) && consumer_count[node.inputs[0]] == 1) {
        const LayerDef& pad = kept[it->second];
        const auto& pads = std::get<PadParams>(pad.params).pads;
        auto& conv = std::get<ConvolutionParams>(node.params);
        conv.pad_top += pads[2];
        conv.pad_left += pads[3];
        conv.pad_bottom += pads[6];
        conv.pad_right += pads[7];
        rename_folded(pad.name, node.name);
        node.inputs[0] = pad.inputs[0];
        kept[it->second].type = LayerType::kIdentity;  // marks the slot as removed
        position.erase(it);
      }
    }
    position[node.name] = kept.size();
    kept.push_back(std::move(node));
  }

  ExecGraph graph;
  graph.input_name = def.input_name;
  graph.input_shape = def.input_shape;
  graph.input_shape[0] = 1;
  std::map<std::string, int> index{{def.input_name, -1}};
  std::vector<Shape> shape_of_input;
  for (LayerDef& node : kept) {
    if (node.type == LayerType::kIdentity) continue;
    if (node.type == LayerType::kLRN && std::get<LRNParams>(node.params).local_size % 2 == 0) {
      // oneDNN sums local_size - 1 channels for even sizes; ONNX sums c-n/2+1 .. c+n/2.
      throw Error("layer '" + node.name + "' (" + node.source_type + "): LRN with an even size (" +
                  std::to_string(std::get<LRNParams>(node.params).local_size) +
                  ") is not supported");
    }
    std::vector<Shape> in;
    std::vector<int> producers;
    for (const std::string& name : node.inputs) {
      const int p = index.at(name);
      in.push_back(p < 0 ? graph.input_shape : graph.shapes[p]);
      producers.push_back(p);
    }
    graph.shapes.push_back(InferOutputShape(node, in));
    const int self = static_cast<int>(graph.nodes.size());
    index[node.name] = self;
    graph.consumers.emplace_back();
    for (int p : producers) {
      if (p >= 0) graph.consumers[p].push_back(self);
    }
    graph.nodes.push_back(std::move(node));
  }

  graph.names[def.input_name] = NameBinding{-1, ""};
  for (const LayerDef& layer : def.layers) {
    std::string name = canonical.at(layer.name);
    NameBinding binding;
    if (auto f = folded.find(name); f != folded.end()) {
      binding.folded_into = f->second;
    } else {
      binding.node = index.at(name);
    }
    graph.names[layer.name] = binding;
  }
  return graph;
}

}  // namespace vprfilter::internal
