#include "vprfilter/evaluation/ground_truth.h"

#include <algorithm>

#include "vprfilter/core/error.h"

namespace vprfilter {

GroundTruth::GroundTruth(int64_t num_references,
                         const std::vector<std::vector<int64_t>>& matches_per_query)
    : num_references_(num_references) {
  if (num_references < 0) throw Error("ground truth: the number of references must be >= 0");
  offsets_.reserve(matches_per_query.size() + 1);
  for (size_t q = 0; q < matches_per_query.size(); ++q) {
    const size_t begin = references_.size();
    for (const int64_t r : matches_per_query[q]) {
      if (r < 0 || r >= num_references) {
        throw Error("ground truth: query " + std::to_string(q) + " names reference " +
                    std::to_string(r) + ", expected 0.." + std::to_string(num_references - 1));
      }
      references_.push_back(r);
    }
    // Sorted and unique so IsMatch can binary-search and counts are not inflated by repeats.
    std::sort(references_.begin() + begin, references_.end());
    references_.erase(std::unique(references_.begin() + begin, references_.end()),
                      references_.end());
    offsets_.push_back(static_cast<int64_t>(references_.size()));
  }
}

GroundTruth GroundTruth::FromFrameTolerance(int64_t num_references, int64_t num_queries,
                                            int64_t tolerance) {
  if (num_references < 0 || num_queries < 0) {
    throw Error("frame-tolerance ground truth: counts must be >= 0");
  }
  if (tolerance < 0) {
    throw Error("GroundTruth::FromFrameTolerance(tolerance) must be >= 0, got " +
                std::to_string(tolerance));
  }
  GroundTruth truth;
  truth.num_references_ = num_references;
  truth.offsets_.reserve(num_queries + 1);
  for (int64_t q = 0; q < num_queries; ++q) {
    const int64_t first = std::max<int64_t>(0, q - tolerance);
    const int64_t last = std::min(num_references - 1, q + tolerance);
    for (int64_t r = first; r <= last; ++r) truth.references_.push_back(r);
    truth.offsets_.push_back(static_cast<int64_t>(truth.references_.size()));
  }
  return truth;
}

std::span<const int64_t> GroundTruth::Matches(int64_t query) const {
  if (query < 0 || query >= num_queries()) {
    throw Error("ground truth: query " + std::to_string(query) + " is outside 0.." +
                std::to_string(num_queries() - 1));
  }
  return {references_.data() + offsets_[query],
          static_cast<size_t>(offsets_[query + 1] - offsets_[query])};
}

bool GroundTruth::IsMatch(int64_t reference, int64_t query) const {
  const auto matches = Matches(query);
  return std::binary_search(matches.begin(), matches.end(), reference);
}

std::vector<int64_t> GroundTruth::QueriesWithoutMatch() const {
  std::vector<int64_t> without;
  for (int64_t q = 0; q < num_queries(); ++q) {
    if (offsets_[q] == offsets_[q + 1]) without.push_back(q);
  }
  return without;
}

GroundTruth GroundTruth::Select(const std::vector<int64_t>& query_indices) const {
  GroundTruth subset;
  subset.num_references_ = num_references_;
  subset.offsets_.reserve(query_indices.size() + 1);
  for (const int64_t q : query_indices) {
    const auto matches = Matches(q);
    subset.references_.insert(subset.references_.end(), matches.begin(), matches.end());
    subset.offsets_.push_back(static_cast<int64_t>(subset.references_.size()));
  }
  return subset;
}

GroundTruth GroundTruth::SelectReferences(const std::vector<int64_t>& reference_indices) const {
  std::vector<int64_t> renumbered(num_references_, -1);
  for (size_t i = 0; i < reference_indices.size(); ++i) {
    const int64_t r = reference_indices[i];
    if (r < 0 || r >= num_references_) {
      throw Error("GroundTruth::SelectReferences: reference " + std::to_string(r) +
                  " is not in 0.." + std::to_string(num_references_ - 1));
    }
    if (renumbered[r] >= 0) {
      throw Error("GroundTruth::SelectReferences: reference " + std::to_string(r) +
                  " is listed twice");
    }
    renumbered[r] = static_cast<int64_t>(i);
  }
  GroundTruth subset;
  subset.num_references_ = static_cast<int64_t>(reference_indices.size());
  subset.offsets_.reserve(offsets_.size());
  for (int64_t q = 0; q < num_queries(); ++q) {
    const size_t first = subset.references_.size();
    for (const int64_t r : Matches(q)) {
      if (renumbered[r] >= 0) subset.references_.push_back(renumbered[r]);
    }
    // Kept sorted: the listed order need not be ascending.
    std::sort(subset.references_.begin() + static_cast<std::ptrdiff_t>(first),
              subset.references_.end());
    subset.offsets_.push_back(static_cast<int64_t>(subset.references_.size()));
  }
  return subset;
}

std::string GroundTruth::ShapeString() const {
  return std::to_string(num_references_) + " references x " + std::to_string(num_queries()) +
         " queries";
}

void GroundTruth::CheckShape(int64_t num_references, int64_t num_queries, const std::string& what,
                             const std::string& compared) const {
  if (num_references == num_references_ && num_queries == this->num_queries()) return;
  const bool swapped = num_references == this->num_queries() && num_queries == num_references_;
  throw Error(what + ": the ground truth is " + ShapeString() + ", " + compared + ": " +
              std::to_string(num_references) + " references x " + std::to_string(num_queries) +
              " queries" +
              (swapped ? " (transposed? queries and references are the other way round)" : ""));
}

}  // namespace vprfilter
