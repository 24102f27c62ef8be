#include "vprfilter/filtering/feature_map_filter.h"

#include <cstdint>
#include <unordered_set>

#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"

namespace vprfilter {
namespace {

using nlohmann::json;

constexpr char kLayerKey[] = "filter_layer";
constexpr char kChannelsKey[] = "removed_channels";
constexpr char kPrefixKey[] = "filter_prefix_tokens";
constexpr char kWeightsKey[] = "channel_weights";

// Shared by reading (where `where` names the file) and ValidateFilter.
void CheckIndicesUniqueAndNonNegative(const std::vector<int64_t>& channels,
                                      const std::string& where) {
  std::unordered_set<int64_t> seen;
  for (int64_t c : channels) {
    if (c < 0) {
      throw Error(where + ": \"removed_channels\" has the negative index " + std::to_string(c));
    }
    if (!seen.insert(c).second) {
      throw Error(where + ": \"removed_channels\" lists channel " + std::to_string(c) + " twice");
    }
  }
}

void CheckWeights(const std::vector<float>& weights, const std::string& where) {
  for (size_t c = 0; c < weights.size(); ++c) {
    // Also rejects NaN.
    if (!(weights[c] >= 0.0f && weights[c] <= 1.0f)) {
      throw Error(where + ": \"channel_weights\" must hold weights in [0, 1], channel " +
                  std::to_string(c) + " has " + std::to_string(weights[c]));
    }
  }
}

}  // namespace

FeatureMapFilter ReadFeatureMapFilter(const std::string& path) {
  json doc = ReadJsonObject(path, "filter file");
  const std::string where = "filter file " + path;

  FeatureMapFilter filter;
  const auto layer = doc.find(kLayerKey);
  if (layer == doc.end()) throw Error(where + ": missing \"filter_layer\" (the layer name)");
  if (!layer->is_string() || layer->get<std::string>().empty()) {
    throw Error(where + ": \"filter_layer\" must be a non-empty string (a layer name), got " +
                layer->dump());
  }
  filter.filter_layer = layer->get<std::string>();

  const auto channels = doc.find(kChannelsKey);
  if (channels == doc.end()) {
    throw Error(where + ": missing \"removed_channels\" (an array of channel indices)");
  }
  if (!channels->is_array()) {
    throw Error(where + ": \"removed_channels\" must be an array of integers, got " +
                channels->dump());
  }
  for (const auto& value : *channels) {
    // Reject 3.0 as well as 3.5: an index written as a float is a sign of a broken producer.
    if (!value.is_number_integer() ||
        (value.is_number_unsigned() && value.get<uint64_t>() > INT64_MAX)) {
      throw Error(where + ": \"removed_channels\" must hold integers, found " + value.dump());
    }
    filter.removed_channels.push_back(value.get<int64_t>());
  }
  CheckIndicesUniqueAndNonNegative(filter.removed_channels, where);

  if (const auto weights = doc.find(kWeightsKey); weights != doc.end()) {
    if (!weights->is_array() || weights->empty()) {
      throw Error(where + ": \"channel_weights\" must be a non-empty array of numbers, got " +
                  weights->dump().substr(0, 80));
    }
    for (const auto& value : *weights) {
      if (!value.is_number()) {
        throw Error(where + ": \"channel_weights\" must hold numbers, found " + value.dump());
      }
      filter.channel_weights.push_back(value.get<float>());
    }
    CheckWeights(filter.channel_weights, where);
  }
  if (const auto prefix = doc.find(kPrefixKey); prefix != doc.end()) {
    if (!prefix->is_boolean()) {
      throw Error(where + ": \"filter_prefix_tokens\" must be true or false, got " +
                  prefix->dump());
    }
    filter.filter_prefix_tokens = prefix->get<bool>();
  }
  for (auto it = doc.begin(); it != doc.end(); ++it) {
    if (it.key() != kLayerKey && it.key() != kChannelsKey && it.key() != kPrefixKey &&
        it.key() != kWeightsKey) {
      filter.extra[it.key()] = it.value();
    }
  }
  return filter;
}

json FilterToJson(const FeatureMapFilter& filter) {
  json doc = filter.extra.is_object() ? filter.extra : json::object();
  doc[kLayerKey] = filter.filter_layer;
  doc[kChannelsKey] = filter.removed_channels;
  if (!filter.channel_weights.empty()) doc[kWeightsKey] = filter.channel_weights;
  if (!filter.filter_prefix_tokens) doc[kPrefixKey] = false;
  return doc;
}

void WriteFeatureMapFilter(const std::string& path, const FeatureMapFilter& filter) {
  if (filter.filter_layer.empty()) throw Error("cannot write filter " + path + ": no filter layer");
  CheckIndicesUniqueAndNonNegative(filter.removed_channels, "cannot write filter " + path);
  CheckWeights(filter.channel_weights, "cannot write filter " + path);
  WriteFileAtomically(path, FilterToJson(filter).dump(2) + "\n");
}

void ValidateFilter(const FeatureMapFilter& filter, int64_t num_channels) {
  const std::string where = "filter on layer \"" + filter.filter_layer + "\"";
  CheckIndicesUniqueAndNonNegative(filter.removed_channels, where);
  for (int64_t c : filter.removed_channels) {
    if (c >= num_channels) {
      throw Error(where + ": removed channel " + std::to_string(c) + " is out of range (layer \"" +
                  filter.filter_layer + "\" has " + std::to_string(num_channels) +
                  " channels, indices 0.." + std::to_string(num_channels - 1) + ")");
    }
  }
  if (!filter.channel_weights.empty() &&
      static_cast<int64_t>(filter.channel_weights.size()) != num_channels) {
    throw Error(where + ": \"channel_weights\" has " +
                std::to_string(filter.channel_weights.size()) + " weights, the layer has " +
                std::to_string(num_channels) + " channels");
  }
  CheckWeights(filter.channel_weights, where);
}

ChannelZeroing ToChannelZeroing(const FeatureMapFilter& filter) {
  ChannelZeroing z;
  z.layer = filter.filter_layer;
  z.channels = filter.removed_channels;
  z.scales = filter.channel_weights;
  return z;
}

ChannelZeroing ToChannelZeroing(const FeatureMapFilter& filter, const Network& network,
                                const TokenLayout& tokens) {
  ChannelZeroing z = ToChannelZeroing(filter);
  if (!filter.filter_prefix_tokens) {
    z.kept_tokens =
        PrefixTokensOf(network.OutputShape(filter.filter_layer), network.def().input_shape, tokens);
  }
  return z;
}

}  // namespace vprfilter
