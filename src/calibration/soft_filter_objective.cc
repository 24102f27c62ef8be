// SoftFilterObjective: J of the calibration sets under per-channel weights on F's output, and
// its gradient with respect to theta through InputGradient's backward pass from E to F.

#include <algorithm>
#include <cmath>
#include <map>

#include "core/omp_threads.h"
#include "gradient_screen.h"
#include "search_setup.h"
#include "subnetwork.h"
#include "vprfilter/calibration/soft_filter.h"
#include "vprfilter/core/error.h"
#include "vprfilter/descriptors/descriptor.h"
#include "vprfilter/network/input_gradient.h"

namespace vprfilter {

struct SoftFilterObjective::Impl {
  Network* network = nullptr;
  FilterSearchOptions search;
  internal::TokenContext tokens;
  int64_t channels = 0;
  int64_t sets_per_pass = 1;
  std::vector<Tensor> activations;  // F's output per set
  // The layers F -> E per batch size (none when F = E).
  std::map<int64_t, std::unique_ptr<InputGradient>> tails;

  InputGradient* TailFor(const Shape& shape) {
    if (search.filter_layer == search.extract_layer) return nullptr;
    auto& tail = tails[shape[0]];
    if (!tail) {
      // The sub-network declared for one image (a constant such as a class token has batch 1).
      Shape single = shape;
      single[0] = 1;
      tail = std::make_unique<InputGradient>(
          internal::Subnetwork(network->def(), search.filter_layer, single, search.extract_layer),
          search.extract_layer, shape[0], network->options().num_threads);
    }
    return tail.get();
  }

  // x * w per channel (the first kept_tokens tokens of a token tensor unweighted).
  Tensor Weighted(const Tensor& x, const std::vector<float>& w) const {
    Tensor out(x.shape());
    const float* in = x.data();
    float* o = out.data();
    if (x.rank() == 3) {
      const int64_t images = x.dim(0), tokens = x.dim(1);
      for (int64_t n = 0; n < images; ++n) {
        for (int64_t t = 0; t < tokens; ++t) {
          const int64_t base = (n * tokens + t) * channels;
          for (int64_t c = 0; c < channels; ++c) {
            o[base + c] = t < this->tokens.kept_tokens ? in[base + c] : in[base + c] * w[c];
          }
        }
      }
      return out;
    }
    const int64_t images = x.dim(0), positions = x.size() / (images * channels);
    for (int64_t n = 0; n < images; ++n) {
      for (int64_t c = 0; c < channels; ++c) {
        const int64_t base = (n * channels + c) * positions;
        for (int64_t i = 0; i < positions; ++i) o[base + i] = in[base + i] * w[c];
      }
    }
    return out;
  }

  // d J / d w_c = sum over images and weighted positions of x_c * dJ/d(x w)_c, added to `sums`.
  void AddWeightGradient(const Tensor& x, const Tensor& g, std::vector<double>& sums) const {
    const float* a = x.data();
    const float* d = g.data();
    if (x.rank() == 3) {
      const int64_t images = x.dim(0), tokens = x.dim(1);
      for (int64_t n = 0; n < images; ++n) {
        for (int64_t t = this->tokens.kept_tokens; t < tokens; ++t) {
          const int64_t base = (n * tokens + t) * channels;
          for (int64_t c = 0; c < channels; ++c) {
            sums[c] += static_cast<double>(a[base + c]) * d[base + c];
          }
        }
      }
      return;
    }
    const int64_t images = x.dim(0), positions = x.size() / (images * channels);
    for (int64_t c = 0; c < channels; ++c) {
      double sum = 0;
      for (int64_t n = 0; n < images; ++n) {
        const int64_t base = (n * channels + c) * positions;
        for (int64_t i = 0; i < positions; ++i)
          sum += static_cast<double>(a[base + i]) * d[base + i];
      }
      sums[c] += sum;
    }
  }

  // Sets are stacked along the batch, up to sets_per_pass a pass (one set: a batch of its own).
  Value Run(const std::vector<float>& w, const std::vector<size_t>& sets,
            std::vector<double>* weight_gradient) {
    const internal::ScopedOmpThreads threads(network->options().num_threads);
    Value value;
    if (weight_gradient) weight_gradient->assign(channels, 0.0);
    for (size_t i : sets) {
      if (i >= activations.size()) {
        throw Error("SoftFilterObjective: set " + std::to_string(i) + " of " +
                    std::to_string(activations.size()));
      }
    }
    for (size_t first = 0; first < sets.size();) {
      // A pass: consecutive sets of the same image count.
      const Shape& shape = activations[sets[first]].shape();
      size_t end = first + 1;
      while (end < sets.size() && end - first < static_cast<size_t>(sets_per_pass) &&
             activations[sets[end]].shape() == shape) {
        ++end;
      }
      const int64_t per_set = shape[0];
      Shape stacked = shape;
      stacked[0] = per_set * static_cast<int64_t>(end - first);
      Tensor x(stacked);
      const int64_t set_floats = activations[sets[first]].size();
      for (size_t k = first; k < end; ++k) {
        std::copy_n(activations[sets[k]].data(), set_floats,
                    x.data() + static_cast<int64_t>(k - first) * set_floats);
      }
      const Tensor weighted = Weighted(x, w);
      InputGradient* tail = TailFor(stacked);
      const Tensor y = tail ? tail->Forward(weighted) : weighted;
      const Tensor descriptors = ComputeDescriptors(y, tokens.grid);
      Tensor descriptor_gradient(descriptors.shape());
      const int64_t length = descriptors.dim(1);
      for (size_t k = first; k < end; ++k) {
        const int64_t row = static_cast<int64_t>(k - first) * per_set * length;
        const internal::ObjectiveTerms terms =
            internal::TripletObjectiveGradient(search.objective, descriptors.data() + row, per_set,
                                               length, descriptor_gradient.data() + row);
        value.objective += terms.objective;
        value.positive_distance += terms.positive;
      }
      if (weight_gradient) {
        const Tensor y_gradient = DescriptorGradient(y, descriptor_gradient, tokens.grid);
        const Tensor x_gradient = tail ? tail->Backward(y_gradient) : y_gradient;
        AddWeightGradient(x, x_gradient, *weight_gradient);
      }
      first = end;
    }
    return value;
  }
};

SoftFilterObjective::SoftFilterObjective(Network& network, const FilterSearchOptions& search,
                                         const std::vector<Tensor>& set_images,
                                         int64_t sets_per_pass)
    : impl_(std::make_unique<Impl>()) {
  if (sets_per_pass < 1) {
    throw Error("SoftFilterOptions::sets_per_pass must be >= 1, got " +
                std::to_string(sets_per_pass));
  }
  impl_->sets_per_pass = sets_per_pass;
  internal::ValidateLayers(network, search);
  impl_->network = &network;
  impl_->search = search;
  impl_->tokens = internal::TokensOf(network, search);
  impl_->channels = internal::FilterChannels(network, search);
  const Shape f = network.OutputShape(search.filter_layer);
  if (f.size() != 4 && f.size() != 3) {
    throw Error("the soft filter needs FilterSearchOptions::filter_layer '" + search.filter_layer +
                "' with a 4-D output or a token tensor (N x T x C), it is " + ShapeToString(f));
  }
  for (const Tensor& images : set_images) {
    internal::CheckSetImages(images);
    impl_->activations.push_back(network.Forward(images, {search.filter_layer})[0]);
  }
}

SoftFilterObjective::~SoftFilterObjective() = default;

int64_t SoftFilterObjective::channels() const { return impl_->channels; }
size_t SoftFilterObjective::sets() const { return impl_->activations.size(); }

SoftFilterObjective::Value SoftFilterObjective::Evaluate(const std::vector<double>& theta,
                                                         const std::vector<size_t>& sets,
                                                         std::vector<double>* gradient) {
  if (static_cast<int64_t>(theta.size()) != impl_->channels) {
    throw Error("SoftFilterObjective: theta has " + std::to_string(theta.size()) + " values for " +
                std::to_string(impl_->channels) + " channels");
  }
  std::vector<double> sigmoid(theta.size());
  std::vector<float> w(theta.size());
  for (size_t c = 0; c < theta.size(); ++c) {
    sigmoid[c] = 1.0 / (1.0 + std::exp(-theta[c]));
    w[c] = static_cast<float>(sigmoid[c]);
  }
  const Value value = impl_->Run(w, sets, gradient);
  if (gradient) {
    // dw/dtheta = w (1 - w).
    for (size_t c = 0; c < theta.size(); ++c) (*gradient)[c] *= sigmoid[c] * (1.0 - sigmoid[c]);
  }
  return value;
}

SoftFilterObjective::Value SoftFilterObjective::EvaluateWeights(const std::vector<float>& weights,
                                                                const std::vector<size_t>& sets) {
  if (static_cast<int64_t>(weights.size()) != impl_->channels) {
    throw Error("SoftFilterObjective: " + std::to_string(weights.size()) + " weights for " +
                std::to_string(impl_->channels) + " channels");
  }
  return impl_->Run(weights, sets, nullptr);
}

}  // namespace vprfilter
