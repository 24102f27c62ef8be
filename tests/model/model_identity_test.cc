#include "vprfilter/model/model_identity.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <vector>

#include "test_support.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;

constexpr const char* kPrototxt = R"(name: "tiny"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 16
input_dim: 16
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 4 kernel_size: 3 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
)";

class ModelIdentityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    for (uint64_t seed : {1, 2}) {  // the same network with two different random weights
      const std::filesystem::path dir = dir_ / ("seed" + std::to_string(seed));
      std::filesystem::create_directory(dir);
      const testing::TinyModelFiles files = testing::WriteRandomCaffeModel(dir, kPrototxt, seed);
      prototxt_ = files.prototxt;
      weights_[seed - 1] = files.weights;
    }
  }
  Model Load(int which) {
    ModelSource source;
    source.model = prototxt_;
    source.weights = weights_[which];
    return LoadModel(source);
  }
  testing::TempDir dir_;
  std::string prototxt_;
  std::string weights_[2];
};

TEST(Sha256Test, KnownDigests) {
  testing::TempDir dir;
  EXPECT_EQ(Sha256OfFile(testing::WriteTestFile(dir / "empty", "")),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256OfFile(testing::WriteTestFile(dir / "abc", "abc")),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_THROW(Sha256OfFile((dir / "missing").string()), Error);
}

// A file of several 1 MiB chunks and a partial one: the digest is coreutils' (the chunks join up
// exactly). How fast it streams is not tested: no test depends on the machine's speed.
TEST(Sha256Test, StreamsLargeFilesInChunks) {
  testing::TempDir dir;
  std::string content(5'000'003, '\0');
  for (size_t i = 0; i < content.size(); ++i) content[i] = static_cast<char>(i * 31 + (i >> 11));
  const std::string path = testing::WriteTestFile(dir / "big", content);
  const std::string digest = Sha256OfFile(path);
  const testing::CommandResult sha256sum = testing::RunCommand("sha256sum " + path);
  ASSERT_EQ(sha256sum.exit_code, 0) << sha256sum.output;
  EXPECT_EQ(digest, sha256sum.output.substr(0, 64));
  // Differs when one byte at a chunk boundary changes.
  content[1 << 20] ^= 1;
  EXPECT_NE(Sha256OfFile(testing::WriteTestFile(dir / "big2", content)), digest);
}

TEST_F(ModelIdentityTest, CaffeModelHasModelAndWeightsFiles) {
  const ModelIdentity identity = IdentifyModel(Load(0));
  EXPECT_EQ(identity.name, "tiny");
  ASSERT_EQ(identity.files.size(), 2u);
  EXPECT_EQ(identity.files[0].file_name, "tiny.prototxt");
  EXPECT_EQ(identity.files[0].role, ModelFileRole::kModel);
  EXPECT_EQ(identity.files[0].sha256, Sha256OfFile(prototxt_));
  EXPECT_EQ(identity.files[1].file_name, "tiny.caffemodel");
  EXPECT_EQ(identity.files[1].role, ModelFileRole::kWeights);
  EXPECT_EQ(WeightsSha256(identity), Sha256OfFile(weights_[0]));
}

TEST_F(ModelIdentityTest, JsonRoundTrip) {
  const ModelIdentity identity = IdentifyModel(Load(0));
  const ModelIdentity back = ModelIdentityFromJson(ModelIdentityToJson(identity), "x");
  EXPECT_EQ(back.name, identity.name);
  ASSERT_EQ(back.files.size(), 2u);
  EXPECT_EQ(back.files[1].sha256, identity.files[1].sha256);
  EXPECT_EQ(back.files[0].role, ModelFileRole::kModel);
  EXPECT_EQ(back.files[1].role, ModelFileRole::kWeights);
  // Filter files keep the role names.
  EXPECT_EQ(ModelIdentityToJson(identity)["files"][0]["role"], "model");
  EXPECT_EQ(ModelIdentityToJson(identity)["files"][1]["role"], "weights");
  EXPECT_EQ(ModelFileRoleFromString(ToString(ModelFileRole::kModel)), ModelFileRole::kModel);
  EXPECT_EQ(ModelFileRoleFromString(ToString(ModelFileRole::kWeights)), ModelFileRole::kWeights);
  EXPECT_THROW(ModelFileRoleFromString("Weights"), Error);
  EXPECT_THROW(ModelIdentityFromJson({{"name", "a"}}, "x"), Error);
  EXPECT_THROW(
      ModelIdentityFromJson(
          {{"name", "a"}, {"files", {{{"file_name", "f"}, {"sha256", "0"}, {"role", "?"}}}}}, "x"),
      Error);
}

TEST_F(ModelIdentityTest, FilterForOtherWeightsIsRefusedUnlessForced) {
  FeatureMapFilter filter;
  filter.filter_layer = "relu1";
  filter.removed_channels = {1};
  // Without identity: accepted for any model.
  EXPECT_NO_THROW(CheckFilterMatchesModel(filter, Load(1), {}, "hand.json"));

  filter.extra["model"] = ModelIdentityToJson(IdentifyModel(Load(0)));
  EXPECT_NO_THROW(CheckFilterMatchesModel(filter, Load(0), {}, "calibrated.json"));
  try {
    CheckFilterMatchesModel(filter, Load(1), {}, "calibrated.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("calibrated.json"));
    // Both weights are named tiny.caffemodel: the message tells them apart by their hashes.
    EXPECT_THAT(e.what(), HasSubstr(Sha256OfFile(weights_[0])));
    EXPECT_THAT(e.what(), HasSubstr(Sha256OfFile(weights_[1])));
    EXPECT_THAT(e.what(), HasSubstr("FilterModelCheck::force"));
  }
  // Forced: no error, one warning to the callback and nothing printed.
  std::vector<std::string> warnings;
  ::testing::internal::CaptureStderr();
  EXPECT_NO_THROW(CheckFilterMatchesModel(
      filter, Load(1), {true, [&](const std::string& m) { warnings.push_back(m); }},
      "calibrated.json"));
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_THAT(warnings[0], HasSubstr("calibrated.json"));
  EXPECT_THAT(warnings[0], HasSubstr("using it anyway"));
  EXPECT_NO_THROW(CheckFilterMatchesModel(filter, Load(1), {true, {}}, "calibrated.json"));

  filter.extra["model"] = "broken";
  EXPECT_THROW(CheckFilterMatchesModel(filter, Load(0), {}, "calibrated.json"), Error);
}

TEST(OnnxIdentityTest, TheOnnxFileIsTheWeights) {
  VPRFILTER_REQUIRE_SHARED("models/mobilenet_v1_0.25_128/mobilenet_v1_0.25_128_quant.onnx");
  const auto path = testing::SharedDirIfPresent() /
                    "models/mobilenet_v1_0.25_128/mobilenet_v1_0.25_128_quant.onnx";
  ModelSource source;
  source.model = path.string();
  const ModelIdentity identity = IdentifyModel(LoadModel(source));
  ASSERT_EQ(identity.files.size(), 1u);
  EXPECT_EQ(identity.files[0].file_name, "mobilenet_v1_0.25_128_quant.onnx");
  EXPECT_EQ(identity.files[0].role, ModelFileRole::kWeights);
  EXPECT_EQ(WeightsSha256(identity), Sha256OfFile(path.string()));
}

}  // namespace
}  // namespace vprfilter
