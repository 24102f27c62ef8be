#include "gradient_screen.h"

#include <cmath>

#include "candidate_evaluators.h"
#include "subnetwork.h"
#include "vprfilter/core/error.h"
#include "vprfilter/descriptors/descriptor.h"

namespace vprfilter::internal {
namespace {

// Adds weight * d(a, b)'s gradient with respect to a to ga and with respect to b to gb, and
// returns d(a, b) (the distances of TripletObjective, here in double).
double AddDistanceGradient(SearchObjective kind, const float* a, const float* b, int64_t length,
                           double weight, double* ga, double* gb) {
  if (kind == SearchObjective::kEuclidean) {
    double sum = 0;
    for (int64_t i = 0; i < length; ++i) {
      const double diff = static_cast<double>(a[i]) - b[i];
      sum += diff * diff;
    }
    const double d = std::sqrt(sum);
    if (d == 0) return 0;  // d's subgradient 0 at a = b
    for (int64_t i = 0; i < length; ++i) {
      const double g = weight * (static_cast<double>(a[i]) - b[i]) / d;
      ga[i] += g;
      gb[i] -= g;
    }
    return d;
  }
  double aa = 0, bb = 0, ab = 0;
  for (int64_t i = 0; i < length; ++i) {
    aa += static_cast<double>(a[i]) * a[i];
    bb += static_cast<double>(b[i]) * b[i];
    ab += static_cast<double>(a[i]) * b[i];
  }
  const double d = CosineTripletDistance(aa, bb, ab);
  // A zero descriptor is at sqrt(2) from everything whatever the other is: no gradient.
  if (d == 0 || aa == 0 || bb == 0) return d;
  // d = sqrt(2 - 2 cos): dd/da = -(1/d) (b / (|a||b|) - cos a / |a|^2), and symmetrically.
  const double norms = std::sqrt(aa * bb), cosine = ab / norms;
  for (int64_t i = 0; i < length; ++i) {
    ga[i] -= weight / d * (b[i] / norms - cosine * a[i] / aa);
    gb[i] -= weight / d * (a[i] / norms - cosine * b[i] / bb);
  }
  return d;
}

// dJ/dm_c of a token tensor x (n x T x C): sum over images and the filtered tokens (from
// kept_tokens on) of x_c * dJ/dx_c.
std::vector<double> TokenMaskGradient(const Tensor& x, const Tensor& gradient,
                                      int64_t kept_tokens) {
  const int64_t images = x.dim(0), tokens = x.dim(1), channels = x.dim(2);
  std::vector<double> sums(channels, 0.0);
  for (int64_t n = 0; n < images; ++n) {
    for (int64_t t = kept_tokens; t < tokens; ++t) {
      const float* a = x.data() + (n * tokens + t) * channels;
      const float* g = gradient.data() + (n * tokens + t) * channels;
      for (int64_t c = 0; c < channels; ++c) sums[c] += static_cast<double>(a[c]) * g[c];
    }
  }
  return sums;
}

}  // namespace

ObjectiveTerms TripletObjectiveGradient(SearchObjective kind, const float* descriptors,
                                        int64_t rows, int64_t length, float* gradient) {
  std::vector<double> g(static_cast<size_t>(rows * length), 0.0);
  auto row = [&](int64_t r) { return descriptors + r * length; };
  auto grad = [&](int64_t r) { return g.data() + r * length; };
  const double negatives = static_cast<double>(rows - 2);
  ObjectiveTerms t;
  // J = mean_k d(r, n_k) - d(q, r); rows: 0 = q, 1 = r, 2.. = n_k.
  t.positive = AddDistanceGradient(kind, row(0), row(1), length, -1.0, grad(0), grad(1));
  for (int64_t n = 2; n < rows; ++n) {
    t.negative +=
        AddDistanceGradient(kind, row(1), row(n), length, 1.0 / negatives, grad(1), grad(n));
  }
  t.negative /= negatives;
  t.objective = t.negative - t.positive;
  for (size_t i = 0; i < g.size(); ++i) gradient[i] = static_cast<float>(g[i]);
  return t;
}

GradientScreen::GradientScreen(const NetworkDef& def, const std::string& filter_layer,
                               const std::string& extract_layer, const Shape& filter_shape,
                               SearchObjective objective, int num_threads,
                               const TokenContext& tokens)
    : extract_layer_(extract_layer),
      filter_shape_(filter_shape),
      objective_(objective),
      tokens_(tokens) {
  if (filter_shape.size() != 4 && filter_shape.size() != 3) {
    throw Error(
        "FilterSearchOptions::search 'screened' needs a filter layer with a 4-D output "
        "or a token tensor (N x T x C); '" +
        filter_layer + "' is " + ShapeToString(filter_shape));
  }
  if (filter_layer != extract_layer) {
    // The sub-network declared for one image (a constant such as a class token has batch 1).
    Shape single = filter_shape;
    single[0] = 1;
    tail_ = std::make_unique<InputGradient>(Subnetwork(def, filter_layer, single, extract_layer),
                                            extract_layer, filter_shape[0], num_threads);
  }
}

void GradientScreen::StartSet(const Tensor& filter_activations) {
  if (filter_activations.shape() != filter_shape_) {
    throw Error("the gradient screen was built for activations " + ShapeToString(filter_shape_) +
                ", got " + ShapeToString(filter_activations.shape()));
  }
  activations_ = filter_activations;
}

std::vector<double> GradientScreen::Estimate(const std::vector<int64_t>& removed) {
  Tensor x(filter_shape_);
  CopyWithZeroedChannels(activations_, removed, -1, x.data(), tokens_.kept_tokens);
  const Tensor y = tail_ ? tail_->Forward(x) : x;
  const Tensor descriptors = ComputeDescriptors(y, tokens_.grid);
  Tensor descriptor_gradient(descriptors.shape());
  const ObjectiveTerms terms =
      TripletObjectiveGradient(objective_, descriptors.data(), descriptors.dim(0),
                               descriptors.dim(1), descriptor_gradient.data());
  const Tensor y_gradient = DescriptorGradient(y, descriptor_gradient, tokens_.grid);
  const Tensor x_gradient = tail_ ? tail_->Backward(y_gradient) : y_gradient;
  std::vector<double> estimates;
  if (filter_shape_.size() == 3) {
    estimates = TokenMaskGradient(x, x_gradient, tokens_.kept_tokens);
    for (double& e : estimates) e = terms.objective - e;
    return estimates;
  }
  // dJ/dm_c = sum over images and positions of X_c * dJ/dX_c.
  const int64_t images = filter_shape_[0], channels = filter_shape_[1];
  const int64_t positions = filter_shape_[2] * filter_shape_[3];
  estimates.assign(channels, terms.objective);
  for (int64_t c = 0; c < channels; ++c) {
    double sum = 0;
    for (int64_t n = 0; n < images; ++n) {
      const float* a = x.data() + (n * channels + c) * positions;
      const float* g = x_gradient.data() + (n * channels + c) * positions;
      for (int64_t i = 0; i < positions; ++i) sum += static_cast<double>(a[i]) * g[i];
    }
    estimates[c] -= sum;
  }
  return estimates;
}

std::vector<double> SummedScreen::Estimate(const std::vector<int64_t>& removed) {
  std::vector<double> sum;
  for (const Tensor* activations : activations_) {
    screen_.StartSet(*activations);
    const std::vector<double> one = screen_.Estimate(removed);
    if (sum.empty()) sum.assign(one.size(), 0.0);
    for (size_t j = 0; j < one.size(); ++j) sum[j] += one[j];
  }
  return sum;
}

}  // namespace vprfilter::internal
