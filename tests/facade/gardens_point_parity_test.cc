// On Gardens Point with SqueezeNet v1.0 (fire9/concat, with a filter at fire3/concat): the facade
// gives exactly what `vprfilter match` gives (best matches, distances, qualities), and
// `localize --video` agrees with `localize --images` on the same frames up to the codec's loss,
// and an exhaustive FAISS index gives the exact matches.
// Skipped when the shared data is absent.

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "test_support.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/facade/localizer.h"
#include "vprfilter/filtering/feature_map_filter.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;

const char* kModel = VPRFILTER_MODELS_DIR "/squeezenet_v1.0_caffe.json";

testing::CommandResult RunCli(const std::string& args) {
  return testing::RunCommand(std::string(VPRFILTER_CLI) + " " + args);
}

std::vector<std::vector<std::string>> ReadCsv(const fs::path& path) {
  std::ifstream in(path);
  std::vector<std::vector<std::string>> rows;
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    std::vector<std::string> row;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) row.push_back(cell);
    rows.push_back(row);
  }
  return rows;
}

std::vector<nlohmann::json> ReadJsonLines(const fs::path& path) {
  std::ifstream in(path);
  std::vector<nlohmann::json> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(nlohmann::json::parse(line));
  return lines;
}

// A filter at fire3/concat (128 maps): every fifth map removed. Not calibrated; it only has to
// change the descriptors.
std::string WriteFilter(const fs::path& dir) {
  FeatureMapFilter filter;
  filter.filter_layer = "fire3/concat";
  for (int64_t c = 0; c < 128; c += 5) filter.removed_channels.push_back(c);
  const std::string path = (dir / "filter.json").string();
  WriteFeatureMapFilter(path, filter);
  return path;
}

TEST(GardensPointParityTest, FacadeEqualsMatch) {
  VPRFILTER_REQUIRE_SHARED("data/GardensPointWalking/night_right");
  VPRFILTER_REQUIRE_SHARED("models/squeezenet_v1.0");
  const fs::path data = testing::SharedDirIfPresent() / "data/GardensPointWalking";
  testing::TempDir tmp;
  const std::string filter = WriteFilter(tmp.path());
  const std::string queries = "0:8:199";  // 25 of the 200 night frames
  const auto r = RunCli(std::string("match --model ") + kModel + " --layer fire9/concat --filter " +
                        filter + " --reference " + (data / "day_left").string() + " --query " +
                        (data / "night_right").string() + " --gt-tolerance 3 --queries " + queries +
                        " --quiet --no-cache --out " + (tmp / "match").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto matches = ReadCsv(tmp / "match" / "matches.csv");
  const Tensor distances = ReadNpy((tmp / "match" / "distances.npy").string());

  DescriberOptions options;
  options.model.model = kModel;
  options.layer = "fire9/concat";
  options.filter_path = filter;
  options.cache.enabled = false;
  auto describer = std::make_shared<const Describer>(options);
  auto database = std::make_shared<PlaceDatabase>(describer->dim(), describer->identity());
  database->Add(describer->DescribeFiles(ListImages((data / "day_left").string())));
  LocalizerOptions lo;
  lo.search.window = 3;
  lo.search.k = 20;
  const Localizer localizer(describer, database, lo);
  const std::vector<std::string> night = ListImages((data / "night_right").string());
  ASSERT_EQ(matches.size(), 25u);

  // The same queries described and searched as one batch, as `match` does: bitwise equal.
  std::vector<std::string> subset;
  for (size_t q = 0; q < 200; q += 8) subset.push_back(night[q]);
  const Tensor descriptors = describer->DescribeFiles(subset);
  PlaceSearchOptions so;
  so.k = 20;
  so.window = 3;
  const PlaceSearchResult found = database->Search(descriptors.data(), descriptors.dim(0), so);
  for (size_t i = 0; i < matches.size(); ++i) {
    EXPECT_EQ(found.indices[i * 20], std::stoll(matches[i][1]));
    EXPECT_EQ(fmt::format("{:.9g}", found.distances[i * 20]), matches[i][2]);
    EXPECT_EQ(fmt::format("{:.9g}", found.quality[i]), matches[i][3]);
    std::stringstream top(matches[i][5]);
    for (int64_t j = 0; j < 20; ++j) {
      int64_t expected = -1;
      top >> expected;
      EXPECT_EQ(found.indices[i * 20 + j], expected);
      EXPECT_EQ(found.distances[i * 20 + j],
                distances.data()[i * distances.dim(1) + found.indices[i * 20 + j]]);
    }
  }

  for (size_t i = 0; i < matches.size(); ++i) {
    const int64_t q = std::stoll(matches[i][0]);
    EXPECT_EQ(q, static_cast<int64_t>(i * 8));
    const Localization l = localizer.LocalizeFile(night[q]);
    EXPECT_EQ(l.best, std::stoll(matches[i][1])) << "query " << q;
    // A frame alone is described at batch 1 and searched as a 1-row matrix product; `match`
    // runs batches of 16 and a 25-row product. Both change the summation order of the float
    // arithmetic, so values agree to rounding, not bitwise; the quality, a log of a distance
    // ratio close to 1, amplifies that rounding about a hundredfold.
    EXPECT_NEAR(l.distance, std::stod(matches[i][2]), 1e-5) << "query " << q;
    EXPECT_NEAR(l.quality, std::stod(matches[i][3]), 2e-3) << "query " << q;
    std::stringstream top(matches[i][5]);
    for (size_t j = 0; j < l.top.size(); ++j) {
      int64_t expected = -1;
      top >> expected;
      EXPECT_EQ(l.top[j], expected) << "query " << q << " rank " << j;
      EXPECT_NEAR(l.top_distances[j], distances.data()[i * distances.dim(1) + l.top[j]], 1e-5);
    }
  }

  // Through a FAISS index that examines every reference (IVF8,Flat probing all 8 lists, and all
  // 8 searched for the farthest reference): the exact search's matches (docs/index.md); distances
  // recomputed per pair agree to rounding.
  PlaceIndexOptions index;
  index.factory = "IVF8,Flat";
  database->BuildIndex(index);
  so.index.nprobe = 8;
  so.index.far_lists = 8;
  const PlaceSearchResult indexed = database->Search(descriptors.data(), descriptors.dim(0), so);
  EXPECT_EQ(indexed.indices, found.indices);
  for (size_t i = 0; i < found.distances.size(); ++i) {
    EXPECT_NEAR(indexed.distances[i], found.distances[i], 1e-5);
  }
  for (size_t i = 0; i < found.quality.size(); ++i) {
    EXPECT_NEAR(indexed.quality[i], found.quality[i], 2e-3) << "query " << i;
  }
}

TEST(GardensPointParityTest, LocalizeVideoAgreesWithImages) {
  VPRFILTER_REQUIRE_SHARED("data/GardensPointWalking/night_right");
  VPRFILTER_REQUIRE_SHARED("models/squeezenet_v1.0");
  const fs::path data = testing::SharedDirIfPresent() / "data/GardensPointWalking";
  testing::TempDir tmp;
  const std::string db = (tmp / "day_left.vpr").string();
  const std::string filter = WriteFilter(tmp.path());
  auto r = RunCli(std::string("build-database --model ") + kModel +
                  " --layer fire9/concat --filter " + filter + " --images " +
                  (data / "day_left").string() + " --no-cache --quiet --out " + db);
  ASSERT_EQ(r.exit_code, 0) << r.output;

  // 40 night frames as images and as a Motion-JPEG video (OpenCV's own encoder, lossy).
  const std::vector<std::string> night = ListImages((data / "night_right").string());
  fs::create_directories(tmp / "frames");
  const std::string video = (tmp / "night.avi").string();
  cv::VideoWriter writer;
  for (size_t i = 0; i < 200; i += 5) {
    const cv::Mat frame = cv::imread(night[i]);
    fs::copy_file(night[i], tmp / "frames" / fs::path(night[i]).filename());
    if (!writer.isOpened()) {
      ASSERT_TRUE(
          writer.open(video, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10, frame.size()));
    }
    writer.write(frame);
  }
  writer.release();
  r = RunCli("localize --database " + db + " --images " + (tmp / "frames").string() +
             " --window 3 --quiet --out " + (tmp / "images.jsonl").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = RunCli("localize --database " + db + " --video " + video + " --window 3 --quiet --out " +
             (tmp / "video.jsonl").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto from_images = ReadJsonLines(tmp / "images.jsonl");
  const auto from_video = ReadJsonLines(tmp / "video.jsonl");
  ASSERT_EQ(from_images.size(), 40u);
  ASSERT_EQ(from_video.size(), 40u);
  int same = 0;
  for (size_t i = 0; i < 40; ++i) {
    EXPECT_EQ(from_video[i]["frame"], i);
    EXPECT_NEAR(from_video[i]["time_s"].get<double>(), i / 10.0, 1e-6);
    same += from_video[i]["best"] == from_images[i]["best"];
  }
  // Tolerance for the codec's loss: the same best match on at least 95 % of the frames.
  EXPECT_GE(same, 38) << same << " of 40 frames agree";
  std::printf("localize --video vs --images: same best match on %d of 40 frames\n", same);
}

}  // namespace
}  // namespace vprfilter
