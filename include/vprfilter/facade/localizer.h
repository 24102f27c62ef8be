#pragma once

// Localizer: online place recognition of single frames against a PlaceDatabase with a Describer
// whose identity equals the database's (method.md §6 for distance and quality).

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "vprfilter/facade/describer.h"
#include "vprfilter/facade/place_database.h"
#include "vprfilter/sequence/seqslam.h"

namespace vprfilter {

struct LocalizerOptions {
  // The search of every frame (PlaceSearchOptions: the nearest references reported, the quality
  // window, the block size) and, with a database that has an index
  // (docs/index.md), its search parameters. The sequence's distance rows are always exact.
  // `distance` must stay cosine (a Describer's descriptors).
  PlaceSearchOptions search;
  // A match is accepted when its quality is <= min_quality. The paper's quality is lower for more
  // distinctive matches (0 = best, 1 = no better than any other reference), so this is the least
  // distinctive match still trusted; 1 accepts every match.
  double min_quality = 1.0;
  // Optional online sequence matching (docs/sequence.md): each frame is also matched as the last
  // frame of a sequence with the ds frames localized before it. The placement must be kCausal
  // (only current and past frames); num_threads is not used (one frame at a time).
  std::optional<SequenceOptions> sequence;

  // Error naming the field for bad search options (PlaceSearchOptions::Check), a distance other
  // than cosine, min_quality outside [0, 1], or bad or non-causal sequence options.
  void Check() const;
};

// Where a database's model files are now, when they moved since it was built, and this process's
// settings for the describer Localizer::Open rebuilds from the database.
struct DescriberOverrides {
  // A model card or model file to load instead of the recorded one; it must be the same network
  // (its files' SHA-256 are compared with the database's identity). Empty: the recorded file.
  std::string model;
  std::string weights;      // the same for a Caffe weights file
  int num_threads = 0;      // DescriberOptions::num_threads (0 = all cores)
  WarningCallback warning;  // DescriberOptions::warning
};

struct Localization {
  int64_t best = 0;                  // index of the nearest reference
  std::string best_name;             // its name in the database
  float distance = 0;                // cosine distance to it
  double quality = 0;                // the paper's quality (lower = more distinctive)
  bool accepted = false;             // quality <= min_quality
  std::vector<int64_t> top;          // the k nearest references, nearest first
  std::vector<float> top_distances;  // their distances
  // With LocalizerOptions::sequence: this frame's causal sequence match (status kNoSequence for
  // the first ds frames of the stream; its top list has k entries), the matched reference's
  // name, and whether it is accepted (matched and uniqueness <= min_quality).
  std::optional<SequenceMatch> sequence;
  std::string sequence_name;
  bool sequence_accepted = false;
};

// One localization as `vprfilter localize` writes it and Python returns it (docs/cli.md,
// "localize"): best, best_name, distance, quality, accepted, top (a list of {index, name,
// distance}, nearest first) and, in sequence mode, sequence (status and, when matched, best,
// best_name, score, uniqueness, velocity, accepted, top of {index, name, score}). Names come from
// `database`.
nlohmann::ordered_json LocalizationToJson(const Localization& localization,
                                          const PlaceDatabase& database);

// Thread-safe: Localize may be called from several threads at once. Forward passes are
// serialised by the Describer, searches run concurrently on the read-only database. With
// LocalizerOptions::sequence the frames form one stream in the order the calls reach the sequence
// step (serialised): a frame's sequence match uses the frames localized before it, so feed one
// stream from one thread.
class Localizer {
 public:
  // Error (naming the differing field) when the describer's identity is not the database's.
  Localizer(std::shared_ptr<const Describer> describer,
            std::shared_ptr<const PlaceDatabase> database, LocalizerOptions options = {});
  ~Localizer();
  Localizer(Localizer&&) noexcept;
  Localizer& operator=(Localizer&&) noexcept;

  // Loads the place database file `database_path` and rebuilds its describer from the record it
  // holds (PlaceDatabase::describer), so that the file alone is enough. Error naming the file when
  // it records no describer, or when `overrides` name another model than the one it was built
  // with.
  static Localizer Open(const std::string& database_path, LocalizerOptions options = {},
                        const DescriberOverrides& overrides = {});

  Localization Localize(const cv::Mat& frame, PixelFormat format = PixelFormat::kBGR) const;
  Localization LocalizeFile(const std::string& path) const;
  // Image files (decoded with OpenCV, BGR), in one forward pass per Describer batch.
  std::vector<Localization> LocalizeFiles(const std::vector<std::string>& paths) const;
  // Several frames in one forward pass (higher throughput, more latency).
  std::vector<Localization> LocalizeBatch(const std::vector<cv::Mat>& frames,
                                          PixelFormat format = PixelFormat::kBGR) const;
  // Frames already described (num_frames x dim descriptors, row-major).
  std::vector<Localization> LocalizeDescriptors(const float* descriptors, int64_t num_frames) const;

  const Describer& describer() const { return *describer_; }
  const PlaceDatabase& database() const { return *database_; }
  const LocalizerOptions& options() const { return options_; }

  // Sequence mode: forgets the frames localized so far (the next frame starts a new stream).
  void ResetSequence() const;

 private:
  struct SequenceState;  // the stream's SequenceMatcher behind a mutex
  std::shared_ptr<const Describer> describer_;
  std::shared_ptr<const PlaceDatabase> database_;
  LocalizerOptions options_;
  std::unique_ptr<SequenceState> sequence_;
};

}  // namespace vprfilter
