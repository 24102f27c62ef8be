// The fast search selects what the naive one (the whole network for every candidate) selects, with
// the same objective values (method.md section 4, "Exactness"), for every evaluation strategy.

#include "vprfilter/calibration/filter_search.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>

#include "search_test_networks.h"
#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/random_weights.h"
#include "vprfilter/preprocessing/image_folder.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {
namespace {

using testing::ExpectSameSearch;
using testing::kFire;
using testing::kWithLrn;
using testing::RandomImages;
using testing::SmallNetwork;

struct Case {
  const char* body;
  std::string filter, extract, strategy;
};

class FilterSearchExactness : public ::testing::TestWithParam<Case> {};

FilterSearchOptions Options(const Case& c, int64_t batch) {
  FilterSearchOptions options;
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
        FilterSearchOptions options = Options(c, batch);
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
    FilterSearchOptions options = Options(c, 2);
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
    FilterSearchOptions options = Options(c, 3);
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
  FilterSearchOptions options{"relu1", "relu3", 4, 0.5, ScoreMode::kTrue, 32};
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
    FilterSearch search(network, FilterSearchOptions{f, e, b, cap, ScoreMode::kTrue, 8});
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
  FilterSearchOptions options{"fire3/concat", "fire5/concat", 2, 2.0 / 128, ScoreMode::kTrue, 16};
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
    FilterSearchOptions options;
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
