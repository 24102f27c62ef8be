#include "vprfilter/network/network.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>

#include <dnnl.hpp>

#include "core/omp_threads.h"
#include "exec_graph.h"
#include "execution_plan.h"
#include "vprfilter/core/error.h"

namespace vprfilter {

struct Network::Impl {
  NetworkDef def;
  NetworkOptions options;
  internal::ExecGraph graph;
  std::vector<Shape> def_shapes;  // per layer of `def` (index 0 = input), batch 1
  dnnl::engine engine{dnnl::engine::kind::cpu, 0};
  dnnl::stream stream{engine};
  // Plans keyed by (batch, output nodes, zeroing nodes); creating primitives is slow.
  std::map<std::tuple<int64_t, std::vector<int>, std::vector<int>>,
           std::unique_ptr<internal::ExecutionPlan>>
      plans;
  std::mutex mutex;
};

Network::Network(NetworkDef def, NetworkOptions options) : impl_(std::make_unique<Impl>()) {
  // Images are N x C x H x W; token sequences and features have other ranks. Dim 0 is the batch.
  if (def.input_shape.size() < 2 || def.input_shape.size() > DNNL_MAX_NDIMS) {
    throw Error("model input '" + def.input_name + "' must have 2 to " +
                std::to_string(DNNL_MAX_NDIMS) + " dimensions (batch first), got " +
                ShapeToString(def.input_shape));
  }
  Shape single = def.input_shape;
  single[0] = 1;
  impl_->def_shapes = InferShapes(def, single);
  impl_->graph = internal::BuildExecGraph(def);
  impl_->def = std::move(def);
  if (options.precision == ComputePrecision::kBFloat16 && !CpuSupportsBFloat16()) {
    throw Error(
        "NetworkOptions::precision bf16 needs a CPU with native bf16 products (oneDNN's "
        "avx512_core_bf16: AVX512_BF16); this one has none, or ONEDNN_MAX_CPU_ISA hides them");
  }
  if (options.pass_bytes < 0) {
    throw Error("NetworkOptions::pass_bytes must be >= 0 (0 = one pass), got " +
                std::to_string(options.pass_bytes));
  }
  impl_->options = options;
}

const char* ToString(ComputePrecision precision) {
  switch (precision) {
    case ComputePrecision::kBFloat16:
      return "bf16";
    case ComputePrecision::kFloat32Winograd:
      return "f32-winograd";
    case ComputePrecision::kFloat32:
      break;
  }
  return "f32";
}

ComputePrecision ComputePrecisionFromString(const std::string& text) {
  if (text == "f32") return ComputePrecision::kFloat32;
  if (text == "bf16") return ComputePrecision::kBFloat16;
  if (text == "f32-winograd") return ComputePrecision::kFloat32Winograd;
  throw Error("precision '" + text + "': expected f32, bf16 or f32-winograd");
}

bool CpuSupportsBFloat16() {
  // The ISA values are nested bit sets: every ISA with bf16 contains avx512_core_bf16's bits.
  const auto isa = static_cast<unsigned>(dnnl::get_effective_cpu_isa());
  const auto bf16 = static_cast<unsigned>(dnnl::cpu_isa::avx512_core_bf16);
  return (isa & bf16) == bf16;
}

int64_t ZeroableChannels(const Shape& shape, const std::string& layer) {
  // Axis 1 of a token tensor is the tokens: its feature maps are the embedding channels.
  if (shape.size() == 3) return shape[2];
  if (shape.size() == 2 || shape.size() == 4) return shape[1];
  throw Error("layer '" + layer + "' has a rank-" + std::to_string(shape.size()) + " output " +
              ShapeToString(shape) +
              "; channels can be zeroed in N x C x H x W, N x C and N x T x C (token) tensors "
              "only");
}

Network::~Network() = default;
Network::Network(Network&&) noexcept = default;
Network& Network::operator=(Network&&) noexcept = default;

const NetworkDef& Network::def() const { return impl_->def; }
const NetworkOptions& Network::options() const { return impl_->options; }
const std::string& Network::input_name() const { return impl_->def.input_name; }

Shape Network::input_shape() const {
  return Shape(impl_->def.input_shape.begin() + 1, impl_->def.input_shape.end());
}

std::vector<LayerInfo> Network::Layers() const {
  std::vector<LayerInfo> layers;
  layers.push_back({impl_->def.input_name, "Input", impl_->def_shapes[0], ""});
  for (size_t i = 0; i < impl_->def.layers.size(); ++i) {
    const LayerDef& layer = impl_->def.layers[i];
    layers.push_back({layer.name, layer.source_type, impl_->def_shapes[i + 1],
                      impl_->graph.names.at(layer.name).folded_into});
  }
  return layers;
}

bool Network::HasLayer(const std::string& name) const { return impl_->graph.names.count(name) > 0; }

Shape Network::OutputShape(const std::string& name) const {
  const int node = impl_->graph.Resolve(name);
  return node < 0 ? impl_->graph.input_shape : impl_->graph.shapes[node];
}

bool Network::ComesBefore(const std::string& a, const std::string& b) const {
  return impl_->graph.Resolve(a) < impl_->graph.Resolve(b);
}

std::vector<Tensor> Network::Forward(const Tensor& input, const std::vector<std::string>& outputs,
                                     const std::vector<ChannelZeroing>& zeroings) {
  std::vector<Tensor> results;
  ForwardInto(input, outputs, results, zeroings);
  return results;
}

void Network::ForwardInto(const Tensor& input, const std::vector<std::string>& outputs,
                          std::vector<Tensor>& results,
                          const std::vector<ChannelZeroing>& zeroings) {
  const Shape expected = impl_->graph.input_shape;
  bool fits = input.rank() == static_cast<int>(expected.size()) && input.dim(0) >= 1;
  for (size_t d = 1; fits && d < expected.size(); ++d) fits = input.dim(d) == expected[d];
  if (!fits) {
    throw Error("input batch " + ShapeToString(input.shape()) + " does not fit the model input " +
                ShapeToString(expected) +
                (expected.size() == 4 ? " (N x C x H x W)" : " (any batch first)"));
  }
  if (outputs.empty()) throw Error("no output layer requested");
  std::vector<int> output_nodes;
  for (const std::string& name : outputs) output_nodes.push_back(impl_->graph.Resolve(name));

  std::vector<int> zeroing_nodes;
  std::vector<std::vector<float>> masks;
  for (const ChannelZeroing& z : zeroings) {
    const int node = impl_->graph.Resolve(z.layer);
    if (z.channels.empty() && z.scales.empty()) continue;  // removing nothing is a no-op
    if (node < 0) throw Error("cannot zero channels of the network input '" + z.layer + "'");
    if (std::find(zeroing_nodes.begin(), zeroing_nodes.end(), node) != zeroing_nodes.end()) {
      throw Error("layer '" + z.layer + "' is zeroed twice");
    }
    const Shape& shape = impl_->graph.shapes[node];
    const int64_t channels = ZeroableChannels(shape, z.layer);
    // A token tensor's mask is T x C (the kept prefix tokens all ones), the others' one per
    // channel.
    const int64_t tokens = shape.size() == 3 ? shape[1] : 1;
    if (z.kept_tokens < 0 || z.kept_tokens > (shape.size() == 3 ? tokens : 0)) {
      throw Error("ChannelZeroing::kept_tokens of layer '" + z.layer + "' must be " +
                  (shape.size() == 3 ? "in [0, " + std::to_string(tokens) + "]"
                                     : std::string("0 (it is not a token tensor)")) +
                  ", got " + std::to_string(z.kept_tokens));
    }
    std::vector<float> mask(tokens * channels, 1.0f);
    if (!z.scales.empty()) {
      if (static_cast<int64_t>(z.scales.size()) != channels) {
        throw Error("ChannelZeroing::scales of layer '" + z.layer +
                    "' must have one value per channel (" + std::to_string(channels) + "), got " +
                    std::to_string(z.scales.size()));
      }
      for (int64_t c = 0; c < channels; ++c) {
        if (!std::isfinite(z.scales[c])) {
          throw Error("ChannelZeroing::scales of layer '" + z.layer + "': channel " +
                      std::to_string(c) + " has a non-finite scale");
        }
        for (int64_t t = z.kept_tokens; t < tokens; ++t) mask[t * channels + c] = z.scales[c];
      }
    }
    for (int64_t c : z.channels) {
      if (c < 0 || c >= channels) {
        throw Error("channel " + std::to_string(c) + " is out of range for layer '" + z.layer +
                    "' with " + std::to_string(channels) + " channels");
      }
      for (int64_t t = z.kept_tokens; t < tokens; ++t) mask[t * channels + c] = 0.0f;
    }
    zeroing_nodes.push_back(node);
    masks.push_back(std::move(mask));
  }

  std::lock_guard<std::mutex> lock(impl_->mutex);
  const internal::ScopedOmpThreads threads(impl_->options.num_threads);
  const int64_t batch = input.dim(0);
  results.resize(output_nodes.size());
  std::vector<int64_t> output_floats;  // per image
  for (size_t k = 0; k < output_nodes.size(); ++k) {
    const int node = output_nodes[k];
    Shape shape = node < 0 ? impl_->graph.input_shape : impl_->graph.shapes[node];
    output_floats.push_back(NumElements(shape));
    shape[0] = batch;
    if (results[k].shape() != shape) results[k] = Tensor(shape);
  }
  const int64_t per_pass = ImagesPerPass(batch, output_nodes);
  const int64_t input_floats = input.size() / batch;
  std::vector<float*> pointers(output_nodes.size());
  for (int64_t first = 0; first < batch; first += per_pass) {
    const int64_t images = std::min(per_pass, batch - first);
    auto& plan = impl_->plans[std::make_tuple(images, output_nodes, zeroing_nodes)];
    if (!plan) {
      plan = std::make_unique<internal::ExecutionPlan>(impl_->graph, images, output_nodes,
                                                       zeroing_nodes, impl_->engine,
                                                       impl_->options.precision);
    }
    for (size_t k = 0; k < pointers.size(); ++k) {
      pointers[k] = results[k].data() + first * output_floats[k];
    }
    plan->Run(impl_->stream, input.data() + first * input_floats, pointers, masks);
  }
}

int64_t Network::ImagesPerPass(int64_t batch, const std::vector<int>& output_nodes) const {
  if (impl_->options.pass_bytes == 0 || batch <= 2) return batch;
  // The largest output of the layers up to the last one requested (the graph is in topological
  // order), per image; products' bf16 inputs are counted as f32, as their outputs are.
  const int last = *std::max_element(output_nodes.begin(), output_nodes.end());
  int64_t largest = NumElements(impl_->graph.input_shape);
  for (int i = 0; i <= last; ++i) largest = std::max(largest, NumElements(impl_->graph.shapes[i]));
  const int64_t fits = impl_->options.pass_bytes / (largest * int64_t{sizeof(float)});
  const int64_t images = std::clamp<int64_t>(fits, 2, batch);
  const int64_t passes = (batch + images - 1) / images;
  return (batch + passes - 1) / passes;
}

}  // namespace vprfilter
