#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "vprfilter/network/network_def.h"

namespace vprfilter {

// One learned blob holding NaN or +-Inf values. A single such weight makes every output it
// reaches NaN, and with it every calibration objective.
struct NonFiniteBlob {
  std::string layer;       // LayerDef::name
  std::string layer_type;  // LayerDef::source_type
  int blob = 0;            // index in LayerDef::blobs
  std::string role;        // what the blob is for its layer type: "weights", "bias", "scale", ...
  int64_t nan_count = 0;
  int64_t inf_count = 0;
  int64_t size = 0;  // elements of the blob
};

// Every blob of `def` with a non-finite value, in layer order (then blob order). The first
// `layer_count` layers only (a network computed up to some layer never reads the rest); -1 = all.
std::vector<NonFiniteBlob> FindNonFiniteWeights(const NetworkDef& def, int layer_count = -1);

// "layer 'conv1' (Convolution) blob 0 (weights): 3 NaN and 1 infinite of 864 values".
std::string DescribeNonFiniteBlob(const NonFiniteBlob& blob);

}  // namespace vprfilter
