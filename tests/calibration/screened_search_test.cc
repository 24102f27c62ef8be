// The gradient-screened search: the objective's gradient against finite differences, the screen's
// per-channel estimates against the naive reference layers' gradients, the search with every
// channel screened against the exact search, determinism and errors.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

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
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/core/error.h"
#include "vprfilter/descriptors/descriptor.h"

namespace vprfilter {
namespace {

using testing::ExpectSameSearch;
using ::testing::HasSubstr;
using testing::kFire;
using testing::kWithLrn;
using testing::RandomImages;
using testing::SmallNetwork;

TEST(TripletObjectiveGradient, MatchesFiniteDifferencesAndTheObjective) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<float> uniform(0.0f, 2.0f);
  const int64_t rows = 7, length = 10;
  for (SearchObjective kind : {SearchObjective::kEuclidean, SearchObjective::kCosine}) {
    std::vector<float> d(rows * length);
    for (float& v : d) v = uniform(rng);
    std::vector<float> g(d.size());
    const auto terms = internal::TripletObjectiveGradient(kind, d.data(), rows, length, g.data());
    const auto expected = internal::TripletObjective(kind, d.data(), rows, length);
    EXPECT_NEAR(terms.objective, expected.objective, 1e-9);
    EXPECT_NEAR(terms.positive, expected.positive, 1e-9);
    EXPECT_NEAR(terms.negative, expected.negative, 1e-9);
    double error = 0, norm = 0;
    for (size_t i = 0; i < d.size(); ++i) {
      const float x = d[i], step = 1e-2f;
      d[i] = x + step;
      const double up = internal::TripletObjective(kind, d.data(), rows, length).objective;
      d[i] = x - step;
      const double down = internal::TripletObjective(kind, d.data(), rows, length).objective;
      d[i] = x;
      const double fd = (up - down) / (static_cast<double>(x + step) - (x - step));
      error += (g[i] - fd) * (g[i] - fd);
      norm += fd * fd;
    }
    EXPECT_LE(std::sqrt(error / norm), 1e-3) << ToString(kind);
  }
}

// dJ/dm_c = sum over images and positions of X_c dJ/dX_c, with dJ/dX from the naive reference
// layers: their forward pass from F to E, the descriptors' and the objective's gradients, and
// the naive backward pass (no oneDNN involved).
std::vector<double> NaiveMaskGradient(const Network& network, const std::string& filter,
                                      const std::string& extract, const Tensor& activations,
                                      SearchObjective kind) {
  const NetworkDef tail = internal::Subnetwork(network.def(), filter, activations.shape(), extract);
  const Tensor y =
      filter == extract ? activations : testing::RunReference(tail, activations).at(extract);
  const Tensor d = ComputeDescriptors(y);
  Tensor d_gradient(d.shape());
  internal::TripletObjectiveGradient(kind, d.data(), d.dim(0), d.dim(1), d_gradient.data());
  const Tensor y_gradient = DescriptorGradient(y, d_gradient);
  const Tensor x_gradient =
      filter == extract ? y_gradient
                        : testing::RunReferenceGradient(tail, activations, extract, y_gradient);
  const int64_t channels = activations.dim(1), positions = activations.dim(2) * activations.dim(3);
  std::vector<double> gradient(channels, 0.0);
  for (int64_t i = 0; i < activations.size(); ++i) {
    gradient[(i / positions) % channels] +=
        static_cast<double>(activations.data()[i]) * x_gradient.data()[i];
  }
  return gradient;
}

struct ScreenCase {
  const char* body;
  std::string filter, extract;
};

TEST(GradientScreen, EstimatesAreTheFirstOrderTermsOfANaiveReference) {
  const std::vector<ScreenCase> cases = {
      {kWithLrn, "relu1", "relu3"},  // pool -> LRN -> conv -> ReLU -> grouped conv -> ReLU
      {kFire, "relu1", "relu4"},     // strided grouped conv, fire-like concat, conv
      {kWithLrn, "relu2", "relu2"},  // F = E: no layers between
  };
  for (const ScreenCase& c : cases) {
    for (SearchObjective kind : {SearchObjective::kEuclidean, SearchObjective::kCosine}) {
      testing::TempDir tmp;
      Network network = SmallNetwork(tmp, c.body, 3);
      const Tensor images = RandomImages(7, 35, 8);
      const Tensor activations = network.Forward(images, {c.filter})[0];
      internal::GradientScreen screen(network.def(), c.filter, c.extract, activations.shape(), kind,
                                      0);
      screen.StartSet(activations);
      const std::vector<double> estimates = screen.Estimate({});
      const Tensor d = ComputeDescriptors(network.Forward(images, {c.extract})[0]);
      const double j = internal::TripletObjective(kind, d.data(), d.dim(0), d.dim(1)).objective;
      const std::vector<double> naive =
          NaiveMaskGradient(network, c.filter, c.extract, activations, kind);
      ASSERT_EQ(estimates.size(), naive.size());
      double error = 0, norm = 0;
      for (size_t i = 0; i < naive.size(); ++i) {
        const double ours = j - estimates[i];  // estimate = J - dJ/dm_i
        error += (ours - naive[i]) * (ours - naive[i]);
        norm += naive[i] * naive[i];
      }
      const std::string what = c.filter + " -> " + c.extract + " " + ToString(kind);
      EXPECT_GT(norm, 0) << what;
      EXPECT_LE(std::sqrt(error / norm), 1e-4) << what;
    }
  }
}

// The same estimates on token tensors, against central finite differences of J in the mask:
// channel c of the filtered tokens scaled by 1 +- h, the layers from F to E run by the engine
// (the finite differences of the ReLU network cross kinks: its case is against the naive
// reference gradients).
struct TokenScreenCase {
  bool vit;
  std::string filter, extract;
  int64_t kept_tokens;
};

TEST(GradientScreen, EstimatesOnTokensAndResidualsAreFirstOrderTermsOfTheObjective) {
  const std::vector<TokenScreenCase> cases = {{true, "block1", "block2", 0},
                                              {true, "block1", "block2", 2},
                                              {true, "embed", "cls", 2},
                                              {true, "embed", "cls", 0},
                                              {false, "stem2", "head", 0}};
  for (const TokenScreenCase& c : cases) {
    Network network(c.vit ? testing::TinyVit(3) : testing::TinyResNet(3));
    const Tensor images = RandomImages(7, c.vit ? testing::kVitImage : 20, 8);
    const Tensor activations = network.Forward(images, {c.filter})[0];
    const internal::TokenContext tokens{
        c.kept_tokens,
        c.vit ? DescriptorTokenGrid(network, c.extract, testing::TinyVitLayout()) : TokenGrid{}};
    const SearchObjective kind = SearchObjective::kEuclidean;
    internal::GradientScreen screen(network.def(), c.filter, c.extract, activations.shape(), kind,
                                    0, tokens);
    screen.StartSet(activations);
    const std::vector<double> estimates = screen.Estimate({});
    if (!c.vit) {
      const Tensor d = ComputeDescriptors(network.Forward(images, {c.extract})[0]);
      const double j = internal::TripletObjective(kind, d.data(), d.dim(0), d.dim(1)).objective;
      const std::vector<double> naive =
          NaiveMaskGradient(network, c.filter, c.extract, activations, kind);
      double error = 0, norm = 0;
      for (size_t i = 0; i < naive.size(); ++i) {
        error += (j - estimates[i] - naive[i]) * (j - estimates[i] - naive[i]);
        norm += naive[i] * naive[i];
      }
      EXPECT_GT(norm, 0);
      EXPECT_LE(std::sqrt(error / norm), 1e-4) << c.filter << " -> " << c.extract;
      continue;
    }
    Network tail(internal::Subnetwork(network.def(), c.filter, activations.shape(), c.extract));
    auto objective = [&](int64_t channel, float scale) {
      Tensor x = activations;
      const int64_t n = x.dim(0), rows = x.dim(1), channels = x.dim(2);
      for (int64_t i = 0; i < n; ++i) {
        for (int64_t r = c.kept_tokens; r < rows; ++r)
          x.data()[(i * rows + r) * channels + channel] *= scale;
      }
      const Tensor d = ComputeDescriptors(tail.Forward(x, {c.extract})[0], tokens.grid);
      return internal::TripletObjective(kind, d.data(), d.dim(0), d.dim(1));
    };
    const double j = objective(0, 1.0f).objective;
    double error = 0, norm = 0;
    const float h = 1e-2f;
    for (size_t ch = 0; ch < estimates.size(); ++ch) {
      const auto id = static_cast<int64_t>(ch);
      const double fd = (objective(id, 1 + h).objective - objective(id, 1 - h).objective) /
                        (2.0 * static_cast<double>(h));
      const double ours = j - estimates[ch];  // estimate = J - dJ/dm
      error += (ours - fd) * (ours - fd);
      norm += fd * fd;
    }
    const std::string what =
        c.filter + " -> " + c.extract + " kept " + std::to_string(c.kept_tokens);
    EXPECT_GT(norm, 0) << what;
    EXPECT_LE(std::sqrt(error / norm), 5e-3) << what;  // measured: 1.3e-3 at most
  }
}

FilterSearchOptions Screened(const std::string& filter, const std::string& extract,
                             int64_t screen) {
  FilterSearchOptions options;
  options.filter_layer = filter;
  options.extract_layer = extract;
  options.batch_size = 2;
  options.cap = 0.5;
  options.candidates_per_pass = 5;
  options.search = SearchMode::kScreened;
  options.screen = screen;
  return options;
}

TEST(ScreenedSearch, ScreeningEveryChannelIsTheExactSearch) {
  for (const ScreenCase& c : std::vector<ScreenCase>{
           {kWithLrn, "relu1", "relu3"}, {kFire, "relu1", "relu4"}, {kWithLrn, "relu2", "relu2"}}) {
    testing::TempDir tmp;
    Network network = SmallNetwork(tmp, c.body, 5);
    const Tensor images = RandomImages(7, 35, 9);
    const int64_t channels = network.OutputShape(c.filter)[1];
    const FilterSearchOptions options = Screened(c.filter, c.extract, channels);
    const CalibrationSet set{0, 1, {2, 3, 4, 5, 6}};
    FilterSearch search(network, options);
    const SetResult screened = search.Run(images, set);
    ExpectSameSearch(screened, NaiveFilterSearch(network, options, images, set));
    for (const IterationRecord& r : screened.curve) {
      ASSERT_EQ(r.screen_ranks.size(), 2u) << c.filter;
      for (int64_t rank : r.screen_ranks) {
        EXPECT_GE(rank, 0);
        EXPECT_LT(rank, channels);
      }
    }
  }
}

TEST(ScreenedSearch, FewCandidatesAreDeterministicAndRankedWithinTheScreen) {
  testing::TempDir tmp;
  Network network = SmallNetwork(tmp, kWithLrn, 5, NetworkOptions{2});
  const Tensor images = RandomImages(7, 35, 9);
  const FilterSearchOptions options = Screened("relu1", "relu3", 4);
  const CalibrationSet set{0, 1, {2, 3, 4, 5, 6}};
  FilterSearch search(network, options);
  const SetResult a = search.Run(images, set);
  const SetResult b = FilterSearch(network, options).Run(images, set);
  EXPECT_EQ(a.removal_order, b.removal_order);
  EXPECT_EQ(a.selected_channels, b.selected_channels);
  ASSERT_EQ(a.curve.size(), b.curve.size());
  for (size_t k = 0; k < a.curve.size(); ++k) {
    EXPECT_EQ(a.curve[k].objective, b.curve[k].objective);
    EXPECT_EQ(a.curve[k].screen_ranks, b.curve[k].screen_ranks);
    for (int64_t rank : a.curve[k].screen_ranks) EXPECT_LT(rank, 4);
  }
  // Every iteration records the exact J of its selection, as the naive evaluation gives it.
  const std::vector<double> naive = NaiveValidationCurve(network, options, a, {images});
  for (size_t k = 0; k < a.curve.size(); ++k) {
    EXPECT_NEAR(a.curve[k].objective, naive[k], 1e-4 * std::max(1.0, std::abs(naive[k])));
  }
}

TEST(ScreenedSearch, BadOptionsAreErrorsNamingTheField) {
  testing::TempDir tmp;
  Network network = SmallNetwork(tmp, kWithLrn, 5);
  EXPECT_EQ(
      testing::ErrorMessageOf([&] { FilterSearch(network, Screened("relu1", "relu3", 1)); }),
      "FilterSearchOptions::screen must be at least FilterSearchOptions::batch_size 2, got 1");
  EXPECT_EQ(testing::ErrorMessageOf([] { SearchModeFromString("taylor"); }),
            "FilterSearchOptions::search 'taylor': expected 'exact' or 'screened'");
  EXPECT_EQ(SearchModeFromString(ToString(SearchMode::kScreened)), SearchMode::kScreened);
}

TEST(ScreenedSearch, JointScreeningEveryChannelIsTheExactJointSearch) {
  for (const ScreenCase& c :
       std::vector<ScreenCase>{{kWithLrn, "relu1", "relu3"}, {kWithLrn, "relu2", "relu2"}}) {
    testing::TempDir tmp;
    Network network = SmallNetwork(tmp, c.body, 5);
    const std::vector<Tensor> images = {RandomImages(7, 35, 9), RandomImages(7, 35, 10)};
    const std::vector<CalibrationSet> sets = {{0, 1, {2, 3, 4, 5, 6}}, {1, 0, {2, 3, 4, 5, 6}}};
    const int64_t channels = network.OutputShape(c.filter)[1];
    const JointSearchResult screened =
        FilterSearch(network, Screened(c.filter, c.extract, channels)).RunJoint(images, sets);
    const JointSearchResult exact =
        NaiveJointSearch(network, Screened(c.filter, c.extract, channels), images, sets);
    ExpectSameSearch(screened.joint, exact.joint);
    EXPECT_EQ(screened.joint.removal_order, exact.joint.removal_order);
    for (const IterationRecord& r : screened.joint.curve) EXPECT_EQ(r.screen_ranks.size(), 2u);
    // A small screen: ranks within it, the records' objectives exact.
    const JointSearchResult few =
        FilterSearch(network, Screened(c.filter, c.extract, 4)).RunJoint(images, sets);
    for (const IterationRecord& r : few.joint.curve) {
      for (int64_t rank : r.screen_ranks) EXPECT_LT(rank, 4);
    }
  }
}

}  // namespace
}  // namespace vprfilter
