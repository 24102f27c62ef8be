#include "sequence/trajectory_search.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

}  // namespace

Trajectories MakeTrajectories(const SequenceOptions& o) {
  Trajectories t;
  t.ds = o.EffectiveDs();
  t.half = t.ds / 2;
  t.causal = o.placement == SequencePlacement::kCausal;
  const double ds = static_cast<double>(t.ds);
  // MATLAB's move_min:move_max (step 1, endpoints not necessarily integers) and v = move / ds,
  // computed by the same double operations as the original so that floor() below agrees.
  const double move_min = o.vmin * ds, move_max = o.vmax * ds;
  // The colon operator's tolerance: an end point that misses by rounding still counts.
  const int64_t count =
      static_cast<int64_t>(std::floor(move_max - move_min + 1e-10 * std::max(1.0, move_max))) + 1;
  for (int64_t k = 0; k < count; ++k) {
    const double v = (move_min + static_cast<double>(k)) / ds;
    std::vector<int64_t> offsets(t.ds + 1);
    for (int64_t step = 0; step <= t.ds; ++step) {
      offsets[step] = static_cast<int64_t>(std::floor(static_cast<double>(step) * v));
    }
    if (t.causal) {
      // Indexed by the last reference: the same trajectory, shifted back by its length.
      const int64_t length = offsets.back();
      for (int64_t& offset : offsets) offset -= length;
      t.front = std::max(t.front, length);
    } else {
      t.back = std::max(t.back, offsets.back() + 1);  // + 1: the original's inf start
    }
    t.velocities.push_back(v);
    t.offsets.push_back(std::move(offsets));
  }
  return t;
}

void CheckFiniteRow(const float* row, int64_t refs, int64_t query, const char* what) {
  for (int64_t r = 0; r < refs; ++r) {
    if (!std::isfinite(row[r])) {
      throw Error(fmt::format("{}: the distance of query {} to reference {} is not finite ({})",
                              what, query, r, row[r]));
    }
  }
}

void EnhanceRow(const float* row, int64_t refs, int64_t window, float* out) {
  const int64_t half = window / 2;
  for (int64_t r = 0; r < refs; ++r) {
    // Clipped at the ends, not shifted: the original's max(1, i - R/2) .. min(n, i + R/2).
    const int64_t first = std::max<int64_t>(0, r - half);
    const int64_t last = std::min(refs - 1, r + half);
    const double n = static_cast<double>(last - first + 1);
    double sum = 0;
    for (int64_t i = first; i <= last; ++i) sum += row[i];
    const double mean = sum / n;
    double squares = 0;
    for (int64_t i = first; i <= last; ++i) squares += (row[i] - mean) * (row[i] - mean);
    // MATLAB's std: N - 1 denominator. Equal values give exactly 0 / 0 = NaN, as in the original.
    const double std_dev = std::sqrt(squares / (n - 1));
    out[r] = static_cast<float>((row[r] - mean) / std_dev);
  }
}

float PrepareRow(const float* row, int64_t refs, const SequenceOptions& options,
                 const Trajectories& t, float* padded) {
  std::fill(padded, padded + t.front, kInf);
  float* cells = padded + t.front;
  if (options.contrast_enhancement) {
    EnhanceRow(row, refs, options.contrast_window, cells);
  } else {
    std::copy(row, row + refs, cells);
  }
  float row_min = kInf;
  for (int64_t r = 0; r < refs; ++r) {
    if (std::isnan(cells[r])) cells[r] = kInf;
    row_min = std::min(row_min, cells[r]);
  }
  std::fill(cells + refs, cells + refs + t.back, kInf);
  return row_min;
}

SequenceMatch SearchSequence(const float* const* rows, int64_t query, int64_t refs, double shift,
                             const Trajectories& t, const SequenceOptions& o, int64_t k,
                             SearchWorkspace& ws) {
  SequenceMatch m;
  m.query = query;
  const int64_t n = t.num_indices(refs);
  ws.sums.resize(n);
  ws.best.assign(n, INFINITY);
  // Sum along each velocity's trajectory for all indices at once (contiguous, vectorisable),
  // then keep the smallest sum per index: the original's min(sum(DD(idx), 2)).
  for (const std::vector<int64_t>& offsets : t.offsets) {
    double* sums = ws.sums.data();
    const float* first = rows[0] + t.front + offsets[0];
    for (int64_t i = 0; i < n; ++i) sums[i] = first[i];
    for (int64_t step = 1; step <= t.ds; ++step) {
      const float* cells = rows[step] + t.front + offsets[step];
      for (int64_t i = 0; i < n; ++i) sums[i] += cells[i];
    }
    double* best = ws.best.data();
    for (int64_t i = 0; i < n; ++i) best[i] = std::min(best[i], sums[i]);
  }
  // The shift is common to all ds + 1 cells of every trajectory: subtracted once per sum.
  const double total_shift = static_cast<double>(t.ds + 1) * shift;
  for (double& s : ws.best) s -= total_shift;  // inf stays inf

  // First minimum: ties go to the lowest index, as MATLAB's min.
  const int64_t b = std::min_element(ws.best.begin(), ws.best.end()) - ws.best.begin();
  if (!std::isfinite(ws.best[b])) {
    m.status = SequenceStatus::kNoFiniteTrajectory;
    return m;
  }
  const int64_t half_window = o.uniqueness_window / 2;
  const int64_t lo = std::max<int64_t>(0, b - half_window);
  const int64_t hi = std::min(n - 1, b + half_window);
  if (lo == 0 && hi == n - 1) {
    m.status = SequenceStatus::kWindowCoversAll;
    return m;
  }
  double second = INFINITY;
  for (int64_t i = 0; i < lo; ++i) second = std::min(second, ws.best[i]);
  for (int64_t i = hi + 1; i < n; ++i) second = std::min(second, ws.best[i]);
  const int64_t reference = t.causal ? b : b + t.half;
  if (reference >= refs) {
    m.status = SequenceStatus::kOutsideReferences;
    return m;
  }
  m.status = SequenceStatus::kMatched;
  m.reference = reference;
  m.score = ws.best[b];
  // x / inf = 0 as in MATLAB; 0 / 0 (a second trajectory as good as a perfect one) is 1.
  m.uniqueness = std::isinf(second) ? 0.0 : second == 0 ? 1.0 : m.score / second;
  // The winning velocity: the same sums for index b alone, first (lowest) velocity on ties.
  for (size_t v = 0; v < t.offsets.size(); ++v) {
    double sum = rows[0][t.front + b + t.offsets[v][0]];
    for (int64_t step = 1; step <= t.ds; ++step)
      sum += rows[step][t.front + b + t.offsets[v][step]];
    if (sum - total_shift == m.score) {
      m.velocity = t.velocities[v];
      break;
    }
  }

  // Per reference: the score of the index that reports it; references no index reports get inf.
  const auto score_of = [&](int64_t r) {
    const int64_t i = t.causal ? r : r - t.half;
    return i >= 0 ? ws.best[i] : INFINITY;
  };
  const int64_t top = std::min(k, refs);
  ws.order.resize(refs);
  for (int64_t r = 0; r < refs; ++r) ws.order[r] = r;
  std::partial_sort(ws.order.begin(), ws.order.begin() + top, ws.order.end(),
                    [&](int64_t a, int64_t c) {
                      const double sa = score_of(a), sc = score_of(c);
                      return sa < sc || (sa == sc && a < c);
                    });
  m.top.assign(ws.order.begin(), ws.order.begin() + top);
  m.top_scores.resize(top);
  for (int64_t i = 0; i < top; ++i) m.top_scores[i] = static_cast<float>(score_of(m.top[i]));
  return m;
}

void CheckShape(int64_t queries, int64_t refs, const SequenceOptions& o, bool streaming) {
  if (o.contrast_enhancement && refs < 2) {
    throw Error(
        fmt::format("SequenceOptions::contrast_enhancement needs at least 2 references (a standard "
                    "deviation over a window of references), have {}",
                    refs));
  }
  if (refs < 1) throw Error("sequence matching: there are no references");
  const int64_t frames = o.EffectiveDs() + 1;
  if (!streaming && queries < frames) {
    throw Error(fmt::format(
        "SequenceOptions::ds = {} is longer than the traverse: a sequence covers ds + 1 = {} "
        "query frames{}, the matrix has {} queries",
        o.ds, frames, o.ds % 2 != 0 ? " (ds rounded up to even)" : "", queries));
  }
}

}  // namespace vprfilter::internal
