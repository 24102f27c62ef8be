#include "vprfilter/facade/localizer.h"

#include "vprfilter/core/error.h"
#include "vprfilter/preprocessing/preprocessing.h"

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
}

Localizer::Localizer(std::shared_ptr<const Describer> describer,
                     std::shared_ptr<const PlaceDatabase> database, LocalizerOptions options)
    : describer_(std::move(describer)), database_(std::move(database)), options_(options) {
  if (!describer_) throw Error("Localizer: no describer given");
  if (!database_) throw Error("Localizer: no database given");
  options_.Check();
  if (database_->size() == 0) throw Error("Localizer: the database is empty");
  database_->CheckCompatible(describer_->identity(), "the place database");
}

std::vector<Localization> Localizer::LocalizeDescriptors(const float* descriptors,
                                                         int64_t num_frames) const {
  PlaceSearchOptions search;
  search.k = options_.top_k;
  search.window = options_.window;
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
