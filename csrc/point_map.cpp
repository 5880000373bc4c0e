#include "point_map.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#if defined(__SSE2__)
#include <emmintrin.h>  // SSE2: baseline x86-64
#endif
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>  // AVX2, only in functions compiled for it and chosen at run time
#endif

namespace navfusion {
namespace {

// float32 squared distance, evaluated left to right without FMA (the build sets
// -ffp-contract=off) so that it is bit-identical to numpy's float32 arithmetic.
inline float dist2(float ax, float ay, float az, float bx, float by, float bz) {
  const float dx = bx - ax, dy = by - ay, dz = bz - az;
  return dx * dx + dy * dy + dz * dz;
}

// Octant of b as seen from a.
inline int octant(float ax, float ay, float az, float bx, float by, float bz) {
  return (bx >= ax) << 2 | (by >= ay) << 1 | int(bz >= az);
}

// A chunk's slots seen from p: d2[s] = dist2(p, slot s) (the same float32 operations, no FMA),
// and (view_chunk) the octant codes of the slots seen from p and of p seen from them. With
// SSE2 the 3 slots are one register: x and y are loaded with a neighbouring coordinate in
// lane 3 (ignored), z from one float earlier and rotated, so no lane computes on a
// non-coordinate. Elsewhere plain loops.
inline void chunk_dist2(const Chunk& ch, float px, float py, float pz, float* d2 /* 16-aligned, 4 */) {
#if defined(__SSE2__)
  const __m128 dx = _mm_sub_ps(_mm_loadu_ps(ch.x), _mm_set1_ps(px));
  const __m128 dy = _mm_sub_ps(_mm_loadu_ps(ch.y), _mm_set1_ps(py));
  const __m128 zr = _mm_loadu_ps(ch.y + Chunk::kCapacity - 1);  // y2 z0 z1 z2
  const __m128 dz = _mm_sub_ps(_mm_shuffle_ps(zr, zr, _MM_SHUFFLE(0, 3, 2, 1)), _mm_set1_ps(pz));
  _mm_store_ps(d2, _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)), _mm_mul_ps(dz, dz)));
#else
  for (int s = 0; s < Chunk::kCapacity; ++s) d2[s] = dist2(px, py, pz, ch.x[s], ch.y[s], ch.z[s]);
#endif
}
struct SlotView {
  alignas(16) float d2[4];
  alignas(16) int32_t o[4], oj[4];  // octant of slot s seen from p (coordinates >=) and of p seen from it (<=)
  unsigned in_range;                // bit s: lo2 <= d2[s] <= hi2
};
inline void view_chunk(const Chunk& ch, float px, float py, float pz, float lo2, float hi2, SlotView& v) {
  static_assert(Chunk::kCapacity == 3, "one SSE register per coordinate, lane 3 spare");
#if defined(__SSE2__)
  const __m128 PX = _mm_set1_ps(px), PY = _mm_set1_ps(py), PZ = _mm_set1_ps(pz);
  const __m128 X = _mm_loadu_ps(ch.x), Y = _mm_loadu_ps(ch.y);
  const __m128 zr = _mm_loadu_ps(ch.y + Chunk::kCapacity - 1);  // y2 z0 z1 z2
  const __m128 Z = _mm_shuffle_ps(zr, zr, _MM_SHUFFLE(0, 3, 2, 1));
  const __m128 dx = _mm_sub_ps(X, PX), dy = _mm_sub_ps(Y, PY), dz = _mm_sub_ps(Z, PZ);
  const __m128 d2 = _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)), _mm_mul_ps(dz, dz));
  _mm_store_ps(v.d2, d2);
  v.in_range = unsigned(_mm_movemask_ps(_mm_and_ps(_mm_cmpge_ps(d2, _mm_set1_ps(lo2)), _mm_cmple_ps(d2, _mm_set1_ps(hi2)))));
  // Octant codes of all lanes at once: 4 [x >=] + 2 [y >=] + [z >=] from the comparison masks.
  auto code = [](__m128 mx, __m128 my, __m128 mz) {
    const __m128i c = _mm_or_si128(_mm_or_si128(_mm_and_si128(_mm_castps_si128(mx), _mm_set1_epi32(4)),
                                                _mm_and_si128(_mm_castps_si128(my), _mm_set1_epi32(2))),
                                   _mm_and_si128(_mm_castps_si128(mz), _mm_set1_epi32(1)));
    return c;
  };
  _mm_store_si128(reinterpret_cast<__m128i*>(v.o), code(_mm_cmpge_ps(X, PX), _mm_cmpge_ps(Y, PY), _mm_cmpge_ps(Z, PZ)));
  _mm_store_si128(reinterpret_cast<__m128i*>(v.oj), code(_mm_cmple_ps(X, PX), _mm_cmple_ps(Y, PY), _mm_cmple_ps(Z, PZ)));
#else
  v.in_range = 0;
  for (int s = 0; s < Chunk::kCapacity; ++s) {
    v.d2[s] = dist2(px, py, pz, ch.x[s], ch.y[s], ch.z[s]);
    v.in_range |= unsigned(v.d2[s] >= lo2 && v.d2[s] <= hi2) << s;
    v.o[s] = octant(px, py, pz, ch.x[s], ch.y[s], ch.z[s]);
    v.oj[s] = int(ch.x[s] <= px) << 2 | int(ch.y[s] <= py) << 1 | int(ch.z[s] <= pz);
  }
#endif
}

// Sum of f(0) + ... + f(n - 1) in 8 independent lanes (two SSE registers): no serial
// dependency chain, so the compiler vectorises it. The AVX2 row fusion (fuse_row_avx2_t)
// adds in the same lanes and reduction tree, so fusion is bit for bit the same on both paths.
template <class F>
inline float lane_sum(int n, F&& f) {
  float a[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  int k = 0;
  for (; k + 8 <= n; k += 8)
    for (int l = 0; l < 8; ++l) a[l] += f(k + l);
  for (int l = 0; k < n; ++k, ++l) a[l] += f(k);
  return ((a[0] + a[4]) + (a[1] + a[5])) + ((a[2] + a[6]) + (a[3] + a[7]));
}

// Natural log of a positive normal float, |error| < 2e-6 (float rounding of the exponent
// term dominates): log(m 2^e) = e ln 2 + 2 atanh(s), s = (m - 1) / (m + 1), m in [1, 2).
// Branch-free, so loops over it vectorise.
inline float fast_log(float x) {
  uint32_t u;
  std::memcpy(&u, &x, sizeof u);
  const float e = float(int32_t(u >> 23) - 127);
  u = (u & 0x007fffffu) | 0x3f800000u;
  float m;
  std::memcpy(&m, &u, sizeof m);
  const float s = (m - 1.0f) / (m + 1.0f), s2 = s * s;
  const float series =
      s * (2.0f + s2 * (2.0f / 3 + s2 * (2.0f / 5 + s2 * (2.0f / 7 + s2 * (2.0f / 9 + s2 * (2.0f / 11 + s2 * (2.0f / 13)))))));
  return e * 0.693147180559945f + series;
}

// The log-probability rows the KL reads are quantised (PointMap::qlogp_): q[k] =
// round(log(p[k] + 1e-6) * kLogScale) as int16 (|log| <= 13.82, so |q| <= 28295), abs error
// <= 1 / (2 kLogScale) = 2.4e-4 per class, hence <= 2.4e-4 on a KL; a row is 32 int16 = one
// cache line for M <= 30 (instead of 2-3 lines of float32), and its last 4 bytes hold the
// point's exact self term sum_k p[k] log(p[k] + 1e-6) as a float.
constexpr float kLogScale = 2048.0f;

inline float row_self(const int16_t* q, int W) {
  float v;
  std::memcpy(&v, q + W - 2, sizeof v);
  return v;
}

// Requests every cache line of a row of M floats: rows are not aligned to lines (84-byte rows
// at M = 21 start at 16 different offsets in a line), so a row spans up to three lines, and
// its two ends alone miss the middle one for a quarter of the rows. The line 64 bytes after
// the start is always the second line.
__attribute__((always_inline)) inline void prefetch_row(const float* row, int M) {
  __builtin_prefetch(row);
  for (int k = 16; k < M - 1; k += 16) __builtin_prefetch(row + k);
  __builtin_prefetch(row + M - 1);
}

// The rows a refresh reads are scattered, so they are requested a few points ahead:
// the probability and qlogp rows of point idx[s] for the log pass (if s < n) ...
__attribute__((always_inline)) inline void prefetch_log_rows(const RowStore<float>& probs, const RowStore<int16_t>& qlogp, const int32_t* idx,
                              size_t s, size_t n, int M) {
  if (s >= n) return;
  prefetch_row(probs.row(idx[s]), M);
  __builtin_prefetch(qlogp.row(idx[s]), 1);
}
// ... and, for the KL, its links, its probabilities and its self term.
__attribute__((always_inline)) inline void prefetch_kl_rows(const RowStore<float>& probs, const RowStore<int16_t>& qlogp,
                             const RowStore<int32_t>& links, const int32_t* idx, size_t s, size_t n, int M) {
  if (s >= n) return;
  const int32_t a = idx[s];
  __builtin_prefetch(links.row(a));
  prefetch_row(probs.row(a), M);
  __builtin_prefetch(qlogp.row(a) + qlogp.width() - 2);
}

// qlogp row (and self term) of the points idx[0..n) from their probability rows.
void log_rows(const RowStore<float>& probs, RowStore<int16_t>& qlogp, const int32_t* idx, size_t n, int M) {
  constexpr size_t kAhead = 4;  // the rows are scattered: request them early
  const int W = qlogp.width();
  float lp[4096];
  for (size_t s = 0; s < n; ++s) {
    prefetch_log_rows(probs, qlogp, idx, s + kAhead, n, M);
    const float* __restrict p = probs.row(idx[s]);
    int16_t* __restrict q = qlogp.row(idx[s]);
    for (int k = 0; k < M; ++k) lp[k] = fast_log(p[k] + PointMap::kLogEps);
    const float self = lane_sum(M, [p, &lp](int k) { return p[k] * lp[k]; });
    // Round to nearest: lp * scale <= 0.5 always (p <= 1), so truncating x - 0.5 toward zero
    // rounds x.
    for (int k = 0; k < M; ++k) q[k] = int16_t(int32_t(lp[k] * kLogScale - 0.5f));
    for (int k = M; k < W - 2; ++k) q[k] = 0;
    std::memcpy(q + W - 2, &self, sizeof self);
  }
}

// out[i] = max over the links j of i of KL(p_i || p_j) (0 without links) for i in idx[0..n):
// self_i - sum_k p_i[k] q_j[k] / kLogScale.
void kl_rows(const RowStore<float>& probs, const RowStore<int16_t>& qlogp, const RowStore<int32_t>& links,
                       const int32_t* idx, size_t n, int M, RowStore<float>& out) {
  // The rows are scattered in memory, so they are requested early, in two stages: the point's
  // own rows (links, probs, self term) kFar places ahead, the log-prob rows of its links
  // kNear places ahead (its link row has arrived by then). A row of M floats is not aligned
  // to a cache line: both ends are requested.
  constexpr size_t kFar = 8, kNear = 4;
  const int W = qlogp.width();
  for (size_t s = 0; s < n; ++s) {
    prefetch_kl_rows(probs, qlogp, links, idx, s + kFar, n, M);
    if (s + kNear < n) {
      const int32_t* la = links.row(idx[s + kNear]);
      for (int o = 0; o < PointMap::kOctants; ++o)
        if (la[o] >= 0) {
          __builtin_prefetch(qlogp.row(la[o]));
          __builtin_prefetch(qlogp.row(la[o]) + M - 1);
        }
    }
    const int32_t i = idx[s];
    const float* p = probs.row(i);
    const float self = row_self(qlogp.row(i), W);
    float best = 0.0f;
    bool any = false;
    const int32_t* L = links.row(i);
    for (int o = 0; o < PointMap::kOctants; ++o) {
      const int32_t j = L[o];
      if (j < 0) continue;
      const int16_t* lq = qlogp.row(j);
      const float kl = self - lane_sum(M, [p, lq](int k) { return p[k] * float(lq[k]); }) * (1.0f / kLogScale);
      if (!any || kl > best) best = kl;
      any = true;
    }
    out[i] = best;
  }
}

constexpr uint8_t kProbsChangedFlag = 1;  // = kProbsChanged below (bit 0 of flags_)

#if defined(__x86_64__) && defined(__GNUC__)
#define NF_HAVE_AVX2_KL 1
// kl_rows for AVX2 machines, chosen at run time (the wheel's baseline is SSE2): the 8
// neighbour dot products of a point are accumulated in 8 registers and reduced together with
// a horizontal-add tree, and the row tail (M % 8 classes) of p is read with a masked load
// (zeros), so a point costs about 2 loads, a conversion and a multiply-add per 8 classes and
// link. The quantised rows are read whole 8 at a time: lanes past M read the row's padding
// (finite values) and are multiplied by the zero lanes of p. Same sums up to the order of the
// additions.
__attribute__((target("avx2"))) inline __m256 madd(__m256 a, __m256 b, float c) {
  return _mm256_add_ps(_mm256_set1_ps(c), _mm256_mul_ps(a, b));  // no FMA: as the scalar code
}

// fast_log of 8 lanes: the same float operations as fast_log, so the same values.
__attribute__((target("avx2"))) inline __m256 fast_log8(__m256 x) {
  const __m256i u = _mm256_castps_si256(x);
  const __m256 e = _mm256_cvtepi32_ps(_mm256_sub_epi32(_mm256_srli_epi32(u, 23), _mm256_set1_epi32(127)));
  const __m256 m = _mm256_castsi256_ps(
      _mm256_or_si256(_mm256_and_si256(u, _mm256_set1_epi32(0x007fffff)), _mm256_set1_epi32(0x3f800000)));
  const __m256 one = _mm256_set1_ps(1.0f);
  const __m256 s = _mm256_div_ps(_mm256_sub_ps(m, one), _mm256_add_ps(m, one));
  const __m256 s2 = _mm256_mul_ps(s, s);
  __m256 t = _mm256_set1_ps(2.0f / 13);
  t = madd(s2, t, 2.0f / 11);
  t = madd(s2, t, 2.0f / 9);
  t = madd(s2, t, 2.0f / 7);
  t = madd(s2, t, 2.0f / 5);
  t = madd(s2, t, 2.0f / 3);
  t = madd(s2, t, 2.0f);
  return _mm256_add_ps(_mm256_mul_ps(e, _mm256_set1_ps(0.693147180559945f)), _mm256_mul_ps(s, t));
}

// log_rows for AVX2 machines: 8 classes at a time, the row tail read with a masked load
// (zeros: they add 0 to the self term and give finite padding that the KL multiplies by 0).
__attribute__((target("avx2"))) void log_rows_avx2(const RowStore<float>& probs, RowStore<int16_t>& qlogp,
                                                   const int32_t* idx, size_t n, int M) {
  constexpr size_t kAhead = 8;  // the rows are scattered: requested 8 rows ahead (4: 7 % slower)
  const int W = qlogp.width();
  const int nch = (M + 7) / 8, tail = M % 8;
  alignas(32) int32_t mask_bits[8];
  for (int l = 0; l < 8; ++l) mask_bits[l] = (tail == 0 || l < tail) ? -1 : 0;
  const __m256i tmask = _mm256_load_si256(reinterpret_cast<const __m256i*>(mask_bits));
  const __m256 eps = _mm256_set1_ps(PointMap::kLogEps), scale = _mm256_set1_ps(kLogScale), half = _mm256_set1_ps(0.5f);
  if (W == 32 && nch <= 4) {
    // One cache line a row (M <= 30; rows are line-aligned): the row is assembled in two
    // registers (the chunks, zeros after them, the self term in the last 4 bytes) and written
    // with two aligned stores, not up to 12 small ones. The same bytes.
    for (size_t s = 0; s < n; ++s) {
      prefetch_log_rows(probs, qlogp, idx, s + kAhead, n, M);
      const float* p = probs.row(idx[s]);
      int16_t* q = qlogp.row(idx[s]);
      __m256 acc = _mm256_setzero_ps();
      __m128i part[4] = {_mm_setzero_si128(), _mm_setzero_si128(), _mm_setzero_si128(), _mm_setzero_si128()};
#pragma GCC unroll 4
      for (int c = 0; c < 4; ++c) {
        if (c >= nch) break;
        const __m256 pc = c == nch - 1 ? _mm256_maskload_ps(p + 8 * c, tmask) : _mm256_loadu_ps(p + 8 * c);
        const __m256 v = fast_log8(_mm256_add_ps(pc, eps));
        acc = _mm256_add_ps(acc, _mm256_mul_ps(pc, v));
        const __m256i qi = _mm256_cvttps_epi32(_mm256_sub_ps(_mm256_mul_ps(v, scale), half));
        part[c] = _mm_packs_epi32(_mm256_castsi256_si128(qi), _mm256_extracti128_si256(qi, 1));
      }
      __m128 h = _mm_add_ps(_mm256_castps256_ps128(acc), _mm256_extractf128_ps(acc, 1));
      h = _mm_add_ps(h, _mm_movehl_ps(h, h));
      h = _mm_add_ss(h, _mm_shuffle_ps(h, h, 1));
      part[3] = _mm_insert_epi32(part[3], _mm_cvtsi128_si32(_mm_castps_si128(h)), 3);  // the self term
      _mm256_store_si256(reinterpret_cast<__m256i*>(q), _mm256_set_m128i(part[1], part[0]));
      _mm256_store_si256(reinterpret_cast<__m256i*>(q + 16), _mm256_set_m128i(part[3], part[2]));
    }
    return;
  }
  for (size_t s = 0; s < n; ++s) {
    prefetch_log_rows(probs, qlogp, idx, s + kAhead, n, M);
    const float* p = probs.row(idx[s]);
    int16_t* q = qlogp.row(idx[s]);
    __m256 acc = _mm256_setzero_ps();
    for (int c = 0; c < nch; ++c) {
      const __m256 pc = c == nch - 1 ? _mm256_maskload_ps(p + 8 * c, tmask) : _mm256_loadu_ps(p + 8 * c);
      const __m256 v = fast_log8(_mm256_add_ps(pc, eps));
      acc = _mm256_add_ps(acc, _mm256_mul_ps(pc, v));
      // Round to nearest: v * scale <= 0.5 (p <= 1), so truncating x - 0.5 rounds x.
      const __m256i qi = _mm256_cvttps_epi32(_mm256_sub_ps(_mm256_mul_ps(v, scale), half));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(q + 8 * c),
                       _mm_packs_epi32(_mm256_castsi256_si128(qi), _mm256_extracti128_si256(qi, 1)));
    }
    for (int k = 8 * nch; k < W - 2; ++k) q[k] = 0;
    __m128 h = _mm_add_ps(_mm256_castps256_ps128(acc), _mm256_extractf128_ps(acc, 1));
    h = _mm_add_ps(h, _mm_movehl_ps(h, h));
    h = _mm_add_ss(h, _mm_shuffle_ps(h, h, 1));
    const float self = _mm_cvtss_f32(h);
    std::memcpy(q + W - 2, &self, sizeof self);
  }
}

// Classes 8c..8c+7 of a quantised row as floats.
__attribute__((target("avx2"))) inline __m256 qchunk(const int16_t* row, int c) {
  return _mm256_cvtepi32_ps(_mm256_cvtepi16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(row + 8 * c))));
}

// NCH = ceil(M / 8) chunks of 8 classes known at compile time (0: any M, a run-time loop):
// then p's chunks and the 8 accumulators stay in registers.
template <int NCH>
__attribute__((target("avx2"))) void kl_rows_avx2_t(const RowStore<float>& probs, const RowStore<int16_t>& qlogp,
                                                    const RowStore<int32_t>& links, const int32_t* idx, size_t n,
                                                    int M, RowStore<float>& out) {
  const int full = M / 8, tail = M % 8;
  const int W = qlogp.width();
  alignas(32) int32_t mask_bits[8];
  for (int l = 0; l < 8; ++l) mask_bits[l] = (tail == 0 || l < tail) ? -1 : 0;
  const __m256i tmask = _mm256_load_si256(reinterpret_cast<const __m256i*>(mask_bits));
  const __m256 neg_inf = _mm256_set1_ps(-std::numeric_limits<float>::infinity());
  // 24 / 12 ahead, not 8 / 4: a point costs only ~100 cycles here, so 8 points ahead was less
  // than one L3 latency when the memory is busy (NF_PROFILE, 6 alternations: KL 0.343 -> 0.311
  // ms per refresh at the minimum; 48 / 24 is slower).
  constexpr size_t kFar = 24, kNear = 12;
  // The neighbours' row addresses are computed once, kNear points ahead, when they are
  // requested, and kept in a ring (a missing link: the point's own row, masked out below).
  constexpr size_t kRing = 16;
  static_assert(kRing > kNear && (kRing & (kRing - 1)) == 0, "ring of a power of two");
  const int16_t* ring[kRing][PointMap::kOctants];
  auto rows_of = [&](size_t t) {
    const int32_t a = idx[t];
    const int32_t* la = links.row(a);
    const int16_t** r = ring[t & (kRing - 1)];
    // The row index is selected with a mask, not by a conditional (GCC compiles that to a
    // branch per link, and which octants are empty is a coin toss: 38 % of links are -1).
    for (int o = 0; o < PointMap::kOctants; ++o) {
      const int32_t none = la[o] >> 31;  // all ones for -1
      r[o] = qlogp.row(size_t((la[o] & ~none) | (a & none)));
    }
  };
  for (size_t t = 0; t < std::min(n, kNear); ++t) rows_of(t);
  for (size_t s = 0; s < n; ++s) {
    prefetch_kl_rows(probs, qlogp, links, idx, s + kFar, n, M);
    if (s + kNear < n) {
      rows_of(s + kNear);
      const int16_t* const* r = ring[(s + kNear) & (kRing - 1)];
      for (int o = 0; o < PointMap::kOctants; ++o) {
        __builtin_prefetch(r[o]);
        if (W > 32) __builtin_prefetch(r[o] + M - 1);
      }
    }
    const int32_t i = idx[s];
    const float* p = probs.row(i);
    const int16_t* lp = qlogp.row(i);
    const int32_t* L = links.row(i);
    const __m256i Lv = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(L));
    const __m256 valid = _mm256_castsi256_ps(_mm256_cmpgt_epi32(Lv, _mm256_set1_epi32(-1)));
    const int16_t* const* q = ring[s & (kRing - 1)];
    __m256 acc[PointMap::kOctants];
    if (NCH > 0) {
#pragma GCC unroll 4
      for (int c = 0; c < (NCH > 0 ? NCH : 1); ++c) {
        const __m256 pc = c == NCH - 1 ? _mm256_maskload_ps(p + 8 * c, tmask) : _mm256_loadu_ps(p + 8 * c);
#pragma GCC unroll 8
        for (int o = 0; o < PointMap::kOctants; ++o) {
          const __m256 prod = _mm256_mul_ps(pc, qchunk(q[o], c));
          acc[o] = c == 0 ? prod : _mm256_add_ps(acc[o], prod);
        }
      }
    } else {
      for (int o = 0; o < PointMap::kOctants; ++o) acc[o] = _mm256_setzero_ps();
      for (int c = 0; c < full + (tail != 0); ++c) {
        const __m256 pc = c == full ? _mm256_maskload_ps(p + 8 * c, tmask) : _mm256_loadu_ps(p + 8 * c);
        for (int o = 0; o < PointMap::kOctants; ++o) acc[o] = _mm256_add_ps(acc[o], _mm256_mul_ps(pc, qchunk(q[o], c)));
      }
    }
    const float self = row_self(lp, W);
    // sums[o] = total of acc[o]: hadd tree, then the two 128-bit halves added.
    const __m256 t0 = _mm256_hadd_ps(_mm256_hadd_ps(acc[0], acc[1]), _mm256_hadd_ps(acc[2], acc[3]));
    const __m256 t1 = _mm256_hadd_ps(_mm256_hadd_ps(acc[4], acc[5]), _mm256_hadd_ps(acc[6], acc[7]));
    const __m256 sums = _mm256_add_ps(_mm256_permute2f128_ps(t0, t1, 0x20), _mm256_permute2f128_ps(t0, t1, 0x31));
    const __m256 kl = _mm256_sub_ps(_mm256_set1_ps(self), _mm256_mul_ps(sums, _mm256_set1_ps(1.0f / kLogScale)));
    // The maximum over the valid lanes (-inf elsewhere), reduced in registers.
    __m256 m8 = _mm256_blendv_ps(neg_inf, kl, valid);
    __m128 m4 = _mm_max_ps(_mm256_castps256_ps128(m8), _mm256_extractf128_ps(m8, 1));
    m4 = _mm_max_ps(m4, _mm_movehl_ps(m4, m4));
    m4 = _mm_max_ss(m4, _mm_shuffle_ps(m4, m4, 1));
    const float best = _mm_cvtss_f32(m4);
    out[i] = best == -std::numeric_limits<float>::infinity() ? 0.0f : best;
  }
}

bool fuse_row(float* s, const float* in, float inv, int M);  // below
bool check_rows(const float* probs, int64_t n, int M, float vmax, float* inv_sum);  // below

// The tail mask of a row of M floats (all lanes of the last chunk where M % 8 == 0).
__attribute__((target("avx2"))) inline __m256i row_tail_mask(int M) {
  const int tail = M % 8;
  alignas(32) int32_t mask_bits[8];
  for (int l = 0; l < 8; ++l) mask_bits[l] = (tail == 0 || l < tail) ? -1 : 0;
  return _mm256_load_si256(reinterpret_cast<const __m256i*>(mask_bits));
}

// fuse_row_avx2_t's work with the tail mask given (NCH > 0).
template <int NCH>
__attribute__((target("avx2"), always_inline)) inline bool fuse_row_avx2_m(float* s, const float* in, float inv,
                                                                         __m256i tmask) {
  const __m256 vinv = _mm256_set1_ps(inv);
  __m256 f[NCH];
  __m256 acc = _mm256_setzero_ps();
#pragma GCC unroll 4
  for (int c = 0; c < NCH; ++c) {
    const bool last = c == NCH - 1;
    const __m256 sv = last ? _mm256_maskload_ps(s + 8 * c, tmask) : _mm256_loadu_ps(s + 8 * c);
    const __m256 pv = _mm256_mul_ps(last ? _mm256_maskload_ps(in + 8 * c, tmask) : _mm256_loadu_ps(in + 8 * c), vinv);
    f[c] = _mm256_max_ps(sv, pv);  // sv > pv ? sv : pv, as the portable code
    acc = _mm256_add_ps(acc, f[c]);
  }
  __m128 b = _mm_add_ps(_mm256_castps256_ps128(acc), _mm256_extractf128_ps(acc, 1));  // a0+a4, a1+a5, ...
  b = _mm_hadd_ps(b, b);                                                                // (a0+a4)+(a1+a5), ...
  const float sum = _mm_cvtss_f32(_mm_add_ss(b, _mm_shuffle_ps(b, b, 1)));
  const __m256 vn = _mm256_set1_ps(1.0f / sum);
  __m256i diff = _mm256_setzero_si256();
#pragma GCC unroll 4
  for (int c = 0; c < NCH; ++c) {
    const bool last = c == NCH - 1;
    const __m256 v = _mm256_mul_ps(f[c], vn);
    const __m256 old = last ? _mm256_maskload_ps(s + 8 * c, tmask) : _mm256_loadu_ps(s + 8 * c);
    diff = _mm256_or_si256(diff, _mm256_xor_si256(_mm256_castps_si256(v), _mm256_castps_si256(old)));
    if (last) {
      _mm256_maskstore_ps(s + 8 * c, tmask, v);
    } else {
      _mm256_storeu_ps(s + 8 * c, v);
    }
  }
  return !_mm256_testz_si256(diff, diff);
}

// Paper eq. 1 for one row: s = normalise(max(s, in * inv)) per class, with the same float
// operations in the same order as the portable code (lane_sum's 8 lanes and its reduction
// tree), so bit for bit the same values; the tail lanes are masked (zeros in, nothing out).
// Returns whether any bit of s changed. NCH = ceil(M / 8) at compile time, or 0 for any M.
template <int NCH>
__attribute__((target("avx2"))) bool fuse_row_avx2_t(float* s, const float* in, float inv, int M) {
  constexpr int kN = NCH > 0 ? NCH : 1;
  if (NCH > 0) return fuse_row_avx2_m<kN>(s, in, inv, row_tail_mask(M));
  return fuse_row(s, in, inv, M);  // any M: the portable code
}

// integrate()'s phase 3 (fusions and appends in row order) for AVX2 machines, NCH = ceil(M / 8)
// > 0 at compile time: the loop of PointMap::integrate with the row fusion inlined and its tail
// mask made once per call (through fuse_row_avx2 it was a call, a dispatch on M and a mask per
// row). The same fusions, flags and dirty list. append(r) appends row r and returns its index.
template <int NCH, class Append>
__attribute__((target("avx2"))) size_t fuse_append_rows_avx2_t(RowStore<float>& probs, RowStore<uint8_t>& flags,
                                                               const int32_t* target, int32_t first_new,
                                                               const float* in_rows, const float* inv_sum, int64_t n,
                                                               int M, int64_t ahead, int32_t* dp, size_t nd,
                                                               Append&& append) {
  const __m256i tmask = row_tail_mask(M);
  for (int64_t r = 0; r < n; ++r) {
    if (r + ahead < n && target[r + ahead] >= 0 && target[r + ahead] < first_new) {
      prefetch_row(probs.row(target[r + ahead]), M);
    }
    const int32_t q = target[r];
    if (q >= 0) {
      dp[nd] = q;
      const bool changed = fuse_row_avx2_m<NCH>(probs.row(q), in_rows + r * M, inv_sum[r], tmask);
      // Unchanged probabilities (e.g. the same one-hot label again) leave the KL cache valid.
      uint8_t& f = flags[q];
      const bool newly = changed & !(f & kProbsChangedFlag);
      f |= changed ? kProbsChangedFlag : 0;
      nd += newly;
    } else {
      dp[nd++] = append(r);
    }
  }
  return nd;
}

__attribute__((target("avx2"))) bool fuse_row_avx2(float* s, const float* in, float inv, int M) {
  switch ((M + 7) / 8) {
    case 1: return fuse_row_avx2_t<1>(s, in, inv, M);
    case 2: return fuse_row_avx2_t<2>(s, in, inv, M);
    case 3: return fuse_row_avx2_t<3>(s, in, inv, M);
    case 4: return fuse_row_avx2_t<4>(s, in, inv, M);
    default: return fuse_row_avx2_t<0>(s, in, inv, M);
  }
}

// The scan phase of PointMap::nearest_stored for AVX2 machines: per row the minimum (d2, index)
// key over its 8 head chunks and their chains, 4 keys at a time: a chunk's 3 slots (lane 3,
// a mix of neighbouring coordinates, forced to the largest key) become 64-bit keys d2 bits
// << 32 | index in one register and are reduced with a 64-bit compare (keys are < 2^63, so
// signed order is unsigned order). The same keys and minimum as the portable code.
__attribute__((target("avx2"))) inline void scan_chunk_avx2(const Chunk& ch, __m128 PX, __m128 PY, __m128 PZ,
                                                            __m256i lane3, __m256i& best) {
  const __m128 dx = _mm_sub_ps(_mm_loadu_ps(ch.x), PX);
  const __m128 dy = _mm_sub_ps(_mm_loadu_ps(ch.y), PY);
  const __m128 zr = _mm_loadu_ps(ch.y + Chunk::kCapacity - 1);  // y2 z0 z1 z2
  const __m128 dz = _mm_sub_ps(_mm_shuffle_ps(zr, zr, _MM_SHUFFLE(0, 3, 2, 1)), PZ);
  const __m128 d2 = _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)), _mm_mul_ps(dz, dz));
  const __m256i hi = _mm256_slli_epi64(_mm256_cvtepu32_epi64(_mm_castps_si128(d2)), 32);
  const __m256i lo = _mm256_cvtepu32_epi64(_mm_loadu_si128(reinterpret_cast<const __m128i*>(ch.id)));
  const __m256i key = _mm256_or_si256(_mm256_or_si256(hi, lo), lane3);
  best = _mm256_blendv_epi8(best, key, _mm256_cmpgt_epi64(best, key));
}

// The second chunks of a row's 8 candidate blocks, for the merge scans: almost half of the
// rows meet a block of more than one chunk (0.7 such chunks a row), but which of the 8 does
// is unpredictable, so instead of a branch per block the existing second chunks are listed
// without branching (more[0..n)), and the first two entries (the empty chunk where there are
// fewer) are scanned unconditionally; only more than two, or a third chunk in a block (0.5 %
// of the rows together), take a branch. Returns n; more needs room for 10.
inline int further_chunks(const Chunk* const* heads, int32_t* more) {
  int n = 0;
  for (int c = 0; c < 8; ++c) {
    const int32_t h = heads[c]->next;
    more[n] = h;
    n += h >= 0;
  }
  more[n] = more[n + 1] = BlockGrid::kNoChunk;
  return n;
}

// A row's minimum key (d2 bits << 32 | index; `none` when no stored point is nearer than the
// merge radius) as the nearest index (-1: none) and its squared distance (merge2: none).
inline void store_nearest(uint64_t key, int64_t none, float merge2, int32_t& best, float& d2) {
  const bool found = key != uint64_t(none);
  const uint32_t bits = uint32_t(key >> 32);
  float best_d2;
  std::memcpy(&best_d2, &bits, sizeof best_d2);
  best = found ? int32_t(uint32_t(key)) : -1;
  d2 = found ? best_d2 : merge2;
}

__attribute__((target("avx2"))) void scan_rows_avx2(const BlockGrid& grid, const Chunk* const (*heads)[8],
                                                    const float* points, int m, float merge2, int32_t* best_out,
                                                    float* d2_out) {
  const __m256i lane3 = _mm256_set_epi64x(0x7fffffffffffffffLL, 0, 0, 0);
  uint32_t none_bits;
  std::memcpy(&none_bits, &merge2, sizeof none_bits);
  const int64_t none = int64_t(uint64_t(none_bits) << 32);
  for (int b = 0; b < m; ++b) {
    const float* p = points + b * 3;
    const __m128 PX = _mm_set1_ps(p[0]), PY = _mm_set1_ps(p[1]), PZ = _mm_set1_ps(p[2]);
    __m256i best = _mm256_set1_epi64x(none);
    for (int c = 0; c < 8; ++c) scan_chunk_avx2(*heads[b][c], PX, PY, PZ, lane3, best);
    int32_t more[10];
    const int nm = further_chunks(heads[b], more);
    scan_chunk_avx2(grid.chunk(more[0]), PX, PY, PZ, lane3, best);
    scan_chunk_avx2(grid.chunk(more[1]), PX, PY, PZ, lane3, best);
    if (__builtin_expect(nm > 2 || grid.chunk(more[0]).next >= 0 || grid.chunk(more[1]).next >= 0, 0))
      for (int k = 0; k < nm; ++k)  // the rare rest: everything after the first two, and deeper chains
        for (int32_t h = k < 2 ? grid.chunk(more[k]).next : more[k]; h >= 0; h = grid.chunk(h).next)
          scan_chunk_avx2(grid.chunk(h), PX, PY, PZ, lane3, best);
    const __m128i a = _mm256_castsi256_si128(best), c2 = _mm256_extracti128_si256(best, 1);
    const __m128i m2 = _mm_blendv_epi8(a, c2, _mm_cmpgt_epi64(a, c2));
    const __m128i m1 = _mm_unpackhi_epi64(m2, m2);
    const __m128i mm = _mm_blendv_epi8(m2, m1, _mm_cmpgt_epi64(m2, m1));
    store_nearest(uint64_t(_mm_cvtsi128_si64(mm)), none, merge2, best_out[b], d2_out[b]);
  }
}

// scan_rows_avx2 for AVX-512 machines (256-bit registers only): a chunk's 3 keys are formed by
// one two-source permute (index in the low half of each 64-bit lane, d2 bits in the high
// half) and folded into the minimum by one masked unsigned 64-bit minimum (lane 3 left out).
// The same keys and minimum.
__attribute__((target("avx512f,avx512vl,avx2"))) inline void scan_chunk_avx512(const Chunk& ch, __m128 PX, __m128 PY,
                                                                               __m128 PZ, __m256i idx, __m256i& best) {
  const __m128 dx = _mm_sub_ps(_mm_loadu_ps(ch.x), PX);
  const __m128 dy = _mm_sub_ps(_mm_loadu_ps(ch.y), PY);
  const __m128 zr = _mm_loadu_ps(ch.y + Chunk::kCapacity - 1);  // y2 z0 z1 z2
  const __m128 dz = _mm_sub_ps(_mm_shuffle_ps(zr, zr, _MM_SHUFFLE(0, 3, 2, 1)), PZ);
  const __m128 d2 = _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)), _mm_mul_ps(dz, dz));
  const __m256i ids = _mm256_castsi128_si256(_mm_loadu_si128(reinterpret_cast<const __m128i*>(ch.id)));
  const __m256i key = _mm256_permutex2var_epi32(ids, idx, _mm256_castsi128_si256(_mm_castps_si128(d2)));
  best = _mm256_mask_min_epu64(best, 0x7, best, key);
}

__attribute__((target("avx512f,avx512vl,avx2"))) void scan_rows_avx512(const BlockGrid& grid, const Chunk* const (*heads)[8],
                                                                      const float* points, int m, float merge2,
                                                                      int32_t* best_out, float* d2_out) {
  const __m256i idx = _mm256_setr_epi32(0, 8, 1, 9, 2, 10, 3, 11);
  uint32_t none_bits;
  std::memcpy(&none_bits, &merge2, sizeof none_bits);
  const int64_t none = int64_t(uint64_t(none_bits) << 32);
  for (int b = 0; b < m; ++b) {
    const float* p = points + b * 3;
    const __m128 PX = _mm_set1_ps(p[0]), PY = _mm_set1_ps(p[1]), PZ = _mm_set1_ps(p[2]);
    __m256i best = _mm256_set1_epi64x(none);
    for (int c = 0; c < 8; ++c) scan_chunk_avx512(*heads[b][c], PX, PY, PZ, idx, best);
    int32_t more[10];
    const int nm = further_chunks(heads[b], more);
    scan_chunk_avx512(grid.chunk(more[0]), PX, PY, PZ, idx, best);
    scan_chunk_avx512(grid.chunk(more[1]), PX, PY, PZ, idx, best);
    if (__builtin_expect(nm > 2 || grid.chunk(more[0]).next >= 0 || grid.chunk(more[1]).next >= 0, 0))
      for (int k = 0; k < nm; ++k)  // the rare rest: everything after the first two, and deeper chains
        for (int32_t h = k < 2 ? grid.chunk(more[k]).next : more[k]; h >= 0; h = grid.chunk(h).next)
          scan_chunk_avx512(grid.chunk(h), PX, PY, PZ, idx, best);
    const __m128i m2 = _mm_min_epu64(_mm256_castsi256_si128(best), _mm256_extracti128_si256(best, 1));
    store_nearest(uint64_t(_mm_cvtsi128_si64(_mm_min_epu64(m2, _mm_unpackhi_epi64(m2, m2)))), none, merge2,
                  best_out[b], d2_out[b]);
  }
}

// The link search's view of a chunk for AVX2 machines (view_chunk's values: the same float
// operations), appended to the candidates at n: the slots in range and not the new point
// itself (id `self`), in slot order, each field's kept lanes moved to the front by one byte
// shuffle and stored whole (the candidates have room for n + 4). Returns how many were kept.
alignas(16) constexpr uint8_t kKeepShuffle[8][16] = {
    {0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80},
    {0, 1, 2, 3, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80},
    {4, 5, 6, 7, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80},
    {0, 1, 2, 3, 4, 5, 6, 7, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80},
    {8, 9, 10, 11, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80},
    {0, 1, 2, 3, 8, 9, 10, 11, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80},
    {4, 5, 6, 7, 8, 9, 10, 11, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80},
    {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 0x80, 0x80, 0x80, 0x80},
};
__attribute__((target("avx2"))) inline void put_kept(void* dst, __m128i v, __m128i shuffle) {
  _mm_storeu_si128(reinterpret_cast<__m128i*>(dst), _mm_shuffle_epi8(v, shuffle));
}
__attribute__((target("avx2"))) inline unsigned view_chunk_append_avx2(const Chunk& ch, float px, float py, float pz,
                                                                        float lo2, float hi2, __m128i self,
                                                                        PointMap::Candidates& C, size_t n) {
  const __m128 PX = _mm_set1_ps(px), PY = _mm_set1_ps(py), PZ = _mm_set1_ps(pz);
  const __m128 X = _mm_loadu_ps(ch.x), Y = _mm_loadu_ps(ch.y);
  const __m128 zr = _mm_loadu_ps(ch.y + Chunk::kCapacity - 1);  // y2 z0 z1 z2
  const __m128 Z = _mm_shuffle_ps(zr, zr, _MM_SHUFFLE(0, 3, 2, 1));
  const __m128 dx = _mm_sub_ps(X, PX), dy = _mm_sub_ps(Y, PY), dz = _mm_sub_ps(Z, PZ);
  const __m128 d2 = _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)), _mm_mul_ps(dz, dz));
  const __m128i ids = _mm_loadu_si128(reinterpret_cast<const __m128i*>(ch.id));
  const __m128 in = _mm_and_ps(_mm_cmpge_ps(d2, _mm_set1_ps(lo2)), _mm_cmple_ps(d2, _mm_set1_ps(hi2)));
  const unsigned keep = unsigned(_mm_movemask_ps(_mm_andnot_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(ids, self)), in))) & 7u;
  auto code = [](__m128 mx, __m128 my, __m128 mz) {
    return _mm_or_si128(_mm_or_si128(_mm_and_si128(_mm_castps_si128(mx), _mm_set1_epi32(4)),
                                     _mm_and_si128(_mm_castps_si128(my), _mm_set1_epi32(2))),
                        _mm_and_si128(_mm_castps_si128(mz), _mm_set1_epi32(1)));
  };
  const __m128i o = code(_mm_cmpge_ps(X, PX), _mm_cmpge_ps(Y, PY), _mm_cmpge_ps(Z, PZ));
  const __m128i oj = code(_mm_cmple_ps(X, PX), _mm_cmple_ps(Y, PY), _mm_cmple_ps(Z, PZ));
  const __m128i sh = _mm_load_si128(reinterpret_cast<const __m128i*>(kKeepShuffle[keep]));
  put_kept(&C.j[n], ids, sh);
  put_kept(&C.d2[n], _mm_castps_si128(d2), sh);
  put_kept(&C.qx[n], _mm_castps_si128(X), sh);
  put_kept(&C.qy[n], _mm_castps_si128(Y), sh);
  put_kept(&C.qz[n], _mm_castps_si128(Z), sh);
  put_kept(&C.o[n], o, sh);
  put_kept(&C.oj[n], oj, sh);
  return unsigned(__builtin_popcount(keep));
}

// Stage 1 of the link search for AVX2 machines: the candidates of new point `self` at p
// (the points within [lo2, hi2] of it) into C, returning their number. The walk of
// BlockGrid::scan_heads (the gathered head chunks, then their chains' further chunks,
// requested as they are met), written out here so that the chunk view is inlined: through
// scan_heads it was a call per chunk (about 35 chunks per new point, 10 candidates).
__attribute__((target("avx2"))) size_t collect_candidates_avx2(const BlockGrid& grid, float px, float py, float pz,
                                                               double r, float lo2, float hi2, int32_t self_id,
                                                               PointMap::Candidates& C) {
  const __m128i self = _mm_set1_epi32(self_id);
  size_t n = 0;
  int32_t heads[BlockGrid::kMaxRadiusHeads];
  int m = grid.gather_heads_in_radius(px, py, pz, r, heads);
  auto view = [&](const Chunk& ch) {  // not inlined (the general walk below only)
    if (C.capacity() < n + 4) C.grow(2 * (n + 4));
    n += view_chunk_append_avx2(ch, px, py, pz, lo2, hi2, self, C, n);
  };
  if (m < 0) {  // a ball of many blocks: the general walk
    grid.for_each_chunk_in_radius(px, py, pz, r, view);
    return n;
  }
  for (int k = 0; k < m; ++k) {
    const Chunk& ch = grid.chunk(heads[k]);
    if (C.capacity() < n + 4) C.grow(2 * (n + 4));
    n += view_chunk_append_avx2(ch, px, py, pz, lo2, hi2, self, C, n);
    if (ch.next >= 0) {
      if (m < BlockGrid::kMaxRadiusHeads) {
        grid.prefetch_chunk(ch.next);
        heads[m++] = ch.next;
      } else {
        for (int32_t c = ch.next; c >= 0; c = grid.chunk(c).next) view(grid.chunk(c));  // a pathological pile
      }
    }
  }
  return n;
}

// The probability rows' range check and sums (PointMap::validate) for AVX2 machines, in one
// pass: per row its chunks of 8 classes (the tail masked: zeros pass the checks and add 0),
// every value tested against [0, vmax] (NaN fails) and summed in lane_sum's 8 lanes and
// reduction tree, so inv_sum is bit for bit the portable one. NCH = ceil(M / 8) at compile
// time. Returns whether every value is in range and every sum positive.
template <int NCH>
__attribute__((target("avx2"))) bool check_rows_avx2_t(const float* probs, int64_t n, int M, float vmax, float* inv_sum) {
  const int tail = M % 8;
  alignas(32) int32_t mask_bits[8];
  for (int l = 0; l < 8; ++l) mask_bits[l] = (tail == 0 || l < tail) ? -1 : 0;
  const __m256i tmask = _mm256_load_si256(reinterpret_cast<const __m256i*>(mask_bits));
  const __m256 zero = _mm256_setzero_ps(), vm = _mm256_set1_ps(vmax);
  __m256 bad = zero;  // all ones in a lane where some value failed
  bool all_positive = true;
  for (int64_t r = 0; r < n; ++r) {
    const float* p = probs + r * M;
    // The input is usually not in cache yet: it streams in, requested 1 KB ahead.
    __builtin_prefetch(p + 256);
    __builtin_prefetch(p + 256 + M - 1);
    __m256 acc = zero;
#pragma GCC unroll 4
    for (int c = 0; c < NCH; ++c) {
      const __m256 v = c == NCH - 1 ? _mm256_maskload_ps(p + 8 * c, tmask) : _mm256_loadu_ps(p + 8 * c);
      bad = _mm256_or_ps(bad, _mm256_or_ps(_mm256_cmp_ps(v, zero, _CMP_NGE_UQ), _mm256_cmp_ps(v, vm, _CMP_GT_OQ)));
      acc = _mm256_add_ps(acc, v);
    }
    __m128 b = _mm_add_ps(_mm256_castps256_ps128(acc), _mm256_extractf128_ps(acc, 1));  // a0+a4, a1+a5, ...
    b = _mm_hadd_ps(b, b);                                                                // (a0+a4)+(a1+a5), ...
    const float sum = _mm_cvtss_f32(_mm_add_ss(b, _mm_shuffle_ps(b, b, 1)));
    all_positive &= sum > 0.0f;
    if (inv_sum) inv_sum[r] = 1.0f / sum;
  }
  return _mm256_movemask_ps(bad) == 0 && all_positive;
}

__attribute__((target("avx2"))) bool check_rows_avx2(const float* probs, int64_t n, int M, float vmax, float* inv_sum) {
  switch ((M + 7) / 8) {
    case 1: return check_rows_avx2_t<1>(probs, n, M, vmax, inv_sum);
    case 2: return check_rows_avx2_t<2>(probs, n, M, vmax, inv_sum);
    case 3: return check_rows_avx2_t<3>(probs, n, M, vmax, inv_sum);
    case 4: return check_rows_avx2_t<4>(probs, n, M, vmax, inv_sum);
    default: return check_rows(probs, n, M, vmax, inv_sum);  // any M: the portable code
  }
}

__attribute__((target("avx2"))) void kl_rows_avx2(const RowStore<float>& probs, const RowStore<int16_t>& qlogp,
                                                  const RowStore<int32_t>& links, const int32_t* idx, size_t n,
                                                  int M, RowStore<float>& out) {
  switch ((M + 7) / 8) {
    case 1: return kl_rows_avx2_t<1>(probs, qlogp, links, idx, n, M, out);
    case 2: return kl_rows_avx2_t<2>(probs, qlogp, links, idx, n, M, out);
    case 3: return kl_rows_avx2_t<3>(probs, qlogp, links, idx, n, M, out);
    case 4: return kl_rows_avx2_t<4>(probs, qlogp, links, idx, n, M, out);
    default: return kl_rows_avx2_t<0>(probs, qlogp, links, idx, n, M, out);
  }
}
#endif

// The portable fuse of one row (see fuse_row_avx2_t): returns whether any bit changed.
bool fuse_row(float* s, const float* in, float inv, int M) {
  // Paper eq. 1: per-class max over views, then normalise.
  float fused[4096];
  for (int k = 0; k < M; ++k) {
    const float p = in[k] * inv;
    fused[k] = s[k] > p ? s[k] : p;
  }
  const float invs = 1.0f / lane_sum(M, [&fused](int k) { return fused[k]; });
  // Changed bits (not values, so the loop vectorises; a -0.0 for 0.0 only costs a refresh).
  uint32_t diff = 0;
  for (int k = 0; k < M; ++k) {
    const float v = fused[k] * invs;
    uint32_t a, b;
    std::memcpy(&a, &v, sizeof a);
    std::memcpy(&b, &s[k], sizeof b);
    diff |= a ^ b;
    s[k] = v;
  }
  return diff != 0;
}

// The portable range check and sums of the probability rows (see check_rows_avx2_t): every
// value in [0, vmax] (NaN fails; comparisons vectorise), then inv_sum[r] = 1 / (row sum in
// lane_sum's order) when inv_sum is given. Returns whether all values pass and all sums are
// positive.
bool check_rows(const float* probs, int64_t n, int M, float vmax, float* inv_sum) {
  int bad = 0;
  // The input is usually not in cache yet: it streams in, requested 1 KB ahead.
  for (int64_t base = 0; base < n * M; base += 16) {
    __builtin_prefetch(probs + base + 256);
    const int64_t end = std::min(base + 16, n * M);
    for (int64_t i = base; i < end; ++i) bad |= int(!(probs[i] >= 0.0f)) | int(probs[i] > vmax);
  }
  bool all_positive = true;
  for (int64_t r = 0; r < n; ++r) {
    const float* p = probs + r * M;
    const float sum = lane_sum(M, [p](int k) { return p[k]; });
    all_positive &= sum > 0.0f;
    if (inv_sum) inv_sum[r] = 1.0f / sum;
  }
  return bad == 0 && all_positive;
}

// The kernels PointMap runs: the AVX2 variants where nf_avx2_enabled() (block_grid.hpp: the
// CPU, NAVFUSION_NO_AVX2, NF_FORCE_BASELINE), else the portable ones.
#ifdef NF_HAVE_AVX2_KL
inline bool use_avx2() { return nf_avx2_enabled(); }
#else
constexpr bool use_avx2() { return false; }
#endif

bool fuse_row_any(float* s, const float* in, float inv, int M) {
#ifdef NF_HAVE_AVX2_KL
  if (use_avx2()) return fuse_row_avx2(s, in, inv, M);
#endif
  return fuse_row(s, in, inv, M);
}

bool check_rows_any(const float* probs, int64_t n, int M, float vmax, float* inv_sum) {
#ifdef NF_HAVE_AVX2_KL
  if (use_avx2()) return check_rows_avx2(probs, n, M, vmax, inv_sum);
#endif
  return check_rows(probs, n, M, vmax, inv_sum);
}

void log_rows_any(const RowStore<float>& probs, RowStore<int16_t>& qlogp, const int32_t* idx, size_t n, int M) {
#ifdef NF_HAVE_AVX2_KL
  if (use_avx2()) return log_rows_avx2(probs, qlogp, idx, n, M);
#endif
  log_rows(probs, qlogp, idx, n, M);
}

void kl_rows_any(const RowStore<float>& probs, const RowStore<int16_t>& qlogp, const RowStore<int32_t>& links,
                 const int32_t* idx, size_t n, int M, RowStore<float>& out) {
#ifdef NF_HAVE_AVX2_KL
  if (use_avx2()) return kl_rows_avx2(probs, qlogp, links, idx, n, M, out);
#endif
  kl_rows(probs, qlogp, links, idx, n, M, out);
}

inline float square32(double r) {
  const float f = static_cast<float>(r);
  return f * f;
}

// SplitMix64: a small, fast, well-mixed generator; deterministic across platforms.
struct SplitMix64 {
  uint64_t s;
  uint64_t next() {
    uint64_t z = (s += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  // Uniform integer in [0, n) without modulo bias (Lemire's method).
  uint64_t below(uint64_t n) {
    __uint128_t m = static_cast<__uint128_t>(next()) * n;
    uint64_t lo = static_cast<uint64_t>(m);
    if (lo < n) {
      const uint64_t t = (0 - n) % n;
      while (lo < t) {
        m = static_cast<__uint128_t>(next()) * n;
        lo = static_cast<uint64_t>(m);
      }
    }
    return static_cast<uint64_t>(m >> 64);
  }
};

constexpr uint8_t kProbsChanged = 1;
static_assert(kProbsChanged == kProbsChangedFlag, "one bit");
constexpr uint8_t kLinksChanged = 2;
// Coordinates are bounded so that block keys fit the grid's packing (and far below the range
// where float32 spacing approaches the merge radius).
constexpr double kMaxCoordinate = 1.0e5;

}  // namespace

#ifdef NF_PROFILE
}  // namespace navfusion
#include <chrono>
#include <cstdio>
namespace navfusion {
static double g_t[4], g_it[6]; static long g_n[4], g_calls;
static double nowt() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
struct ProfPrint { ~ProfPrint() {
  fprintf(stderr, "refreshes %ld: log %.3f ms (%ld rows) scan %.3f ms kl %.3f ms (%ld stale) per refresh\n", g_n[0], g_t[0]/g_n[0]*1e3, g_n[1]/g_n[0], g_t[1]/g_n[0]*1e3, g_t[2]/g_n[0]*1e3, g_n[2]/g_n[0]);
  fprintf(stderr, "integrate %ld calls, us/call: validate %.1f nearest %.1f resolve %.1f fuse/append %.1f link %.1f\n", g_calls, g_it[0]/g_calls*1e6, g_it[1]/g_calls*1e6, g_it[2]/g_calls*1e6, g_it[3]/g_calls*1e6, g_it[4]/g_calls*1e6); } } g_pp;
#define PROF(k) do { double t_ = nowt(); g_t[k] += t_ - t_last; t_last = t_; } while (0)
#define IPROF(k) do { double t_ = nowt(); g_it[k] += t_ - t_last; t_last = t_; } while (0)
#else
#define PROF(k) do {} while (0)
#define IPROF(k) do {} while (0)
#endif

PointMap::PointMap(const PointMapConfig& c)
    : cfg_(c), M_(c.num_classes), grid_(c.block_size), xyz_(3), probs_(c.num_classes),
      qlogp_(c.num_classes + 2 <= 32 ? 32 : (c.num_classes + 2 + 15) / 16 * 16), links_(kOctants), consistency_(1), flags_(1),
      call_head_(kCallBuckets, -1) {
  if (c.num_classes < 1 || c.num_classes > 4096)
    throw InputError("num_classes must be in [1, 4096], got " + std::to_string(c.num_classes));
  if (!(c.block_size > 0.0) || !std::isfinite(c.block_size))
    throw InputError("block_size must be a positive number of metres");
  if (!(c.merge_radius > 0.0) || !std::isfinite(c.merge_radius))
    throw InputError("merge_radius must be a positive number of metres");
  if (!(c.link_radius_min >= 0.0) || !(c.link_radius_max >= c.link_radius_min) ||
      !std::isfinite(c.link_radius_max))
    throw InputError("link_radius must be (min, max) with 0 <= min <= max");
  if (c.max_points < 1 || c.max_points > std::numeric_limits<int32_t>::max())
    throw InputError("max_points must be in [1, 2^31 - 1], got " + std::to_string(c.max_points));
  if (kMaxCoordinate / c.block_size >= double(BlockGrid::kMaxBlockKey))
    throw InputError("block_size is too small for the supported coordinate range (+-1e5 m)");
  merge2_ = square32(c.merge_radius);
  link_lo2_ = square32(c.link_radius_min);
  link_hi2_ = square32(c.link_radius_max);
  // Cells a little over twice the merge radius: a merge ball meets at most 2 cells per axis.
  call_cell_ = 2.0 * (c.merge_radius + 1e-6) * 1.001;
}

void PointMap::validate(const float* points, const float* probs, int64_t n, float* inv_sum) const {
  if (n < 0) throw InputError("negative number of points");
  // Fast path: branch-free passes over the points and the probability rows (check_rows_any):
  // every |coordinate| <= 1e5 and every probability in [0, FLT_MAX / 4096] (NaN fails both
  // comparisons; -0.0 passes, as it should). Then every row sum is finite, and it is positive
  // exactly when the row has a positive value; the sums are kept (inv_sum[r] = 1 / sum) for
  // the normalisation. Only when something fails does the slow pass below run, to name the
  // row.
  const float lim = static_cast<float>(kMaxCoordinate);
  const float vmax = std::numeric_limits<float>::max() / 4096;
  int bad = 0;
  for (int64_t i = 0; i < n * 3; ++i) bad |= int(!(std::fabs(points[i]) <= lim));
  const bool rows_ok = check_rows_any(probs, n, M_, vmax, inv_sum);
  if (bad == 0 && rows_ok) return;
  for (int64_t r = 0; r < n; ++r) {
    for (int a = 0; a < 3; ++a) {
      const float v = points[r * 3 + a];
      if (!std::isfinite(v))
        throw InputError("points[" + std::to_string(r) + "] has a NaN or infinite coordinate");
      if (std::fabs(v) > lim) throw InputError("points[" + std::to_string(r) + "] lies beyond +-1e5 m");
    }
    const float* p = probs + r * M_;
    float sum = 0.0f;
    for (int k = 0; k < M_; ++k) {
      if (!std::isfinite(p[k]))
        throw InputError("probs[" + std::to_string(r) + "] has a NaN or infinite value");
      if (p[k] < 0.0f) throw InputError("probs[" + std::to_string(r) + "] has a negative value");
      if (p[k] > std::numeric_limits<float>::max() / 4096)
        throw InputError("probs[" + std::to_string(r) + "] has a value above 1e34");
      sum += p[k];
    }
    if (!(sum > 0.0f) || !std::isfinite(sum))
      throw InputError("probs[" + std::to_string(r) + "] sums to " + std::to_string(sum) +
                       "; every row needs a positive, finite sum");
  }
}

int32_t PointMap::nearest_within_merge(float px, float py, float pz) const {
  int32_t best = -1;
  float best_d2 = merge2_;  // strictly closer than the merge radius
  // Branch-free over the slots of a chunk (unused slots are at +inf): the comparisons are
  // unpredictable, selects are not.
  grid_.for_each_chunk_nearest_first(
      px, py, pz, cfg_.merge_radius, [&] { return double(best_d2); }, [&](const Chunk& ch) {
        for (int s = 0; s < Chunk::kCapacity; ++s) {
          const float d2 = dist2(px, py, pz, ch.x[s], ch.y[s], ch.z[s]);
          const int32_t j = ch.id[s];
          const bool better = (d2 < best_d2) | ((d2 == best_d2) & (best >= 0) & (j < best));
          best_d2 = better ? d2 : best_d2;
          best = better ? j : best;
        }
      });
  return best;
}

void PointMap::nearest_stored(const float* points, int64_t n, int32_t* best_out, float* d2_out) const {
  // The nearest stored point (d2 < merge2, ties to the lowest index) of every row, against the
  // map as it is: rows do not depend on each other here, so their memory reads are batched:
  // all block slots of a batch are requested, then all head chunks, then the chunks are
  // scanned (nearest first, pruned by the shrinking bound, as nearest_within_merge).
  const double r = cfg_.merge_radius;
  if (!grid_.small_radius(r)) {
    for (int64_t i = 0; i < n; ++i) {
      best_out[i] = nearest_within_merge(points[i * 3], points[i * 3 + 1], points[i * 3 + 2]);
      if (best_out[i] >= 0) {
        const float* q = xyz_.row(best_out[i]);
        d2_out[i] = dist2(points[i * 3], points[i * 3 + 1], points[i * 3 + 2], q[0], q[1], q[2]);
      } else {
        d2_out[i] = merge2_;
      }
    }
    return;
  }
  constexpr int kBatch = 32;
  const int32_t* slots[kBatch][8];
  const Chunk* heads[kBatch][8];
  for (int64_t base = 0; base < n; base += kBatch) {
    const int m = int(std::min<int64_t>(kBatch, n - base));
#ifdef NF_HAVE_AVX2_KL
    if (nf_avx512_enabled()) {
      grid_.candidates8_rows_avx512(points + base * 3, m, r, slots);
    } else if (use_avx2()) {
      grid_.candidates8_rows_avx2(points + base * 3, m, r, slots);
    } else
#endif
    for (int b = 0; b < m; ++b) {
      const float* p = points + (base + b) * 3;
      grid_.candidates8(p[0], p[1], p[2], r, slots[b]);
      for (int c = 0; c < 8; ++c) __builtin_prefetch(slots[b][c]);
    }
    for (int b = 0; b < m; ++b)
      for (int c = 0; c < 8; ++c) {
        const int32_t h = *slots[b][c];
        heads[b][c] = &grid_.chunk(h < 0 ? BlockGrid::kNoChunk : h);
        __builtin_prefetch(heads[b][c]);
      }
#ifdef NF_HAVE_AVX2_KL
    if (nf_avx512_enabled()) {
      scan_rows_avx512(grid_, heads, points + base * 3, m, merge2_, best_out + base, d2_out + base);
      continue;
    }
    if (use_avx2()) {
      scan_rows_avx2(grid_, heads, points + base * 3, m, merge2_, best_out + base, d2_out + base);
      continue;
    }
#endif
    for (int b = 0; b < m; ++b) {
      const float* p = points + (base + b) * 3;
      const float px = p[0], py = p[1], pz = p[2];
      // The minimum of (d2, index) as one 64-bit key: d2 >= 0, so its float bits order like
      // the values, and the index breaks ties. Starting at (merge2, 0), a point at exactly
      // merge2 never wins (strictly closer only); unused slots are at +inf.
      auto key_of = [](float d2, int32_t j) {
        uint32_t bits;
        std::memcpy(&bits, &d2, sizeof bits);
        return uint64_t(bits) << 32 | uint32_t(j);
      };
      const uint64_t none = key_of(merge2_, 0);
      uint64_t best = none;
      auto scan = [&](const Chunk& ch) {
        alignas(16) float d2[4];
        chunk_dist2(ch, px, py, pz, d2);
        for (int s = 0; s < Chunk::kCapacity; ++s) {
          const uint64_t key = key_of(d2[s], ch.id[s]);
          best = key < best ? key : best;
        }
      };
      // Every candidate's head chunk (the empty chunk for none), then the rare longer chains.
#pragma GCC unroll 8
      for (int c = 0; c < 8; ++c) scan(*heads[b][c]);
      for (int c = 0; c < 8; ++c)
        for (int32_t h = heads[b][c]->next; h >= 0; h = grid_.chunk(h).next) scan(grid_.chunk(h));
      const bool found = best != none;
      const uint32_t bits = uint32_t(best >> 32);
      float best_d2;
      std::memcpy(&best_d2, &bits, sizeof best_d2);
      best_out[base + b] = found ? int32_t(uint32_t(best)) : -1;
      d2_out[base + b] = found ? best_d2 : merge2_;
    }
  }
}

#ifdef NF_HAVE_AVX2_KL
// The call buckets of resolve_within_call's rows (cell(v) = floor(v / cell side) per axis,
// each times its odd constant, xored, folded and masked) for AVX-512 machines, 4 rows at a
// time, one row per lane: the same double products and floors (as 64-bit integers), the same
// 64-bit products and hash (mask: the number of buckets - 1). Rows [0, result) are done (a
// multiple of 4); the caller does the rest.
__attribute__((target("avx512f,avx512vl,avx512dq,avx2"))) static int64_t call_buckets_avx512(const float* points, int64_t n,
                                                                                          double inv, int64_t mask, int32_t* out) {
  constexpr uint64_t KX = 0x9e3779b97f4a7c15ULL, KY = 0xc2b2ae3d27d4eb4fULL, KZ = 0x165667b19e3779f9ULL;
  const __m256d I = _mm256_set1_pd(inv);
  const __m256i K[3] = {_mm256_set1_epi64x(int64_t(KX)), _mm256_set1_epi64x(int64_t(KY)), _mm256_set1_epi64x(int64_t(KZ))};
  const __m256i lanes[3] = {_mm256_setr_epi32(0, 3, 6, 9, 0, 0, 0, 0), _mm256_setr_epi32(1, 4, 7, 10, 0, 0, 0, 0),
                            _mm256_setr_epi32(2, 5, 8, 11, 0, 0, 0, 0)};
  const __m256i bmask = _mm256_set1_epi64x(mask);
  int64_t r = 0;
  for (; r + 4 <= n; r += 4) {
    const float* p = points + 3 * r;
    const __m256 A = _mm256_loadu_ps(p);
    const __m256 C = _mm256_castps128_ps256(_mm_loadu_ps(p + 8));
    __m256i k = _mm256_setzero_si256();
    for (int a = 0; a < 3; ++a) {
      const __m256d q = _mm256_mul_pd(_mm256_cvtps_pd(_mm256_castps256_ps128(_mm256_permutex2var_ps(A, lanes[a], C))), I);
      k = _mm256_xor_si256(k, _mm256_mullo_epi64(_mm256_cvtpd_epi64(_mm256_floor_pd(q)), K[a]));
    }
    k = _mm256_and_si256(_mm256_xor_si256(k, _mm256_srli_epi64(k, 29)), bmask);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + r), _mm256_cvtepi64_epi32(k));
  }
  return r;
}
#endif

int64_t PointMap::resolve_within_call(const float* points, int64_t n, int32_t* target, float* target_d2) {
  // Rows in order: row r also sees the points appended by rows before it in this call (their
  // ids follow every stored id). target[r] becomes the fuse target, or -1 for an append.
  // Only a row without a stored target can become an append, and such rows are few, so the
  // search runs from the appends: every row of the call is hashed by cells of side call_cell_
  // (> 2 merge radii: a merge ball meets at most 2 cells per axis), and each row that is
  // still without a target when its turn comes is appended and offers itself to the later
  // rows within the merge radius. A row's target stays the minimum of (d2, index) over the
  // stored points and the earlier appends: the offers come in increasing index, after every
  // stored candidate, so a strictly smaller d2 wins and a tie keeps the lower index (dist2 is
  // symmetric bit for bit: a - b = -(b - a)). Returns the appends.
  const int32_t first_new = static_cast<int32_t>(size());
  const double re = cfg_.merge_radius + 1e-6;
  const double inv = 1.0 / call_cell_;
  auto cell = [inv](double v) {
    const double q = v * inv;
    const int64_t t = static_cast<int64_t>(q);
    return t - (q < double(t));
  };
  constexpr uint64_t KX = 0x9e3779b97f4a7c15ULL, KY = 0xc2b2ae3d27d4eb4fULL, KZ = 0x165667b19e3779f9ULL;
  auto bucket = [](uint64_t hx, uint64_t hy, uint64_t hz) {
    uint64_t k = hx ^ hy ^ hz;
    k ^= k >> 29;
    return int(k & (kCallBuckets - 1));
  };
  // Rows pushed in increasing order: every chain runs from the highest row down, so the walk
  // of an offer stops at the first row that is not later than the offering one. Each row's
  // bucket is kept, to reset the heads to -1 at the end without a branch per row.
  // The rows without a stored target (the only ones that can become appends, 13 % of them
  // in no predictable pattern) are listed without branching, and only they are visited.
  call_next_.resize(size_t(n));
  call_bucket_.resize(size_t(n));
  call_open_.resize(size_t(n));
  int64_t n_open = 0;
  int64_t done = 0;  // rows whose bucket is computed
#ifdef NF_HAVE_AVX2_KL
  if (nf_avx512_enabled()) done = call_buckets_avx512(points, n, inv, kCallBuckets - 1, call_bucket_.data());
#endif
  for (int64_t r = 0; r < done; ++r) {
    const int bkt = call_bucket_[size_t(r)];
    call_next_[size_t(r)] = call_head_[bkt];
    call_head_[bkt] = int32_t(r);
    call_open_[size_t(n_open)] = int32_t(r);
    n_open += target[r] < 0;
  }
  for (int64_t r = done; r < n; ++r) {
    const float* p = points + r * 3;
    const int bkt = bucket(uint64_t(cell(p[0])) * KX, uint64_t(cell(p[1])) * KY, uint64_t(cell(p[2])) * KZ);
    call_bucket_[size_t(r)] = bkt;
    call_next_[size_t(r)] = call_head_[bkt];
    call_head_[bkt] = int32_t(r);
    call_open_[size_t(n_open)] = int32_t(r);
    n_open += target[r] < 0;
  }
  const int32_t* next = call_next_.data();
  int32_t added = 0;
  for (int64_t o = 0; o < n_open; ++o) {
    const int64_t r = call_open_[size_t(o)];
    if (target[r] >= 0) continue;  // found an append of this call
    const int32_t j = first_new + added++;
    const float px = points[r * 3], py = points[r * 3 + 1], pz = points[r * 3 + 2];
    // Always the 8 cells x0, x0 + 1 per axis (an extra cell is harmless, distances are exact),
    // with bucket hashes from per-axis products: (c + 1) * K = c * K + K (mod 2^64).
    const uint64_t ax = uint64_t(cell(px - re)) * KX, ay = uint64_t(cell(py - re)) * KY,
                   az = uint64_t(cell(pz - re)) * KZ;
    const uint64_t hx[2] = {ax, ax + KX}, hy[2] = {ay, ay + KY}, hz[2] = {az, az + KZ};
    int32_t heads[8];
#pragma GCC unroll 8
    for (int m = 0; m < 8; ++m) heads[m] = call_head_[bucket(hx[m >> 2], hy[(m >> 1) & 1], hz[m & 1])];
    for (int m = 0; m < 8; ++m)
      for (int32_t e = heads[m]; e > r; e = next[e]) {
        const float* q = points + size_t(e) * 3;
        const float d2 = dist2(px, py, pz, q[0], q[1], q[2]);
        if (d2 < target_d2[e]) {
          target_d2[e] = d2;
          target[e] = j;
        }
      }
  }
  for (int bkt : call_bucket_) call_head_[bkt] = -1;
  return added;
}

IntegrateStats PointMap::integrate(const float* points, const float* probs, int64_t n) {
  // Exact and in row order, in four phases:
  // 1. the nearest stored point of every row against the map before the call (rows are
  //    independent here, so memory reads of many rows overlap);
  // 2. rows in order against the points appended earlier in the same call (positions never
  //    move, so these are the only points phase 1 missed): fuse target or append;
  // 3. fusions and appends in row order (fusion into one point does not commute);
  // 4. links of the new points: every link is the lexicographic minimum of (d2, index) over
  //    its candidates, so the order of the updates does not matter.
  // Phases 1-2 change nothing, so bad input and capacity are refused before any change.
#ifdef NF_PROFILE
  double t_last = nowt(); g_calls++;
#endif
  inv_sum_.resize(size_t(n));
  validate(points, probs, n, inv_sum_.data());
  IPROF(0);
  target_.resize(size_t(n));
  target_d2_.resize(size_t(n));
  nearest_stored(points, n, target_.data(), target_d2_.data());
  IPROF(1);
  const int64_t would = resolve_within_call(points, n, target_.data(), target_d2_.data());
  IPROF(2);
  if (size() + would > cfg_.max_points)
    throw CapacityError("integrate would store " + std::to_string(size() + would) +
                        " points, more than max_points = " + std::to_string(cfg_.max_points));
  const int32_t first_new = static_cast<int32_t>(size());
  IntegrateStats stats;
  stats.inserted = would;
  stats.fused = n - would;
  constexpr int64_t kAhead = 8;  // fuse targets are known: request their rows early (4: 5 % slower, 12: slower)
  // Every row may add a point to the dirty list: room is made first, so that a fusion adds
  // its target without a branch on whether the target is newly dirty (about 40 % are, in no
  // predictable pattern); the list is trimmed after the loop.
  size_t nd = dirty_probs_.size();
  dirty_probs_.resize(nd + size_t(n));
  int32_t* dp = dirty_probs_.data();
  auto append_row = [&](int64_t r) {  // normalised as it is stored
    return append(points[r * 3], points[r * 3 + 1], points[r * 3 + 2], probs + r * M_, inv_sum_[r]);
  };
#ifdef NF_HAVE_AVX2_KL
  const int nch = (M_ + 7) / 8;
  if (use_avx2() && nch >= 1 && nch <= 4) {
    auto loop = [&](auto tag) {
      return fuse_append_rows_avx2_t<decltype(tag)::value>(probs_, flags_, target_.data(), first_new, probs,
                                                            inv_sum_.data(), n, M_, kAhead, dp, nd, append_row);
    };
    nd = nch == 1 ? loop(std::integral_constant<int, 1>()) : nch == 2 ? loop(std::integral_constant<int, 2>())
         : nch == 3 ? loop(std::integral_constant<int, 3>()) : loop(std::integral_constant<int, 4>());
  } else
#endif
  for (int64_t r = 0; r < n; ++r) {
    if (r + kAhead < n && target_[r + kAhead] >= 0 && target_[r + kAhead] < first_new) {
      prefetch_row(probs_.row(target_[r + kAhead]), M_);
    }
    if (target_[r] >= 0) {
      dp[nd] = target_[r];
      nd += fuse_into(target_[r], probs + r * M_, inv_sum_[r]);
    } else {
      dp[nd++] = append_row(r);
    }
  }
  dirty_probs_.resize(nd);
  IPROF(3);
  link_new_points(first_new, static_cast<int32_t>(size()));
  IPROF(4);
  return stats;
}

IntegrateStats PointMap::integrate_depth(const float* depth, const float* probs, int64_t H, int64_t W,
                                         const double* K, const double* T, int64_t num_samples,
                                         uint64_t seed, const int64_t* index, int64_t table_rows) {
  if (H < 1 || W < 1) throw InputError("depth must have at least one pixel");
  if (num_samples < 0) throw InputError("num_samples must be >= 0");
  if (!(K[0] > 0.0) || !(K[1] > 0.0) || !std::isfinite(K[2]) || !std::isfinite(K[3]))
    throw InputError("intrinsics must be finite with positive focal lengths");
  for (int i = 0; i < 16; ++i)
    if (!std::isfinite(T[i])) throw InputError("pose must be a finite 4x4 matrix");
  std::vector<int32_t> valid;
  valid.reserve(size_t(H * W));
  for (int64_t i = 0; i < H * W; ++i)
    if (depth[i] > 0.0f && depth[i] <= std::numeric_limits<float>::max()) valid.push_back(int32_t(i));
  // Partial Fisher-Yates: the first k entries become a uniform random k-sample, in random order.
  SplitMix64 rng{seed};
  const int64_t k = std::min<int64_t>(num_samples, int64_t(valid.size()));
  for (int64_t i = 0; i < k; ++i) {
    const int64_t j = i + int64_t(rng.below(uint64_t(valid.size() - i)));
    std::swap(valid[i], valid[j]);
  }
  std::vector<float> pts(size_t(k) * 3), rows(size_t(k) * M_);
  for (int64_t r = 0; r < k; ++r) {
    const int64_t pix = valid[r], v = pix / W, u = pix % W;
    const double z = depth[pix];
    const double xc = (double(u) - K[2]) / K[0] * z, yc = (double(v) - K[3]) / K[1] * z;
    for (int a = 0; a < 3; ++a)
      pts[r * 3 + a] = float(T[a * 4] * xc + T[a * 4 + 1] * yc + T[a * 4 + 2] * z + T[a * 4 + 3]);
    int64_t row = pix;
    if (index) {
      row = index[pix];
      if (row < 0 || row >= table_rows)
        throw InputError("probability index " + std::to_string(row) + " of pixel " + std::to_string(pix) +
                         " is outside the table's [0, " + std::to_string(table_rows) + ") rows");
    }
    std::memcpy(&rows[size_t(r) * M_], probs + row * M_, sizeof(float) * M_);
  }
  return integrate(pts.data(), rows.data(), k);
}

void PointMap::insert_unmerged(const float* points, const float* probs, int64_t n) {
  validate(points, probs, n);
  if (size() + n > cfg_.max_points)
    throw CapacityError("the map would hold " + std::to_string(size() + n) +
                        " points, more than max_points = " + std::to_string(cfg_.max_points));
  // Rows are stored verbatim (a saved map round-trips bit for bit), so they must already be
  // normalised.
  for (int64_t r = 0; r < n; ++r) {
    double sum = 0.0;
    for (int k = 0; k < M_; ++k) sum += probs[r * M_ + k];
    if (std::fabs(sum - 1.0) > 1e-3)
      throw InputError("probs[" + std::to_string(r) + "] sums to " + std::to_string(sum) + ", not 1");
  }
  // On a broken precondition the map is left partly filled (its links exact): load() only
  // uses a fresh map.
  const int32_t first_new = static_cast<int32_t>(size());
  for (int64_t r = 0; r < n; ++r) {
    const float px = points[r * 3], py = points[r * 3 + 1], pz = points[r * 3 + 2];
    if (nearest_within_merge(px, py, pz) >= 0) {
      link_new_points(first_new, static_cast<int32_t>(size()));
      throw InputError("points[" + std::to_string(r) + "] lies within merge_radius of an earlier point");
    }
    // Verbatim: x * 1.0f is x for every value validate() lets through (no NaN).
    dirty_probs_.push_back(append(px, py, pz, probs + r * M_, 1.0f));
  }
  link_new_points(first_new, static_cast<int32_t>(size()));
}

bool PointMap::fuse_into(int32_t q, const float* in, float inv) {
  const bool changed = fuse_row_any(probs_.row(q), in, inv, M_);
  // Unchanged probabilities (e.g. the same one-hot label again) leave the KL cache valid.
  uint8_t& f = flags_[q];
  const bool newly = changed & !(f & kProbsChanged);
  f |= changed ? kProbsChanged : 0;
  return newly;
}

int32_t PointMap::append(float px, float py, float pz, const float* p, float scale) {
  const int32_t i = static_cast<int32_t>(size());
  float* xyz = xyz_.push_row();
  xyz[0] = px;
  xyz[1] = py;
  xyz[2] = pz;
  float* pr = probs_.push_row();
  for (int k = 0; k < M_; ++k) pr[k] = p[k] * scale;
  qlogp_.push_row();  // filled by refresh_consistency
  int32_t* l = links_.push_row();
  std::fill(l, l + kOctants, -1);
  *consistency_.push_row() = 0.0f;
  *flags_.push_row() = kProbsChanged | kLinksChanged;  // the caller adds i to dirty_probs_
  grid_.insert(i, px, py, pz);
  return i;
}

void PointMap::link_new_points(int32_t first, int32_t end) {
  // Links of the new points [first, end) and their effect on the older points' links. A link
  // is the minimum of (d2, index) over the points in its octant and distance range, so each
  // new point i takes the minimum over everything it finds (old and new points alike) for its
  // own row, and offers itself to every old point it finds; a new point's row is left to its
  // own search. The order of the new points does not matter.
  for (int32_t i = first; i < end; ++i) {
    const float* pi = xyz_.row(i);
    const float px = pi[0], py = pi[1], pz = pi[2];
    // Stages, so that the scattered reads of many neighbours are in flight together:
    // 1. the points in the link range, from the chunks, without branching per slot: the
    //    distances and both octants of a chunk's 3 slots in SSE registers (lane 3 ignored),
    //    each slot written as a candidate and kept (n advances) only when in range and not i
    //    (AVX2: the kept slots of a chunk moved to the front of each field's register by one
    //    shuffle and stored whole, 7 stores a chunk instead of 21);
    size_t n = 0;
    Candidates& C = cand_;
#ifdef NF_HAVE_AVX2_KL
    if (use_avx2()) {
      n = collect_candidates_avx2(grid_, px, py, pz, cfg_.link_radius_max, link_lo2_, link_hi2_, i, C);
    } else
#endif
    {
      SlotView v;
      grid_.for_each_chunk_in_radius(px, py, pz, cfg_.link_radius_max, [&](const Chunk& ch) {
        view_chunk(ch, px, py, pz, link_lo2_, link_hi2_, v);
        if (C.capacity() < n + 4) C.grow(2 * (n + 4));
        for (int s = 0; s < Chunk::kCapacity; ++s) {
          C.j[n] = ch.id[s];
          C.d2[n] = v.d2[s];
          C.qx[n] = ch.x[s];
          C.qy[n] = ch.y[s];
          C.qz[n] = ch.z[s];
          // Octant of the slot seen from i (coordinates >= i's) and of i seen from the slot (<=).
          C.o[n] = v.o[s];
          C.oj[n] = v.oj[s];
          n += ((v.in_range >> s) & 1) & unsigned(ch.id[s] != i);
        }
      });
    }
    // 2. i's own links: per octant the minimum of (d2, index) as one 64-bit key (d2 >= 0
    //    orders like its bits), without branches; the old neighbours' link rows are requested.
    //    (The candidates' fields and the stores' page tables are read through local copies:
    //    the flag stores of stage 4, through a char type, would make the compiler reload them
    //    for every candidate.)
    const int32_t* const cj = C.j.data();
    const int32_t* const co = C.o.data();
    const int32_t* const coj = C.oj.data();
    int32_t* const ccur = C.cur.data();
    const float* const cd2 = C.d2.data();
    const float* const cqx = C.qx.data();
    const float* const cqy = C.qy.data();
    const float* const cqz = C.qz.data();
    const auto L = links_.view();
    const auto X = xyz_.view();
    const auto F = flags_.view();
    uint64_t own_key[kOctants];
    std::fill(own_key, own_key + kOctants, ~uint64_t(0));
    for (size_t k = 0; k < n; ++k) {
      uint32_t bits;
      std::memcpy(&bits, &cd2[k], sizeof bits);
      const uint64_t key = uint64_t(bits) << 32 | uint32_t(cj[k]);
      const int o = co[k];
      own_key[o] = key < own_key[o] ? key : own_key[o];
      if (cj[k] < first) __builtin_prefetch(L.row(cj[k]) + coj[k]);
    }
    int32_t own[kOctants];
    for (int o = 0; o < kOctants; ++o) own[o] = own_key[o] == ~uint64_t(0) ? -1 : int32_t(uint32_t(own_key[o]));
    // 3. each old neighbour's link in i's octant, whose position is requested;
    //    (a missing link, -1 for 38 % of them in no predictable pattern, requests j's own
    //    position instead of branching: the index is selected with a mask);
    for (size_t k = 0; k < n; ++k) {
      const int32_t j = cj[k];
      if (j >= first) continue;
      const int32_t cur = L.row(j)[coj[k]];
      ccur[k] = cur;
      const int32_t none = cur >> 31;  // all ones for -1
      __builtin_prefetch(X.row(size_t((cur & ~none) | (j & none))));
    }
    // 4. is i nearer to the old neighbour j than that link (ties: the lower index)? Without
    //    branching on the answer (a coin toss): the link is always written back, and j's
    //    flag set when it changed (the stale scan finds the flagged points).
    for (size_t k = 0; k < n; ++k) {
      const int32_t j = cj[k];
      if (j >= first) continue;
      const int32_t cur = ccur[k];
      const float* pk = X.row(cur < 0 ? 0 : cur);
      const float cur_d2 = dist2(cqx[k], cqy[k], cqz[k], pk[0], pk[1], pk[2]);
      const float d2 = cd2[k];
      const bool better = (cur < 0) | (d2 < cur_d2) | ((d2 == cur_d2) & (i < cur));
      L.row(j)[coj[k]] = better ? i : cur;
      *F.row(j) |= better ? kLinksChanged : 0;
    }
    std::copy(own, own + kOctants, links_.row(i));
  }
}

void PointMap::refresh_consistency() {
  if (!consistency_dirty()) return;
#ifdef NF_PROFILE
  double t_last = nowt(); g_n[0]++; g_n[1] += dirty_probs_.size();
#endif
  const int64_t P = size();
  // A point's KL is stale if its probabilities or links changed, or if the probabilities of a
  // point it links to changed. Links are not symmetric, so the last case needs a scan of all
  // links against a map of the changed points: changed[j + 1] = 1 for a point j whose probabilities changed; changed[0] (no link, -1)
  // stays 0. One byte per point (P bytes stay in L2) and no shifts: a plain load per link.
  // Scratch that grows with the map (by an eighth at a time, not doubling: it counts in nbytes).
  if (changed_.capacity() < size_t(P) + 1) changed_.reserve(size_t(P) + size_t(P) / 8 + 64);
  changed_.assign(size_t(P) + 1, 0);
  for (int32_t i : dirty_probs_) changed_[size_t(i) + 1] = 1;
  const uint8_t* C = changed_.data() + 1;
  // (Grown by an eighth only when too small: a reserve() at every growth of the map moved
  // the list to fresh memory at every refresh, 0.15-0.2 ms of copying and page faults.)
  if (stale_.capacity() < size_t(P) + 1) stale_.reserve(size_t(P) + size_t(P) / 8 + 64);
  if (stale_.size() < size_t(P) + 1) stale_.resize(size_t(P) + 1);
  int32_t* out = stale_.data();
  size_t count = 0;
  // The link rows stream in page by page (32 KB each), requested kAhead rows ahead (the
  // hardware prefetcher stops at every 4 KB boundary); the next page's first rows near the
  // end of a page.
  constexpr int64_t kAhead = 64;
  for (int64_t base = 0; base < P; base += RowStore<int32_t>::kRows) {
    const int32_t* L = links_.row(base);
    uint8_t* F = &flags_[base];
    const int64_t rows = std::min<int64_t>(RowStore<int32_t>::kRows, P - base);
    const int64_t next_base = base + int64_t(RowStore<int32_t>::kRows);
    const int32_t* next_page = next_base < P ? links_.row(next_base) : L;
    for (int64_t r = 0; r < rows; ++r) {
      if ((r & 1) == 0)  // two rows a cache line
        __builtin_prefetch(r + kAhead < rows ? L + (r + kAhead) * kOctants : next_page + (r + kAhead - rows) * kOctants);
      // The links in pairs (4 loads instead of 8: the loop is bound by loads), each split by
      // sign-extending moves and shifts.
      const int32_t* l = L + r * kOctants;
      uint64_t pr[kOctants / 2];
      for (int q = 0; q < kOctants / 2; ++q) std::memcpy(&pr[q], l + 2 * q, sizeof(uint64_t));
      auto lo = [](uint64_t v) { return int64_t(int32_t(uint32_t(v))); };
      auto hi = [](uint64_t v) { return int64_t(v) >> 32; };
      const unsigned stale = F[r] | C[lo(pr[0])] | C[hi(pr[0])] | C[lo(pr[1])] | C[hi(pr[1])] | C[lo(pr[2])] |
                             C[hi(pr[2])] | C[lo(pr[3])] | C[hi(pr[3])];
      // Branch-free append (about one point in seven is stale: a branch would mispredict).
      out[count] = int32_t(base + r);
      count += stale != 0;
    }
    // Every point with flags is stale (so in the list): the flags are cleared here, a page at a
    // time, instead of point by point from the dirty lists (scattered writes).
    std::memset(F, 0, size_t(rows));
  }
  PROF(1);
  log_rows_any(probs_, qlogp_, dirty_probs_.data(), dirty_probs_.size(), M_);
  PROF(0);
  kl_rows_any(probs_, qlogp_, links_, stale_.data(), count, M_, consistency_);
  PROF(2);
#ifdef NF_PROFILE
  g_n[2] += count;
#endif
  dirty_probs_.clear();
}

void PointMap::copy_positions(float* out) const { xyz_.copy_to(out); }

void PointMap::copy_probs(float* out) const { probs_.copy_to(out); }

void PointMap::copy_links(int32_t* out) const { links_.copy_to(out); }

void PointMap::copy_consistency(float* out) {
  refresh_consistency();
  consistency_.copy_to(out);
}

std::vector<int64_t> PointMap::identify(int c, double tau, IdentifyRule rule) const {
  if (c < 0 || c >= M_)
    throw InputError("category " + std::to_string(c) + " is out of range [0, " + std::to_string(M_) + ")");
  if (!std::isfinite(tau)) throw InputError("threshold must be finite");
  const int64_t P = size();
  std::vector<uint8_t> cand(P);
  for (int64_t i = 0; i < P; ++i) cand[i] = double(probs_.row(i)[c]) > tau;
  std::vector<int64_t> out;
  if (rule == IdentifyRule::kTwoRing) {
    // i is kept if some linked j is a candidate that itself links to a candidate k != i.
    for (int64_t i = 0; i < P; ++i) {
      if (!cand[i]) continue;
      bool keep = false;
      for (int a = 0; a < kOctants && !keep; ++a) {
        const int32_t j = links_.row(i)[a];
        if (j < 0 || !cand[j]) continue;
        for (int b = 0; b < kOctants && !keep; ++b) {
          const int32_t k = links_.row(j)[b];
          keep = k >= 0 && k != i && cand[k];
        }
      }
      if (keep) out.push_back(i);
    }
  } else {
    // The public release: more than 4 of the 8 linked points share the point's argmax label.
    auto argmax = [&](int64_t i) {
      const float* p = probs_.row(i);
      return int(std::max_element(p, p + M_) - p);
    };
    for (int64_t i = 0; i < P; ++i) {
      if (!cand[i]) continue;
      const int label = argmax(i);
      int agree = 0;
      for (int a = 0; a < kOctants; ++a) {
        const int32_t j = links_.row(i)[a];
        agree += j >= 0 && argmax(j) == label;
      }
      if (agree > 4) out.push_back(i);
    }
  }
  return out;
}

void PointMap::sample(int64_t k, uint64_t seed, float* out) {
  if (k < 0) throw InputError("k must be non-negative");
  refresh_consistency();
  const int64_t P = size();
  const int W = 3 + M_ + 1;
  std::vector<int32_t> idx;
  if (P <= k) {
    idx.resize(P);
    for (int64_t i = 0; i < P; ++i) idx[i] = int32_t(i);
  } else {
    // Floyd's algorithm: k distinct indices, uniform over all k-subsets, in k draws; a bitmap
    // keeps membership and yields the indices in ascending order.
    SplitMix64 rng{seed};
    std::vector<uint64_t> bits((P + 63) / 64, 0);
    for (int64_t j = P - k; j < P; ++j) {
      int64_t t = static_cast<int64_t>(rng.below(uint64_t(j) + 1));
      if (bits[t >> 6] >> (t & 63) & 1) t = j;
      bits[t >> 6] |= uint64_t(1) << (t & 63);
    }
    idx.reserve(k);
    for (size_t w = 0; w < bits.size(); ++w)
      for (uint64_t b = bits[w]; b; b &= b - 1) idx.push_back(int32_t(w * 64 + __builtin_ctzll(b)));
  }
  // The drawn points are scattered over the map: all their rows (position, probabilities,
  // consistency) are requested kAhead draws ahead.
  constexpr size_t kAhead = 8;
  for (size_t r = 0; r < idx.size(); ++r) {
    if (r + kAhead < idx.size()) {
      const int32_t a = idx[r + kAhead];
      __builtin_prefetch(xyz_.row(a));
      prefetch_row(probs_.row(a), M_);
      __builtin_prefetch(consistency_.row(a));
    }
    float* o = out + r * W;
    const int32_t i = idx[r];
    std::memcpy(o, xyz_.row(i), sizeof(float) * 3);
    std::memcpy(o + 3, probs_.row(i), sizeof(float) * M_);
    o[3 + M_] = consistency_[i];
  }
  std::memset(out + idx.size() * W, 0, sizeof(float) * (size_t(k) - idx.size()) * W);
}

size_t PointMap::nbytes() const {
  // Scratch buffers that persist between calls count too (the refresh's stale list and
  // changed map are O(P)).
  const size_t scratch = (stale_.capacity() + target_.capacity() + call_head_.capacity() +
                          call_next_.capacity() + call_bucket_.capacity() + call_open_.capacity()) * sizeof(int32_t) +
                         (target_d2_.capacity() + inv_sum_.capacity()) * sizeof(float) +
                         changed_.capacity() + cand_.nbytes();
  return xyz_.nbytes() + probs_.nbytes() + qlogp_.nbytes() + links_.nbytes() +
         consistency_.nbytes() + flags_.nbytes() +
         dirty_probs_.capacity() * sizeof(int32_t) +
         grid_.nbytes() + scratch + sizeof(*this);
}

void PointMap::clear() {
  grid_.clear();
  xyz_.clear();
  probs_.clear();
  qlogp_.clear();
  links_.clear();
  consistency_.clear();
  flags_.clear();
  dirty_probs_.clear();
}

}  // namespace navfusion
