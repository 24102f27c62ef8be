// The learned soft filter: the objective's gradient with respect to theta against finite
// differences on CNN tails (conv, ReLU, max pooling, LRN, concat, fully connected), a ResNet's
// residual blocks and a tiny ViT, for both distances; the engine applying the weights as the
// training does; the training's determinism, validation record and hard threshold; the filter
// file's weights; the permuted control; errors naming fields.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "calibration/gradient_screen.h"
#include "calibration/greedy_search.h"
#include "calibration/subnetwork.h"
#include "reference_gradients.h"
#include "reference_layers.h"
#include "search_test_networks.h"
#include "test_support.h"
#include "transformer_test_nets.h"
#include "vprfilter/calibration/calibrated_filter.h"
#include "vprfilter/calibration/random_filter.h"
#include "vprfilter/calibration/soft_filter.h"
#include "vprfilter/core/error.h"
#include "vprfilter/descriptors/descriptor.h"
#include "vprfilter/filtering/feature_map_filter.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;
using testing::kFire;
using testing::kWithLrn;
using testing::RandomImages;
using testing::SmallNetwork;

struct GradientCase {
  std::string network;  // "lrn" | "fire" | "resnet" | "vit"
  std::string filter, extract;
};

Network MakeNetwork(const testing::TempDir& tmp, const std::string& kind) {
  if (kind == "lrn") return SmallNetwork(tmp, kWithLrn, 3);
  if (kind == "fire") return SmallNetwork(tmp, kFire, 3);
  if (kind == "resnet") return Network(testing::TinyResNet(3));
  return Network(testing::TinyVit(3));
}

int64_t ImageSize(const std::string& kind) {
  if (kind == "resnet") return 20;
  if (kind == "vit") return testing::kVitImage;
  return 35;
}

std::vector<Tensor> SetImages(const std::string& kind, int64_t sets, int64_t per_set) {
  std::vector<Tensor> images;
  for (int64_t i = 0; i < sets; ++i) {
    images.push_back(RandomImages(per_set, ImageSize(kind), static_cast<uint32_t>(20 + i)));
  }
  return images;
}

FilterSearchOptions Search(const GradientCase& c, SearchObjective objective) {
  FilterSearchOptions o;
  o.filter_layer = c.filter;
  o.extract_layer = c.extract;
  o.objective = objective;
  if (c.network == "vit") o.token_layout = testing::TinyVitLayout();
  return o;
}

std::vector<double> RandomTheta(int64_t channels, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 2.5);
  std::vector<double> theta(channels);
  for (double& t : theta) t = u(rng);
  return theta;
}

// d (sum_i J_i) / d theta by the naive reference layers (no oneDNN): x~ = w X, the reference
// forward pass from F to E, the objective's and the descriptors' gradients, the reference
// backward pass, dJ/dw_c = sum X_c dJ/dx~_c, times w (1 - w).
std::vector<double> ReferenceThetaGradient(Network& network, const FilterSearchOptions& search,
                                           const std::vector<Tensor>& images,
                                           const std::vector<double>& theta) {
  std::vector<double> gradient(theta.size(), 0.0);
  for (const Tensor& set : images) {
    const Tensor x = network.Forward(set, {search.filter_layer})[0];
    const int64_t channels = x.dim(1), positions = x.size() / (x.dim(0) * channels);
    Tensor weighted = x;
    for (int64_t i = 0; i < x.size(); ++i) {
      const double t = theta[(i / positions) % channels];
      weighted.data()[i] = x.data()[i] * static_cast<float>(1.0 / (1.0 + std::exp(-t)));
    }
    const bool same = search.filter_layer == search.extract_layer;
    const NetworkDef tail = internal::Subnetwork(network.def(), search.filter_layer,
                                                 weighted.shape(), search.extract_layer);
    const Tensor y =
        same ? weighted : testing::RunReference(tail, weighted).at(search.extract_layer);
    const Tensor d = ComputeDescriptors(y);
    Tensor d_gradient(d.shape());
    internal::TripletObjectiveGradient(search.objective, d.data(), d.dim(0), d.dim(1),
                                       d_gradient.data());
    const Tensor y_gradient = DescriptorGradient(y, d_gradient);
    const Tensor x_gradient =
        same ? y_gradient
             : testing::RunReferenceGradient(tail, weighted, search.extract_layer, y_gradient);
    for (int64_t i = 0; i < x.size(); ++i) {
      gradient[(i / positions) % channels] +=
          static_cast<double>(x.data()[i]) * x_gradient.data()[i];
    }
  }
  for (size_t c = 0; c < theta.size(); ++c) {
    const double w = 1.0 / (1.0 + std::exp(-theta[c]));
    gradient[c] *= w * (1.0 - w);
  }
  return gradient;
}

double RelativeError(const std::vector<double>& ours, const std::vector<double>& reference) {
  double error = 0, norm = 0;
  for (size_t c = 0; c < ours.size(); ++c) {
    error += (ours[c] - reference[c]) * (ours[c] - reference[c]);
    norm += reference[c] * reference[c];
  }
  EXPECT_GT(norm, 0);
  return std::sqrt(error / norm);
}

TEST(SoftFilterObjective, GradientMatchesFiniteDifferencesAndTheReferenceLayers) {
  testing::TempDir tmp;
  const std::vector<GradientCase> cases = {
      {"lrn", "relu1", "relu3"},    // ReLU -> max pool -> LRN -> conv -> grouped conv
      {"lrn", "relu1", "relu1"},    // F = E
      {"fire", "relu1", "relu4"},   // grouped strided conv, a fire module's concat, conv
      {"fire", "relu2", "concat"},  // into a concatenation
      {"resnet", "stem2", "head"},  // two residual blocks
      {"vit", "block1", "block2"},  // a transformer block, E a token tensor over its grid
      {"vit", "embed", "cls"},      // two blocks to the class token
  };
  for (const GradientCase& c : cases) {
    for (SearchObjective objective : {SearchObjective::kEuclidean, SearchObjective::kCosine}) {
      const std::string what =
          c.network + " " + c.filter + " -> " + c.extract + " " + ToString(objective);
      Network network = MakeNetwork(tmp, c.network);
      const FilterSearchOptions search = Search(c, objective);
      const std::vector<Tensor> images = SetImages(c.network, 2, 5);
      SoftFilterObjective soft(network, search, images);
      const std::vector<size_t> sets{0, 1};
      std::vector<double> theta = RandomTheta(soft.channels(), 7), gradient;
      soft.Evaluate(theta, sets, &gradient);
      ASSERT_EQ(static_cast<int64_t>(gradient.size()), soft.channels()) << what;
      // Central differences of J in theta (the engine's float forward passes).
      const double h = 1e-2;
      std::vector<double> fd(theta.size());
      for (size_t ch = 0; ch < theta.size(); ++ch) {
        const double t = theta[ch];
        theta[ch] = t + h;
        const double up = soft.Evaluate(theta, sets, nullptr).objective;
        theta[ch] = t - h;
        const double down = soft.Evaluate(theta, sets, nullptr).objective;
        theta[ch] = t;
        fd[ch] = (up - down) / (2 * h);
      }
      if (c.network == "vit") {
        // GELU, softmax and LayerNorm are smooth; only the region maxima of a token E's
        // descriptor have kinks: finite differences agree closely.
        EXPECT_LE(RelativeError(gradient, fd), 2e-2) << what;  // measured: 8.7e-3 at most
        continue;
      }
      // A ReLU network's finite differences cross kinks (ReLU, max pooling, the descriptors'
      // region maxima): most channels agree, and the exact check is against the reference
      // layers' analytic gradient.
      double largest = 0;
      for (double g : fd) largest = std::max(largest, std::abs(g));
      int64_t agree = 0;
      for (size_t ch = 0; ch < fd.size(); ++ch) {
        agree += std::abs(gradient[ch] - fd[ch]) <= 0.05 * largest ? 1 : 0;
      }
      EXPECT_GE(static_cast<double>(agree), 0.75 * static_cast<double>(fd.size())) << what;
      EXPECT_LE(RelativeError(gradient, ReferenceThetaGradient(network, search, images, theta)),
                1e-4)
          << what;
    }
  }
}

TEST(SoftFilterObjective, TheEngineAppliesTheWeightsAsTheTrainingDoes) {
  testing::TempDir tmp;
  for (const GradientCase& c :
       std::vector<GradientCase>{{"lrn", "relu1", "relu4"}, {"vit", "block1", "block2"}}) {
    Network network = MakeNetwork(tmp, c.network);
    const std::vector<Tensor> images = SetImages(c.network, 1, 6);
    const FilterSearchOptions search = Search(c, SearchObjective::kEuclidean);
    SoftFilterObjective soft(network, search, images);
    std::vector<float> weights(soft.channels());
    for (size_t k = 0; k < weights.size(); ++k) weights[k] = 0.1f + 0.8f * (k % 5) / 4.0f;
    FeatureMapFilter filter;
    filter.filter_layer = c.filter;
    filter.channel_weights = weights;
    const Tensor out = network.Forward(images[0], {c.extract}, {ToChannelZeroing(filter)})[0];
    const TokenGrid grid = c.network == "vit"
                               ? DescriptorTokenGrid(network, c.extract, search.token_layout)
                               : TokenGrid{};
    const Tensor d = ComputeDescriptors(out, grid);
    const double engine =
        internal::TripletObjective(SearchObjective::kEuclidean, d.data(), d.dim(0), d.dim(1))
            .objective;
    const double training = soft.EvaluateWeights(weights, {0}).objective;
    EXPECT_NEAR(engine, training, 1e-4 * std::max(1.0, std::abs(engine))) << c.network;
    // All ones is no filter.
    const Tensor plain = ComputeDescriptors(network.Forward(images[0], {c.extract})[0], grid);
    const double unfiltered = internal::TripletObjective(SearchObjective::kEuclidean, plain.data(),
                                                         plain.dim(0), plain.dim(1))
                                  .objective;
    EXPECT_NEAR(soft.EvaluateWeights(std::vector<float>(weights.size(), 1.0f), {0}).objective,
                unfiltered, 1e-4 * std::max(1.0, std::abs(unfiltered)));
  }
}

SoftFilterOptions SmallTraining() {
  SoftFilterOptions o;
  o.step_sizes = {0.1, 0.5};
  o.penalties = {0.0, 0.5};
  o.max_steps = 6;
  o.validation_interval = 2;
  return o;
}

TEST(TrainSoftFilter, RepeatsBitIdenticallyAndRecordsItsValidation) {
  testing::TempDir tmp;
  Network network = SmallNetwork(tmp, kWithLrn, 5, NetworkOptions{2});
  FilterSearchOptions search;
  search.filter_layer = "relu1";
  search.extract_layer = "relu4";
  search.cap = 0.25;
  const std::vector<Tensor> images = SetImages("lrn", 3, 5);
  const SoftFilterOptions options = SmallTraining();
  const SoftFilterResult a = TrainSoftFilter(network, search, options, images);
  const SoftFilterResult b = TrainSoftFilter(network, search, options, images);
  EXPECT_EQ(a.weights, b.weights);  // bit-identical
  ASSERT_EQ(a.validation.size(), 4u);
  for (size_t r = 0; r < a.validation.size(); ++r) {
    EXPECT_EQ(a.validation[r].held_out_gain, b.validation[r].held_out_gain);
    EXPECT_EQ(a.validation[r].steps, (std::vector<int64_t>{0, 2, 4, 6}));
  }
  EXPECT_EQ(a.folds, 3);  // leave-one-set-out
  ASSERT_EQ(a.weights.size(), 24u);
  // The choice is the validation's best (the first run, then its earliest step, on ties).
  double best = -INFINITY;
  for (const SoftValidationRun& run : a.validation) {
    for (double g : run.held_out_gain) best = std::max(best, g);
  }
  EXPECT_EQ(a.held_out_gain, best);
  ASSERT_EQ(static_cast<int64_t>(a.curve.size()), a.steps + 1);
  for (const SoftTrainingStep& r : a.curve) {
    EXPECT_DOUBLE_EQ(r.loss, -r.objective + a.penalty * r.budget);
  }
  double budget = 0;
  for (float w : a.weights) budget += 1.0 - w;
  EXPECT_NEAR(a.curve.back().budget, budget / 24.0, 1e-6);
  // Step 0 is the initial weights: the choice of 0 steps would leave them.
  for (float w : a.weights) {
    EXPECT_GT(w, 0.0f);
    EXPECT_LT(w, 1.0f);
  }
  // The hard filter: the weakest maps below the threshold, at most floor(0.25 * 24).
  EXPECT_LE(a.hard_removed_channels.size(), 6u);
  EXPECT_EQ(a.hard_removed_channels,
            ThresholdSoftFilter(a.weights, options.hard_threshold, search.cap));
  // Another seed moves the initial noise, so the result.
  SoftFilterOptions other = options;
  other.seed = 2;
  EXPECT_NE(TrainSoftFilter(network, search, other, images).weights, a.weights);
  // Minibatches of one of the two training sets per fold: other steps, repeated exactly.
  SoftFilterOptions minibatch = options;
  minibatch.sets_per_step = 1;
  const SoftFilterResult m = TrainSoftFilter(network, search, minibatch, images);
  EXPECT_EQ(TrainSoftFilter(network, search, minibatch, images).weights, m.weights);
  EXPECT_NE(m.validation[1].held_out_gain, a.validation[1].held_out_gain);
}

TEST(ThresholdSoftFilter, RemovesTheWeakestBelowTheThresholdUnderTheCap) {
  const std::vector<float> w = {0.9f, 0.1f, 0.45f, 0.3f, 0.3f, 0.8f, 0.2f, 0.6f};
  EXPECT_EQ(ThresholdSoftFilter(w, 0.5, 1.0), (std::vector<int64_t>{1, 6, 3, 4, 2}));
  EXPECT_EQ(ThresholdSoftFilter(w, 0.5, 0.25), (std::vector<int64_t>{1, 6}));  // floor(2)
  EXPECT_TRUE(ThresholdSoftFilter(w, 0.05, 1.0).empty());
}

TEST(SoftFilterOptions, CheckNamesTheField) {
  const auto message = [](auto change) {
    SoftFilterOptions o;
    change(o);
    try {
      o.Check();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_THAT(message([](SoftFilterOptions& o) { o.step_sizes = {}; }),
              HasSubstr("SoftFilterOptions::step_sizes"));
  EXPECT_THAT(message([](SoftFilterOptions& o) {
                o.step_sizes = {0.1, -1};
              }),
              HasSubstr("SoftFilterOptions::step_sizes must be > 0"));
  EXPECT_THAT(message([](SoftFilterOptions& o) { o.penalties = {-0.5}; }),
              HasSubstr("SoftFilterOptions::penalties"));
  EXPECT_THAT(message([](SoftFilterOptions& o) { o.max_steps = 0; }),
              HasSubstr("SoftFilterOptions::max_steps"));
  EXPECT_THAT(message([](SoftFilterOptions& o) { o.initial_weight = 1; }),
              HasSubstr("SoftFilterOptions::initial_weight"));
  EXPECT_THAT(message([](SoftFilterOptions& o) { o.max_folds = 1; }),
              HasSubstr("SoftFilterOptions::max_folds"));
  EXPECT_THAT(message([](SoftFilterOptions& o) { o.hard_threshold = 1.5; }),
              HasSubstr("SoftFilterOptions::hard_threshold"));
  EXPECT_THAT(message([](SoftFilterOptions& o) { o.sets_per_pass = 0; }),
              HasSubstr("SoftFilterOptions::sets_per_pass"));
  EXPECT_EQ(message([](SoftFilterOptions&) {}), "");
}

TEST(TrainSoftFilter, OneSetIsAnErrorAndStopIsHonoured) {
  testing::TempDir tmp;
  Network network = SmallNetwork(tmp, kWithLrn, 5);
  FilterSearchOptions search;
  search.filter_layer = "relu1";
  search.extract_layer = "relu4";
  try {
    TrainSoftFilter(network, search, SmallTraining(), SetImages("lrn", 1, 5));
    FAIL() << "one set trained";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("at least 2 calibration sets"));
  }
  SoftFilterHooks hooks;
  int64_t steps = 0;
  hooks.progress = [&](const SoftFilterProgress& p) {
    steps = p.done;
    EXPECT_LE(p.done, p.total);
    EXPECT_FALSE(p.phase.empty());
  };
  hooks.should_stop = [&] { return steps >= 3; };
  EXPECT_THROW(TrainSoftFilter(network, search, SmallTraining(), SetImages("lrn", 2, 5), hooks),
               Stopped);
  EXPECT_EQ(steps, 3);
}

TEST(SoftFilterFile, WeightsRoundTripAndBadWeightsNameTheFile) {
  testing::TempDir tmp;
  FeatureMapFilter f;
  f.filter_layer = "relu1";
  f.channel_weights = {0.25f, 1.0f, 0.0f, 0.123456789f};
  const std::string path = (tmp / "soft.json").string();
  WriteFeatureMapFilter(path, f);
  const FeatureMapFilter back = ReadFeatureMapFilter(path);
  EXPECT_EQ(back.channel_weights, f.channel_weights);
  EXPECT_TRUE(back.removed_channels.empty());
  EXPECT_FALSE(back.extra.contains("channel_weights"));
  ValidateFilter(back, 4);
  EXPECT_THROW(ValidateFilter(back, 5), Error);  // 4 weights for 5 channels
  for (const std::string bad : {"[0.5, 1.5]", "[0.5, \"x\"]", "[]", "0.5"}) {
    testing::WriteTestFile(path,
                           "{\"filter_layer\": \"relu1\", \"removed_channels\": [], "
                           "\"channel_weights\": " +
                               bad + "}");
    try {
      ReadFeatureMapFilter(path);
      FAIL() << bad;
    } catch (const Error& e) {
      EXPECT_THAT(e.what(), HasSubstr(path)) << bad;
      EXPECT_THAT(e.what(), HasSubstr("channel_weights")) << bad;
    }
  }
}

TEST(SoftFilterFile, PermutedControlAndHardFilterOfSoft) {
  FeatureMapFilter soft;
  soft.filter_layer = "relu1";
  for (int c = 0; c < 20; ++c) soft.channel_weights.push_back(0.05f * static_cast<float>(c));
  soft.extra["soft"] = {{"hard_removed_channels", {1, 0, 2}}};
  const FeatureMapFilter permuted = MakePermutedSoftFilter(soft, "soft.json", 3);
  EXPECT_NE(permuted.channel_weights, soft.channel_weights);
  std::vector<float> a = permuted.channel_weights, b = soft.channel_weights;
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  EXPECT_EQ(a, b);  // the same weights
  EXPECT_EQ(MakePermutedSoftFilter(soft, "soft.json", 3).channel_weights, permuted.channel_weights);
  EXPECT_TRUE(permuted.removed_channels.empty());
  const FeatureMapFilter hard = HardFilterOfSoft(soft, "soft.json");
  EXPECT_EQ(hard.removed_channels, (std::vector<int64_t>{1, 0, 2}));
  EXPECT_TRUE(hard.channel_weights.empty());
  FeatureMapFilter plain;
  plain.filter_layer = "relu1";
  EXPECT_THROW(HardFilterOfSoft(plain, "plain.json"), Error);
  EXPECT_THROW(MakePermutedSoftFilter(plain, "plain.json", 1), Error);
}

}  // namespace
}  // namespace vprfilter
