// Every model card in models/ parses, so that the shipped cards cannot rot. The files a card
// names (the user's ONNX export, Caffe files, a mean image) are replaced by placeholders in a
// temporary folder: ReadModelCard only requires them to exist (a mean image is read, so its
// placeholder is a valid 3-value .npy). No shared data is needed.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/model/model_card.h"
#include "vprfilter/preprocessing/preprocessing.h"

#ifndef VPRFILTER_MODELS_DIR
#error "VPRFILTER_MODELS_DIR (the repository's models/ folder) must be defined by the build"
#endif

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::FloatEq;
using ::testing::HasSubstr;

// The cards of models/ (not its subfolders), in name order.
std::vector<fs::path> ShippedCards() {
  std::vector<fs::path> cards;
  for (const auto& entry : fs::directory_iterator(VPRFILTER_MODELS_DIR)) {
    if (entry.is_regular_file() && IsModelCard(entry.path().string())) {
      cards.push_back(entry.path());
    }
  }
  std::sort(cards.begin(), cards.end());
  return cards;
}

// Sets VPRFILTER_SHARED for the lifetime of the object, then restores it.
class ScopedShared {
 public:
  explicit ScopedShared(const fs::path& dir) {
    if (const char* old = std::getenv("VPRFILTER_SHARED")) saved_ = old, had_ = true;
    ::setenv("VPRFILTER_SHARED", dir.c_str(), 1);
  }
  ~ScopedShared() {
    if (had_) {
      ::setenv("VPRFILTER_SHARED", saved_.c_str(), 1);
    } else {
      ::unsetenv("VPRFILTER_SHARED");
    }
  }

 private:
  std::string saved_;
  bool had_ = false;
};

// A copy of `card` in `dir`/cards with a placeholder for every file it names (paths as
// ReadModelCard resolves them: ${VPRFILTER_SHARED} expanded, relative ones against the card's
// folder). Returns the copy's path. VPRFILTER_SHARED must already point into `dir`.
std::string CardWithPlaceholders(const fs::path& card, const fs::path& dir) {
  std::ifstream in(card);
  const nlohmann::json doc = nlohmann::json::parse(in);
  const fs::path copy = dir / "cards" / card.filename();
  fs::create_directories(copy.parent_path());
  fs::copy_file(card, copy);

  std::vector<std::string> files;
  for (const char* key : {"model", "weights"}) {
    if (doc.contains(key) && doc[key].is_string()) files.push_back(doc[key].get<std::string>());
  }
  if (doc.contains("preprocessing") && doc["preprocessing"].contains("mean") &&
      doc["preprocessing"]["mean"].is_string()) {
    files.push_back(doc["preprocessing"]["mean"].get<std::string>());
  }
  for (const std::string& text : files) {
    fs::path p(ExpandSharedDir(text));
    if (p.is_relative()) p = copy.parent_path() / p;
    fs::create_directories(p.parent_path());
    if (fs::exists(p)) continue;
    if (p.extension() == ".npy") {
      WriteNpy(p.string(), Tensor({3}, std::vector<float>{120, 121, 122}));
    } else {
      std::ofstream(p) << "placeholder";
    }
  }
  return copy.string();
}

TEST(ShippedCards, EveryCardInModelsParses) {
  const std::vector<fs::path> cards = ShippedCards();
  ASSERT_GE(cards.size(), 5u) << "no cards found in " << VPRFILTER_MODELS_DIR;
  std::set<std::string> names;
  for (const fs::path& card : cards) {
    SCOPED_TRACE(card.string());
    testing::TempDir dir;
    const ScopedShared shared(dir / "shared");
    const std::string copy = CardWithPlaceholders(card, dir.path());
    try {
      const ModelCard c = ReadModelCard(copy);
      EXPECT_FALSE(c.name.empty());
      EXPECT_TRUE(names.insert(c.name).second) << "two cards are named " << c.name;
      EXPECT_GT(c.preprocessing.width, 0);
      EXPECT_GT(c.preprocessing.height, 0);
      EXPECT_TRUE(fs::exists(c.model_path));
    } catch (const Error& e) {
      ADD_FAILURE() << e.what();
    }
  }
}

// The published models of docs/models.md: the user exports the ONNX file, so each card says
// where to find the command; the input size is the one the export is made at.
struct Published {
  int width, height;
};
const std::map<std::string, Published>& PublishedCards() {
  static const std::map<std::string, Published> cards = {
      {"megaloc.json", {322, 322}},
      {"salad_dinov2_322.json", {322, 322}},
      {"boq_dinov2_322.json", {322, 322}},
      {"boq_resnet50_384.json", {384, 384}},
      {"mixvpr_resnet50_320.json", {320, 320}},
      {"cosplace_resnet50_512.json", {512, 512}},
      {"eigenplaces_resnet50_512.json", {512, 512}},
      {"netvlad_vgg16_pitts.json", {640, 480}},
      {"netvlad_vgg16_pitts_pca4096.json", {640, 480}},
      {"anyloc_dinov2_vitb14_322.json", {322, 322}},
  };
  return cards;
}

TEST(ShippedCards, PublishedModelsUseImageNetNormalisationInTheToolkitsConvention) {
  for (const auto& [file, expected] : PublishedCards()) {
    SCOPED_TRACE(file);
    const fs::path card = fs::path(VPRFILTER_MODELS_DIR) / file;
    ASSERT_TRUE(fs::exists(card));
    testing::TempDir dir;
    const ScopedShared shared(dir / "shared");
    ModelCard c;
    try {
      c = ReadModelCard(CardWithPlaceholders(card, dir.path()));
    } catch (const Error& e) {
      ADD_FAILURE() << e.what();
      continue;
    }
    EXPECT_EQ(c.format, ModelFormat::kOnnx);
    EXPECT_THAT(c.notes, HasSubstr("docs/models.md"));
    const PreprocessOptions& p = c.preprocessing;
    EXPECT_EQ(p.width, expected.width);
    EXPECT_EQ(p.height, expected.height);
    EXPECT_EQ(p.channel_order, ChannelOrder::kRGB);
    // 255 x ImageNet's mean and std of RGB in 0..1.
    EXPECT_THAT(p.mean, ElementsAre(FloatEq(123.675f), FloatEq(116.28f), FloatEq(103.53f)));
    EXPECT_THAT(p.std, ElementsAre(FloatEq(58.395f), FloatEq(57.12f), FloatEq(57.375f)));
    EXPECT_EQ(p.scale, 1.0f);

    // What the network gets is torchvision's Normalize of ToTensor's RGB / 255: one pixel of
    // each channel's extremes, at the input size (so no resizing is involved).
    cv::Mat bgr(p.height, p.width, CV_8UC3, cv::Scalar(0, 128, 255));  // B = 0, G = 128, R = 255
    std::vector<float> out(3 * static_cast<size_t>(p.width) * p.height);
    PreprocessImage(bgr, p, out.data());
    const size_t plane = static_cast<size_t>(p.width) * p.height;
    const double rgb[3] = {255, 128, 0};
    const double m[3] = {0.485, 0.456, 0.406}, s[3] = {0.229, 0.224, 0.225};
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(out[k * plane], (rgb[k] / 255.0 - m[k]) / s[k], 1e-5) << "channel " << k;
    }
  }
}

}  // namespace
}  // namespace vprfilter
