#include <algorithm>
#include <cmath>
#include <cstring>

#include "vprfilter/core/error.h"
#include "vprfilter/matching/distance.h"

namespace vprfilter {
namespace {

// Eight float lanes. GCC's vector extensions define the arithmetic lane by lane, so every
// instruction set the kernel is compiled for (below) sums in exactly the same order.
typedef float V8 __attribute__((vector_size(32)));
typedef int32_t I8 __attribute__((vector_size(32)));

// Helpers take vectors by reference: passing 32-byte vectors by value would depend on the
// instruction set (-Wpsabi), and these are inlined anyway.
inline void Load(V8& v, const float* p) { std::memcpy(&v, p, sizeof(v)); }  // unaligned

// s += |a - b|, lane by lane (the sign bit cleared).
inline void AddAbsDiff(V8& s, const V8& a, const V8& b) {
  const V8 diff = a - b;
  s += __builtin_bit_cast(V8, __builtin_bit_cast(I8, diff) & 0x7fffffff);
}

inline float Sum(const V8& v) {
  return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]));
}

// The tail of the rows (d % 8 values), in order.
inline float Tail(const float* q, const float* r, int64_t from, int64_t d) {
  float s = 0;
  for (int64_t k = from; k < d; ++k) s += std::abs(q[k] - r[k]);
  return s;
}

// Queries per register tile and per panel: a panel of 32 queries (256 KB at D = 2048) stays in
// the L2 cache while every reference row streams past it once, and a tile of 4 queries x 2
// references keeps its 8 accumulators and inputs in registers.
constexpr int64_t kTileQueries = 4, kTileReferences = 2, kPanel = 32;

// Distances of queries [q0, q1) to references [r0, r1) (sums, not yet divided by d).
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__)
__attribute__((target_clones("avx512f", "avx2", "default")))
#endif
void SadPanel(const float* queries, const float* references, int64_t d, int64_t q0, int64_t q1,
              int64_t r0, int64_t r1, float* out, int64_t ld) {
  const int64_t body = d - d % 8;
  for (int64_t r = r0; r < r1; r += kTileReferences) {
    const int64_t nr = std::min(kTileReferences, r1 - r);
    for (int64_t q = q0; q < q1; q += kTileQueries) {
      const int64_t nq = std::min(kTileQueries, q1 - q);
      if (nq == kTileQueries && nr == kTileReferences) {
        const float* a[4] = {queries + q * d, queries + (q + 1) * d, queries + (q + 2) * d,
                             queries + (q + 3) * d};
        const float* b0 = references + r * d;
        const float* b1 = b0 + d;
        V8 s[4][2] = {};
        for (int64_t k = 0; k < body; k += 8) {
          V8 x0, x1, y;
          Load(x0, b0 + k);
          Load(x1, b1 + k);
          for (int i = 0; i < 4; ++i) {
            Load(y, a[i] + k);
            AddAbsDiff(s[i][0], y, x0);
            AddAbsDiff(s[i][1], y, x1);
          }
        }
        for (int i = 0; i < 4; ++i) {
          out[(q + i) * ld + r] = Sum(s[i][0]) + Tail(a[i], b0, body, d);
          out[(q + i) * ld + r + 1] = Sum(s[i][1]) + Tail(a[i], b1, body, d);
        }
        continue;
      }
      // Edges of the panel: one pair at a time, in the same lane order.
      for (int64_t i = q; i < q + nq; ++i) {
        for (int64_t j = r; j < r + nr; ++j) {
          const float* a = queries + i * d;
          const float* b = references + j * d;
          V8 s = {}, x, y;
          for (int64_t k = 0; k < body; k += 8) {
            Load(x, a + k);
            Load(y, b + k);
            AddAbsDiff(s, x, y);
          }
          out[i * ld + j] = Sum(s) + Tail(a, b, body, d);
        }
      }
    }
  }
}

}  // namespace

void SadDistanceBlock(const float* queries, int64_t nq, const float* references, int64_t nr,
                      int64_t d, float* out, int64_t ld) {
  if (d < 1) throw Error("SAD distances need descriptors of length >= 1");
  const int64_t panels = (nq + kPanel - 1) / kPanel;
  const float length = static_cast<float>(d);
#pragma omp parallel for schedule(dynamic, 1)
  for (int64_t p = 0; p < panels; ++p) {
    const int64_t q0 = p * kPanel, q1 = std::min(nq, q0 + kPanel);
    SadPanel(queries, references, d, q0, q1, 0, nr, out, ld);
    for (int64_t i = q0; i < q1; ++i) {
      for (int64_t j = 0; j < nr; ++j) out[i * ld + j] /= length;
    }
  }
}

Tensor SadDistances(const Tensor& queries, const Tensor& references) {
  if (queries.rank() != 2 || references.rank() != 2 || queries.dim(1) != references.dim(1)) {
    throw Error("descriptor matrices must be Q x D and R x D with the same D, got " +
                ShapeToString(queries.shape()) + " and " + ShapeToString(references.shape()));
  }
  Tensor distances({queries.dim(0), references.dim(0)});
  if (distances.size() > 0) {
    SadDistanceBlock(queries.data(), queries.dim(0), references.data(), references.dim(0),
                     queries.dim(1), distances.data(), references.dim(0));
  }
  return distances;
}

}  // namespace vprfilter
