// The fast search selects what the naive one (the whole network for every candidate) selects, with
// the same objective values (method.md section 4, "Exactness"), for every evaluation strategy.

#include "vprfilter/calibration/filter_search.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/random_weights.h"
#include "vprfilter/preprocessing/image_folder.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {
namespace {

constexpr const char* kHeader = R"(name: "small"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 35
input_dim: 35
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 24 kernel_size: 3 stride: 1 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
)";

// relu1 -> pool -> LRN -> conv (the HybridNet relu2 -> relu5 structure, small).
constexpr const char* kWithLrn = R"(
layer { name: "pool1" type: "Pooling" bottom: "conv1" top: "pool1"
        pooling_param { pool: MAX kernel_size: 3 stride: 2 } }
layer { name: "norm1" type: "LRN" bottom: "pool1" top: "norm1"
        lrn_param { local_size: 5 alpha: 0.5 beta: 0.75 k: 1 } }
layer { name: "conv2" type: "Convolution" bottom: "norm1" top: "conv2"
        convolution_param { num_output: 20 kernel_size: 3 pad: 1 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
layer { name: "conv3" type: "Convolution" bottom: "conv2" top: "conv3"
        convolution_param { num_output: 16 kernel_size: 3 pad: 1 group: 2 } }
layer { name: "relu3" type: "ReLU" bottom: "conv3" top: "conv3" }
layer { name: "fc4" type: "InnerProduct" bottom: "conv3" top: "fc4"
        inner_product_param { num_output: 30 } }
layer { name: "relu4" type: "ReLU" bottom: "fc4" top: "fc4" }
)";

// relu1 -> grouped strided conv directly (no chain), and a fire-like concat later.
constexpr const char* kFire = R"(
layer { name: "conv2" type: "Convolution" bottom: "conv1" top: "conv2"
        convolution_param { num_output: 12 kernel_size: 3 stride: 2 group: 4 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
layer { name: "e1" type: "Convolution" bottom: "conv2" top: "e1"
        convolution_param { num_output: 8 kernel_size: 1 } }
layer { name: "relu_e1" type: "ReLU" bottom: "e1" top: "e1" }
layer { name: "e3" type: "Convolution" bottom: "conv2" top: "e3"
        convolution_param { num_output: 8 kernel_size: 3 pad: 1 } }
layer { name: "relu_e3" type: "ReLU" bottom: "e3" top: "e3" }
layer { name: "concat" type: "Concat" bottom: "e1" bottom: "e3" top: "concat" }
layer { name: "conv4" type: "Convolution" bottom: "concat" top: "conv4"
        convolution_param { num_output: 10 kernel_size: 3 } }
layer { name: "relu4" type: "ReLU" bottom: "conv4" top: "conv4" }
)";

Network SmallNetwork(const testing::TempDir& tmp, const std::string& body, uint64_t seed,
                     NetworkOptions options = {}) {
  const std::string path = (tmp / "small.prototxt").string();
  std::ofstream(path) << kHeader << body;
  NetworkDef def = ImportCaffePrototxt(path);
  FillRandomWeights(def, seed);
  return Network(std::move(def), options);
}

Tensor RandomImages(int64_t n, int64_t size, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Tensor t({n, 3, size, size});
  for (float& v : t.values()) v = u(rng);
  return t;
}

void ExpectSameSearch(const SetResult& fast, const SetResult& naive) {
  auto close = [](double a, double b) {
    return std::abs(a - b) <= 1e-4 * std::max({1.0, std::abs(a), std::abs(b)});
  };
  EXPECT_TRUE(close(fast.objective_unfiltered, naive.objective_unfiltered))
      << fast.objective_unfiltered << " vs " << naive.objective_unfiltered;
  ASSERT_EQ(fast.curve.size(), naive.curve.size());
  for (size_t k = 0; k < fast.curve.size(); ++k) {
    EXPECT_TRUE(close(fast.curve[k].objective, naive.curve[k].objective)) << "iteration " << k;
    EXPECT_TRUE(close(fast.curve[k].best_single, naive.curve[k].best_single)) << "iteration " << k;
    EXPECT_TRUE(close(fast.curve[k].positive_distance, naive.curve[k].positive_distance));
    EXPECT_TRUE(close(fast.curve[k].negative_distance, naive.curve[k].negative_distance));
    EXPECT_EQ(fast.curve[k].num_removed, naive.curve[k].num_removed);
  }
  // The selection: the same, unless the best scores of two iterations are a near tie (then either
  // iteration is acceptable, and the shorter selection is a prefix of the longer).
  if (fast.best_iteration != naive.best_iteration) {
    const auto& a = naive.curve[fast.best_iteration];
    const auto& b = naive.curve[naive.best_iteration];
    EXPECT_TRUE(close(a.objective, b.objective) || close(a.best_single, b.best_single))
        << "best iterations " << fast.best_iteration << " and " << naive.best_iteration
        << " are not a near tie";
    const auto& shorter = fast.selected_channels.size() < naive.selected_channels.size()
                              ? fast.selected_channels
                              : naive.selected_channels;
    const auto& longer =
        &shorter == &fast.selected_channels ? naive.selected_channels : fast.selected_channels;
    EXPECT_TRUE(std::equal(shorter.begin(), shorter.end(), longer.begin()));
  } else {
    EXPECT_EQ(fast.selected_channels, naive.selected_channels);
  }
}

struct Case {
  const char* body;
  std::string filter, extract, strategy;
};

class FilterSearchExactness : public ::testing::TestWithParam<Case> {};

SearchOptions Options(const Case& c, int64_t batch) {
  SearchOptions options;
  options.filter_layer = c.filter;
  options.extract_layer = c.extract;
  options.batch_size = batch;
  options.cap = 0.5;
  options.candidates_per_pass = 5;  // several passes, and a padded last one
  return options;
}

TEST_P(FilterSearchExactness, FastEqualsNaive) {
  const Case& c = GetParam();
  testing::TempDir tmp;
  Network network = SmallNetwork(tmp, c.body, 11);
  const Tensor images = RandomImages(7, 35, 5);
  const CalibrationSet set{0, 1, {2, 3, 4, 5, 6}};
  for (SearchObjective objective : {SearchObjective::kEuclidean, SearchObjective::kCosine}) {
    for (int64_t batch : {1, 3}) {
      for (ScoreMode score : {ScoreMode::kTrue, ScoreMode::kReference}) {
        SearchOptions options = Options(c, batch);
        options.score = score;
        options.objective = objective;
        FilterSearch search(network, options);
        EXPECT_EQ(SearchStrategyName(search.strategy()), c.strategy);
        const SetResult fast = search.Run(images, set);
        const SetResult naive = NaiveFilterSearch(network, options, images, set);
        SCOPED_TRACE(std::string(ToString(objective)) + ", batch " + std::to_string(batch) +
                     ", score " + (score == ScoreMode::kTrue ? "true" : "reference"));
        ExpectSameSearch(fast, naive);
        EXPECT_EQ(fast.set.negatives, set.negatives);
        EXPECT_EQ(fast.removal_order.size(), fast.curve.back().num_removed);
      }
    }
  }
}

// Aggregate joint: the fast joint search equals the naive one (the sum of naive per-set
// objectives), and its records add up: the joint curve is the sum of the per-set curves.
TEST_P(FilterSearchExactness, JointFastEqualsNaive) {
  const Case& c = GetParam();
  testing::TempDir tmp;
  Network network = SmallNetwork(tmp, c.body, 11);
  const std::vector<Tensor> images = {RandomImages(7, 35, 5), RandomImages(7, 35, 6),
                                      RandomImages(7, 35, 7)};
  const std::vector<CalibrationSet> sets = {
      {0, 1, {2, 3, 4, 5, 6}}, {7, 8, {9, 10, 11, 12, 13}}, {14, 15, {16, 17, 18, 19, 20}}};
  for (SearchObjective objective : {SearchObjective::kEuclidean, SearchObjective::kCosine}) {
    SearchOptions options = Options(c, 2);
    options.objective = objective;
    FilterSearch search(network, options);
    const JointSearchResult fast = search.RunJoint(images, sets);
    const JointSearchResult naive = NaiveJointSearch(network, options, images, sets);
    SCOPED_TRACE(ToString(objective));
    ExpectSameSearch(fast.joint, naive.joint);
    ASSERT_EQ(fast.sets.size(), 3u);
    for (size_t i = 0; i < 3; ++i) {
      SCOPED_TRACE("set " + std::to_string(i));
      EXPECT_EQ(fast.sets[i].set.query, sets[i].query);
      EXPECT_EQ(fast.sets[i].selected_channels, fast.joint.selected_channels);
      if (fast.joint.removal_order == naive.joint.removal_order) {
        ExpectSameSearch(fast.sets[i], naive.sets[i]);
      }
    }
    double unfiltered = 0;
    for (const SetResult& r : fast.sets) unfiltered += r.objective_unfiltered;
    EXPECT_NEAR(fast.joint.objective_unfiltered, unfiltered, 1e-9 * std::abs(unfiltered));
    for (size_t k = 0; k < fast.joint.curve.size(); ++k) {
      double sum = 0, best_single_bound = 0;
      for (const SetResult& r : fast.sets) {
        sum += r.curve[k].objective;
        best_single_bound += r.curve[k].best_single;
      }
      EXPECT_NEAR(fast.joint.curve[k].objective, sum, 1e-9 * std::max(1.0, std::abs(sum)));
      // max_j sum_i s_ij <= sum_i max_j s_ij.
      EXPECT_LE(fast.joint.curve[k].best_single, best_single_bound + 1e-9);
    }
  }
}

// Cut validated: the fast validation (one F -> E pass for several sets' images) equals the naive
// one (the whole network per set and prefix).
TEST_P(FilterSearchExactness, ValidationFastEqualsNaive) {
  const Case& c = GetParam();
  testing::TempDir tmp;
  Network network = SmallNetwork(tmp, c.body, 11);
  const Tensor own = RandomImages(7, 35, 5);
  const std::vector<Tensor> others = {RandomImages(7, 35, 6), RandomImages(7, 35, 7),
                                      RandomImages(7, 35, 8)};
  for (SearchObjective objective : {SearchObjective::kEuclidean, SearchObjective::kCosine}) {
    SearchOptions options = Options(c, 3);
    options.objective = objective;
    options.candidates_per_pass = 2;  // two passes for the three other sets
    FilterSearch search(network, options);
    const SetResult result = search.Run(own, {0, 1, {2, 3, 4, 5, 6}});
    std::vector<Tensor> activations;
    std::vector<const Tensor*> pointers;
    for (const Tensor& images : others) activations.push_back(search.FilterActivations(images));
    for (const Tensor& a : activations) pointers.push_back(&a);
    const std::vector<double> fast = search.ValidationCurve(result, pointers);
    const std::vector<double> naive = NaiveValidationCurve(network, options, result, others);
    SCOPED_TRACE(ToString(objective));
    ASSERT_EQ(fast.size(), result.curve.size());
    ASSERT_EQ(naive.size(), fast.size());
    for (size_t k = 0; k < fast.size(); ++k) {
      EXPECT_NEAR(fast[k], naive[k], 1e-4 * std::max(1.0, std::abs(naive[k]))) << "iteration " << k;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    Strategies, FilterSearchExactness,
    ::testing::Values(Case{kWithLrn, "relu1", "relu3", "incremental"},  // chain pool + LRN
                      Case{kWithLrn, "relu1", "relu4", "incremental"},  // fully connected E
                      Case{kWithLrn, "relu2", "relu3", "incremental"},  // grouped C1, no chain
                      Case{kWithLrn, "norm1", "relu3", "incremental"},  // LRN output as F
                      Case{kWithLrn, "relu3", "relu3", "same-layer"},
                      Case{kWithLrn, "relu4", "relu4", "same-layer"},  // fully connected F = E
                      Case{kFire, "relu1", "relu4", "incremental"},    // grouped strided C1
                      Case{kFire, "relu2", "relu4", "tail"},           // F read by two layers
                      Case{kFire, "relu2", "concat", "tail"}));

TEST(FilterSearch, GreedyRecordsAndSelection) {
  testing::TempDir tmp;
  Network network = SmallNetwork(tmp, kWithLrn, 3);
  SearchOptions options{"relu1", "relu3", 4, 0.5, ScoreMode::kTrue, 32};
  FilterSearch search(network, options);
  EXPECT_EQ(search.channels(), 24);
  EXPECT_EQ(search.iterations(), 3);  // floor(0.5 * 24) = 12 maps, 4 per iteration
  int64_t calls = 0;
  const SetResult r =
      search.Run(RandomImages(7, 35, 9), {3, 4, {5, 6, 7, 8, 9}}, [&](int64_t done, int64_t total) {
        EXPECT_EQ(done, ++calls);
        EXPECT_EQ(total, 3);
      });
  EXPECT_EQ(calls, 3);
  ASSERT_EQ(r.curve.size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(r.curve[k].num_removed, 4 * static_cast<int64_t>(k + 1));
    EXPECT_NEAR(r.curve[k].objective, r.curve[k].negative_distance - r.curve[k].positive_distance,
                1e-9);
  }
  // The selection is the prefix of the removal order up to the best iteration.
  EXPECT_EQ(r.selected_channels.size(), static_cast<size_t>(4 * (r.best_iteration + 1)));
  double best = -1e300;
  for (const auto& rec : r.curve) best = std::max(best, rec.objective);
  EXPECT_EQ(r.curve[r.best_iteration].objective, best);
  std::vector<int64_t> sorted = r.selected_channels;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(std::unique(sorted.begin(), sorted.end()), sorted.end());
}

TEST(FilterSearch, BadOptionsAreErrors) {
  testing::TempDir tmp;
  Network network = SmallNetwork(tmp, kWithLrn, 3);
  auto make = [&](const std::string& f, const std::string& e, int64_t b, double cap) {
    FilterSearch search(network, SearchOptions{f, e, b, cap, ScoreMode::kTrue, 8});
  };
  EXPECT_THROW(make("nope", "relu3", 4, 0.5), Error);
  EXPECT_THROW(make("relu1", "nope", 4, 0.5), Error);
  EXPECT_THROW(make("relu3", "relu1", 4, 0.5), Error);  // extraction before filter layer
  EXPECT_THROW(make("relu1", "relu3", 4, 0.1), Error);  // cap 2 < batch size 4
  EXPECT_THROW(make("relu1", "relu3", 0, 0.5), Error);
  try {
    make("relu3", "relu1", 4, 0.5);
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("comes before"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ParseScoreMode("best"), Error);
}

// SqueezeNet fire3/concat -> fire5/concat on real Gardens Point images, with a reduced cap.
TEST(FilterSearch, SqueezeNetFastEqualsNaive) {
  VPRFILTER_REQUIRE_SHARED("models/squeezenet_v1.0/squeezenet_v1.0_dc.caffemodel");
  VPRFILTER_REQUIRE_SHARED("data/GardensPointWalking/day_left");
  const auto shared = testing::SharedDirIfPresent();
  Network network(
      ImportCaffe((shared / "models/squeezenet_v1.0/SqueezeNet_deploy.prototxt").string(),
                  (shared / "models/squeezenet_v1.0/squeezenet_v1.0_dc.caffemodel").string()));
  const auto night = ListImages((shared / "data/GardensPointWalking/night_right").string());
  const auto day = ListImages((shared / "data/GardensPointWalking/day_left").string());
  PreprocessOptions p;
  p.width = p.height = 227;
  p.mean = {104, 117, 123};
  const Tensor images =
      LoadBatch({night[20], day[20], day[30], day[70], day[110], day[150], day[190]}, p);
  // One iteration of two maps: the naive side runs the network 129 times.
  SearchOptions options{"fire3/concat", "fire5/concat", 2, 2.0 / 128, ScoreMode::kTrue, 16};
  FilterSearch search(network, options);
  EXPECT_EQ(search.strategy(), SearchStrategy::kIncremental);
  const CalibrationSet set{20, 20, {30, 70, 110, 150, 190}};
  ExpectSameSearch(search.Run(images, set), NaiveFilterSearch(network, options, images, set));
}

// The network's thread count applies to the search's own work only (its evaluators run oneDNN
// primitives of their own): the caller's OpenMP setting is the same afterwards.
TEST(FilterSearchThreads, LeaveTheCallersSettingAlone) {
  const int before = omp_get_max_threads();
  omp_set_num_threads(3);
  testing::TempDir tmp;
  Network network = SmallNetwork(tmp, kWithLrn, 11, NetworkOptions{1});
  const Tensor images = RandomImages(7, 35, 5);
  for (const char* filter : {"relu1", "relu3"}) {  // incremental, same-layer
    SearchOptions options;
    options.filter_layer = filter;
    options.extract_layer = "relu3";
    options.batch_size = 2;
    FilterSearch search(network, options);
    EXPECT_EQ(omp_get_max_threads(), 3) << filter;
    search.Run(images, CalibrationSet{0, 1, {2, 3, 4, 5, 6}});
    EXPECT_EQ(omp_get_max_threads(), 3) << filter;
  }
  omp_set_num_threads(before);
}

}  // namespace
}  // namespace vprfilter
