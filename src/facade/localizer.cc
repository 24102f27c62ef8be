#include "vprfilter/facade/localizer.h"

#include <mutex>

#include "vprfilter/core/error.h"
#include "vprfilter/preprocessing/preprocessing.h"
#include "vprfilter/sequence/sequence_matcher.h"

namespace vprfilter {

void LocalizerOptions::Check() const {
  search.Check();
  if (search.distance != DistanceKind::kCosine) {
    throw Error("LocalizerOptions::search.distance must be cosine (a Describer's descriptors)");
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
        {}, SequenceMatcher(database_->size(), *options_.sequence, options_.search.k)});
  }
}

nlohmann::ordered_json LocalizationToJson(const Localization& l, const PlaceDatabase& database) {
  nlohmann::ordered_json top = nlohmann::ordered_json::array();
  for (size_t i = 0; i < l.top.size(); ++i) {
    top.push_back({{"index", l.top[i]},
                   {"name", database.names()[l.top[i]]},
                   {"distance", l.top_distances[i]}});
  }
  nlohmann::ordered_json out = {{"best", l.best},         {"best_name", l.best_name},
                                {"distance", l.distance}, {"quality", l.quality},
                                {"accepted", l.accepted}, {"top", top}};
  if (l.sequence) {
    const SequenceMatch& s = *l.sequence;
    nlohmann::ordered_json sequence = {{"status", ToString(s.status)}};
    if (s.matched()) {
      nlohmann::ordered_json best = nlohmann::ordered_json::array();
      for (size_t i = 0; i < s.top.size(); ++i) {
        best.push_back({{"index", s.top[i]},
                        {"name", database.names()[s.top[i]]},
                        {"score", s.top_scores[i]}});
      }
      sequence.update({{"best", s.reference},
                       {"best_name", l.sequence_name},
                       {"score", s.score},
                       {"uniqueness", s.uniqueness},
                       {"velocity", s.velocity},
                       {"accepted", l.sequence_accepted},
                       {"top", best}});
    }
    out["sequence"] = sequence;
  }
  return out;
}

Localizer Localizer::Open(const std::string& database_path, LocalizerOptions options,
                          const DescriberOverrides& overrides) {
  auto database = std::make_shared<const PlaceDatabase>(PlaceDatabase::Load(database_path));
  const std::string where = "place database " + database_path;
  if (database->describer().is_null()) {
    throw Error(where +
                " records no describer (model, layer, filter): it was made from bare "
                "descriptors; make it with a Describer (PlaceDatabase(describer), `vprfilter "
                "build-database`) to open it alone, or give the Localizer a Describer");
  }
  DescriberOptions describer = Describer::OptionsFromJson(database->describer(), where);
  if (!overrides.model.empty()) describer.model.model = overrides.model;
  if (!overrides.weights.empty()) describer.model.weights = overrides.weights;
  describer.num_threads = overrides.num_threads;
  describer.warning = overrides.warning;
  // Moved files must still be the network the references were described with.
  describer.required_identity = database->identity();
  describer.required_by = where;
  return Localizer(std::make_shared<const Describer>(std::move(describer)), std::move(database),
                   std::move(options));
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
  const PlaceSearchResult found = database_->Search(descriptors, num_frames, options_.search);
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

std::vector<Localization> Localizer::LocalizeFiles(const std::vector<std::string>& paths) const {
  std::vector<cv::Mat> frames;
  frames.reserve(paths.size());
  for (const std::string& path : paths) frames.push_back(ReadImage(path));
  return LocalizeBatch(frames, PixelFormat::kBGR);
}

Localization Localizer::LocalizeFile(const std::string& path) const {
  return Localize(ReadImage(path), PixelFormat::kBGR);
}

}  // namespace vprfilter
