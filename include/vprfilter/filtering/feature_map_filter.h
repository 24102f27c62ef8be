#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/network/network.h"
#include "vprfilter/network/token_layout.h"

namespace vprfilter {

// A feature map filter (method.md section 3): the channels `removed_channels` of layer
// `filter_layer`'s output are set to zero before the network continues; a soft filter (method.md,
// "The learned soft filter") also scales every channel c by channel_weights[c]. The JSON format
// is in docs/filter_format.md.
struct FeatureMapFilter {
  std::string filter_layer;
  // 0-based channel indices, in the order they were chosen (calibration removal order); unique.
  std::vector<int64_t> removed_channels;
  // Every other top-level key of the file (calibration provenance, votes, ...), kept verbatim so a
  // read-modify-write round trip loses nothing.
  nlohmann::json extra = nlohmann::json::object();
  // For a token tensor filter layer (N x T x C, channels the last axis): whether the prefix tokens
  // (class, registers) lose the removed channels too (true, the default: a removed channel is gone
  // from every token, as a removed map is gone from every position) or keep them. JSON key
  // "filter_prefix_tokens", written only when false.
  bool filter_prefix_tokens = true;
  // Empty (a hard filter), or one weight in [0, 1] per channel of the filter layer, multiplied
  // into that channel at every position. JSON key "channel_weights", written only when set.
  std::vector<float> channel_weights = {};
};

// Reads a filter file. Error naming the file and the field if it is not JSON, not an object,
// lacks "filter_layer" (a non-empty string) or "removed_channels" (an array of integers), has a
// negative or duplicate index, or a "channel_weights" that is not an array of numbers in [0, 1].
FeatureMapFilter ReadFeatureMapFilter(const std::string& path);

// The JSON object of a filter (the `extra` keys, then filter_layer and removed_channels).
nlohmann::json FilterToJson(const FeatureMapFilter& filter);

// Writes the filter as pretty-printed JSON, atomically (temporary file + rename).
void WriteFeatureMapFilter(const std::string& path, const FeatureMapFilter& filter);

// Error if a removed index is >= num_channels (naming the index, the layer and its channel
// count), or is negative or duplicated, or channel_weights is set with another count than
// num_channels or a weight outside [0, 1].
void ValidateFilter(const FeatureMapFilter& filter, int64_t num_channels);

// The network-side form (the weights as ChannelZeroing::scales); an empty removed list without
// weights is a valid no-op zeroing. With
// filter_prefix_tokens false and a filter layer holding the prefix tokens of `tokens`
// (PrefixTokensOf), those tokens keep their channels.
ChannelZeroing ToChannelZeroing(const FeatureMapFilter& filter);
ChannelZeroing ToChannelZeroing(const FeatureMapFilter& filter, const Network& network,
                                const TokenLayout& tokens);

}  // namespace vprfilter
