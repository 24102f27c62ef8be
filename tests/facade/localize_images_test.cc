// LocalizeImages: every frame once, in list order, on one rank or spread over several (ranks as
// threads sharing one in-memory communicator), and a bad frame is that frame's error only.

#include "vprfilter/facade/localize_images.h"

#include <gtest/gtest.h>

#include <condition_variable>
#include <fstream>
#include <mutex>
#include <thread>

#include "facade_fixture.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using testing::FacadeFixture;

// Ranks as threads: Gather and Barrier meet in shared memory (LocalizeImages needs no more).
class ThreadRanks {
 public:
  explicit ThreadRanks(int size) : size_(size), buffers_(size) {}

  class Rank final : public Communicator {
   public:
    Rank(ThreadRanks& group, int rank) : group_(group), rank_(rank) {}
    int rank() const override { return rank_; }
    int size() const override { return group_.size_; }
    std::vector<std::string> Gather(const std::string& bytes) override {
      std::unique_lock<std::mutex> lock(group_.mutex_);
      group_.buffers_[rank_] = bytes;
      const int generation = group_.generation_;
      if (++group_.arrived_ == group_.size_) {
        group_.arrived_ = 0;
        ++group_.generation_;
        group_.changed_.notify_all();
      } else {
        group_.changed_.wait(lock, [&] { return group_.generation_ != generation; });
      }
      return rank_ == 0 ? group_.buffers_ : std::vector<std::string>{};
    }
    std::string Broadcast(const std::string&) override { throw Error("not needed here"); }
    void Barrier() override { Gather(""); }
    [[noreturn]] void Fail(const std::string& message) override {
      throw CollectiveError(rank_, message);
    }

   private:
    ThreadRanks& group_;
    int rank_;
  };

 private:
  int size_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::vector<std::string> buffers_;
  int arrived_ = 0, generation_ = 0;
};

struct World {
  FacadeFixture fx{9};
  std::shared_ptr<const Describer> describer;
  std::shared_ptr<PlaceDatabase> database;
  std::vector<std::string> frames;  // the images, with an undecodable file in the middle

  World() {
    describer = std::make_shared<const Describer>(fx.Options());
    database = std::make_shared<PlaceDatabase>(describer->dim(), describer->identity());
    database->Add(describer->DescribeFiles(fx.images), fx.images);
    frames = fx.images;
    const std::string bad = (fx.dir / "bad.png").string();
    std::ofstream(bad) << "not a png";
    frames.insert(frames.begin() + 4, bad);
  }
};

TEST(LocalizeImagesTest, OneProcessHandsOnEveryFrameInOrder) {
  World w;
  const Localizer localizer(w.describer, w.database);
  std::vector<FrameLocalization> seen;
  size_t last_done = 0, last_total = 0;
  LocalizeImagesOptions options;
  options.on_frame = [&](const FrameLocalization& f) { seen.push_back(f); };
  options.progress = [&](size_t done, size_t total) {
    last_done = done;
    last_total = total;
  };
  const LocalizationCounts counts = LocalizeImages(localizer, w.frames, options);
  EXPECT_EQ(counts.frames, 10);
  EXPECT_EQ(counts.failed, 1);
  EXPECT_EQ(last_done, 10u);
  EXPECT_EQ(last_total, 10u);
  ASSERT_EQ(seen.size(), 10u);
  int64_t accepted = 0;
  for (size_t i = 0; i < seen.size(); ++i) {
    EXPECT_EQ(seen[i].frame, i);
    if (i == 4) {
      EXPECT_FALSE(seen[i].localization);
      EXPECT_NE(seen[i].error.find("bad.png"), std::string::npos) << seen[i].error;
      continue;
    }
    ASSERT_TRUE(seen[i].localization) << seen[i].error;
    const Localization expected = localizer.LocalizeFile(w.frames[i]);
    EXPECT_EQ(seen[i].localization->top, expected.top);
    EXPECT_EQ(seen[i].localization->best_name, w.frames[i]);  // each frame is its own reference
    accepted += seen[i].localization->accepted;
  }
  EXPECT_EQ(counts.accepted, accepted);
}

TEST(LocalizeImagesTest, RanksGiveTheOneProcessFramesExactly) {
  World w;
  const Localizer localizer(w.describer, w.database);
  std::vector<FrameLocalization> one;
  LocalizeImagesOptions single;
  single.on_frame = [&](const FrameLocalization& f) { one.push_back(f); };
  const LocalizationCounts one_counts = LocalizeImages(localizer, w.frames, single);
  for (int size : {2, 3}) {
    ThreadRanks group(size);
    std::vector<FrameLocalization> root;
    std::vector<LocalizationCounts> counts(size);
    std::vector<std::thread> threads;
    for (int r = 0; r < size; ++r) {
      threads.emplace_back([&, r] {
        ThreadRanks::Rank rank(group, r);
        LocalizeImagesOptions options;
        options.communicator = &rank;
        options.on_frame = [&](const FrameLocalization& f) { root.push_back(f); };  // rank 0 only
        counts[r] = LocalizeImages(localizer, w.frames, options);
      });
    }
    for (std::thread& t : threads) t.join();
    EXPECT_EQ(counts[0].frames, one_counts.frames) << size;
    EXPECT_EQ(counts[0].failed, one_counts.failed) << size;
    EXPECT_EQ(counts[0].accepted, one_counts.accepted) << size;
    EXPECT_LT(counts[1].frames, one_counts.frames) << size;  // its own block only
    ASSERT_EQ(root.size(), one.size()) << size;
    for (size_t i = 0; i < one.size(); ++i) {
      EXPECT_EQ(root[i].frame, i);
      EXPECT_EQ(root[i].error, one[i].error);
      ASSERT_EQ(root[i].localization.has_value(), one[i].localization.has_value());
      if (!one[i].localization) continue;
      const Localization &a = *root[i].localization, &b = *one[i].localization;
      EXPECT_EQ(a.best, b.best);
      EXPECT_EQ(a.best_name, b.best_name);
      EXPECT_EQ(a.distance, b.distance);  // bitwise: the same frame alone in its forward pass
      EXPECT_EQ(a.quality, b.quality);
      EXPECT_EQ(a.accepted, b.accepted);
      EXPECT_EQ(a.top, b.top);
      EXPECT_EQ(a.top_distances, b.top_distances);
    }
  }
}

TEST(LocalizeImagesTest, SequenceMatchingRefusesSeveralRanks) {
  World w;
  LocalizerOptions options;
  options.sequence = SequenceOptions{};
  options.sequence->placement = SequencePlacement::kCausal;
  options.sequence->ds = 2;
  const Localizer localizer(w.describer, w.database, options);
  ThreadRanks group(2);
  ThreadRanks::Rank rank(group, 0);
  LocalizeImagesOptions run;
  run.communicator = &rank;
  EXPECT_EQ(testing::ErrorMessageOf([&] { LocalizeImages(localizer, w.frames, run); }),
            "LocalizerOptions::sequence localizes frame after frame and runs in one process only "
            "for now");
}

}  // namespace
}  // namespace vprfilter
