#include "vprfilter/model/model_card.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"

#ifndef VPRFILTER_MODELS_DIR
#error "VPRFILTER_MODELS_DIR (the repository's models/ folder) must be defined by the build"
#endif

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::FloatNear;
using ::testing::HasSubstr;
using ::testing::Pointwise;

class ModelCardTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::ofstream(dir_ / "net.prototxt") << "name: \"x\"\n";
    std::ofstream(dir_ / "net.caffemodel") << "w";
    std::ofstream(dir_ / "net.onnx") << "o";
  }
  std::string Write(const std::string& text, const std::string& name = "card.json") {
    const std::string path = (dir_ / name).string();
    std::ofstream(path) << text;
    return path;
  }
  // A valid Caffe card with `insert` spliced in at the top level (e.g. `"x": 1,`) and `pre`
  // as the preprocessing object.
  std::string Card(const std::string& insert = "",
                   const std::string& pre = R"({"width": 227, "height": 227})") {
    return "{" + insert + R"("name": "t", "format": "caffe", "model": "net.prototxt",
      "weights": "net.caffemodel", "preprocessing": )" +
           pre + "}";
  }
  std::string ErrorOf(const std::string& text) {
    const std::string path = Write(text);
    try {
      ReadModelCard(path);
    } catch (const Error& e) {
      EXPECT_THAT(e.what(), HasSubstr(path));
      return e.what();
    }
    return "(no error)";
  }
  testing::TempDir dir_;
};

TEST_F(ModelCardTest, MinimalCaffeCardWithDefaults) {
  const ModelCard card = ReadModelCard(Write(Card()));
  EXPECT_EQ(card.name, "t");
  EXPECT_EQ(card.format, ModelFormat::kCaffe);
  // Relative paths resolve against the card's folder.
  EXPECT_EQ(fs::path(card.model_path), (dir_ / "net.prototxt").lexically_normal());
  EXPECT_EQ(fs::path(card.weights_path), (dir_ / "net.caffemodel").lexically_normal());
  const PreprocessOptions& p = card.preprocessing;
  EXPECT_EQ(p.width, 227);
  EXPECT_EQ(p.height, 227);
  EXPECT_EQ(p.channel_order, ChannelOrder::kBGR);
  EXPECT_EQ(p.resize, ResizeMethod::kLanczos);
  EXPECT_THAT(p.mean, ElementsAre(0, 0, 0));
  EXPECT_THAT(p.std, ElementsAre(1, 1, 1));
  EXPECT_EQ(p.scale, 1.0f);
  EXPECT_EQ(p.crop.top + p.crop.bottom + p.crop.left + p.crop.right, 0);
  EXPECT_EQ(card.card_path, (dir_ / "card.json").string());
}

TEST_F(ModelCardTest, EveryPreprocessingKey) {
  const ModelCard card = ReadModelCard(Write(Card(R"("notes": "n", "weights_hint": "h",)",
                                                  R"({"width": 128, "height": 96,
      "channel_order": "RGB", "mean": [1, 2, 3], "scale": 0.5, "std": 2, "resize": "area",
      "crop": [20, 140, 1, 2]})")));
  const PreprocessOptions& p = card.preprocessing;
  EXPECT_EQ(p.width, 128);
  EXPECT_EQ(p.height, 96);
  EXPECT_EQ(p.channel_order, ChannelOrder::kRGB);
  // One casing rule for every reader of a channel order: any case.
  EXPECT_EQ(ReadModelCard(Write(Card("", R"({"width": 2, "height": 2, "channel_order": "rgb"})")))
                .preprocessing.channel_order,
            ChannelOrder::kRGB);
  EXPECT_THAT(p.mean, ElementsAre(1, 2, 3));
  EXPECT_EQ(p.scale, 0.5f);
  EXPECT_THAT(p.std, ElementsAre(2, 2, 2));
  EXPECT_EQ(p.resize, ResizeMethod::kArea);
  EXPECT_EQ(p.crop.top, 20);
  EXPECT_EQ(p.crop.bottom, 140);
  EXPECT_EQ(p.crop.left, 1);
  EXPECT_EQ(p.crop.right, 2);
  EXPECT_EQ(card.notes, "n");
  EXPECT_EQ(card.weights_hint, "h");
}

TEST_F(ModelCardTest, MeanFromAFile) {
  fs::create_directory(dir_ / "sub");
  WriteNpy((dir_ / "sub" / "mean.npy").string(), Tensor({3}, std::vector<float>{5, 6, 7}));
  const ModelCard card =
      ReadModelCard(Write(Card("", R"({"width": 4, "height": 4, "mean": "sub/mean.npy"})")));
  EXPECT_THAT(card.preprocessing.mean, ElementsAre(5, 6, 7));

  WriteNpy((dir_ / "bad_mean.npy").string(), Tensor({2, 2}));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 4, "height": 4, "mean": "bad_mean.npy"})")),
              AllOf(HasSubstr("preprocessing.mean"), HasSubstr("2x2")));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 4, "height": 4, "mean": "nope.npy"})")),
              AllOf(HasSubstr("nope.npy"), HasSubstr("does not exist")));
}

TEST_F(ModelCardTest, OnnxCardDefaultsToRgbAndHasNoWeights) {
  const std::string onnx = R"({"name": "o", "format": "onnx", "model": "net.onnx", )";
  const ModelCard card =
      ReadModelCard(Write(onnx + R"("preprocessing": {"width": 8, "height": 8}})"));
  EXPECT_EQ(card.format, ModelFormat::kOnnx);
  EXPECT_EQ(card.preprocessing.channel_order, ChannelOrder::kRGB);
  EXPECT_TRUE(card.weights_path.empty());
  EXPECT_EQ(ResolveWeights(card, ""), "");
  EXPECT_THAT([&] { ResolveWeights(card, "x.caffemodel"); },
              ::testing::ThrowsMessage<Error>(HasSubstr("ONNX")));
  EXPECT_NO_THROW(ReadModelCard(
      Write(onnx + R"("weights": null, "preprocessing": {"width": 8, "height": 8}})")));
  EXPECT_THAT(ErrorOf(onnx + R"("weights": "net.caffemodel",
      "preprocessing": {"width": 8, "height": 8}})"),
              HasSubstr("\"weights\" must be null or absent"));
}

TEST_F(ModelCardTest, NullWeightsNeedAnOverride) {
  const std::string path = Write(R"({"name": "h", "format": "caffe", "model": "net.prototxt",
      "weights": null, "weights_hint": "ask the authors",
      "preprocessing": {"width": 227, "height": 227}})");
  const ModelCard card = ReadModelCard(path);
  EXPECT_TRUE(card.weights_path.empty());
  EXPECT_THAT(
      [&] { ResolveWeights(card, ""); },
      ::testing::ThrowsMessage<Error>(
          AllOf(HasSubstr(path), HasSubstr("ModelSource::weights"), HasSubstr("ask the authors"))));
  const std::string weights = (dir_ / "net.caffemodel").string();
  EXPECT_EQ(ResolveWeights(card, weights), weights);
  EXPECT_THAT([&] { ResolveWeights(card, (dir_ / "missing.caffemodel").string()); },
              ::testing::ThrowsMessage<Error>(HasSubstr("missing.caffemodel")));
}

TEST_F(ModelCardTest, SharedDirIsExpanded) {
  const char* old = std::getenv("VPRFILTER_SHARED");
  const std::string saved = old ? old : "";
  ::setenv("VPRFILTER_SHARED", dir_.path().c_str(), 1);
  fs::create_directory(dir_ / "elsewhere");
  const std::string path = Write(R"({"name": "s", "format": "caffe",
      "model": "${VPRFILTER_SHARED}/net.prototxt", "weights": "${VPRFILTER_SHARED}/net.caffemodel",
      "preprocessing": {"width": 1, "height": 1}})",
                                 "elsewhere/card.json");
  const ModelCard card = ReadModelCard(path);
  if (old) {
    ::setenv("VPRFILTER_SHARED", saved.c_str(), 1);
  } else {
    ::unsetenv("VPRFILTER_SHARED");
  }
  EXPECT_EQ(fs::path(card.model_path), (dir_ / "net.prototxt").lexically_normal());
}

// A relative VPRFILTER_SHARED (the documented "../shared") means the working directory's, like any
// other path variable, not the card's folder.
TEST_F(ModelCardTest, RelativeSharedDirIsResolvedAgainstTheWorkingDirectory) {
  const char* old = std::getenv("VPRFILTER_SHARED");
  const std::string saved = old ? old : "";
  const fs::path cwd = fs::current_path();
  fs::create_directories(dir_ / "work");
  fs::create_directories(dir_ / "cards");
  fs::current_path(dir_ / "work");
  ::setenv("VPRFILTER_SHARED", "..", 1);
  const std::string path = Write(R"({"name": "s", "format": "caffe",
      "model": "${VPRFILTER_SHARED}/net.prototxt", "weights": "${VPRFILTER_SHARED}/net.caffemodel",
      "preprocessing": {"width": 1, "height": 1}})",
                                 "cards/card.json");
  std::string model_path, error;
  try {
    model_path = ReadModelCard(path).model_path;
  } catch (const Error& e) {
    error = e.what();
  }
  fs::current_path(cwd);
  if (old) {
    ::setenv("VPRFILTER_SHARED", saved.c_str(), 1);
  } else {
    ::unsetenv("VPRFILTER_SHARED");
  }
  ASSERT_EQ(error, "");
  EXPECT_EQ(fs::path(model_path), (dir_ / "net.prototxt").lexically_normal());
}

TEST_F(ModelCardTest, BadCardsGiveClearErrors) {
  EXPECT_THAT(ErrorOf("{ not json"), HasSubstr("not valid JSON"));
  // Found by fuzzing: a number beyond double's range is the parser's out_of_range, not a
  // parse_error, and escaped as an uncaught exception.
  EXPECT_THAT(ErrorOf(R"({"name": 44e44444})"), HasSubstr("not valid JSON"));
  EXPECT_THAT(ErrorOf("[]"), HasSubstr("JSON object"));
  EXPECT_THAT(ErrorOf(Card(R"("colour": 1,)")), HasSubstr("unknown key \"colour\""));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 2, "height": 2, "men": [1, 2, 3]})")),
              HasSubstr("unknown key \"preprocessing.men\""));
  EXPECT_THAT(ErrorOf(R"({"format": "caffe", "model": "net.prototxt", "weights": null,
      "preprocessing": {"width": 2, "height": 2}})"),
              HasSubstr("missing \"name\""));
  EXPECT_THAT(ErrorOf(R"({"name": "x", "format": "caffe", "model": "net.prototxt",
      "preprocessing": {"width": 2, "height": 2}})"),
              HasSubstr("missing \"weights\""));
  EXPECT_THAT(ErrorOf(R"({"name": "x", "format": "tflite", "model": "net.prototxt",
      "weights": null, "preprocessing": {"width": 2, "height": 2}})"),
              HasSubstr("\"format\" must be \"caffe\" or \"onnx\""));
  EXPECT_THAT(ErrorOf(R"({"name": 3, "format": "caffe", "model": "net.prototxt",
      "weights": null, "preprocessing": {"width": 2, "height": 2}})"),
              HasSubstr("\"name\" must be a string"));
  EXPECT_THAT(ErrorOf(R"({"name": "x", "format": "caffe", "model": "gone.prototxt",
      "weights": null, "preprocessing": {"width": 2, "height": 2}})"),
              AllOf(HasSubstr("gone.prototxt"), HasSubstr("does not exist")));
  EXPECT_THAT(ErrorOf(R"({"name": "x", "format": "caffe", "model": "net.prototxt",
      "weights": "gone.caffemodel", "preprocessing": {"width": 2, "height": 2}})"),
              HasSubstr("gone.caffemodel"));
  EXPECT_THAT(ErrorOf(Card("", "[]")), HasSubstr("\"preprocessing\" must be an object"));
  EXPECT_THAT(ErrorOf(Card("", R"({"height": 2})")), HasSubstr("missing \"preprocessing.width\""));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": -3, "height": 2})")),
              HasSubstr("\"preprocessing.width\" must be a positive integer"));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 2.5, "height": 2})")),
              HasSubstr("preprocessing.width"));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 2, "height": 2, "channel_order": "gbr"})")),
              HasSubstr("\"preprocessing.channel_order\" 'gbr': expected bgr or rgb"));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 2, "height": 2, "mean": [1, 2]})")),
              HasSubstr("array of 3 numbers"));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 2, "height": 2, "mean": [1, "2", 3]})")),
              HasSubstr("preprocessing.mean"));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 2, "height": 2, "std": [1, 0, 1]})")),
              HasSubstr("preprocessing.std"));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 2, "height": 2, "scale": "1"})")),
              HasSubstr("\"preprocessing.scale\" must be a number"));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 2, "height": 2, "resize": "cubic"})")),
              HasSubstr("\"lanczos\", \"linear\" or \"area\""));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 2, "height": 2, "crop": [1, 2, 3]})")),
              HasSubstr("[top, bottom, left, right]"));
  EXPECT_THAT(ErrorOf(Card("", R"({"width": 2, "height": 2, "crop": [1, 2, 3, -4]})")),
              HasSubstr("preprocessing.crop"));
  EXPECT_THROW(ReadModelCard((dir_ / "absent.json").string()), Error);
}

// "token_layout" is optional (absent: not a token model); both keys are required integers, and
// unknown keys, wrong types and ranges are errors naming the key.
TEST_F(ModelCardTest, TokenLayout) {
  EXPECT_FALSE(ReadModelCard(Write(Card())).token_layout.IsTokenModel());
  const ModelCard vit =
      ReadModelCard(Write(Card(R"("token_layout": {"prefix_tokens": 5, "patch_size": 14},)",
                               R"({"width": 224, "height": 224})")));
  EXPECT_EQ(vit.token_layout, (TokenLayout{5, 14}));
  EXPECT_TRUE(vit.token_layout.IsTokenModel());
  EXPECT_THAT(ErrorOf(Card(R"("token_layout": 16,)")),
              HasSubstr("\"token_layout\" must be an object {\"prefix_tokens\": P, "
                        "\"patch_size\": S}, got 16"));
  EXPECT_THAT(ErrorOf(Card(R"("token_layout": {"patch_size": 16},)")),
              HasSubstr("missing \"token_layout.prefix_tokens\""));
  EXPECT_THAT(ErrorOf(Card(R"("token_layout": {"prefix_tokens": 1},)")),
              HasSubstr("missing \"token_layout.patch_size\""));
  EXPECT_THAT(ErrorOf(Card(R"("token_layout": {"prefix_tokens": -1, "patch_size": 16},)")),
              HasSubstr("\"token_layout.prefix_tokens\" must be an integer in [0, 100000]"));
  EXPECT_THAT(ErrorOf(Card(R"("token_layout": {"prefix_tokens": 1, "patch_size": 0},)")),
              HasSubstr("\"token_layout.patch_size\" must be an integer in [1, 100000]"));
  EXPECT_THAT(ErrorOf(Card(R"("token_layout": {"prefix_tokens": 1, "patch_size": 1.5},)")),
              HasSubstr("\"token_layout.patch_size\" must be an integer"));
  EXPECT_THAT(
      ErrorOf(Card(R"("token_layout": {"prefix_tokens": 1, "patch_size": 16, "registers": 4},)")),
      HasSubstr("unknown key \"token_layout.registers\""));
  EXPECT_THAT(ErrorOf(Card(R"("token_layout": {"prefix_tokens": 1, "patch_size": 300},)")),
              HasSubstr("\"token_layout\" patch_size 300 is larger than the input 227x227"));
}

TEST(IsModelCard, ByExtension) {
  EXPECT_TRUE(IsModelCard("models/hybridnet.json"));
  EXPECT_TRUE(IsModelCard("X.JSON"));
  EXPECT_FALSE(IsModelCard("net.prototxt"));
  EXPECT_FALSE(IsModelCard("net.onnx"));
  EXPECT_FALSE(IsModelCard("json"));
}

// The cards shipped in models/ load against the shared data.
class ShippedCard : public ::testing::TestWithParam<const char*> {};

TEST_P(ShippedCard, Loads) {
  VPRFILTER_REQUIRE_SHARED("models");
  const std::string path = (fs::path(VPRFILTER_MODELS_DIR) / GetParam()).string();
  const ModelCard card = ReadModelCard(path);
  EXPECT_FALSE(card.name.empty());
  EXPECT_TRUE(fs::exists(card.model_path));
  EXPECT_EQ(card.preprocessing.resize, ResizeMethod::kLanczos);
  EXPECT_EQ(card.preprocessing.width, card.preprocessing.height);
}

INSTANTIATE_TEST_SUITE_P(Models, ShippedCard,
                         ::testing::Values("squeezenet_v1.0_caffe.json",
                                           "squeezenet_v1.0_onnx.json", "mobilenet_v2_1.0_224.json",
                                           "mobilenet_v1_0.25_128.json", "hybridnet.json"));

TEST(ShippedCards, PreprocessingMatchesProvenance) {
  VPRFILTER_REQUIRE_SHARED("models");
  const fs::path dir(VPRFILTER_MODELS_DIR);
  const ModelCard caffe = ReadModelCard((dir / "squeezenet_v1.0_caffe.json").string());
  const ModelCard onnx = ReadModelCard((dir / "squeezenet_v1.0_onnx.json").string());
  EXPECT_EQ(caffe.format, ModelFormat::kCaffe);
  EXPECT_FALSE(caffe.weights_path.empty());
  EXPECT_EQ(onnx.format, ModelFormat::kOnnx);
  EXPECT_EQ(caffe.preprocessing.Describe(), onnx.preprocessing.Describe());
  EXPECT_EQ(caffe.preprocessing.Describe(),
            "227x227 crop=0,0,0,0 resize=lanczos order=BGR mean=104,117,123 scale=1 std=1,1,1");

  for (const char* name : {"mobilenet_v2_1.0_224.json", "mobilenet_v1_0.25_128.json"}) {
    const ModelCard m = ReadModelCard((dir / name).string());
    EXPECT_EQ(m.preprocessing.channel_order, ChannelOrder::kRGB) << name;
    EXPECT_THAT(m.preprocessing.mean, ElementsAre(127.5f, 127.5f, 127.5f)) << name;
    EXPECT_THAT(m.preprocessing.std, ElementsAre(127.5f, 127.5f, 127.5f)) << name;
  }
  EXPECT_EQ(ReadModelCard((dir / "mobilenet_v1_0.25_128.json").string()).preprocessing.width, 128);
  EXPECT_EQ(ReadModelCard((dir / "mobilenet_v2_1.0_224.json").string()).preprocessing.width, 224);

  const ModelCard hybrid = ReadModelCard((dir / "hybridnet.json").string());
  EXPECT_EQ(hybrid.format, ModelFormat::kCaffe);
  EXPECT_TRUE(hybrid.weights_path.empty());
  EXPECT_FALSE(hybrid.weights_hint.empty());
  EXPECT_EQ(hybrid.preprocessing.channel_order, ChannelOrder::kBGR);
  EXPECT_EQ(hybrid.preprocessing.width, 227);
  EXPECT_THAT(hybrid.preprocessing.mean,
              Pointwise(FloatNear(0.1), std::vector<float>{121.5f, 122.4f, 121.3f}));
  EXPECT_THROW(ResolveWeights(hybrid, ""), Error);
}

}  // namespace
}  // namespace vprfilter
