#include "vprfilter/calibration/random_filter.h"

#include <algorithm>
#include <random>
#include <vector>

#include "vprfilter/calibration/calibration_set.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/paths.h"

namespace vprfilter {

FeatureMapFilter MakeRandomFilter(const FeatureMapFilter& like, const std::string& like_path,
                                  const RandomFilterOptions& options) {
  const std::string where = "filter file " + like_path;
  std::optional<int64_t> channels;
  if (const auto it = like.extra.find("channels"); it != like.extra.end()) {
    if (!it->is_number_integer() || it->get<int64_t>() < 1) {
      throw Error(where + ": \"channels\" must be a positive integer, got " + it->dump());
    }
    channels = it->get<int64_t>();
  }
  if (options.channels) {
    if (*options.channels < 1) {
      throw Error("RandomFilterOptions::channels must be >= 1, got " +
                  std::to_string(*options.channels));
    }
    if (channels && *channels != *options.channels) {
      throw Error(where + " says its layer has " + std::to_string(*channels) +
                  " channels, RandomFilterOptions::channels says " +
                  std::to_string(*options.channels));
    }
    channels = options.channels;
  }
  if (!channels) {
    throw Error(where + " has no \"channels\" field (the channel count of layer '" +
                like.filter_layer + "'); pass it as RandomFilterOptions::channels N");
  }
  const auto count = static_cast<int64_t>(like.removed_channels.size());
  if (count > *channels) {
    throw Error(where + " removes " + std::to_string(count) + " channels but its layer has only " +
                std::to_string(*channels));
  }
  ValidateFilter(like, *channels);

  std::vector<int64_t> all(static_cast<size_t>(*channels));
  for (int64_t c = 0; c < *channels; ++c) all[c] = c;
  std::mt19937_64 rng(options.seed);
  FeatureMapFilter filter;
  filter.filter_layer = like.filter_layer;
  filter.filter_prefix_tokens = like.filter_prefix_tokens;  // applied as the calibrated one
  filter.removed_channels = SampleWithoutReplacement(std::move(all), count, rng);
  // Ascending: the draw order means nothing for a control filter, sorted lists are easier to read.
  std::sort(filter.removed_channels.begin(), filter.removed_channels.end());
  for (const char* key : {"extract_layer", "model"}) {
    if (const auto it = like.extra.find(key); it != like.extra.end()) filter.extra[key] = *it;
  }
  filter.extra["channels"] = *channels;
  filter.extra["random_control"] = {{"like", like_path}, {"seed", options.seed}};
  filter.extra["tool_version"] = ToolkitVersion();
  return filter;
}

FeatureMapFilter MakePermutedSoftFilter(const FeatureMapFilter& like, const std::string& like_path,
                                        uint64_t seed) {
  if (like.channel_weights.empty()) {
    throw Error("filter file " + like_path +
                " has no \"channel_weights\": only a soft filter has weights to permute");
  }
  const auto channels = static_cast<int64_t>(like.channel_weights.size());
  std::vector<int64_t> all(static_cast<size_t>(channels));
  for (int64_t c = 0; c < channels; ++c) all[c] = c;
  std::mt19937_64 rng(seed);
  const std::vector<int64_t> order = SampleWithoutReplacement(std::move(all), channels, rng);
  FeatureMapFilter filter;
  filter.filter_layer = like.filter_layer;
  filter.filter_prefix_tokens = like.filter_prefix_tokens;
  filter.channel_weights.resize(static_cast<size_t>(channels));
  for (int64_t k = 0; k < channels; ++k) filter.channel_weights[k] = like.channel_weights[order[k]];
  for (const char* key : {"extract_layer", "model"}) {
    if (const auto it = like.extra.find(key); it != like.extra.end()) filter.extra[key] = *it;
  }
  filter.extra["channels"] = channels;
  filter.extra["random_control"] = {{"like", like_path}, {"seed", seed}, {"permuted", true}};
  filter.extra["tool_version"] = ToolkitVersion();
  return filter;
}

}  // namespace vprfilter
