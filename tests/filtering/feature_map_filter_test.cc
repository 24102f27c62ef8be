#include "vprfilter/filtering/feature_map_filter.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "test_support.h"
#include "transformer_test_nets.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using testing::MakeLayer;

class FilterFileTest : public ::testing::Test {
 protected:
  std::string Write(const std::string& text, const std::string& name = "filter.json") {
    const std::string path = (dir_ / name).string();
    std::ofstream(path) << text;
    return path;
  }
  std::string ErrorOf(const std::string& text) {
    const std::string path = Write(text);
    try {
      ReadFeatureMapFilter(path);
    } catch (const Error& e) {
      EXPECT_THAT(e.what(), HasSubstr(path));
      return e.what();
    }
    return "(no error)";
  }
  testing::TempDir dir_;
};

TEST_F(FilterFileTest, ReadsMinimalFilter) {
  const auto f =
      ReadFeatureMapFilter(Write(R"({"filter_layer": "relu2", "removed_channels": [3, 17]})"));
  EXPECT_EQ(f.filter_layer, "relu2");
  EXPECT_THAT(f.removed_channels, ElementsAre(3, 17));
  EXPECT_TRUE(f.extra.is_object());
  EXPECT_TRUE(f.extra.empty());
}

TEST_F(FilterFileTest, KeepsRemovalOrder) {
  const auto f =
      ReadFeatureMapFilter(Write(R"({"filter_layer": "relu2", "removed_channels": [9, 1, 5]})"));
  EXPECT_THAT(f.removed_channels, ElementsAre(9, 1, 5));
}

TEST_F(FilterFileTest, EmptyRemovedListIsANoOp) {
  const auto f =
      ReadFeatureMapFilter(Write(R"({"filter_layer": "relu3", "removed_channels": []})"));
  EXPECT_TRUE(f.removed_channels.empty());
  const ChannelZeroing z = ToChannelZeroing(f);
  EXPECT_EQ(z.layer, "relu3");
  EXPECT_TRUE(z.channels.empty());
  EXPECT_NO_THROW(ValidateFilter(f, 1));
}

TEST_F(FilterFileTest, RoundTripPreservesOtherFields) {
  const std::string path = Write(R"({
    "filter_layer": "relu2", "removed_channels": [4, 2],
    "extraction_layer": "relu5", "votes": [1, 0, 2], "calibration": {"sets": 5, "seed": 42}
  })");
  const auto f = ReadFeatureMapFilter(path);
  EXPECT_EQ(f.extra.at("extraction_layer"), "relu5");
  EXPECT_EQ(f.extra.at("calibration").at("seed"), 42);

  const std::string copy = (dir_ / "copy.json").string();
  WriteFeatureMapFilter(copy, f);
  const auto g = ReadFeatureMapFilter(copy);
  EXPECT_EQ(g.filter_layer, f.filter_layer);
  EXPECT_EQ(g.removed_channels, f.removed_channels);
  EXPECT_EQ(g.extra, f.extra);
  EXPECT_EQ(FilterToJson(g), FilterToJson(f));
}

TEST_F(FilterFileTest, WriteIsAtomicAndOverwrites) {
  const std::string path = (dir_ / "out.json").string();
  FeatureMapFilter f{"relu2", {1, 2, 3}, nlohmann::json::object()};
  WriteFeatureMapFilter(path, f);
  f.removed_channels = {7};
  WriteFeatureMapFilter(path, f);
  EXPECT_THAT(ReadFeatureMapFilter(path).removed_channels, ElementsAre(7));
  int entries = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir_.path())) ++entries;
  EXPECT_EQ(entries, 1);
  // A filter that could not be read back is refused.
  f.removed_channels = {1, 1};
  EXPECT_THROW(WriteFeatureMapFilter(path, f), Error);
  EXPECT_THAT(ReadFeatureMapFilter(path).removed_channels, ElementsAre(7));
}

TEST_F(FilterFileTest, BadFilesNameTheFileAndField) {
  EXPECT_THAT(ErrorOf("not json {"), HasSubstr("not valid JSON"));
  EXPECT_THAT(ErrorOf("[1, 2]"), HasSubstr("JSON object"));
  EXPECT_THAT(ErrorOf(R"({"removed_channels": [1]})"), HasSubstr("missing \"filter_layer\""));
  EXPECT_THAT(ErrorOf(R"({"filter_layer": 3, "removed_channels": [1]})"),
              HasSubstr("\"filter_layer\" must be a non-empty string"));
  EXPECT_THAT(ErrorOf(R"({"filter_layer": "", "removed_channels": [1]})"),
              HasSubstr("\"filter_layer\""));
  EXPECT_THAT(ErrorOf(R"({"filter_layer": "relu2"})"), HasSubstr("missing \"removed_channels\""));
  EXPECT_THAT(ErrorOf(R"({"filter_layer": "relu2", "removed_channels": 3})"),
              HasSubstr("\"removed_channels\" must be an array"));
  EXPECT_THAT(ErrorOf(R"({"filter_layer": "relu2", "removed_channels": [1, "2"]})"),
              HasSubstr("must hold integers"));
  EXPECT_THAT(ErrorOf(R"({"filter_layer": "relu2", "removed_channels": [1.5]})"),
              HasSubstr("must hold integers"));
  EXPECT_THAT(ErrorOf(R"({"filter_layer": "relu2", "removed_channels": [1, -4]})"),
              HasSubstr("negative index -4"));
  EXPECT_THAT(ErrorOf(R"({"filter_layer": "relu2", "removed_channels": [5, 1, 5]})"),
              HasSubstr("channel 5 twice"));
  EXPECT_THROW(ReadFeatureMapFilter((dir_ / "missing.json").string()), Error);
}

TEST(ValidateFilter, OutOfRangeIndexNamesIndexLayerAndCount) {
  const FeatureMapFilter f{"relu2", {3, 256}, nlohmann::json::object()};
  try {
    ValidateFilter(f, 256);
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), AllOf(HasSubstr("256"), HasSubstr("relu2"), HasSubstr("256 channels")));
  }
  EXPECT_NO_THROW(ValidateFilter(f, 257));
  EXPECT_THROW(ValidateFilter(FeatureMapFilter{"relu2", {2, 2}, {}}, 10), Error);
  EXPECT_THROW(ValidateFilter(FeatureMapFilter{"relu2", {-1}, {}}, 10), Error);
}

TEST(ToChannelZeroing, CopiesLayerAndChannels) {
  const ChannelZeroing z = ToChannelZeroing(FeatureMapFilter{"conv3", {8, 0, 4}, {}});
  EXPECT_EQ(z.layer, "conv3");
  EXPECT_THAT(z.channels, ElementsAre(8, 0, 4));
}

// A token filter may leave the prefix tokens (class, registers) alone: the file says so with
// "filter_prefix_tokens": false (absent: true, written only when false), and the zeroing then
// keeps the model's prefix tokens in a layer that holds them.
TEST_F(FilterFileTest, FilterPrefixTokensRoundTripsAndReachesTheZeroing) {
  // 32 x 32 images in 16 x 16 patches: "tokens" holds the 4 patch tokens, "b1" 2 prefix tokens
  // before them.
  ConvolutionParams patch;
  patch.out_channels = 4;
  patch.kernel_h = patch.kernel_w = patch.stride_h = patch.stride_w = 16;
  NetworkDef def;
  def.input_shape = {1, 3, 32, 32};
  def.layers = {
      MakeLayer("patch", LayerType::kConvolution, {"data"}, patch,
                {Tensor({4, 3, 16, 16}, 0.01f), Tensor({4}, 0.0f)}),
      MakeLayer("flat", LayerType::kReshape, {"patch"}, ReshapeParams{{0, 4, 4}}, {}),
      MakeLayer("tokens", LayerType::kTranspose, {"flat"}, TransposeParams{{0, 2, 1}}, {}),
      MakeLayer("prefix", LayerType::kConstant, {}, {}, {Tensor({1, 2, 4}, 1.0f)}),
      MakeLayer("b1", LayerType::kConcat, {"prefix", "tokens"}, ConcatParams{1}, {})};
  const Network network(def);
  const TokenLayout tokens{2, 16};

  const auto all =
      ReadFeatureMapFilter(Write(R"({"filter_layer": "b1", "removed_channels": [2]})"));
  EXPECT_TRUE(all.filter_prefix_tokens);
  EXPECT_FALSE(FilterToJson(all).contains("filter_prefix_tokens"));
  EXPECT_EQ(ToChannelZeroing(all, network, tokens).kept_tokens, 0);

  auto patches = ReadFeatureMapFilter(
      Write(R"({"filter_layer": "b1", "removed_channels": [2], "filter_prefix_tokens": false})"));
  EXPECT_FALSE(patches.filter_prefix_tokens);
  EXPECT_FALSE(patches.extra.contains("filter_prefix_tokens"));
  EXPECT_EQ(FilterToJson(patches).at("filter_prefix_tokens"), false);
  EXPECT_EQ(ToChannelZeroing(patches, network, tokens).kept_tokens, 2);
  EXPECT_EQ(ToChannelZeroing(patches, network, {}).kept_tokens, 0);  // no token layout
  EXPECT_EQ(ToChannelZeroing(patches).kept_tokens, 0);
  patches.filter_layer = "tokens";  // no prefix tokens yet: nothing to keep
  EXPECT_EQ(ToChannelZeroing(patches, network, tokens).kept_tokens, 0);
  patches.filter_layer = "b1";

  WriteFeatureMapFilter((dir_ / "out.json").string(), patches);
  EXPECT_FALSE(ReadFeatureMapFilter((dir_ / "out.json").string()).filter_prefix_tokens);
  EXPECT_THAT(
      ErrorOf(R"({"filter_layer": "b1", "removed_channels": [], "filter_prefix_tokens": 0})"),
      HasSubstr("\"filter_prefix_tokens\" must be true or false, got 0"));
}

}  // namespace
}  // namespace vprfilter
