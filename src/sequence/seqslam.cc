#include "vprfilter/sequence/seqslam.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "core/omp_threads.h"
#include "sequence/trajectory_search.h"
#include "vprfilter/core/error.h"

namespace vprfilter {

const char* ToString(SequencePlacement placement) {
  switch (placement) {
    case SequencePlacement::kOriginal:
      return "original";
    case SequencePlacement::kCausal:
      return "causal";
  }
  return "?";
}

SequencePlacement SequencePlacementFromString(const std::string& text) {
  if (text == "original") return SequencePlacement::kOriginal;
  if (text == "causal") return SequencePlacement::kCausal;
  throw Error("SequenceOptions::placement must be original or causal, got '" + text + "'");
}

const char* ToString(SequenceStatus status) {
  switch (status) {
    case SequenceStatus::kMatched:
      return "matched";
    case SequenceStatus::kNoSequence:
      return "no_sequence";
    case SequenceStatus::kNoFiniteTrajectory:
      return "no_finite_trajectory";
    case SequenceStatus::kWindowCoversAll:
      return "window_covers_all";
    case SequenceStatus::kOutsideReferences:
      return "outside_references";
  }
  return "?";
}

void SequenceOptions::Check() const {
  if (ds < 2) throw Error(fmt::format("SequenceOptions::ds must be >= 2, got {}", ds));
  if (!std::isfinite(vmin) || vmin < 0) {
    throw Error(fmt::format("SequenceOptions::vmin must be finite and >= 0, got {}", vmin));
  }
  if (!std::isfinite(vmax)) {
    throw Error(fmt::format("SequenceOptions::vmax must be finite, got {}", vmax));
  }
  if (vmin > vmax) {
    throw Error(fmt::format("SequenceOptions::vmin ({}) must be <= SequenceOptions::vmax ({})",
                            vmin, vmax));
  }
  // The original indexes rows i - R/2 .. i + R/2: an odd R makes MATLAB fail on a non-integer
  // index, so only even windows have a defined meaning.
  if (contrast_enhancement && (contrast_window < 2 || contrast_window % 2 != 0)) {
    throw Error(fmt::format("SequenceOptions::contrast_window must be even and >= 2, got {}",
                            contrast_window));
  }
  if (uniqueness_window < 0 || uniqueness_window % 2 != 0) {
    throw Error(fmt::format("SequenceOptions::uniqueness_window must be even and >= 0, got {}",
                            uniqueness_window));
  }
  if (num_threads < 0) {
    throw Error(fmt::format("SequenceOptions::num_threads must be >= 0, got {}", num_threads));
  }
}

nlohmann::json SequenceOptionsToJson(const SequenceOptions& o) {
  return {{"ds", o.ds},
          {"ds_used", o.EffectiveDs()},
          {"vmin", o.vmin},
          {"vmax", o.vmax},
          {"contrast_enhancement", o.contrast_enhancement},
          {"contrast_window", o.contrast_window},
          {"uniqueness_window", o.uniqueness_window},
          {"placement", ToString(o.placement)}};
}

namespace {

void CheckMatrix(const Tensor& distances, const char* what) {
  if (distances.rank() != 2) {
    throw Error(fmt::format("{}: distances must be a queries x references matrix, have shape {}",
                            what, ShapeToString(distances.shape())));
  }
  const int64_t refs = distances.dim(1);
  for (int64_t q = 0; q < distances.dim(0); ++q) {
    internal::CheckFiniteRow(distances.data() + q * refs, refs, q, what);
  }
}

}  // namespace

Tensor EnhanceContrast(const Tensor& distances, int64_t window, int num_threads) {
  CheckMatrix(distances, "EnhanceContrast");
  if (window < 2 || window % 2 != 0) {
    throw Error(fmt::format("EnhanceContrast(window) must be even and >= 2, got {}", window));
  }
  const int64_t queries = distances.dim(0), refs = distances.dim(1);
  if (refs < 2) throw Error("EnhanceContrast: needs at least 2 references");
  Tensor out({queries, refs});
  const internal::ScopedOmpThreads threads(num_threads);
#pragma omp parallel for schedule(static)
  for (int64_t q = 0; q < queries; ++q) {
    internal::EnhanceRow(distances.data() + q * refs, refs, window, out.data() + q * refs);
  }
  return out;
}

std::vector<SequenceMatch> MatchSequences(const Tensor& distances, const SequenceOptions& o,
                                          int64_t k) {
  o.Check();
  if (k < 0) throw Error(fmt::format("MatchSequences(k) must be >= 0, got {}", k));
  CheckMatrix(distances, "MatchSequences");
  const int64_t queries = distances.dim(0), refs = distances.dim(1);
  internal::CheckShape(queries, refs, o, false);
  const internal::Trajectories t = internal::MakeTrajectories(o);
  const int64_t stride = t.stride(refs);
  const internal::ScopedOmpThreads threads(o.num_threads);

  std::vector<float> padded(static_cast<size_t>(queries * stride));
  std::vector<float> row_min(queries);
#pragma omp parallel for schedule(static)
  for (int64_t q = 0; q < queries; ++q) {
    row_min[q] =
        internal::PrepareRow(distances.data() + q * refs, refs, o, t, padded.data() + q * stride);
  }
  // The minimum shift ("let the minimum distance be 0"): over the whole matrix in the original;
  // over the queries seen so far in the causal placement, which is what a stream can know.
  std::vector<double> shift(queries, 0.0);
  if (o.contrast_enhancement) {
    float running = INFINITY;
    for (int64_t q = 0; q < queries; ++q) {
      running = std::min(running, row_min[q]);
      shift[q] = std::isfinite(running) ? running : 0.0;
    }
    if (o.placement == SequencePlacement::kOriginal)
      std::fill(shift.begin(), shift.end(), shift.back());
  }

  std::vector<SequenceMatch> matches(queries);
#pragma omp parallel
  {
    internal::SearchWorkspace workspace;
    std::vector<const float*> rows(t.ds + 1);
#pragma omp for schedule(dynamic, 8)
    for (int64_t q = 0; q < queries; ++q) {
      const int64_t first = t.first_query(q);
      if (first < 0 || first + t.ds >= queries) {
        matches[q].query = q;
        matches[q].status = SequenceStatus::kNoSequence;
        continue;
      }
      for (int64_t step = 0; step <= t.ds; ++step) {
        rows[step] = padded.data() + (first + step) * stride;
      }
      matches[q] = internal::SearchSequence(rows.data(), q, refs, shift[q], t, o, k, workspace);
    }
  }
  return matches;
}

std::vector<int64_t> MatchedQueries(const std::vector<SequenceMatch>& matches,
                                    const std::vector<int64_t>& query_indices) {
  std::vector<int64_t> matched;
  for (const int64_t q : query_indices) {
    if (q < 0 || q >= static_cast<int64_t>(matches.size())) {
      throw Error(fmt::format("MatchedQueries: query {} is outside the {} matched queries", q,
                              matches.size()));
    }
    if (matches[q].matched()) matched.push_back(q);
  }
  return matched;
}

std::vector<QueryMatch> ToQueryMatches(const std::vector<SequenceMatch>& matches,
                                       const std::vector<int64_t>& query_indices) {
  std::vector<QueryMatch> out;
  out.reserve(query_indices.size());
  for (const int64_t q : query_indices) {
    if (q < 0 || q >= static_cast<int64_t>(matches.size())) {
      throw Error(fmt::format("ToQueryMatches: query {} is outside the {} matched queries", q,
                              matches.size()));
    }
    const SequenceMatch& s = matches[q];
    if (!s.matched()) {
      throw Error(fmt::format("ToQueryMatches: query {} has no sequence match ({})", q,
                              ToString(s.status)));
    }
    QueryMatch m;
    m.query = static_cast<int64_t>(out.size());
    m.best = s.reference;
    m.distance = static_cast<float>(s.score);
    m.quality = s.uniqueness;
    m.top = s.top;
    m.top_distances = s.top_scores;
    out.push_back(std::move(m));
  }
  return out;
}

}  // namespace vprfilter
