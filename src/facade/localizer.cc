#include "vprfilter/facade/localizer.h"

#include <mutex>

#include "vprfilter/core/error.h"
#include "vprfilter/preprocessing/preprocessing.h"
#include "vprfilter/sequence/sequence_matcher.h"

namespace vprfilter {

void LocalizerOptions::Check() const {
  if (top_k < 1) throw Error("LocalizerOptions::top_k must be >= 1, got " + std::to_string(top_k));
  if (window < 0) {
    throw Error("LocalizerOptions::window must be >= 0, got " + std::to_string(window));
  }
  if (!(min_quality >= 0 && min_quality <= 1)) {
    throw Error("LocalizerOptions::min_quality must be in [0, 1], got " +
                std::to_string(min_quality));
  }
  if (sequence) {
    sequence->Check();
    if (sequence->placement != SequencePlacement::kCausal) {
      throw Error(
          "LocalizerOptions::sequence needs placement causal: online, a frame's answer can use "
          "only the current and past frames");
    }
  }
  index.Check();
}

struct Localizer::SequenceState {
  std::mutex mutex;
  SequenceMatcher matcher;
};

Localizer::Localizer(std::shared_ptr<const Describer> describer,
                     std::shared_ptr<const PlaceDatabase> database, LocalizerOptions options)
    : describer_(std::move(describer)), database_(std::move(database)), options_(options) {
  if (!describer_) throw Error("Localizer: no describer given");
  if (!database_) throw Error("Localizer: no database given");
  options_.Check();
  if (database_->size() == 0) throw Error("Localizer: the database is empty");
  database_->CheckCompatible(describer_->identity(), "the place database");
  if (options_.sequence) {
    sequence_.reset(new SequenceState{
        {}, SequenceMatcher(database_->size(), *options_.sequence, options_.top_k)});
  }
}

Localizer::~Localizer() = default;
Localizer::Localizer(Localizer&&) noexcept = default;
Localizer& Localizer::operator=(Localizer&&) noexcept = default;

void Localizer::ResetSequence() const {
  if (!sequence_) return;
  const std::lock_guard<std::mutex> lock(sequence_->mutex);
  sequence_->matcher.Reset();
}

std::vector<Localization> Localizer::LocalizeDescriptors(const float* descriptors,
                                                         int64_t num_frames) const {
  PlaceSearchOptions search;
  search.k = options_.top_k;
  search.window = options_.window;
  search.index = options_.index;
  const PlaceSearchResult found = database_->Search(descriptors, num_frames, search);
  std::vector<Localization> out(num_frames);
  for (int64_t i = 0; i < num_frames; ++i) {
    Localization& l = out[i];
    l.top.assign(found.indices.begin() + i * found.k, found.indices.begin() + (i + 1) * found.k);
    l.top_distances.assign(found.distances.begin() + i * found.k,
                           found.distances.begin() + (i + 1) * found.k);
    l.best = l.top.front();
    l.best_name = database_->names()[l.best];
    l.distance = l.top_distances.front();
    l.quality = found.quality[i];
    l.accepted = l.quality <= options_.min_quality;
  }
  if (sequence_ && num_frames > 0) {
    // The sequence needs each frame's distance to every reference, not only the top k.
    Tensor frames({num_frames, database_->dim()});
    std::copy_n(descriptors, frames.size(), frames.data());
    TopMatchOptions all;
    all.k = 1;
    all.window = 0;
    all.keep_distances = true;
    const TopMatchResult rows = database_->Match(frames, all);
    const int64_t refs = database_->size();
    const std::lock_guard<std::mutex> lock(sequence_->mutex);
    for (int64_t i = 0; i < num_frames; ++i) {
      Localization& l = out[i];
      l.sequence = sequence_->matcher.Push(rows.distances.data() + i * refs, refs);
      if (l.sequence->matched()) {
        l.sequence_name = database_->names()[l.sequence->reference];
        l.sequence_accepted = l.sequence->uniqueness <= options_.min_quality;
      }
    }
  }
  return out;
}

std::vector<Localization> Localizer::LocalizeBatch(const std::vector<cv::Mat>& frames,
                                                   PixelFormat format) const {
  const Tensor descriptors = describer_->DescribeImages(frames, format);
  return LocalizeDescriptors(descriptors.data(), descriptors.dim(0));
}

Localization Localizer::Localize(const cv::Mat& frame, PixelFormat format) const {
  return LocalizeBatch({frame}, format).front();
}

Localization Localizer::LocalizeFile(const std::string& path) const {
  return Localize(ReadImage(path), PixelFormat::kBGR);
}

}  // namespace vprfilter
