#pragma once

#include <memory>
#include <string>
#include <vector>

#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter {

// The arithmetic of the convolutions, inner products and matrix products (the layers that hold
// nearly all of a network's operations). kBFloat16 rounds their inputs and weights to bfloat16
// (8 significant bits) and accumulates in f32 on oneDNN's avx512_core_bf16 kernels; their outputs
// and every other layer stay f32. Opt-in: 1.6x faster on ViT-B/14 and ResNet-50, descriptors at
// cosine 0.995 to 0.99999 of kFloat32's (docs/benchmarks.md, "bf16 mode"); kFloat32 is the default.
// kFloat32Winograd computes the 3x3 stride-1 convolutions by oneDNN's f32 Winograd F(4x4, 3x3)
// kernel where it has one (channel counts that are multiples of 16), everything else as kFloat32:
// fewer multiplications (ResNet-50 and SqueezeNet about 13 % cheaper), outputs within about 1e-5
// relative of kFloat32's, but, unlike kFloat32, not bit-identical across batch sizes (the kernel's
// blocking follows the batch). Opt-in too.
enum class ComputePrecision { kFloat32, kBFloat16, kFloat32Winograd };
// "f32" | "bf16" | "f32-winograd".
const char* ToString(ComputePrecision precision);
// The inverse; Error naming the text otherwise.
ComputePrecision ComputePrecisionFromString(const std::string& text);
// Whether this CPU (as oneDNN sees it, ONEDNN_MAX_CPU_ISA included) has native bf16 products.
bool CpuSupportsBFloat16();

struct NetworkOptions {
  // Threads used by the forward pass (oneDNN's OpenMP pool) and the calibration search on this
  // network; 0 = the caller's OpenMP default (all cores unless changed). Applied only while the
  // library computes: the caller's omp_get_max_threads() is the same afterwards.
  int num_threads = 0;
  // Precision of the products (see ComputePrecision). kBFloat16 on a CPU without native bf16
  // (CpuSupportsBFloat16() false) is an Error naming this field when the Network is created:
  // oneDNN would emulate it, slower than f32.
  ComputePrecision precision = ComputePrecision::kFloat32;
  // A batch runs in passes of as many images as keep the largest layer output of one pass
  // within this many bytes (at least 2 images a pass, the passes as equal as they can be), so
  // that a layer's output is still in the cache when the next layer reads it: SqueezeNet,
  // MobileNetV2 and ResNet-50 at batch 16 are 4 to 9 % faster than in one pass, transformers
  // about the same (docs/benchmarks.md). The results do not depend on it, except under
  // kFloat32Winograd, whose results follow the batch size. 0 = the whole batch in one pass.
  int64_t pass_bytes = int64_t{26} << 20;
};

// Channels of one layer's output that are set to zero (for all positions) right after that layer
// is computed, before any consumer reads it. This is how a FeatureMapFilter is applied. The
// channels are axis 1 of a feature map (N x C x H x W) or a vector (N x C), and the last axis of a
// token tensor (N x T x C: the embedding channels, zeroed in every token).
struct ChannelZeroing {
  std::string layer;
  std::vector<int64_t> channels;
  // Token tensors only: the first kept_tokens tokens (the class and register tokens, when the
  // filter leaves them alone) keep every channel. 0 (the default) zeroes the channels everywhere.
  int64_t kept_tokens = 0;
  // Empty (the default), or one finite multiplier per channel applied at every position (a soft
  // filter's weights, FeatureMapFilter::channel_weights); `channels` are zeroed as well.
  std::vector<float> scales = {};
};

// The channels a ChannelZeroing addresses in a layer output of `shape` (batch included): axis 1
// of a rank-2 or rank-4 tensor, the last axis of a rank-3 token tensor. Error for other ranks.
int64_t ZeroableChannels(const Shape& shape, const std::string& layer);

struct LayerInfo {
  std::string name;
  std::string type;         // as written in the model file
  Shape shape;              // output shape for one image (batch 1)
  std::string folded_into;  // non-empty: folded away at load time; address this layer instead
};

// A CNN executed with oneDNN primitives. Built from a NetworkDef; at load time batch norm / scale
// layers are folded into the preceding convolution and identity layers become aliases. Execution
// plans (primitives and memory) are created per batch size and set of requested outputs and kept
// for later calls; intermediate buffers are reused between layers once no later layer reads them.
class Network {
 public:
  explicit Network(NetworkDef def, NetworkOptions options = {});
  ~Network();
  Network(Network&&) noexcept;
  Network& operator=(Network&&) noexcept;

  const NetworkDef& def() const;
  const NetworkOptions& options() const;
  const std::string& input_name() const;
  // Input shape per image: C x H x W.
  Shape input_shape() const;

  // Every addressable layer (the input first) with its output shape for one image.
  std::vector<LayerInfo> Layers() const;
  bool HasLayer(const std::string& name) const;
  // Output shape of `name` for one image (batch dimension 1 included). Throws Error naming the
  // layer if it is unknown or was folded away (the message names the tensor to ask for instead).
  Shape OutputShape(const std::string& name) const;
  // True if `a` is computed before `b` (both must exist); used to check filter/extract order.
  bool ComesBefore(const std::string& a, const std::string& b) const;

  // Runs a batch (N x C x H x W, in the network's input channel order, already preprocessed) and
  // returns the requested layer outputs in C order (N x ...), in the order of `outputs`.
  std::vector<Tensor> Forward(const Tensor& input, const std::vector<std::string>& outputs,
                              const std::vector<ChannelZeroing>& zeroings = {});
  // As Forward, writing into `results`, whose tensors are reused when they already have the right
  // shapes (hot loops avoid allocating and page-faulting large outputs on every call).
  void ForwardInto(const Tensor& input, const std::vector<std::string>& outputs,
                   std::vector<Tensor>& results, const std::vector<ChannelZeroing>& zeroings = {});

 private:
  // Images per pass of ForwardInto for a batch of `batch` (NetworkOptions::pass_bytes).
  int64_t ImagesPerPass(int64_t batch, const std::vector<int>& output_nodes) const;

  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vprfilter
