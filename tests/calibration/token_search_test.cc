// The exact search on token tensors (a tiny ViT) and through residual blocks (a tiny ResNet):
// the fast search selects what the naive one (the whole network per candidate) selects, with the
// same objectives; where the linear first-layer update does not apply it says so and recomputes.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <string>
#include <vector>

#include "search_test_networks.h"
#include "transformer_test_nets.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/core/error.h"
#include "vprfilter/network/network.h"

namespace vprfilter {
namespace {

using testing::ExpectSameSearch;
using ::testing::HasSubstr;
using testing::RandomImages;

struct TokenCase {
  std::string network;  // "vit" | "resnet"
  std::string filter, extract, strategy;
  bool filter_prefix_tokens = true;
  std::string reason;  // in the tail strategy's warning
};

std::string Name(const ::testing::TestParamInfo<TokenCase>& info) {
  std::string name = info.param.network + "_" + info.param.filter + "_" + info.param.extract +
                     (info.param.filter_prefix_tokens ? "" : "_keep_prefix");
  for (char& ch : name) {
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  }
  return name;
}

class TokenSearchExactness : public ::testing::TestWithParam<TokenCase> {
 protected:
  Network MakeNetwork() const {
    return Network(GetParam().network == "vit" ? testing::TinyVit(3) : testing::TinyResNet(3));
  }
  Tensor Images(uint32_t seed) const {
    return RandomImages(7, GetParam().network == "vit" ? testing::kVitImage : 20, seed);
  }
  FilterSearchOptions Options(int64_t batch) const {
    const TokenCase& c = GetParam();
    FilterSearchOptions options;
    options.filter_layer = c.filter;
    options.extract_layer = c.extract;
    options.batch_size = batch;
    options.cap = 0.5;
    options.candidates_per_pass = 5;  // several passes, and a padded last one
    if (c.network == "vit") options.token_layout = testing::TinyVitLayout();
    options.filter_prefix_tokens = c.filter_prefix_tokens;
    return options;
  }
};

TEST_P(TokenSearchExactness, FastEqualsNaive) {
  const TokenCase& c = GetParam();
  Network network = MakeNetwork();
  const Tensor images = Images(5);
  const CalibrationSet set{0, 1, {2, 3, 4, 5, 6}};
  for (SearchObjective objective : {SearchObjective::kEuclidean, SearchObjective::kCosine}) {
    for (int64_t batch : {1, 3}) {
      for (ScoreMode score : {ScoreMode::kTrue, ScoreMode::kReference}) {
        FilterSearchOptions options = Options(batch);
        options.score = score;
        options.objective = objective;
        std::vector<std::string> warnings;
        options.warning = [&](const std::string& m) { warnings.push_back(m); };
        FilterSearch search(network, options);
        EXPECT_EQ(SearchStrategyName(search.strategy()), c.strategy);
        if (c.strategy == "tail") {
          ASSERT_EQ(warnings.size(), 1u);
          EXPECT_THAT(warnings[0], HasSubstr("cannot update the first layer after filter layer '" +
                                             c.filter + "' linearly"));
          EXPECT_THAT(warnings[0], HasSubstr(c.reason));
          EXPECT_THAT(warnings[0], HasSubstr("(strategy tail)"));
        } else {
          EXPECT_TRUE(warnings.empty());
        }
        const SetResult fast = search.Run(images, set);
        const SetResult naive = NaiveFilterSearch(network, options, images, set);
        SCOPED_TRACE(std::string(ToString(objective)) + ", batch " + std::to_string(batch) +
                     ", score " + ScoreModeName(score));
        ExpectSameSearch(fast, naive);
        EXPECT_EQ(fast.removal_order.size(), fast.curve.back().num_removed);
      }
    }
  }
}

// The gradient-screened search with a screen of every channel evaluates every candidate exactly:
// the naive search's result, single and joint, whatever the screen's ranks.
TEST_P(TokenSearchExactness, ScreenedWithEveryChannelEqualsNaive) {
  Network network = MakeNetwork();
  const CalibrationSet set{0, 1, {2, 3, 4, 5, 6}};
  // The cosine objective for the ViT, the Euclidean one for the ResNet (both in the first case).
  for (SearchObjective objective : {SearchObjective::kEuclidean, SearchObjective::kCosine}) {
    if ((objective == SearchObjective::kCosine) != (GetParam().network == "vit") &&
        GetParam().filter != "block1") {
      continue;
    }
    FilterSearchOptions options = Options(2);
    options.objective = objective;
    options.search = SearchMode::kScreened;
    options.screen = FilterSearch(network, options).channels();
    SCOPED_TRACE(ToString(objective));
    FilterSearch search(network, options);
    const Tensor images = Images(5);
    const SetResult screened = search.Run(images, set);
    ExpectSameSearch(screened, NaiveFilterSearch(network, options, images, set));
    for (const IterationRecord& r : screened.curve) {
      EXPECT_EQ(r.screen_ranks.size(), 2u);
      for (int64_t rank : r.screen_ranks) {
        EXPECT_GE(rank, 0);
        EXPECT_LT(rank, options.screen);
      }
    }
  }
  FilterSearchOptions options = Options(2);
  options.search = SearchMode::kScreened;
  options.screen = FilterSearch(network, options).channels();
  const std::vector<Tensor> images = {Images(5), Images(6)};
  const std::vector<CalibrationSet> sets = {{0, 1, {2, 3, 4, 5, 6}}, {7, 8, {9, 10, 11, 12, 13}}};
  ExpectSameSearch(FilterSearch(network, options).RunJoint(images, sets).joint,
                   NaiveJointSearch(network, options, images, sets).joint);
}

TEST_P(TokenSearchExactness, JointAndValidationFastEqualNaive) {
  Network network = MakeNetwork();
  const std::vector<Tensor> images = {Images(5), Images(6), Images(7)};
  const std::vector<CalibrationSet> sets = {
      {0, 1, {2, 3, 4, 5, 6}}, {7, 8, {9, 10, 11, 12, 13}}, {14, 15, {16, 17, 18, 19, 20}}};
  const FilterSearchOptions options = Options(2);
  FilterSearch search(network, options);
  ExpectSameSearch(search.RunJoint(images, sets).joint,
                   NaiveJointSearch(network, options, images, sets).joint);
  // The validated cut's values: one selection on the other sets' stacked activations.
  const SetResult result = search.Run(images[0], sets[0]);
  const Tensor a1 = search.FilterActivations(images[1]), a2 = search.FilterActivations(images[2]);
  const std::vector<double> fast = search.ValidationCurve(result, {&a1, &a2});
  const std::vector<double> naive =
      NaiveValidationCurve(network, options, result, {images[1], images[2]});
  ASSERT_EQ(fast.size(), naive.size());
  for (size_t k = 0; k < fast.size(); ++k) {
    EXPECT_NEAR(fast[k], naive[k], 1e-4 * std::max(1.0, std::abs(naive[k]))) << "iteration " << k;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Networks, TokenSearchExactness,
    ::testing::Values(
        // A block output: read by the next block's LayerNorm and its residual Add.
        TokenCase{"vit", "block1", "block2", "tail", true,
                  "read by 2 layers on the way to the extraction layer: block2/ln1 (LayerNorm), "
                  "block2/res1 (Add)"},
        TokenCase{"vit", "block1", "block2", "tail", false, "block2/ln1 (LayerNorm)"},
        // The class token as the descriptor (a vector), and the embedding as the filter layer.
        TokenCase{"vit", "embed", "cls", "tail", true, "block1/ln1 (LayerNorm)"},
        TokenCase{"vit", "embed", "cls", "tail", false, "block1/ln1 (LayerNorm)"},
        // Before the prefix tokens exist: the patch embedding (N x C x H x W) and the patch
        // tokens alone (no prefix tokens to keep).
        TokenCase{"vit", "patch", "block2", "tail", true, "layer 'flat' (Reshape) mixes channels"},
        TokenCase{"vit", "tokens", "cls", "tail", false, "layer 'cat' (Concat) mixes channels"},
        TokenCase{"vit", "block1", "block1", "same-layer", true, ""},
        // A residual block's input: read by the block's convolution and its Add.
        TokenCase{"resnet", "stem2", "head", "tail", true,
                  "block1/conv_a (Convolution), block1/sum (Add)"},
        TokenCase{"resnet", "block1", "block2", "tail", true, "block2/sum (Add)"},
        // Before the blocks: ReLU -> convolution, the linear update applies.
        TokenCase{"resnet", "stem", "head", "incremental", true, ""}),
    Name);

// The prefix tokens are not in block 2's patch-token descriptor, but attention carries them into
// the patch tokens: leaving them unfiltered changes the objectives (each search equals its naive
// one above).
TEST(TokenSearch, KeepingThePrefixTokensChangesTheObjective) {
  Network network(testing::TinyVit(3));
  const Tensor images = RandomImages(7, testing::kVitImage, 5);
  const CalibrationSet set{0, 1, {2, 3, 4, 5, 6}};
  FilterSearchOptions options;
  options.filter_layer = "block1";
  options.extract_layer = "block2";
  options.batch_size = 1;
  options.token_layout = testing::TinyVitLayout();
  const SetResult all = FilterSearch(network, options).Run(images, set);
  options.filter_prefix_tokens = false;
  const SetResult patches = FilterSearch(network, options).Run(images, set);
  EXPECT_DOUBLE_EQ(all.objective_unfiltered, patches.objective_unfiltered);
  EXPECT_NE(all.curve[0].objective, patches.curve[0].objective);
}

TEST(TokenSearch, ErrorsNameTheTokenLayout) {
  Network network(testing::TinyVit(3));
  FilterSearchOptions options;
  options.filter_layer = "block1";
  options.extract_layer = "block2";
  try {
    FilterSearch search(network, options);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("FilterSearchOptions::token_layout: layer 'block2' is a token "
                                    "tensor 1x18x12 (N x T x C); describing it needs the model's "
                                    "token_layout"));
  }
  options.token_layout = TokenLayout{1, 4};  // 1 + 16 tokens, but block2 has 18
  try {
    FilterSearch search(network, options);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("layer 'block2' has 18 tokens (1x18x12), but the input "
                                    "1x3x16x16 with token_layout {prefix_tokens: 1, patch_size: "
                                    "4} gives 1 prefix tokens + a 4 x 4 patch grid = 17 tokens"));
  }
}

// The screened search through residual blocks (InputGradient sums the Add's two gradient
// terms): with the screen covering every channel it is the exact search.
TEST(TokenSearch, ScreenedThroughResidualBlocksWithAFullScreenIsExact) {
  Network network(testing::TinyResNet(3));
  const Tensor images = RandomImages(7, 20, 5);
  const CalibrationSet set{0, 1, {2, 3, 4, 5, 6}};
  FilterSearchOptions options;
  options.filter_layer = "stem2";
  options.extract_layer = "head";
  options.batch_size = 2;
  const SetResult exact = FilterSearch(network, options).Run(images, set);
  options.search = SearchMode::kScreened;
  options.screen = 16;
  ExpectSameSearch(FilterSearch(network, options).Run(images, set), exact);
}

}  // namespace
}  // namespace vprfilter
