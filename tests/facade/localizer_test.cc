// Localizer: equals describing + searching, refuses a describer of another identity, and gives
// the same answers when called from several threads at once.

#include "vprfilter/facade/localizer.h"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <thread>

#include "facade_fixture.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using testing::FacadeFixture;

struct World {
  FacadeFixture fx{12};
  std::shared_ptr<const Describer> describer;
  std::shared_ptr<PlaceDatabase> database;

  World() {
    describer = std::make_shared<const Describer>(fx.Options());
    database = std::make_shared<PlaceDatabase>(describer->dim(), describer->identity());
    std::vector<std::string> names;
    for (size_t i = 0; i < fx.images.size(); ++i) names.push_back("ref" + std::to_string(i));
    database->Add(describer->DescribeFiles(fx.images), names);
  }
};

TEST(LocalizerTest, EqualsDescribeThenSearch) {
  World w;
  LocalizerOptions options;
  options.search.k = 4;
  options.search.window = 1;
  options.min_quality = 0.5;
  const Localizer localizer(w.describer, w.database, options);
  const Tensor queries = w.describer->DescribeImages(w.fx.decoded);
  PlaceSearchOptions search;
  search.k = 4;
  search.window = 1;
  const PlaceSearchResult expected = w.database->Search(queries.data(), queries.dim(0), search);
  for (size_t i = 0; i < w.fx.decoded.size(); ++i) {
    const Localization l = localizer.Localize(w.fx.decoded[i]);
    EXPECT_EQ(l.best, expected.indices[i * 4]);
    EXPECT_EQ(l.best, static_cast<int64_t>(i));  // each frame is its own reference
    EXPECT_EQ(l.best_name, "ref" + std::to_string(i));
    // One frame is one row of the matrix product, 12 frames are 12: the product's summation
    // order depends on the number of rows, so values agree to float rounding, not bitwise.
    EXPECT_NEAR(l.distance, 0.0f, 1e-6);
    EXPECT_NEAR(l.quality, expected.quality[i], 1e-6);
    EXPECT_EQ(l.accepted, l.quality <= 0.5);
    ASSERT_EQ(l.top.size(), 4u);
    ASSERT_EQ(l.top_distances.size(), 4u);
    EXPECT_EQ(std::vector<int64_t>(expected.indices.begin() + i * 4,
                                   expected.indices.begin() + (i + 1) * 4),
              l.top);
    const Localization from_file = localizer.LocalizeFile(w.fx.images[i]);
    EXPECT_EQ(from_file.top, l.top);
    EXPECT_EQ(from_file.top_distances, l.top_distances);  // same frame, same batch: bitwise
  }
  const std::vector<Localization> batch = localizer.LocalizeBatch(w.fx.decoded);
  ASSERT_EQ(batch.size(), w.fx.decoded.size());
  EXPECT_EQ(batch[3].top, localizer.Localize(w.fx.decoded[3]).top);
  EXPECT_EQ(batch[3].top,
            std::vector<int64_t>(expected.indices.begin() + 12, expected.indices.begin() + 16));
}

TEST(LocalizerTest, RefusesAnotherDescriberAndBadOptions) {
  World w;
  DescriberOptions other = w.fx.Options("relu1");
  auto relu1 = std::make_shared<const Describer>(other);
  try {
    Localizer l(relu1, w.database);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("layer"), std::string::npos) << e.what();
  }
  other = w.fx.Options();
  other.filter = FeatureMapFilter{"relu1", {0}, nlohmann::json::object()};
  auto filtered = std::make_shared<const Describer>(other);
  EXPECT_THROW(Localizer(filtered, w.database), Error);
  LocalizerOptions bad;
  bad.min_quality = 1.5;
  try {
    Localizer l(w.describer, w.database, bad);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("LocalizerOptions::min_quality"), std::string::npos);
  }
  bad = LocalizerOptions{};
  bad.search.k = 0;
  EXPECT_THROW(Localizer(w.describer, w.database, bad), Error);
  EXPECT_THROW(Localizer(nullptr, w.database), Error);
}

// Sequence mode: frame by frame, the causal sequence match of the stream so far, which equals
// the batch causal search on the frames' distance matrix; a reset starts a new stream.
TEST(LocalizerTest, SequenceModeIsTheCausalSearchOfTheStream) {
  World w;
  LocalizerOptions options;
  options.search.k = 3;
  options.min_quality = 0.9;
  SequenceOptions sequence;
  sequence.ds = 2;
  sequence.contrast_window = 2;
  sequence.uniqueness_window = 2;
  sequence.placement = SequencePlacement::kCausal;
  options.sequence = sequence;
  const Localizer localizer(w.describer, w.database, options);
  const Tensor frames = w.describer->DescribeImages(w.fx.decoded);
  TopMatchOptions all;
  all.keep_distances = true;
  const std::vector<SequenceMatch> expected =
      MatchSequences(w.database->Match(frames, all).distances, sequence, 3);
  int matched = 0;
  for (size_t i = 0; i < w.fx.decoded.size(); ++i) {
    const Localization l = localizer.Localize(w.fx.decoded[i]);
    ASSERT_TRUE(l.sequence.has_value());
    EXPECT_EQ(l.sequence->status, expected[i].status) << i;
    EXPECT_EQ(l.sequence->reference, expected[i].reference) << i;
    // One frame per product, as above: equal to float rounding of the distances.
    EXPECT_NEAR(l.sequence->score, expected[i].score, 1e-4) << i;
    EXPECT_EQ(l.sequence->top.size(), expected[i].top.size()) << i;
    if (l.sequence->matched()) {
      ++matched;
      EXPECT_EQ(l.sequence_name, "ref" + std::to_string(l.sequence->reference));
      EXPECT_EQ(l.sequence_accepted, l.sequence->uniqueness <= 0.9);
    }
    EXPECT_EQ(l.best, static_cast<int64_t>(i));  // the single-frame answer is unchanged
  }
  EXPECT_EQ(matched, 12 - 2);
  localizer.ResetSequence();
  EXPECT_EQ(localizer.Localize(w.fx.decoded[5]).sequence->status, SequenceStatus::kNoSequence);

  LocalizerOptions original = options;
  original.sequence->placement = SequencePlacement::kOriginal;
  try {
    Localizer l(w.describer, w.database, original);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("LocalizerOptions::sequence needs placement causal"),
              std::string::npos)
        << e.what();
  }
}

TEST(LocalizerTest, ThreadSafe) {
  World w;
  const Localizer localizer(w.describer, w.database);
  std::vector<Localization> expected;
  for (const cv::Mat& frame : w.fx.decoded) expected.push_back(localizer.Localize(frame));
  std::atomic<int> mismatches{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < 10; ++k) {
        const size_t i = (t + k) % w.fx.decoded.size();
        const Localization l = localizer.Localize(w.fx.decoded[i]);
        if (l.top != expected[i].top || l.quality != expected[i].quality) ++mismatches;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(mismatches.load(), 0);
}

// The database records its describer: saved and reopened alone, it localizes as the describer
// and database it was made from.
TEST(LocalizerTest, OpenRebuildsTheDescriberTheDatabaseRecords) {
  World w;
  PlaceDatabase recorded(*w.describer);
  recorded.Add(w.describer->DescribeFiles(w.fx.images), w.database->names());
  EXPECT_FALSE(recorded.describer().is_null());
  const std::string path = (w.fx.dir / "db.vpr").string();
  recorded.Save(path);
  EXPECT_EQ(PlaceDatabase::Load(path).describer(), recorded.describer());
  LocalizerOptions options;
  options.search.k = 3;
  const Localizer opened = Localizer::Open(path, options);
  const Localizer direct(w.describer, w.database, options);
  EXPECT_EQ(opened.describer().identity().Difference(w.describer->identity()), "");
  for (const cv::Mat& frame : w.fx.decoded) {
    const Localization a = opened.Localize(frame), b = direct.Localize(frame);
    EXPECT_EQ(a.top, b.top);
    EXPECT_EQ(a.top_distances, b.top_distances);
    EXPECT_EQ(a.quality, b.quality);
    EXPECT_EQ(LocalizationToJson(a, opened.database()), LocalizationToJson(b, *w.database));
  }
  // SetDescriber records it on a database made from bare rows.
  PlaceDatabase bare(w.describer->dim());
  bare.Add(w.describer->DescribeFiles(w.fx.images));
  bare.SetDescriber(*w.describer);
  EXPECT_EQ(bare.describer(), recorded.describer());
  EXPECT_EQ(bare.identity().Difference(w.describer->identity()), "");
}

TEST(LocalizerTest, OpenRefusesADatabaseWithoutADescriber) {
  World w;
  PlaceDatabase bare(w.describer->dim());
  bare.Add(w.describer->DescribeFiles(w.fx.images));
  const std::string path = (w.fx.dir / "bare.vpr").string();
  bare.Save(path);
  try {
    Localizer::Open(path);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("records no describer"), std::string::npos) << e.what();
  }
  // Nor does a Localizer take it with a describer: nothing says the rows are its descriptors.
  try {
    Localizer(w.describer, std::make_shared<const PlaceDatabase>(bare));
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("records no descriptor identity"), std::string::npos)
        << e.what();
  }
}

// Another network given for moved model files, even one without the database's layer, is
// reported as another model, not as a missing layer.
TEST(LocalizerTest, OpenWithAnotherModelSaysItIsAnotherModel) {
  World w;
  PlaceDatabase recorded(*w.describer);
  recorded.Add(w.describer->DescribeFiles(w.fx.images));
  const std::string path = (w.fx.dir / "db.vpr").string();
  recorded.Save(path);
  std::filesystem::create_directories(w.fx.dir / "other");
  const std::string other_prototxt = R"(name: "other"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 32
input_dim: 32
layer { name: "c" type: "Convolution" bottom: "data" top: "c"
        convolution_param { num_output: 4 kernel_size: 3 } }
)";
  const testing::TinyModelFiles other =
      testing::WriteRandomCaffeModel(w.fx.dir / "other", other_prototxt, 9);
  const testing::TinyModelFiles same_net_other_weights =
      testing::WriteRandomCaffeModel(w.fx.dir / "other", testing::kTinyPrototxt, 99);
  for (const testing::TinyModelFiles& files : {other, same_net_other_weights}) {
    DescriberOverrides overrides;
    overrides.model = files.prototxt;
    overrides.weights = files.weights;
    try {
      Localizer::Open(path, {}, overrides);
      FAIL() << "expected an error";
    } catch (const Error& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find("place database " + path + " was built with another describer"),
                std::string::npos)
          << message;
      EXPECT_NE(message.find("model: "), std::string::npos) << message;
      EXPECT_EQ(message.find("layer"), std::string::npos) << message;
    }
  }
  // The same files at another place are accepted.
  std::filesystem::create_directories(w.fx.dir / "moved");
  std::filesystem::copy(w.fx.model.prototxt, w.fx.dir / "moved" / "net.prototxt");
  std::filesystem::copy(w.fx.model.weights, w.fx.dir / "moved" / "net.caffemodel");
  DescriberOverrides moved;
  moved.model = (w.fx.dir / "moved" / "net.prototxt").string();
  moved.weights = (w.fx.dir / "moved" / "net.caffemodel").string();
  EXPECT_NO_THROW(Localizer::Open(path, {}, moved));
}

}  // namespace
}  // namespace vprfilter
