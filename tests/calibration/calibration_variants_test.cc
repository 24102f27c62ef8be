// The calibration variants of issue 9 item 6 on cases computed by hand: the cosine objective
// (zero descriptors included) in every evaluator, joint against vote on an additive objective,
// the validated cut, and the modes' names.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <numeric>

#include "calibration/candidate_evaluators.h"
#include "calibration/greedy_search.h"
#include "calibration/joint_search.h"
#include "test_support.h"
#include "vprfilter/calibration/aggregation.h"
#include "vprfilter/calibration/calibration_run.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/core/error.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/random_weights.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

const double kSqrt2 = std::sqrt(2.0);

// --- the cosine objective ----------------------------------------------------------------------

TEST(CosineObjective, DistancesOfNormalisedDescriptors) {
  // q, r, n1, n2, n3 (2 values each): q and r point the same way at different lengths, n1 is
  // orthogonal to r, n2 at 45 degrees, n3 is the zero descriptor.
  const std::vector<float> d = {1, 0, 3, 0, 0, 2, 1, 1, 0, 0};
  const auto cosine = internal::TripletObjective(SearchObjective::kCosine, d.data(), 5, 2);
  EXPECT_NEAR(cosine.positive, 0.0, 1e-12);
  const double at45 = std::sqrt(2.0 - kSqrt2);  // ||u(r) - u(n2)|| = sqrt(2 - 2 cos 45)
  EXPECT_NEAR(cosine.negative, (kSqrt2 + at45 + kSqrt2) / 3, 1e-12);
  EXPECT_NEAR(cosine.objective, cosine.negative - cosine.positive, 1e-15);
  // The paper's Euclidean objective on the same rows.
  const auto euclidean = internal::TripletObjective(SearchObjective::kEuclidean, d.data(), 5, 2);
  EXPECT_NEAR(euclidean.positive, 2.0, 1e-12);
  EXPECT_NEAR(euclidean.negative, (std::sqrt(13.0) + std::sqrt(5.0) + 3.0) / 3, 1e-12);
}

TEST(CosineObjective, ZeroDescriptorsAreAtSqrt2FromEverything) {
  EXPECT_DOUBLE_EQ(internal::CosineTripletDistance(0, 4, 0), kSqrt2);
  EXPECT_DOUBLE_EQ(internal::CosineTripletDistance(4, 0, 0), kSqrt2);
  EXPECT_DOUBLE_EQ(internal::CosineTripletDistance(0, 0, 0), kSqrt2);  // two zeros, too
  EXPECT_DOUBLE_EQ(internal::CosineTripletDistance(4, 4, 4), 0.0);
  // Rounding that makes cos slightly above 1 gives 0, not NaN.
  EXPECT_EQ(internal::CosineTripletDistance(1, 1, 1 + 1e-15), 0.0);
}

// A network whose maps are known: input 3 x 4 x 4, conv1 1x1 with relu1 = (relu x0, relu x1,
// relu x2, relu -x0), then conv2 1x1 identity with relu2. Constant images give constant maps.
Network HandNetwork(const testing::TempDir& tmp) {
  const std::string path = (tmp / "hand.prototxt").string();
  std::ofstream(path) << R"(name: "hand"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 4
input_dim: 4
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 4 kernel_size: 1 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
layer { name: "conv2" type: "Convolution" bottom: "conv1" top: "conv2"
        convolution_param { num_output: 4 kernel_size: 1 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
)";
  NetworkDef def = ImportCaffePrototxt(path);
  FillRandomWeights(def, 1);  // creates the blobs; every value is set below
  for (LayerDef& layer : def.layers) {
    if (layer.type != LayerType::kConvolution) continue;
    for (float& v : layer.blobs.at(0).values()) v = 0;
    for (float& v : layer.blobs.at(1).values()) v = 0;
    float* w = layer.blobs.at(0).data();  // (4 out, in, 1, 1)
    const int64_t in = layer.blobs.at(0).dim(1);
    for (int64_t o = 0; o < std::min<int64_t>(in, 3); ++o) w[o * in + o] = 1;
    if (in == 3) {
      w[3 * in + 0] = -1;
    } else {
      w[3 * in + 3] = 1;
    }
  }
  return Network(std::move(def));
}

// q, r, n1, n2 of constant colours: relu1 = q (1,0,0,0), r (1,1,0,0), n1 (0,0,1,1), n2 (0,0,0,1).
Tensor HandImages() {
  const std::vector<std::vector<float>> colours = {
      {1, -1, -1}, {1, 1, -1}, {-1, 0, 1}, {-1, -1, -1}};
  Tensor t({4, 3, 4, 4});
  for (int64_t i = 0; i < 4; ++i) {
    for (int64_t c = 0; c < 3; ++c) {
      std::fill_n(t.data() + (i * 3 + c) * 16, 16, colours[i][c]);
    }
  }
  return t;
}

// J under removing {j} for j = 0..3, by hand: {0} makes q zero (d(q, r) = sqrt 2, all negatives
// orthogonal to r: J = 0); {1} makes q = r (J = sqrt 2); {2} changes nothing that matters; {3}
// makes n2 zero (still sqrt 2 from r).
std::vector<double> HandCandidateObjectives() {
  const double unfiltered = kSqrt2 - std::sqrt(2.0 - kSqrt2);  // cos(q, r) = 1 / sqrt 2
  return {0.0, kSqrt2, unfiltered, unfiltered};
}

TEST(CosineObjective, EveryEvaluatorHandlesZeroDescriptors) {
  testing::TempDir tmp;
  Network network = HandNetwork(tmp);
  const Tensor images = HandImages();
  const std::vector<int64_t> all = {0, 1, 2, 3};
  auto check = [&](internal::CandidateEvaluator& evaluator, const std::string& name) {
    SCOPED_TRACE(name);
    evaluator.SetBase({});
    std::vector<double> scores;
    evaluator.Evaluate(all, scores);
    const std::vector<double> expected = HandCandidateObjectives();
    ASSERT_EQ(scores.size(), 4u);
    for (size_t j = 0; j < 4; ++j) EXPECT_NEAR(scores[j], expected[j], 1e-6) << "channel " << j;
    // q and r both zero: every distance is sqrt 2.
    const internal::ObjectiveTerms both = evaluator.EvaluateSelection({0, 1});
    EXPECT_NEAR(both.positive, kSqrt2, 1e-6);
    EXPECT_NEAR(both.negative, kSqrt2, 1e-6);
    EXPECT_NEAR(both.objective, 0.0, 1e-6);
    // From a base with channel 0 removed, removing 1 as well (the candidate path).
    evaluator.SetBase({0});
    evaluator.Evaluate({1}, scores);
    EXPECT_NEAR(scores[0], 0.0, 1e-6);
  };
  for (const char* extract : {"relu1", "relu2"}) {
    internal::SetContext context{&network, "relu1", extract, images, SearchObjective::kCosine};
    check(*internal::MakeNaiveEvaluator(context), std::string("naive, E = ") + extract);
  }
  internal::SetContext same{&network, "relu1", "relu1", images, SearchObjective::kCosine};
  check(*internal::MakeSameLayerEvaluator(same), "same-layer");
  std::string reason;
  auto incremental = internal::MakeIncrementalEvaluator(network.def(), "relu1", "relu2", 2,
                                                        SearchObjective::kCosine, {}, reason);
  ASSERT_TRUE(incremental) << reason;
  incremental->StartSet(network.Forward(images, {"relu1"})[0]);
  check(*incremental, "incremental");
  auto tail =
      internal::MakeTailEvaluator(network.def(), "relu1", "relu2", 3, SearchObjective::kCosine, {});
  tail->StartSet(network.Forward(images, {"relu1"})[0]);
  check(*tail, "tail");
}

// --- joint against vote ------------------------------------------------------------------------

// J(R) = sum of w[c] over c in R: the greedy choice is the largest remaining weight.
class AdditiveEvaluator : public internal::CandidateEvaluator {
 public:
  explicit AdditiveEvaluator(std::vector<double> weights) : weights_(std::move(weights)) {}
  void SetBase(const std::vector<int64_t>& removed) override { base_ = removed; }
  void Evaluate(const std::vector<int64_t>& candidates, std::vector<double>& scores) override {
    scores.clear();
    for (int64_t j : candidates) scores.push_back(Sum(base_) + weights_[j]);
  }
  internal::ObjectiveTerms EvaluateSelection(const std::vector<int64_t>& removed) override {
    return {Sum(removed), 1.0, 1.0 + Sum(removed)};
  }

 private:
  double Sum(const std::vector<int64_t>& removed) const {
    double sum = 0;
    for (int64_t c : removed) sum += weights_[c];
    return sum;
  }
  std::vector<double> weights_;
  std::vector<int64_t> base_;
};

// Three sets over 4 channels, b = 1, cap 2 maps. Sets A and B gain only from channel 0; set C
// loses a lot from it and gains from 1 and 2. Vote: {0} (2 of 3 votes > 0.66 x 3). Joint: the
// sums are (-10, -1, -1, -3), so it removes channel 1 (the tie with 2 goes to the lower index)
// and stops there: {1}.
TEST(JointAggregation, DiffersFromTheVoteOnASumOfObjectives) {
  const std::vector<std::vector<double>> weights = {
      {5, -1, -1, -1}, {5, -1, -1, -1}, {-20, 1, 1, -1}};
  FilterSearchOptions options;
  options.filter_layer = "F";
  options.batch_size = 1;
  options.cap = 0.5;

  std::vector<SetResult> per_set;
  for (const auto& w : weights) {
    AdditiveEvaluator evaluator(w);
    per_set.push_back(internal::GreedySearch(evaluator, 4, options));
  }
  EXPECT_THAT(per_set[0].selected_channels, ElementsAre(0));
  EXPECT_THAT(per_set[1].selected_channels, ElementsAre(0));
  EXPECT_THAT(per_set[2].selected_channels, ElementsAre(1, 2));
  EXPECT_THAT(ChannelsAboveVote(CountVotes(per_set, 4), 3), ElementsAre(0));

  std::vector<AdditiveEvaluator> evaluators;
  for (const auto& w : weights) evaluators.emplace_back(w);
  const std::vector<CalibrationSet> sets = {{1, 1, {5}}, {2, 2, {6}}, {3, 3, {7}}};
  const JointSearchResult joint = internal::JointGreedySearch(
      [&](size_t i) -> internal::CandidateEvaluator& { return evaluators[i]; }, 4, options, sets,
      {});
  EXPECT_THAT(joint.joint.selected_channels, ElementsAre(1));
  EXPECT_THAT(joint.joint.removal_order, ElementsAre(1, 2));
  EXPECT_EQ(joint.joint.best_iteration, 0);
  ASSERT_EQ(joint.joint.curve.size(), 2u);
  EXPECT_DOUBLE_EQ(joint.joint.curve[0].objective, -1);
  EXPECT_DOUBLE_EQ(joint.joint.curve[1].objective, -2);
  EXPECT_DOUBLE_EQ(joint.joint.curve[0].best_single, -1);  // max_j of the summed s_j
  EXPECT_DOUBLE_EQ(joint.joint.objective_unfiltered, 0);
  // Per set, along the joint order: J_i({1}), J_i({1, 2}), and the set's own best single value.
  ASSERT_EQ(joint.sets.size(), 3u);
  EXPECT_EQ(joint.sets[2].set.query, 3);
  EXPECT_DOUBLE_EQ(joint.sets[0].curve[0].objective, -1);
  EXPECT_DOUBLE_EQ(joint.sets[0].curve[1].objective, -2);
  EXPECT_DOUBLE_EQ(joint.sets[0].curve[0].best_single, 5);
  EXPECT_DOUBLE_EQ(joint.sets[2].curve[1].objective, 2);
  EXPECT_DOUBLE_EQ(joint.sets[2].curve[1].best_single, 2);  // {1} + 2
  EXPECT_DOUBLE_EQ(joint.sets[0].curve[0].positive_distance, 1);
  for (const SetResult& r : joint.sets) {
    EXPECT_THAT(r.selected_channels, ElementsAre(1));
    EXPECT_EQ(r.best_iteration, 0);
  }
  // The reference score: max_j sum_i s_ij, the same choice here.
  options.score = ScoreMode::kReference;
  const JointSearchResult reference = internal::JointGreedySearch(
      [&](size_t i) -> internal::CandidateEvaluator& { return evaluators[i]; }, 4, options, sets,
      {});
  EXPECT_THAT(reference.joint.selected_channels, ElementsAre(1));
}

// An interrupted joint search continued from its checkpointed state gives the same result.
TEST(JointAggregation, ResumesFromItsState) {
  const std::vector<std::vector<double>> weights = {{3, 1, -2, 0.5, 2, -1},
                                                    {-1, 2, 0.25, 1, 1.5, 0}};
  std::vector<AdditiveEvaluator> evaluators;
  for (const auto& w : weights) evaluators.emplace_back(w);
  auto select = [&](size_t i) -> internal::CandidateEvaluator& { return evaluators[i]; };
  const std::vector<CalibrationSet> sets = {{1, 1, {5}}, {2, 2, {6}}};
  FilterSearchOptions options;
  options.filter_layer = "F";
  options.batch_size = 1;
  options.cap = 0.5;  // 3 iterations
  const JointSearchResult full = internal::JointGreedySearch(select, 6, options, sets, {});
  ASSERT_EQ(full.joint.curve.size(), 3u);

  std::vector<JointSearchResult> states;
  JointSearchHooks hooks;
  hooks.checkpoint = [&](const JointSearchResult& so_far) { states.push_back(so_far); };
  hooks.stop_after = 1;
  const JointSearchResult stopped = internal::JointGreedySearch(select, 6, options, sets, hooks);
  EXPECT_EQ(stopped.joint.curve.size(), 1u);
  ASSERT_EQ(states.size(), 1u);
  hooks = {};
  hooks.resume = &states[0];
  const JointSearchResult resumed = internal::JointGreedySearch(select, 6, options, sets, hooks);
  EXPECT_EQ(resumed.joint.removal_order, full.joint.removal_order);
  EXPECT_EQ(resumed.joint.selected_channels, full.joint.selected_channels);
  EXPECT_EQ(resumed.joint.best_iteration, full.joint.best_iteration);
  for (size_t i = 0; i < 2; ++i) {
    ASSERT_EQ(resumed.sets[i].curve.size(), 3u);
    for (size_t k = 0; k < 3; ++k) {
      EXPECT_EQ(resumed.sets[i].curve[k].objective, full.sets[i].curve[k].objective);
      EXPECT_EQ(resumed.sets[i].curve[k].best_single, full.sets[i].curve[k].best_single);
    }
    EXPECT_EQ(resumed.sets[i].objective_unfiltered, full.sets[i].objective_unfiltered);
  }
}

// --- the validated cut -------------------------------------------------------------------------

TEST(ValidatedCut, KeepsThePrefixWithTheBestMeanOnTheOtherSets) {
  SetResult result;
  result.removal_order = {4, 1, 7, 0, 2, 6};
  result.curve.resize(3);
  for (int64_t k = 0; k < 3; ++k) result.curve[k].num_removed = 2 * (k + 1);
  result.best_iteration = 2;  // the set's own objective rises to the cap
  result.selected_channels = result.removal_order;
  ApplyValidatedCut(result, {0.5, 0.75, 0.75});  // the others peak earlier (first of a tie)
  EXPECT_EQ(result.own_best_iteration, 2);
  EXPECT_EQ(result.best_iteration, 1);
  EXPECT_THAT(result.selected_channels, ElementsAre(4, 1, 7, 0));
  EXPECT_THAT(result.validation, ElementsAre(0.5, 0.75, 0.75));
  EXPECT_THAT(testing::ErrorMessageOf([&] { ApplyValidatedCut(result, {1.0}); }),
              HasSubstr("one value per greedy iteration"));
}

// On the hand network: set A's own objective peaks after removing channel 1 (q = r) and does not
// gain from removing channel 2 next; on set B, whose reference differs from its query by channel
// 2, removing 2 as well is what helps.
TEST(ValidatedCut, ChoosesAnotherIterationThanTheOwnOne) {
  testing::TempDir tmp;
  Network network = HandNetwork(tmp);
  FilterSearchOptions options{
      "relu1", "relu2", 1, 0.5, ScoreMode::kTrue, 4, SearchObjective::kCosine};
  FilterSearch search(network, options);
  const SetResult own = search.Run(HandImages(), {0, 1, {2, 3}});
  // R_1 = {1} (J = sqrt 2), R_2 = {1, 2} (J = sqrt 2 again, 2 and 3 tie): the first is kept.
  EXPECT_THAT(own.removal_order, ElementsAre(1, 2));
  EXPECT_EQ(own.best_iteration, 0);
  // Set B: relu1 = q (0,0,0,1), r (0,0,1,1), n1 (1,0,0,0), n2 (0,1,0,0).
  Tensor b = HandImages();
  const std::vector<std::vector<float>> colours = {
      {-1, -1, -1}, {-1, -1, 1}, {1, -1, -1}, {0, 1, -1}};
  for (int64_t i = 0; i < 4; ++i) {
    for (int64_t c = 0; c < 3; ++c) std::fill_n(b.data() + (i * 3 + c) * 16, 16, colours[i][c]);
  }
  const Tensor activations = search.FilterActivations(b);
  const std::vector<double> validation = search.ValidationCurve(own, {&activations});
  const std::vector<double> naive = NaiveValidationCurve(network, options, own, {b});
  // {1}: d(q, r) = sqrt(2 - sqrt 2) (45 degrees), n1 orthogonal, n2 zero; {1, 2}: q = r.
  ASSERT_EQ(validation.size(), 2u);
  EXPECT_NEAR(validation[0], kSqrt2 - std::sqrt(2.0 - kSqrt2), 1e-6);
  EXPECT_NEAR(validation[1], kSqrt2, 1e-6);
  for (size_t k = 0; k < 2; ++k) EXPECT_NEAR(validation[k], naive[k], 1e-6);
  SetResult cut = own;
  ApplyValidatedCut(cut, validation);
  EXPECT_EQ(cut.own_best_iteration, 0);
  EXPECT_EQ(cut.best_iteration, 1) << validation[0] << " " << validation[1];
  EXPECT_EQ(cut.selected_channels, own.removal_order);
}

// --- names and errors --------------------------------------------------------------------------

TEST(CalibrationModes, NamesRoundTripAndErrorsNameTheField) {
  for (SearchObjective o : {SearchObjective::kEuclidean, SearchObjective::kCosine}) {
    EXPECT_EQ(SearchObjectiveFromString(ToString(o)), o);
  }
  for (AggregationMode a : {AggregationMode::kVote, AggregationMode::kJoint}) {
    EXPECT_EQ(AggregationModeFromString(ToString(a)), a);
  }
  for (CutMode c : {CutMode::kOwn, CutMode::kValidated})
    EXPECT_EQ(CutModeFromString(ToString(c)), c);
  EXPECT_EQ(testing::ErrorMessageOf([] { SearchObjectiveFromString("cos"); }),
            "FilterSearchOptions::objective 'cos': expected 'euclidean' or 'cosine'");
  EXPECT_EQ(testing::ErrorMessageOf([] { AggregationModeFromString("sum"); }),
            "CalibrationRunOptions::aggregate 'sum': expected 'vote' or 'joint'");
  EXPECT_EQ(testing::ErrorMessageOf([] { CutModeFromString("loo"); }),
            "CalibrationRunOptions::cut 'loo': expected 'own' or 'validated'");
}

// The paper's modes add nothing to the recorded options (old filters and checkpoints still
// match); the others add their key.
TEST(CalibrationModes, RecordedOnlyWhenNotTheDefault) {
  nlohmann::json options = {{"vote", 0.66}};
  FilterSearchOptions search;
  RecordCalibrationModes(options, search, AggregationMode::kVote, CutMode::kOwn);
  EXPECT_EQ(options.dump(), R"({"vote":0.66})");
  search.objective = SearchObjective::kCosine;
  RecordCalibrationModes(options, search, AggregationMode::kJoint, CutMode::kOwn);
  EXPECT_EQ(options.dump(), R"({"aggregate":"joint","objective":"cosine","vote":0.66})");
  nlohmann::json cut = nlohmann::json::object();
  RecordCalibrationModes(cut, FilterSearchOptions{}, AggregationMode::kVote, CutMode::kValidated);
  EXPECT_EQ(cut.dump(), R"({"cut":"validated"})");
  nlohmann::json screened = nlohmann::json::object();
  search = FilterSearchOptions{};
  search.search = SearchMode::kScreened;
  search.screen = 12;
  RecordCalibrationModes(screened, search, AggregationMode::kVote, CutMode::kOwn);
  EXPECT_EQ(screened.dump(), R"({"screen":12,"search":"screened"})");
}

}  // namespace
}  // namespace vprfilter
