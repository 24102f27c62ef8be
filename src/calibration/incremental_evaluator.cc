// The incremental candidate evaluation (method.md section 10): F -> per-channel layers [-> LRN] ->
// C1. Zeroing channel j of F changes only channel j of the chain's output (or the LRN window around
// j), and C1 is linear in its input channels, so
//   C1(R + {j}) = C1(R) + conv(delta_j, W1[:, window(j)])      (no bias)
// with delta_j the change of those few input channels. C1(R) is computed once per iteration; per
// candidate only the small correction, then the rest of the network runs for many candidates
// stacked along the batch.

#include <cmath>
#include <cstring>
#include <map>

#include <dnnl.hpp>

#include "candidate_evaluators.h"
#include "subnetwork.h"
#include "vprfilter/core/error.h"
#include "vprfilter/descriptors/descriptor.h"

namespace vprfilter::internal {
namespace {

using dnnl::memory;

class IncrementalEvaluator : public StackedEvaluator {
 public:
  IncrementalEvaluator(const NetworkDef& def, const IncrementalPath& path,
                       const std::string& filter_layer, const std::string& extract_layer,
                       int64_t candidates_per_pass, SearchObjective objective,
                       const TokenGrid& grid)
      : path_(path),
        extract_layer_(extract_layer),
        per_pass_(candidates_per_pass),
        objective_(objective),
        grid_(grid) {
    Shape single = def.input_shape;
    single[0] = 1;
    const std::vector<Shape> shapes = InferShapes(def, single);
    const Shape filter_shape = shapes.at(def.FindLayer(filter_layer) + 1);
    conv_shape_ = shapes.at(path.conv_layer + 1);
    chain_ = std::make_unique<Network>(Subnetwork(def, filter_layer, filter_shape, path.conv));
    // A ReLU/Clip right after C1 is applied while updating C1, so the rest starts after it.
    const std::string rest_input =
        path.activation_layer >= 0 ? def.layers[path.activation_layer].name : path.conv;
    if (path.activation_layer >= 0) activation_ = def.layers[path.activation_layer];
    rest_ = std::make_unique<Network>(Subnetwork(def, rest_input, conv_shape_, extract_layer));
    tail_ = std::make_unique<Network>(Subnetwork(def, filter_layer, filter_shape, extract_layer));
    channels_ = filter_shape[1];
    if (path.lrn_layer >= 0) {
      lrn_ = std::get<LRNParams>(def.layers[path.lrn_layer].params);
      window_ = lrn_.local_size;
    }
    PrepareWindowWeights(def.layers[path.conv_layer]);
  }

  void StartSet(const Tensor& activations) override {
    activations_ = activations;
    images_ = activations.dim(0);
    CreateDeltaConvolution();
  }

  Network& Tail() override { return *tail_; }

  void SetBase(const std::vector<int64_t>& removed) override {
    Tensor masked(activations_.shape());
    CopyWithZeroedChannels(activations_, removed, -1, masked.data());
    std::vector<std::string> outputs{path_.chain_end, path_.conv};
    if (window_ > 1) outputs.push_back(path_.lrn_input);
    std::vector<Tensor> out = chain_->Forward(masked, outputs);
    chain_out_ = std::move(out[0]);
    conv_out_ = std::move(out[1]);
    if (window_ > 1) {
      lrn_in_ = std::move(out[2]);
      PrepareLrnSums();
    }
  }

  void Evaluate(const std::vector<int64_t>& candidates, std::vector<double>& scores) override {
    scores.clear();
    const int64_t block = conv_out_.size();  // one candidate's images at C1
    for (const auto& pass : CandidatePasses(candidates, per_pass_)) {
      const int64_t count = static_cast<int64_t>(pass.size());
      Tensor& batch = Batch(count);
      const int64_t delta_size = static_cast<int64_t>(delta_.size()) / per_pass_;
#pragma omp parallel for schedule(static)
      for (int64_t g = 0; g < count; ++g) {
        std::memcpy(batch.data() + g * block, conv_out_.data(), block * sizeof(float));
        FillDelta(pass[g], delta_.data() + g * delta_size);
      }
      for (int64_t g = 0; g < count; ++g) {
        float* dst = batch.data() + g * block;
        delta_mem_.set_data_handle(delta_.data() + g * delta_size);
        delta_dst_.set_data_handle(dst);
        weight_mem_.set_data_handle(window_weights_.data() + pass[g] * weights_per_channel_);
        delta_conv_.execute(stream_, {{DNNL_ARG_SRC, delta_mem_},
                                      {DNNL_ARG_WEIGHTS, weight_mem_},
                                      {DNNL_ARG_DST, delta_dst_},
                                      {DNNL_ARG_SCRATCHPAD, scratch_}});
      }
      stream_.wait();
      if (activation_.type != LayerType::kIdentity) {
#pragma omp parallel for schedule(static)
        for (int64_t g = 0; g < count; ++g) Activate(batch.data() + g * block, block);
      }
      std::vector<Tensor>& out = outputs_[count];
      rest_->ForwardInto(batch, {extract_layer_}, out);
      std::vector<double> pass_scores;
      StackedObjectives(objective_, out[0], images_, count, pass_scores, grid_);
      scores.insert(scores.end(), pass_scores.begin(), pass_scores.end());
    }
    scores.resize(candidates.size());
  }

  ObjectiveTerms EvaluateSelection(const std::vector<int64_t>& removed) override {
    Tensor masked(activations_.shape());
    CopyWithZeroedChannels(activations_, removed, -1, masked.data());
    const Tensor d = ComputeDescriptors(tail_->Forward(masked, {extract_layer_})[0], grid_);
    return TripletObjective(objective_, d.data(), d.dim(0), d.dim(1));
  }

 private:
  // The stacked C1 output for `count` candidates, kept across passes and iterations.
  Tensor& Batch(int64_t count) {
    Tensor& batch = batches_[count];
    Shape shape = conv_out_.shape();
    shape[0] = images_ * count;
    if (batch.shape() != shape) batch = Tensor(shape);
    return batch;
  }

  // window_weights_[j]: W1's weights for the input channels j - half .. j + half, as a dense
  // (OC, window, KH, KW) block; zero for channels outside [0, C) and, for a grouped C1, for the
  // output channels of other groups.
  void PrepareWindowWeights(const LayerDef& conv) {
    params_ = std::get<ConvolutionParams>(conv.params);
    const Tensor& w = conv.blobs.at(0);
    const int64_t oc = params_.out_channels, per_group_in = w.dim(1);
    const int64_t kernel = params_.kernel_h * params_.kernel_w;
    const int64_t out_per_group = oc / params_.groups;
    weights_per_channel_ = oc * window_ * kernel;
    window_weights_.assign(channels_ * weights_per_channel_, 0.0f);
    const int64_t half = window_ / 2;
    for (int64_t j = 0; j < channels_; ++j) {
      float* block = window_weights_.data() + j * weights_per_channel_;
      for (int64_t t = 0; t < window_; ++t) {
        const int64_t c = j - half + t;
        if (c < 0 || c >= channels_) continue;
        const int64_t group = c / per_group_in;
        for (int64_t o = group * out_per_group; o < (group + 1) * out_per_group; ++o) {
          std::memcpy(block + (o * window_ + t) * kernel,
                      w.data() + (o * per_group_in + (c - group * per_group_in)) * kernel,
                      kernel * sizeof(float));
        }
      }
    }
  }

  // A convolution of the window channels' change, added to C1(R) in place (sum post-op).
  void CreateDeltaConvolution() {
    const Shape& in = chain_->OutputShape(path_.chain_end);
    const memory::dims src{images_, window_, in[2], in[3]};
    const memory::dims wei{params_.out_channels, window_, params_.kernel_h, params_.kernel_w};
    const memory::dims dst{images_, params_.out_channels, conv_shape_[2], conv_shape_[3]};
    const auto f32 = memory::data_type::f32;
    dnnl::convolution_forward::desc desc(
        dnnl::prop_kind::forward_inference, dnnl::algorithm::convolution_direct,
        {src, f32, memory::format_tag::nchw}, {wei, f32, memory::format_tag::oihw},
        {dst, f32, memory::format_tag::nchw}, {params_.stride_h, params_.stride_w},
        {params_.dilation_h - 1, params_.dilation_w - 1}, {params_.pad_top, params_.pad_left},
        {params_.pad_bottom, params_.pad_right});
    dnnl::post_ops ops;
    ops.append_sum(1.0f);  // (an eltwise post-op here makes oneDNN's gemm convolution 10x slower)
    dnnl::primitive_attr attr;
    attr.set_post_ops(ops);
    attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
    dnnl::convolution_forward::primitive_desc pd(desc, attr, engine_);
    delta_conv_ = dnnl::convolution_forward(pd);
    delta_.assign(per_pass_ * images_ * window_ * in[2] * in[3], 0.0f);
    delta_mem_ = memory(pd.src_desc(), engine_, delta_.data());
    weight_mem_ = memory(pd.weights_desc(), engine_, window_weights_.data());
    delta_dst_ = memory(pd.dst_desc(), engine_, static_cast<void*>(nullptr));
    scratch_ = memory(pd.scratchpad_desc(), engine_);
  }

  // LRN: y_c = x_c / (k + alpha / n * sum_{window(c)} x^2)^beta, computed here for the window
  // channels with and without channel j, from the LRN input of the base state.
  void PrepareLrnSums() {
    const int64_t plane = lrn_in_.size() / (images_ * channels_);
    const int64_t half = window_ / 2;
    square_sums_.assign(lrn_in_.size(), 0.0f);
    for (int64_t i = 0; i < images_; ++i) {
      for (int64_t c = 0; c < channels_; ++c) {
        float* sum = square_sums_.data() + (i * channels_ + c) * plane;
        for (int64_t w = std::max<int64_t>(0, c - half); w <= std::min(channels_ - 1, c + half);
             ++w) {
          const float* x = lrn_in_.data() + (i * channels_ + w) * plane;
          for (int64_t p = 0; p < plane; ++p) sum[p] += x[p] * x[p];
        }
      }
    }
  }

  // The ReLU/Clip after C1, in place.
  void Activate(float* x, int64_t n) const {
    if (activation_.type == LayerType::kReLU) {
      const float slope = std::get<ReLUParams>(activation_.params).negative_slope;
      for (int64_t i = 0; i < n; ++i) x[i] = x[i] > 0 ? x[i] : x[i] * slope;
    } else {
      const auto& clip = std::get<ClipParams>(activation_.params);
      for (int64_t i = 0; i < n; ++i) x[i] = std::min(std::max(x[i], clip.min), clip.max);
    }
  }

  float Lrn(float x, float square_sum) const {
    return x / std::pow(lrn_.k + lrn_.alpha / lrn_.local_size * square_sum, lrn_.beta);
  }

  void FillDelta(int64_t j, float* delta) const {
    const int64_t plane = chain_out_.size() / (images_ * channels_);
    const int64_t half = window_ / 2;
    for (int64_t i = 0; i < images_; ++i) {
      for (int64_t t = 0; t < window_; ++t) {
        float* d = delta + (i * window_ + t) * plane;
        const int64_t c = j - half + t;
        if (c < 0 || c >= channels_) {
          std::fill_n(d, plane, 0.0f);
          continue;
        }
        const float* x = chain_out_.data() + (i * channels_ + c) * plane;
        if (window_ == 1) {  // zero-preserving chain: channel j becomes zero
          for (int64_t p = 0; p < plane; ++p) d[p] = -x[p];
          continue;
        }
        const float* in = lrn_in_.data() + (i * channels_ + c) * plane;
        const float* removed = lrn_in_.data() + (i * channels_ + j) * plane;
        const float* sum = square_sums_.data() + (i * channels_ + c) * plane;
        for (int64_t p = 0; p < plane; ++p) {
          const float after = c == j ? 0.0f : Lrn(in[p], sum[p] - removed[p] * removed[p]);
          d[p] = after - Lrn(in[p], sum[p]);
        }
      }
    }
  }

  IncrementalPath path_;
  std::string extract_layer_;
  int64_t per_pass_;
  SearchObjective objective_;
  TokenGrid grid_;  // E's patch grid when E is a token tensor
  std::unique_ptr<Network> chain_, rest_, tail_;
  Shape conv_shape_;
  int64_t channels_ = 0, images_ = 0, window_ = 1, weights_per_channel_ = 0;
  LRNParams lrn_;
  LayerDef activation_;  // type kIdentity when there is none to fuse
  ConvolutionParams params_;
  std::vector<float> window_weights_, delta_, square_sums_;
  Tensor activations_, chain_out_, conv_out_, lrn_in_;
  std::map<int64_t, Tensor> batches_;               // by candidates per pass
  std::map<int64_t, std::vector<Tensor>> outputs_;  // by candidates per pass

  dnnl::engine engine_{dnnl::engine::kind::cpu, 0};
  dnnl::stream stream_{engine_};
  dnnl::convolution_forward delta_conv_;
  memory delta_mem_, weight_mem_, delta_dst_, scratch_;
};

}  // namespace

std::unique_ptr<StackedEvaluator> MakeIncrementalEvaluator(
    const NetworkDef& def, const std::string& filter_layer, const std::string& extract_layer,
    int64_t candidates_per_pass, SearchObjective objective, const TokenContext& tokens,
    std::string& reason) {
  const IncrementalPath path = FindIncrementalPath(def, filter_layer, extract_layer);
  if (!path.found) {
    reason = path.reason;
    return nullptr;
  }
  return std::make_unique<IncrementalEvaluator>(def, path, filter_layer, extract_layer,
                                                candidates_per_pass, objective, tokens.grid);
}

}  // namespace vprfilter::internal
