#include "vprfilter/evaluation/place_matching.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

// Quality from the raw distances: O_k is a decreasing function of d_k, so the best match is the
// minimum distance and O2 comes from the minimum distance outside the window; no O vector needed.
double Quality(const float* row, int64_t refs, int64_t best, int64_t window) {
  const auto [min_it, max_it] = std::minmax_element(row, row + refs);
  const double min_d = *min_it, max_d = *max_it;
  if (max_d == min_d) return 1.0;  // every O is eps: log(eps) / log(eps)
  const int64_t first = best - window, last = best + window;
  double outside_min = INFINITY;
  for (int64_t k = 0; k < std::min(first, refs); ++k)
    outside_min = std::min<double>(outside_min, row[k]);
  for (int64_t k = std::max<int64_t>(last + 1, 0); k < refs; ++k) {
    outside_min = std::min<double>(outside_min, row[k]);
  }
  if (outside_min == INFINITY) return 0.0;  // the window covers every reference
  double o2 = (max_d - outside_min) / (max_d - min_d) - kQualityEps;
  if (o2 < kQualityFloor) o2 = kQualityEps;
  // A second minimum outside the window scores like the best: O2 = 0.999 and quality 1.
  o2 = std::min(o2, kQualityBest);
  return std::log(kQualityBest) / std::log(o2);
}

}  // namespace

std::vector<QueryMatch> MatchPlaces(const Tensor& distances, int64_t window, int64_t k) {
  if (distances.rank() != 2) {
    throw Error("place matching: distances must be a queries x references matrix, have shape " +
                ShapeToString(distances.shape()));
  }
  if (window < 0) throw Error("MatchPlaces(window) must be >= 0, got " + std::to_string(window));
  if (k < 0) throw Error("MatchPlaces(k) must be >= 0, got " + std::to_string(k));
  const int64_t queries = distances.dim(0), refs = distances.dim(1);
  if (refs == 0 && queries > 0) throw Error("place matching: there are no references");
  const int64_t top = std::min(k, refs);

  // Validated first so the parallel loop below cannot throw.
  for (int64_t i = 0; i < distances.size(); ++i) {
    if (!std::isfinite(distances.data()[i])) {
      throw Error("place matching: distance of query " + std::to_string(i / refs) +
                  " to reference " + std::to_string(i % refs) + " is not finite");
    }
  }

  std::vector<QueryMatch> matches(queries);
#pragma omp parallel
  {
    std::vector<int64_t> order(refs);
#pragma omp for schedule(static)
    for (int64_t q = 0; q < queries; ++q) {
      const float* row = distances.data() + q * refs;
      QueryMatch& m = matches[q];
      m.query = q;
      // min_element returns the first minimum: ties go to the lowest index, as docs/method.md says.
      m.best = std::min_element(row, row + refs) - row;
      m.distance = row[m.best];
      m.quality = Quality(row, refs, m.best, window);
      std::iota(order.begin(), order.end(), 0);
      std::partial_sort(
          order.begin(), order.begin() + top, order.end(),
          [row](int64_t a, int64_t b) { return row[a] < row[b] || (row[a] == row[b] && a < b); });
      m.top.assign(order.begin(), order.begin() + top);
      m.top_distances.resize(top);
      for (int64_t i = 0; i < top; ++i) m.top_distances[i] = row[m.top[i]];
    }
  }
  return matches;
}

}  // namespace vprfilter
