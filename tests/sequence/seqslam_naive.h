#pragma once

// Naive references for the sequence tests: OpenSeqSLAM's doContrastEnhancement.m and
// doFindMatches.m translated line by line (1-based, references x queries, the appended inf row,
// MATLAB's NaN-skipping min), and the causal placement written from its definition. Slow and
// obvious on purpose: the library's search is checked against them on random matrices.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "vprfilter/core/tensor.h"

namespace vprfilter::testing {

struct NaiveMatch {
  bool matched = false;
  int64_t reference = -1;  // 0-based
  double score = 0, ratio = 0;
};

struct NaiveParams {
  int64_t ds = 10;
  double vmin = 0.8, vmax = 1.2;
  bool contrast = true;
  int64_t R = 10, Rwindow = 10;
};

// MATLAB's min over a vector: NaN skipped, first index of the minimum; NaN if all are NaN.
inline std::pair<double, int64_t> MatlabMin(const std::vector<double>& v) {
  double best = NAN;
  int64_t index = 0;
  for (size_t i = 0; i < v.size(); ++i) {
    if (std::isnan(v[i])) continue;
    if (std::isnan(best) || v[i] < best) {
      best = v[i];
      index = static_cast<int64_t>(i);
    }
  }
  return {best, index};
}

// DD(i, j), references x queries, 1-based storage [i][j] with i in 1..n, j in 1..m.
inline std::vector<std::vector<double>> NaiveEnhance(const Tensor& d, const NaiveParams& p,
                                                     bool shift_by_global_min) {
  const int64_t m = d.dim(0), n = d.dim(1);
  std::vector<std::vector<double>> D(n + 2, std::vector<double>(m + 1, 0.0));
  for (int64_t i = 1; i <= n; ++i)
    for (int64_t j = 1; j <= m; ++j) D[i][j] = d.data()[(j - 1) * n + (i - 1)];
  if (!p.contrast) return D;
  std::vector<std::vector<double>> DD = D;
  for (int64_t i = 1; i <= n; ++i) {
    const int64_t a = std::max<int64_t>(1, i - p.R / 2), b = std::min(n, i + p.R / 2);
    for (int64_t j = 1; j <= m; ++j) {
      double mean = 0;
      for (int64_t k = a; k <= b; ++k) mean += D[k][j];
      mean /= static_cast<double>(b - a + 1);
      double var = 0;
      for (int64_t k = a; k <= b; ++k) var += (D[k][j] - mean) * (D[k][j] - mean);
      var /= static_cast<double>(b - a);
      DD[i][j] = static_cast<float>((D[i][j] - mean) / std::sqrt(var));  // single, as MATLAB's
    }
  }
  if (shift_by_global_min) {
    std::vector<double> all;
    for (int64_t i = 1; i <= n; ++i)
      for (int64_t j = 1; j <= m; ++j) all.push_back(DD[i][j]);
    const double mn = MatlabMin(all).first;
    for (int64_t i = 1; i <= n; ++i)
      for (int64_t j = 1; j <= m; ++j) DD[i][j] -= mn;
  }
  return DD;
}

inline std::vector<double> NaiveVelocities(int64_t ds, double vmin, double vmax) {
  std::vector<double> v;
  const double move_min = vmin * ds, move_max = vmax * ds;
  for (double move = move_min; move <= move_max + 1e-10 * std::max(1.0, move_max); move += 1) {
    v.push_back(move / ds);
  }
  return v;
}

// doFindMatches.m: matches(N) for every 0-based query N.
inline std::vector<NaiveMatch> NaiveOriginal(const Tensor& d, NaiveParams p) {
  const int64_t m = d.dim(0), n = d.dim(1);
  std::vector<std::vector<double>> DD = NaiveEnhance(d, p, true);
  p.ds += p.ds % 2;
  const double inf = std::numeric_limits<double>::infinity();
  for (int64_t j = 0; j <= m; ++j) DD[n + 1][j] = inf;  // DD = [DD; inf(1, size(DD, 2))]
  const std::vector<double> v = NaiveVelocities(p.ds, p.vmin, p.vmax);
  std::vector<NaiveMatch> out(m);
  for (int64_t N = p.ds / 2 + 1; N <= m - p.ds / 2; ++N) {
    const int64_t n_start = N - p.ds / 2;
    const int64_t y_max = n + 1;
    std::vector<double> score(y_max);
    for (int64_t s = 1; s <= y_max; ++s) {
      std::vector<double> sums;
      for (const double vk : v) {
        double sum = 0;
        for (int64_t t = 0; t <= p.ds; ++t) {
          const int64_t y = std::min(static_cast<int64_t>(std::floor(t * vk)) + s, y_max);
          sum += DD[y][n_start + t];
        }
        sums.push_back(sum);
      }
      score[s - 1] = MatlabMin(sums).first;
    }
    const auto [min_value, min_pos] = MatlabMin(score);
    const int64_t min_idx = min_pos + 1;
    const int64_t lo = std::max<int64_t>(1, min_idx - p.Rwindow / 2);
    const int64_t hi = std::min<int64_t>(y_max, min_idx + p.Rwindow / 2);
    std::vector<double> outside;
    for (int64_t s = 1; s <= y_max; ++s)
      if (s < lo || s > hi) outside.push_back(score[s - 1]);
    NaiveMatch& r = out[N - 1];
    if (outside.empty() || !std::isfinite(min_value)) continue;
    r.reference = min_idx + p.ds / 2 - 1;
    if (r.reference >= n) continue;
    r.matched = true;
    r.score = min_value;
    r.ratio = min_value / MatlabMin(outside).first;
  }
  return out;
}

// The causal placement from its definition (docs/sequence.md): queries q - ds .. q, trajectories
// indexed by their last reference e, reference e - floor(ds v) + floor(t v) at step t (inf before
// reference 0), the minimum shift over queries 0..q.
inline std::vector<NaiveMatch> NaiveCausal(const Tensor& d, NaiveParams p) {
  const int64_t m = d.dim(0), n = d.dim(1);
  const std::vector<std::vector<double>> DD = NaiveEnhance(d, p, false);
  p.ds += p.ds % 2;
  const std::vector<double> v = NaiveVelocities(p.ds, p.vmin, p.vmax);
  std::vector<NaiveMatch> out(m);
  double running = INFINITY;
  for (int64_t q = 0; q < m; ++q) {
    for (int64_t i = 1; i <= n; ++i) running = std::min(running, DD[i][q + 1]);
    if (q < p.ds) continue;
    const double shift = p.contrast ? running : 0.0;
    std::vector<double> score(n);
    for (int64_t e = 0; e < n; ++e) {
      double best = INFINITY;
      for (const double vk : v) {
        const int64_t length = static_cast<int64_t>(std::floor(p.ds * vk));
        double sum = 0;
        for (int64_t t = 0; t <= p.ds; ++t) {
          const int64_t r = e - length + static_cast<int64_t>(std::floor(t * vk));
          sum += r < 0 ? INFINITY : DD[r + 1][q - p.ds + t + 1] - shift;
        }
        best = std::min(best, sum);
      }
      score[e] = best;
    }
    const auto [min_value, b] = MatlabMin(score);
    const int64_t lo = std::max<int64_t>(0, b - p.Rwindow / 2);
    const int64_t hi = std::min<int64_t>(n - 1, b + p.Rwindow / 2);
    double second = INFINITY;
    for (int64_t e = 0; e < n; ++e)
      if (e < lo || e > hi) second = std::min(second, score[e]);
    if (!std::isfinite(min_value) || (lo == 0 && hi == n - 1)) continue;
    out[q] = {true, b, min_value, std::isinf(second) ? 0.0 : min_value / second};
  }
  return out;
}

}  // namespace vprfilter::testing
