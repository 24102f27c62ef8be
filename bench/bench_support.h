#pragma once

// Shared by the benchmarks: convolution shapes of a network and "peak", the time of a bare oneDNN
// fp32 convolution with the same shape and batch.

#include <chrono>
#include <string>
#include <vector>

#include "bench_util.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter::bench {

struct ConvShape {
  std::string name;
  ConvolutionParams p;
  Shape in, out;          // batch 1
  double Flops() const {  // 2 x MACs for one image
    return 2.0 * p.out_channels * out[2] * out[3] * (in[1] / p.groups) * p.kernel_h * p.kernel_w;
  }
};

// The convolutions of `def` in topological order that come after layer `after` (all if empty),
// up to the layer `upto` included.
std::vector<ConvShape> Convolutions(const NetworkDef& def, const std::string& after,
                                    const std::string& upto);

// Seconds per batch of a bare oneDNN fp32 convolution with this shape (best of `repeats`),
// layouts chosen by oneDNN (format_tag::any).
double BareConvolutionSeconds(const ConvShape& conv, int64_t batch, int repeats);

}  // namespace vprfilter::bench
