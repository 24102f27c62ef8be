#pragma once

// Localizer: online place recognition of single frames against a PlaceDatabase with a Describer
// whose identity equals the database's (method.md §6 for distance and quality).

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vprfilter/facade/describer.h"
#include "vprfilter/facade/place_database.h"

namespace vprfilter {

struct LocalizerOptions {
  // Nearest references reported per frame.
  int64_t top_k = 5;
  // A match is accepted when its quality is <= min_quality. The paper's quality is lower for more
  // distinctive matches (0 = best, 1 = no better than any other reference), so this is the least
  // distinctive match still trusted; 1 accepts every match.
  double min_quality = 1.0;
  // Quality exclusion window in reference frames (method.md §6); the authors' value.
  int64_t window = 10;

  // Error naming the field for top_k < 1, window < 0 or min_quality outside [0, 1].
  void Check() const;
};

struct Localization {
  int64_t best = 0;                  // index of the nearest reference
  std::string best_name;             // its name in the database
  float distance = 0;                // cosine distance to it
  double quality = 0;                // the paper's quality (lower = more distinctive)
  bool accepted = false;             // quality <= min_quality
  std::vector<int64_t> top;          // the top_k nearest references, nearest first
  std::vector<float> top_distances;  // their distances
};

// Thread-safe: Localize may be called from several threads at once. Forward passes are
// serialised by the Describer, searches run concurrently on the read-only database.
class Localizer {
 public:
  // Error (naming the differing field) when the describer's identity is not the database's.
  Localizer(std::shared_ptr<const Describer> describer,
            std::shared_ptr<const PlaceDatabase> database, LocalizerOptions options = {});

  Localization Localize(const cv::Mat& frame, PixelFormat format = PixelFormat::kBGR) const;
  Localization LocalizeFile(const std::string& path) const;
  // Several frames in one forward pass (higher throughput, more latency).
  std::vector<Localization> LocalizeBatch(const std::vector<cv::Mat>& frames,
                                          PixelFormat format = PixelFormat::kBGR) const;
  // Frames already described (num_frames x dim descriptors, row-major).
  std::vector<Localization> LocalizeDescriptors(const float* descriptors, int64_t num_frames) const;

  const Describer& describer() const { return *describer_; }
  const PlaceDatabase& database() const { return *database_; }
  const LocalizerOptions& options() const { return options_; }

 private:
  std::shared_ptr<const Describer> describer_;
  std::shared_ptr<const PlaceDatabase> database_;
  LocalizerOptions options_;
};

}  // namespace vprfilter
