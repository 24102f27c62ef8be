#include "subnetwork.h"

#include <map>
#include <set>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

// Readers of each tensor among the layers needed for `to`.
std::map<std::string, std::vector<int>> Readers(const NetworkDef& def,
                                                const std::set<int>& needed) {
  std::map<std::string, std::vector<int>> readers;
  for (int i : needed) {
    for (const std::string& in : def.layers[i].inputs) readers[in].push_back(i);
  }
  return readers;
}

// Layers needed to compute `to`, stopping at `from`.
std::set<int> NeededLayers(const NetworkDef& def, const std::string& from, const std::string& to) {
  std::set<int> needed;
  std::vector<std::string> stack{to};
  while (!stack.empty()) {
    const std::string name = stack.back();
    stack.pop_back();
    if (name == from) continue;
    const int index = def.FindLayer(name);
    if (index < 0) {
      throw Error("layer '" + from + "' does not separate the network: '" + to +
                  "' also depends on '" + name + "', which does not pass through it");
    }
    if (!needed.insert(index).second) continue;
    for (const std::string& in : def.layers[index].inputs) stack.push_back(in);
  }
  return needed;
}

bool KeepsZeroChannelsZero(const LayerDef& layer) {
  switch (layer.type) {
    case LayerType::kReLU:
    case LayerType::kPooling:
    case LayerType::kDropout:
    case LayerType::kIdentity:
      return true;
    case LayerType::kClip: {
      const auto& p = std::get<ClipParams>(layer.params);
      return p.min <= 0.0f && p.max >= 0.0f;
    }
    default:
      return false;
  }
}

}  // namespace

NetworkDef Subnetwork(const NetworkDef& def, const std::string& from, const Shape& from_shape,
                      const std::string& to) {
  if (def.FindLayer(from) < 0 && from != def.input_name) {
    throw Error("layer '" + from + "' is not in the model");
  }
  NetworkDef sub;
  sub.name = def.name + " [" + from + " -> " + to + "]";
  sub.input_name = from;
  sub.input_shape = from_shape;
  sub.source_format = def.source_format;
  sub.source_files = def.source_files;
  for (int i : NeededLayers(def, from, to)) sub.layers.push_back(def.layers[i]);
  return sub;
}

IncrementalPath FindIncrementalPath(const NetworkDef& def, const std::string& filter_layer,
                                    const std::string& extract_layer) {
  IncrementalPath path;
  const std::set<int> needed = NeededLayers(def, filter_layer, extract_layer);
  const auto readers = Readers(def, needed);
  std::string tensor = filter_layer;
  for (;;) {
    auto it = readers.find(tensor);
    if (it == readers.end() || it->second.size() != 1) {
      path.reason = "'" + tensor + "' is read by " +
                    std::to_string(it == readers.end() ? 0 : it->second.size()) +
                    " layers on the way to the extraction layer";
      if (it != readers.end()) {  // which, e.g. a residual Add beside a block's first layer
        std::string names;
        for (int r : it->second) {
          names += (names.empty() ? "" : ", ") + def.layers[r].name + " (" +
                   def.layers[r].source_type + ")";
        }
        path.reason += ": " + names;
      }
      return path;
    }
    const int index = it->second[0];
    const LayerDef& layer = def.layers[index];
    if (layer.type == LayerType::kConvolution) {
      path.found = true;
      path.chain_end = tensor;
      path.conv = layer.name;
      path.conv_layer = index;
      auto next = readers.find(layer.name);
      if (layer.name != extract_layer && next != readers.end() && next->second.size() == 1) {
        const LayerDef& activation = def.layers[next->second[0]];
        if (activation.type == LayerType::kReLU || activation.type == LayerType::kClip) {
          path.activation_layer = next->second[0];
        }
      }
      return path;
    }
    if (path.lrn_layer >= 0) {
      path.reason = "the LRN after the filter layer is not directly followed by a convolution";
      return path;
    }
    if (layer.type == LayerType::kLRN && std::get<LRNParams>(layer.params).local_size % 2 == 1) {
      path.lrn_layer = index;
      path.lrn_input = tensor;
    } else if (!KeepsZeroChannelsZero(layer)) {
      path.reason = "layer '" + layer.name + "' (" + layer.source_type +
                    ") mixes channels or does not keep zero maps zero";
      return path;
    }
    if (layer.name == extract_layer) {
      path.reason = "the extraction layer comes before any convolution";
      return path;
    }
    tensor = layer.name;
  }
}

}  // namespace vprfilter::internal
