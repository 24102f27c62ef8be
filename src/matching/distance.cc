#include "vprfilter/matching/distance.h"

#include "vprfilter/core/error.h"
#include "vprfilter/matching/cosine_distance.h"

namespace vprfilter {

const char* ToString(DistanceKind kind) { return kind == DistanceKind::kSad ? "sad" : "cosine"; }

DistanceKind DistanceKindFromString(const std::string& text) {
  if (text == "cosine") return DistanceKind::kCosine;
  if (text == "sad") return DistanceKind::kSad;
  throw Error("distance '" + text + "': expected cosine or sad");
}

DistanceKind DistanceFor(DescriptorKind kind) {
  return kind == DescriptorKind::kSeqSlamPixels ? DistanceKind::kSad : DistanceKind::kCosine;
}

Tensor Distances(DistanceKind kind, const Tensor& queries, const Tensor& references,
                 int64_t* zero_norm_count) {
  if (kind == DistanceKind::kCosine) return CosineDistances(queries, references, zero_norm_count);
  if (zero_norm_count != nullptr) *zero_norm_count = 0;
  return SadDistances(queries, references);
}

}  // namespace vprfilter
