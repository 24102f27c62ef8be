// The experiment's test set (docs/experiment.md, "Test set"): ranges, the calibration queries kept
// out, and the explicit dark and duplicate exclusions.

#include <fmt/format.h>

#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>

#include "vprfilter/core/error.h"
#include "vprfilter/experiment/experiment.h"
#include "vprfilter/model/model_identity.h"

namespace vprfilter {
namespace {

std::vector<int64_t> RangeOrAll(const std::optional<IndexRange>& range, int64_t size,
                                const std::string& key, const std::string& folder) {
  if (!range) {
    std::vector<int64_t> all(static_cast<size_t>(size));
    for (int64_t i = 0; i < size; ++i) all[static_cast<size_t>(i)] = i;
    return all;
  }
  std::vector<int64_t> indices = Expand(*range);
  if (indices.back() >= size) {
    throw Error(
        fmt::format("experiment config: '{}' reaches index {} but the {} folder has {} "
                    "images (0..{})",
                    key, indices.back(), folder, size, size - 1));
  }
  return indices;
}

// Mean grey level of an image file, 0..255 (colour images are converted as OpenCV does).
double MeanGrey(const std::string& path) {
  const cv::Mat image = cv::imread(path, cv::IMREAD_GRAYSCALE);
  if (image.empty()) throw Error(path + ": cannot decode the image (for exclude_dark_below)");
  return cv::mean(image)[0];
}

// Frames whose file content occurs more than once in the traverse.
std::vector<bool> DuplicateFrames(const std::vector<std::string>& images) {
  std::map<std::string, std::vector<size_t>> by_content;
  for (size_t i = 0; i < images.size(); ++i) by_content[Sha256OfFile(images[i])].push_back(i);
  std::vector<bool> duplicate(images.size(), false);
  for (const auto& [hash, frames] : by_content) {
    if (frames.size() > 1) {
      for (size_t i : frames) duplicate[i] = true;
    }
  }
  return duplicate;
}

}  // namespace

ExperimentTestSet SelectExperimentTestSet(const ExperimentConfig& c,
                                          const std::vector<std::string>& query_images,
                                          const std::vector<std::string>& reference_images) {
  const auto num_queries = static_cast<int64_t>(query_images.size());
  const auto num_references = static_cast<int64_t>(reference_images.size());
  ExperimentTestSet set;
  set.references = RangeOrAll(c.test_references, num_references, "test_references", "reference");
  const std::set<int64_t> calibration(c.calibration_queries.begin(), c.calibration_queries.end());
  std::vector<int64_t> candidates;
  for (int64_t q : RangeOrAll(c.test_queries, num_queries, "test_queries", "query")) {
    if (!calibration.count(q)) {
      candidates.push_back(q);
    } else if (c.test_queries) {
      throw Error(
          fmt::format("experiment config: 'test_queries' includes calibration query {}: "
                      "the test must be disjoint from the calibration",
                      q));
    }
  }
  // The frame-aligned reference of query q is reference q (the experiment's ground truth).
  auto aligned_reference = [&](int64_t q) -> const std::string* {
    return q < num_references ? &reference_images[static_cast<size_t>(q)] : nullptr;
  };
  if (c.exclude_dark_below > 0) {
    auto dark = [&](const std::string& path) { return MeanGrey(path) < c.exclude_dark_below; };
    for (int64_t q : c.calibration_queries) {
      if (q < 0 || q >= num_queries) continue;  // BuildCalibrationSets names the bad index
      for (const std::string* path :
           {&query_images[static_cast<size_t>(q)], aligned_reference(q)}) {
        if (path && dark(*path)) {
          throw Error(
              fmt::format("experiment config: calibration query {} uses {}, whose mean "
                          "grey level is below 'exclude_dark_below' ({:g})",
                          q, *path, c.exclude_dark_below));
        }
      }
    }
    std::vector<int64_t> kept;
    for (int64_t q : candidates) {
      const std::string* reference = aligned_reference(q);
      const bool is_dark =
          dark(query_images[static_cast<size_t>(q)]) || (reference && dark(*reference));
      (is_dark ? set.excluded_dark : kept).push_back(q);
    }
    candidates = std::move(kept);
  }
  if (c.exclude_duplicates) {
    const std::vector<bool> query_duplicate = DuplicateFrames(query_images);
    const std::vector<bool> reference_duplicate = DuplicateFrames(reference_images);
    std::vector<int64_t> kept;
    for (int64_t q : candidates) {
      const bool duplicate = query_duplicate[static_cast<size_t>(q)] ||
                             (q < num_references && reference_duplicate[static_cast<size_t>(q)]);
      (duplicate ? set.excluded_duplicate : kept).push_back(q);
    }
    candidates = std::move(kept);
  }
  if (candidates.empty()) throw Error("experiment config: no test query is left");
  set.queries = std::move(candidates);
  return set;
}

}  // namespace vprfilter
