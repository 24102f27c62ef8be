// The objects that say they are thread-safe (Describer, PlaceDatabase's searches, Localizer),
// hammered from 8 threads at once with every entry point mixed, each answer compared with the
// sequential one. Labelled `concurrency`: scripts/check_sanitizers.sh runs it under
// ThreadSanitizer (-DVPRFILTER_SANITIZE=thread), where a data race fails it.

#include <gtest/gtest.h>

#include <atomic>
#include <memory>
#include <thread>
#include <vector>

#include "facade_fixture.h"
#include "vprfilter/facade/localizer.h"
#include "vprfilter/matching/place_index.h"

namespace vprfilter {
namespace {

using testing::FacadeFixture;

constexpr int kThreads = 8;
constexpr int kRounds = 6;

// Runs body(thread, round) on kThreads threads kRounds times each; returns how many calls
// returned false (a mismatch with the sequential answer).
template <class Body>
int Hammer(const Body& body) {
  std::atomic<int> mismatches{0};
  std::atomic<int> ready{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      // Start together, so that the calls overlap.
      ++ready;
      while (ready.load() < kThreads) std::this_thread::yield();
      for (int round = 0; round < kRounds; ++round) {
        if (!body(t, round)) ++mismatches;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  return mismatches.load();
}

bool SameLocalization(const Localization& a, const Localization& b) {
  return a.best == b.best && a.best_name == b.best_name && a.distance == b.distance &&
         a.quality == b.quality && a.accepted == b.accepted && a.top == b.top &&
         a.top_distances == b.top_distances;
}

struct Scene {
  FacadeFixture fx{12};
  std::shared_ptr<const Describer> describer;
  std::shared_ptr<PlaceDatabase> exact, indexed;
  Tensor descriptors;

  Scene() {
    describer = std::make_shared<const Describer>(fx.Options());
    descriptors = describer->DescribeFiles(fx.images);
    exact = std::make_shared<PlaceDatabase>(describer->dim(), describer->identity());
    exact->Add(descriptors);
    indexed = std::make_shared<PlaceDatabase>(*exact);
    PlaceIndexOptions index;
    index.factory = "IVF2,Flat";
    indexed->BuildIndex(index);
  }
};

TEST(Concurrency, DescriberEntryPointsMixed) {
  Scene s;
  const Tensor files = s.describer->DescribeFiles(s.fx.images);
  const Tensor images = s.describer->DescribeImages(s.fx.decoded);
  EXPECT_EQ(Hammer([&](int t, int round) {
              if ((t + round) % 2 == 0) {
                return s.describer->DescribeFiles(s.fx.images).values() == files.values();
              }
              return s.describer->DescribeImages(s.fx.decoded).values() == images.values();
            }),
            0);
}

TEST(Concurrency, DatabaseSearchesExactAndIndexed) {
  Scene s;
  PlaceSearchOptions options;
  options.k = 3;
  options.window = 1;
  const PlaceSearchResult exact =
      s.exact->Search(s.descriptors.data(), s.descriptors.dim(0), options);
  const PlaceSearchResult indexed =
      s.indexed->Search(s.descriptors.data(), s.descriptors.dim(0), options);
  EXPECT_EQ(Hammer([&](int t, int) {
              const PlaceDatabase& db = t % 2 ? *s.indexed : *s.exact;
              const PlaceSearchResult& expected = t % 2 ? indexed : exact;
              const PlaceSearchResult got =
                  db.Search(s.descriptors.data(), s.descriptors.dim(0), options);
              return got.indices == expected.indices && got.distances == expected.distances &&
                     got.quality == expected.quality;
            }),
            0);
}

TEST(Concurrency, LocalizerEntryPointsMixed) {
  Scene s;
  for (const auto& database : {s.exact, s.indexed}) {
    LocalizerOptions options;
    options.search.k = 3;
    options.search.window = 1;
    const Localizer localizer(s.describer, database, options);
    const size_t n = s.fx.decoded.size();
    std::vector<Localization> frames, files;
    for (size_t i = 0; i < n; ++i) {
      frames.push_back(localizer.Localize(s.fx.decoded[i]));
      files.push_back(localizer.LocalizeFile(s.fx.images[i]));
    }
    const std::vector<Localization> batch = localizer.LocalizeBatch(s.fx.decoded);
    const std::vector<Localization> described =
        localizer.LocalizeDescriptors(s.descriptors.data(), s.descriptors.dim(0));
    EXPECT_EQ(Hammer([&](int t, int round) {
                const size_t i = static_cast<size_t>(t * kRounds + round) % n;
                switch ((t + round) % 4) {
                  case 0:
                    return SameLocalization(localizer.Localize(s.fx.decoded[i]), frames[i]);
                  case 1:
                    return SameLocalization(localizer.LocalizeFile(s.fx.images[i]), files[i]);
                  case 2: {
                    const std::vector<Localization> got = localizer.LocalizeBatch(s.fx.decoded);
                    for (size_t j = 0; j < n; ++j) {
                      if (!SameLocalization(got[j], batch[j])) return false;
                    }
                    return true;
                  }
                  default: {
                    const std::vector<Localization> got =
                        localizer.LocalizeDescriptors(s.descriptors.data(), s.descriptors.dim(0));
                    for (size_t j = 0; j < n; ++j) {
                      if (!SameLocalization(got[j], described[j])) return false;
                    }
                    return true;
                  }
                }
              }),
              0);
  }
}

// The sequence step is serialised: concurrent calls must not race, and every frame gets a
// sequence answer (its order in the stream is the order the calls reach it).
TEST(Concurrency, LocalizerSequenceModeFromManyThreads) {
  Scene s;
  LocalizerOptions options;
  options.search.window = 1;
  SequenceOptions sequence;
  sequence.ds = 3;
  sequence.placement = SequencePlacement::kCausal;
  options.sequence = sequence;
  const Localizer localizer(s.describer, s.exact, options);
  EXPECT_EQ(Hammer([&](int t, int round) {
              const Localization l =
                  localizer.Localize(s.fx.decoded[(t + round) % s.fx.decoded.size()]);
              return l.sequence.has_value();
            }),
            0);
}

}  // namespace
}  // namespace vprfilter
