#pragma once

// Localizing a list of image files (`vprfilter localize --images`), spread over the ranks of a
// Communicator: the frames of a Localizer without sequence matching do not depend on each other,
// so rank r localizes the r-th contiguous block of them (BlockOfRank) and rank 0 hands every
// frame's outcome on in list order, its own as they are done and then the other ranks', so that a
// caller can stream them (docs/scaling.md).

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vprfilter/facade/localizer.h"
#include "vprfilter/parallel/communicator.h"

namespace vprfilter {

// One frame's outcome: a localization, or why there is none (unreadable or undecodable, or the
// Localizer's error).
struct FrameLocalization {
  size_t frame = 0;  // position in the list or the stream
  std::optional<Localization> localization;
  std::string error;  // set exactly when there is no localization
};

// Frames counted as a run reports them.
struct LocalizationCounts {
  int64_t frames = 0, failed = 0, accepted = 0, sequence_accepted = 0;
  void Add(const FrameLocalization& frame);
};

// Frame `index` as `read` gives it (an exception or an empty image is the frame's error, not the
// run's), localized: the step of LocalizeImages, and of a caller's own stream such as a video.
FrameLocalization LocalizeFrame(const Localizer& localizer, size_t index,
                                const std::function<cv::Mat()>& read);

struct LocalizeImagesOptions {
  // The ranks the frames are spread over; null: this process.
  Communicator* communicator = nullptr;
  // Called on rank 0 for every frame, in list order.
  std::function<void(const FrameLocalization& frame)> on_frame;
  // The calling rank's progress: `done` of its `total` frames.
  std::function<void(size_t done, size_t total)> progress;
};

// Localizes every image (ReadImage) and returns the counts: of all frames on rank 0, of the own
// block on the other ranks. Error, before any frame, when the Localizer matches sequences on more
// than one rank (a sequence needs the frames in order, in one process).
LocalizationCounts LocalizeImages(const Localizer& localizer,
                                  const std::vector<std::string>& images,
                                  const LocalizeImagesOptions& options);

}  // namespace vprfilter
