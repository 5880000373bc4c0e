// A sparse two-level grid of point blocks.
//
// Space is cut into cubic blocks of side `block_size`; a block is found by its integer key
// floor(p / block_size). Blocks are grouped into bricks of 8x8x8 blocks; bricks live in an
// open-addressing hash table (and in a dense directory over the box of the bricks, which the
// hot queries read instead: dir_add), and a brick is a dense table of 512 block heads, so a
// lookup is one hash probe (or directory read) per brick plus an array read. A block stores
// its points in a chain of 64-byte chunks (one cache line) of up to 3 points each, coordinates
// inline, so a radius query reads one line per few points without touching the global point
// arrays. (With 10 cm blocks and a 4 cm merge radius a block on a surface holds 2-4 points, so
// bigger chunks waste memory.)
//
// Guarantees: the queries visit every stored point q with |q - p| <= r (a conservative
// superset; callers test the exact distance). Insertion is O(1) amortised; no
// point ever moves. Not thread-safe for concurrent mutation.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <vector>

#include "paged.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>  // the AVX2 variant of candidates8, chosen at run time
#endif

namespace navfusion {

// Whether the AVX2 variants of the kernels run (chosen once, at run time): the CPU has AVX2 and
// the environment variable NAVFUSION_NO_AVX2 is not set (the tests run the baseline SSE2 code
// through it; -DNF_FORCE_BASELINE does the same at build time).
inline bool nf_avx2_enabled() {
#if defined(__x86_64__) && defined(__GNUC__) && !defined(NF_FORCE_BASELINE)
  static const bool on = __builtin_cpu_supports("avx2") && std::getenv("NAVFUSION_NO_AVX2") == nullptr;
  return on;
#else
  return false;
#endif
}

// Whether the AVX-512 variants of some kernels run (chosen once, at run time): the AVX2 ones
// run (nf_avx2_enabled()), the CPU has AVX-512 F, VL, BW and DQ (every CPU with the first three
// has DQ; the in-call buckets use its 64-bit multiplies and conversions), and the environment
// variable NAVFUSION_NO_AVX512 is not set (the tests compare them with the AVX2 ones through it).
inline bool nf_avx512_enabled() {
#if defined(__x86_64__) && defined(__GNUC__) && !defined(NF_FORCE_BASELINE)
  static const bool on = nf_avx2_enabled() && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
                         __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq") &&
                         std::getenv("NAVFUSION_NO_AVX512") == nullptr;
  return on;
#else
  return false;
#endif
}

// Unused slots hold +inf coordinates, so a query may scan all slots without branching on
// `count` (the distance to an unused slot is +inf).
struct alignas(64) Chunk {
  static constexpr int kCapacity = 3;
  float x[kCapacity];
  float y[kCapacity];
  float z[kCapacity];
  int32_t id[kCapacity];
  int32_t count;
  int32_t next;  // next chunk of the same block, -1 at the end
};
static_assert(sizeof(Chunk) == 64, "a chunk is one cache line");

class BlockGrid {
 public:
  static constexpr int kBrickBits = 3;  // 8 blocks per brick side
  static constexpr int kBrickSide = 1 << kBrickBits;
  static constexpr int kBrickBlocks = kBrickSide * kBrickSide * kBrickSide;
  // Block keys are kept within +-2^23 so that brick keys pack into 21 bits per axis.
  static constexpr int64_t kMaxBlockKey = int64_t(1) << 23;

  explicit BlockGrid(double block_size)
      : block_size_(block_size), inv_block_(1.0 / block_size), bricks_(kBrickBlocks), chunks_(1) {
    table_keys_.assign(kInitialTable, kEmptyKey);
    table_vals_.assign(kInitialTable, -1);
    std::fill(cache_keys_, cache_keys_ + (1 << kCacheBits), kEmptyKey);
    std::fill(empty_brick_, empty_brick_ + kBrickBlocks, -1);
    add_empty_chunk();
  }

  // The lookup cache points into this object (empty_brick_): not copied or moved.
  BlockGrid(const BlockGrid&) = delete;
  BlockGrid& operator=(const BlockGrid&) = delete;

  double block_size() const { return block_size_; }

  // Integer block coordinate of a coordinate (floor division).
  int64_t block_of(double v) const {
    // floor() without a libm call (baseline x86-64 has no SSE4.1 round); exact for |v| < 2^53.
    const double q = v * inv_block_;
    const int64_t t = static_cast<int64_t>(q);
    return t - (q < double(t));
  }

  // Adds point `id` at (x, y, z) to its block.
  void insert(int32_t id, float x, float y, float z) {
    const int64_t bx = block_of(x), by = block_of(y), bz = block_of(z);
    // The brick's slot row from the directory where it has one (no hash probe), else found
    // or added through the table.
    int32_t* slots = dir_slots(bx >> kBrickBits, by >> kBrickBits, bz >> kBrickBits);
    if (!slots) slots = bricks_.row(find_or_add_brick(bx >> kBrickBits, by >> kBrickBits, bz >> kBrickBits));
    int32_t& head = slots[local_index(bx, by, bz)];
    if (head < 0 || chunks_[head].count == Chunk::kCapacity) {
      // A full (or missing) head chunk gets a fresh chunk in front of it.
      const int32_t c = add_empty_chunk();
      chunks_[c].next = head;
      head = c;
    }
    Chunk& ch = chunks_[head];
    const int s = ch.count++;
    ch.x[s] = x;
    ch.y[s] = y;
    ch.z[s] = z;
    ch.id[s] = id;
  }

  // The head chunks of the blocks that intersect the ball of radius r around p (the first
  // stage of for_each_chunk_in_radius), gathered without branching on the (unpredictable)
  // sphere test or emptiness, each brick looked up once and the per-axis gaps computed once,
  // and their lines requested. heads needs kMaxRadiusHeads entries. Returns their number, or -1
  // when the ball spans more than 8 blocks along an axis (then for_each_chunk_in_radius walks
  // it in general).
  static constexpr int kMaxRadiusSpan = 8;
  static constexpr int kMaxRadiusHeads = kMaxRadiusSpan * kMaxRadiusSpan * kMaxRadiusSpan + 64;
  int gather_heads_in_radius(float px, float py, float pz, double r, int32_t* heads) const {
#if defined(__x86_64__) && defined(__GNUC__)
    if (nf_avx512_enabled()) {
      const int n = gather_heads_avx512(px, py, pz, r, heads);
      if (n >= 0) return n;
    }
#endif
    constexpr int kMaxSpan = kMaxRadiusSpan;
    const double re = r + kEps, r2 = re * re;
    const double p[3] = {px, py, pz};
    int64_t lo[3], hi[3];
    double g2[3][kMaxSpan];
#if defined(__x86_64__) && defined(__GNUC__)
    if (!(nf_avx2_enabled() && radius_setup_avx2(px, py, pz, re, lo, hi, g2)))
#endif
    for (int a = 0; a < 3; ++a) {
      lo[a] = block_of(p[a] - re);
      hi[a] = block_of(p[a] + re);
      if (hi[a] - lo[a] >= kMaxSpan) return -1;  // a radius of many blocks: the general walk
      for (int64_t k = lo[a]; k <= hi[a]; ++k) {
        const double g = axis_gap(p[a], k);
        g2[a][k - lo[a]] = g * g;
      }
    }
    const int m = kBrickSide - 1;
    int n = 0;
    for (int64_t kx = lo[0] >> kBrickBits; kx <= hi[0] >> kBrickBits; ++kx) {
      const int64_t x0 = std::max(lo[0], kx * kBrickSide), x1 = std::min(hi[0], kx * kBrickSide + m);
      for (int64_t ky = lo[1] >> kBrickBits; ky <= hi[1] >> kBrickBits; ++ky) {
        const int64_t y0 = std::max(lo[1], ky * kBrickSide), y1 = std::min(hi[1], ky * kBrickSide + m);
        for (int64_t kz = lo[2] >> kBrickBits; kz <= hi[2] >> kBrickBits; ++kz) {
          const int64_t z0 = std::max(lo[2], kz * kBrickSide), z1 = std::min(hi[2], kz * kBrickSide + m);
          const int32_t brick = find_brick(pack(kx, ky, kz));
          if (brick < 0) continue;
          const int32_t* slots = bricks_.row(brick);
          // No pruning branches in x and y (they would be unpredictable): the test of each
          // block below implies them, as every term is >= 0.
          for (int64_t bx = x0; bx <= x1; ++bx) {
            const double gx2 = g2[0][bx - lo[0]];
            for (int64_t by = y0; by <= y1; ++by) {
              const double gxy2 = gx2 + g2[1][by - lo[1]];
              const int32_t* col = slots + local_index(bx, by, 0);
              for (int64_t bz = z0; bz <= z1; ++bz) {
                const int32_t h = col[int(bz) & m];
                heads[n] = h;
                n += (h >= 0) & (gxy2 + g2[2][bz - lo[2]] <= r2);
              }
            }
          }
        }
      }
    }
    for (int k = 0; k < n; ++k) __builtin_prefetch(&chunks_.item(heads[k]));
    return n;
  }

#if defined(__x86_64__) && defined(__GNUC__)
  // gather_heads_in_radius for AVX-512 machines, when the ball spans at most 4 blocks per axis
  // (else -1): the set-up of radius_setup_avx2 (the same gaps), then per (x, y) column of
  // blocks its up to 4 z slots at once: the column's 8 slots in each of the (at most 2) bricks
  // the z range meets, the range's slots picked by one permute, the sphere test of the 4 in
  // double lanes (gxy2 + gz2 <= r2: the same sums and set as the portable loop) and the kept
  // heads compressed out. The bricks' slot rows come from the lookup cache (a missing brick:
  // the empty row), so there is no branch on absence. Uses the lookup cache, so only from
  // mutating callers, as candidates8_rows_avx2.
  __attribute__((target("avx512f,avx512vl,avx512bw,avx2,popcnt"))) int gather_heads_avx512(float px, float py, float pz,
                                                                                           double r, int32_t* heads) const {
    const double re = r + kEps, r2 = re * re;
    int64_t lo[3], hi[3];
    double g2[3][kMaxRadiusSpan];
    if (!radius_setup_avx2(px, py, pz, re, lo, hi, g2)) return -1;
    const int nz = int(hi[2] - lo[2]) + 1, lz0 = int(lo[2]) & (kBrickSide - 1);
    const __mmask8 zvalid = __mmask8((1u << nz) - 1);
    // Lane t: z = lo + t; its slot is entry lz0 + t of the column in the first brick (< 8) or
    // entry lz0 + t - 8 in the next one (vpermt2d's second source).
    const __m128i zidx = _mm_add_epi32(_mm_set1_epi32(lz0), _mm_setr_epi32(0, 1, 2, 3));
    const __m256d g2z = _mm256_loadu_pd(g2[2]);  // lanes >= nz are masked out below
    const __m256d R2 = _mm256_set1_pd(r2);
    const __m128i minus_one = _mm_set1_epi32(-1);
    const int64_t off = int64_t(1) << 20, mask = (int64_t(1) << 21) - 1;  // as in pack()
    const int64_t kz0 = ((lo[2] >> kBrickBits) + off) & mask, kz1 = ((hi[2] >> kBrickBits) + off) & mask;
    int n = 0;
    // The bricks from the directory when the ball's bricks all lie in its box (nearly always).
    const int64_t ux0 = ((lo[0] >> kBrickBits) + off) & mask, ux1 = ((hi[0] >> kBrickBits) + off) & mask;
    const int64_t uy0 = ((lo[1] >> kBrickBits) + off) & mask, uy1 = ((hi[1] >> kBrickBits) + off) & mask;
    const bool in_dir = ux0 >= dir_lo_[0] && ux1 < dir_lo_[0] + dir_n_[0] && uy0 >= dir_lo_[1] &&
                        uy1 < dir_lo_[1] + dir_n_[1] && kz0 >= dir_lo_[2] && kz1 < dir_lo_[2] + dir_n_[2];
    const int64_t sx = int64_t(dir_n_[1]) * dir_n_[2], sy = dir_n_[2];
    const int64_t dza = kz0 - dir_lo_[2], dzb = kz1 - dir_lo_[2];
    for (int64_t bx = lo[0]; bx <= hi[0]; ++bx) {
      const int64_t kx = ((bx >> kBrickBits) + off) & mask;
      const double gx2 = g2[0][bx - lo[0]];
      const int64_t tx = (kx - dir_lo_[0]) * sx;
      for (int64_t by = lo[1]; by <= hi[1]; ++by) {
        const int64_t ky = ((by >> kBrickBits) + off) & mask;
        const int64_t kxy = kx << 42 | ky << 21;
        const int64_t txy = tx + (ky - dir_lo_[1]) * sy;
        const int32_t* rowa = in_dir ? dir_[size_t(txy + dza)] : find_brick_row_cached(kxy | kz0);
        const int32_t* rowb = in_dir ? dir_[size_t(txy + dzb)] : find_brick_row_cached(kxy | kz1);
        const int col = local_index(bx, by, 0);
        const __m256i a = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(rowa + col));
        const __m256i b = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(rowb + col));
        const __m128i h = _mm256_castsi256_si128(_mm256_permutex2var_epi32(a, _mm256_castsi128_si256(zidx), b));
        const __m256d gxy2 = _mm256_set1_pd(gx2 + g2[1][by - lo[1]]);
        const __mmask8 in = _mm256_cmp_pd_mask(_mm256_add_pd(gxy2, g2z), R2, _CMP_LE_OQ);
        const __mmask8 keep = in & zvalid & _mm_cmpgt_epi32_mask(h, minus_one);
        _mm_mask_compressstoreu_epi32(heads + n, keep, h);
        n += __builtin_popcount(unsigned(keep));
      }
    }
    for (int k = 0; k < n; ++k) __builtin_prefetch(&chunks_.item(heads[k]));
    return n;
  }
#endif

  // The second stage: calls fn(chunk) for the n gathered head chunks (heads: room for
  // kMaxRadiusHeads) and the rest of their chains, the chains' further chunks requested as
  // they are met.
  template <class Fn>
  void scan_heads(int32_t* heads, int n, Fn&& fn) const {
    for (int k = 0; k < n; ++k) {
      const Chunk& ch = chunks_.item(heads[k]);
      fn(ch);
      if (ch.next >= 0) {
        if (n < kMaxRadiusHeads) {
          __builtin_prefetch(&chunks_.item(ch.next));
          heads[n++] = ch.next;
        } else {
          scan_chain(ch.next, fn);  // a pathological pile of chunks: walk it in place
        }
      }
    }
  }

  // Calls fn(chunk) for every chunk of the blocks that intersect the ball of radius r around
  // p, in no particular order (fn sees whole chunks, unused slots at +inf): the two stages
  // above, or the general walk for a ball of many blocks.
  template <class Fn>
  void for_each_chunk_in_radius(float px, float py, float pz, double r, Fn&& fn) const {
    int32_t heads[kMaxRadiusHeads];
    const int n = gather_heads_in_radius(px, py, pz, r, heads);
    if (n < 0) {
      const double re = r + kEps, r2 = re * re;
      auto limit = [r2] { return r2; };
      visit(px, py, pz, r, limit, fn);
      return;
    }
    scan_heads(heads, n, fn);
  }

  // Calls fn(chunk) for the chunks of the point's own block first, then of the other blocks
  // within r whose gap to p is within sqrt(limit2()) — for nearest-neighbour queries whose
  // bound shrinks as they go. fn sees whole chunks (unused slots at +inf).
  template <class Limit, class Fn>
  void for_each_chunk_nearest_first(float px, float py, float pz, double r, Limit&& limit2, Fn&& fn) const {
    if (2.0 * (r + kEps) >= block_size_) {
      const int64_t bx = block_of(px), by = block_of(py), bz = block_of(pz);
      const int32_t own = head_of(bx, by, bz);
      scan_chain(own, fn);
      visit(px, py, pz, r, limit2, fn, own);
      return;
    }
    // r < block/2: along each axis the ball reaches at most the one neighbour on the side of
    // the nearer face, so the candidates are the own block and up to 7 neighbours, visited in
    // order of their gap and pruned by the shrinking bound.
    const double p[3] = {px, py, pz};
    int64_t k[3], step[3];
    double gap2[3];
    for (int a = 0; a < 3; ++a) {
      k[a] = block_of(p[a]);
      const double lo = p[a] - double(k[a]) * block_size_, hi = block_size_ - lo;
      step[a] = lo < hi ? -1 : 1;
      const double g = (lo < hi ? lo : hi) - kEps;
      gap2[a] = g > 0.0 ? g * g : 0.0;
    }
    const double r2 = (r + kEps) * (r + kEps);
    scan_chain(head_of(k[0], k[1], k[2]), fn);
    static constexpr int kOrder[7] = {4, 2, 1, 6, 5, 3, 7};  // single axes, pairs, the corner
    for (int m : kOrder) {
      const double g2 = ((m & 4) ? gap2[0] : 0.0) + ((m & 2) ? gap2[1] : 0.0) + ((m & 1) ? gap2[2] : 0.0);
      if (g2 > r2 || g2 > limit2()) continue;
      scan_chain(head_of(k[0] + ((m & 4) ? step[0] : 0), k[1] + ((m & 2) ? step[1] : 0),
                         k[2] + ((m & 1) ? step[2] : 0)),
                 fn);
    }
  }

  // --- Batched nearest-first queries (PointMap::integrate's first phase) -------------------
  // A query is split into steps so that many queries can have their memory reads in flight at
  // once: candidates8() lists the block slots to read, the caller prefetches them, reads the
  // head chunk indices, prefetches those chunks, and only then scans them.

  // True when a ball of radius r reaches at most one neighbour block per axis (r < block / 2),
  // which candidates8() needs.
  bool small_radius(double r) const { return 2.0 * (r + kEps) < block_size_; }

  // The empty chunk that stands in for a missing block.
  static constexpr int32_t kNoChunk = 0;

  // The block slots that may hold a point within r of p (r must be small_radius): always 8
  // slot pointers (the own block, then the 7 neighbours on the near side), where a neighbour
  // beyond r or in a missing brick points into the empty brick (-1). Fewer mispredicted branches
  // than skipping them; scanning an extra block is harmless (callers test exact distances).
  void candidates8(float px, float py, float pz, double r, const int32_t** slots) const {
    // Per axis: the block, the side of the nearer face (step) and the shrunk squared gap to it.
    int64_t k[3];
    int step[3];
    double g2a[3];
    const double p[3] = {px, py, pz};
    for (int a = 0; a < 3; ++a) {
      k[a] = block_of(p[a]);
      const double lo = p[a] - double(k[a]) * block_size_, hi = block_size_ - lo;
      // Without branches (which side is nearer is a coin toss per row): minsd / maxsd and a
      // flag, the same values as the selects they replace.
      step[a] = 1 - 2 * int(lo < hi);
      const double g = std::max(std::min(lo, hi) - kEps, 0.0);
      g2a[a] = g * g;
    }
    const double r2 = (r + kEps) * (r + kEps);
    const double gx = g2a[0], gy = g2a[1], gz = g2a[2];
    const double g2m[8] = {0.0, gz, gy, gy + gz, gx, gx + gz, gx + gy, gx + gy + gz};
    // The brick of each of the 8 blocks, looked up through the cache every time (the same
    // brick for most of them, so mostly cache hits): no branch on whether a neighbour lies in
    // the next brick, which would be mispredicted for a third of the rows.
    const int64_t off = int64_t(1) << 20, mask = (int64_t(1) << 21) - 1;  // as in pack()
    int64_t part[3][2];
    int lc[3][2];
    for (int a = 0; a < 3; ++a) {
      part[a][0] = ((k[a] >> kBrickBits) + off) & mask;
      part[a][1] = (((k[a] + step[a]) >> kBrickBits) + off) & mask;
      lc[a][0] = int(k[a]) & (kBrickSide - 1);
      lc[a][1] = int(k[a] + step[a]) & (kBrickSide - 1);
    }
#pragma GCC unroll 8
    for (int m = 0; m < 8; ++m) {
      const int ix = (m >> 2) & 1, iy = (m >> 1) & 1, iz = m & 1;
      const int32_t* row = find_brick_row_cached(part[0][ix] << 42 | part[1][iy] << 21 | part[2][iz]);
      const int local = lc[0][ix] << (2 * kBrickBits) | lc[1][iy] << kBrickBits | lc[2][iz];
      slots[m] = (g2m[m] <= r2 ? row : empty_brick_) + local;  // a missing brick: the empty one
    }
  }

#if defined(__x86_64__) && defined(__GNUC__)
  // candidates8() of rows points[0..m) (slots: 8 per row, each requested) for AVX2 machines:
  // the three axes in the lanes of one register (floor, gaps and steps at once), the same
  // double operations and values as candidates8(), so the same slots.
  __attribute__((target("avx2"))) void candidates8_rows_avx2(const float* points, int m, double r,
                                                             const int32_t* (*slots)[8]) const {
    const __m256d B = _mm256_set1_pd(block_size_), inv = _mm256_set1_pd(inv_block_);
    const __m256d eps = _mm256_set1_pd(kEps), zero = _mm256_setzero_pd();
    const __m256d one = _mm256_set1_pd(1.0), minus_one = _mm256_set1_pd(-1.0);
    const __m128i off = _mm_set1_epi32(1 << 20), mask = _mm_set1_epi32((1 << 21) - 1), lmask = _mm_set1_epi32(kBrickSide - 1);
    const double r2 = (r + kEps) * (r + kEps);
    const __m128i dlo = _mm_setr_epi32(dir_lo_[0], dir_lo_[1], dir_lo_[2], 0);
    const __m128i dn = _mm_setr_epi32(dir_n_[0], dir_n_[1], dir_n_[2], 0);
    const __m128i dstride = _mm_setr_epi32(dir_n_[1] * dir_n_[2], dir_n_[2], 1, 0);
    const __m128i minus1 = _mm_set1_epi32(-1);
    for (int b = 0; b < m; ++b) {
      const float* p = points + 3 * b;
      const __m256d P = _mm256_set_pd(0.0, double(p[2]), double(p[1]), double(p[0]));
      // block_of: floor(p * inv) (exact for these magnitudes, as the truncation and fix-up)
      const __m256d K = _mm256_floor_pd(_mm256_mul_pd(P, inv));
      const __m256d lo = _mm256_sub_pd(P, _mm256_mul_pd(K, B)), hi = _mm256_sub_pd(B, lo);
      const __m256d down = _mm256_cmp_pd(lo, hi, _CMP_LT_OQ);
      // std::max(std::min(lo, hi) - kEps, 0.0): min_pd(hi, lo) = hi < lo ? hi : lo; a -0.0
      // where std::max would keep it squares to the same 0.
      const __m256d g = _mm256_max_pd(_mm256_sub_pd(_mm256_min_pd(hi, lo), eps), zero);
      alignas(32) double g2a[4];
      _mm256_store_pd(g2a, _mm256_mul_pd(g, g));
      const __m128i k0 = _mm256_cvtpd_epi32(K);
      const __m128i k1 = _mm_add_epi32(k0, _mm256_cvtpd_epi32(_mm256_blendv_pd(one, minus_one, down)));
      alignas(16) int32_t part[2][4], lc[2][4];
      _mm_store_si128(reinterpret_cast<__m128i*>(part[0]), _mm_and_si128(_mm_add_epi32(_mm_srai_epi32(k0, kBrickBits), off), mask));
      _mm_store_si128(reinterpret_cast<__m128i*>(part[1]), _mm_and_si128(_mm_add_epi32(_mm_srai_epi32(k1, kBrickBits), off), mask));
      _mm_store_si128(reinterpret_cast<__m128i*>(lc[0]), _mm_and_si128(k0, lmask));
      _mm_store_si128(reinterpret_cast<__m128i*>(lc[1]), _mm_and_si128(k1, lmask));
      const double gx = g2a[0], gy = g2a[1], gz = g2a[2];
      const double g2m[8] = {0.0, gz, gy, gy + gz, gx, gx + gz, gx + gy, gx + gy + gz};
      // The bricks from the directory when all of them lie in its box (nearly always): per
      // axis the two offsets into it, and per candidate one sum and one read.
      const __m128i D0 = _mm_sub_epi32(_mm_load_si128(reinterpret_cast<const __m128i*>(part[0])), dlo);
      const __m128i D1 = _mm_sub_epi32(_mm_load_si128(reinterpret_cast<const __m128i*>(part[1])), dlo);
      const __m128i in = _mm_and_si128(_mm_and_si128(_mm_cmpgt_epi32(D0, minus1), _mm_cmpgt_epi32(dn, D0)),
                                       _mm_and_si128(_mm_cmpgt_epi32(D1, minus1), _mm_cmpgt_epi32(dn, D1)));
      if (__builtin_expect((_mm_movemask_epi8(in) & 0x0fff) == 0x0fff, 1)) {
        alignas(16) int32_t t[2][4];
        _mm_store_si128(reinterpret_cast<__m128i*>(t[0]), _mm_mullo_epi32(D0, dstride));
        _mm_store_si128(reinterpret_cast<__m128i*>(t[1]), _mm_mullo_epi32(D1, dstride));
        const int32_t* const* dir = dir_.data();
#pragma GCC unroll 8
        for (int c = 0; c < 8; ++c) {
          const int ix = (c >> 2) & 1, iy = (c >> 1) & 1, iz = c & 1;
          const int32_t* row = dir[t[ix][0] + t[iy][1] + t[iz][2]];
          const int local = lc[ix][0] << (2 * kBrickBits) | lc[iy][1] << kBrickBits | lc[iz][2];
          slots[b][c] = (g2m[c] <= r2 ? row : empty_brick_) + local;
          __builtin_prefetch(slots[b][c]);
        }
        continue;
      }
#pragma GCC unroll 8
      for (int c = 0; c < 8; ++c) {
        const int ix = (c >> 2) & 1, iy = (c >> 1) & 1, iz = c & 1;
        const int32_t* row = find_brick_row_cached(int64_t(part[ix][0]) << 42 | int64_t(part[iy][1]) << 21 |
                                                   int64_t(part[iz][2]));
        const int local = lc[ix][0] << (2 * kBrickBits) | lc[iy][1] << kBrickBits | lc[iz][2];
        slots[b][c] = (g2m[c] <= r2 ? row : empty_brick_) + local;
        __builtin_prefetch(slots[b][c]);
      }
    }
  }
#endif

#if defined(__x86_64__) && defined(__GNUC__)
  // candidates8_rows_avx2() for AVX-512 machines: 4 rows at a time, one row per double lane of
  // a 256-bit register (the AVX2 variant puts the 3 axes of one row in the lanes, about 190
  // instructions a row): per axis the floor, gaps, steps and directory offsets of 4 rows at
  // once, then per candidate block the 4 rows' directory entries by one gather and their slot
  // addresses (requested), and the 8 x 4 slot table transposed into the rows' slot lists. The
  // same double operations per lane as candidates8() (so the same blocks and gaps), and the
  // same slots. AVX-512VL for the masks and the two-source permute only: 512-bit registers
  // (8 rows a lane each) were no faster. Groups of fewer than 4 rows, or with a brick outside
  // the directory's box, are left to the AVX2 variant.
  __attribute__((target("avx512f,avx512vl,avx512bw,avx512dq,avx2"))) void candidates8_rows_avx512(
      const float* points, int m, double r, const int32_t* (*slots)[8]) const {
    const double r2 = (r + kEps) * (r + kEps);
    const __m256d B = _mm256_set1_pd(block_size_), inv = _mm256_set1_pd(inv_block_);
    const __m256d eps = _mm256_set1_pd(kEps), zero = _mm256_setzero_pd(), R2 = _mm256_set1_pd(r2);
    const __m128i off = _mm_set1_epi32(1 << 20), mask = _mm_set1_epi32((1 << 21) - 1);
    const __m128i lmask = _mm_set1_epi32(kBrickSide - 1), one = _mm_set1_epi32(1);
    const long long* dir = reinterpret_cast<const long long*>(dir_.data());
    const __m256i empty = _mm256_set1_epi64x(static_cast<long long>(reinterpret_cast<uintptr_t>(empty_brick_)));
    // Lanes of the 12 floats of 4 rows (the first 8, then the last 4 as the second source).
    const __m256i ix = _mm256_setr_epi32(0, 3, 6, 9, 0, 0, 0, 0);
    const __m256i iy = _mm256_add_epi32(ix, _mm256_set1_epi32(1)), iz = _mm256_add_epi32(ix, _mm256_set1_epi32(2));
    const int32_t stride[3] = {dir_n_[1] * dir_n_[2], dir_n_[2], 1};
    int b = 0;
    for (; b + 4 <= m && dir_n_[0] > 0; b += 4) {
      const float* p = points + 3 * b;
      const __m256 A = _mm256_loadu_ps(p);
      const __m256 C = _mm256_castps128_ps256(_mm_loadu_ps(p + 8));
      const __m256i lanes[3] = {ix, iy, iz};
      __m256d g2[3];
      __m128i t[2][3], lc[2][3];
      __mmask8 in = 0xf;
      for (int a = 0; a < 3; ++a) {
        const __m256d P = _mm256_cvtps_pd(_mm256_castps256_ps128(_mm256_permutex2var_ps(A, lanes[a], C)));
        const __m256d K = _mm256_floor_pd(_mm256_mul_pd(P, inv));
        const __m256d lo = _mm256_sub_pd(P, _mm256_mul_pd(K, B)), hi = _mm256_sub_pd(B, lo);
        const __mmask8 down = _mm256_cmp_pd_mask(lo, hi, _CMP_LT_OQ);
        const __m256d g = _mm256_max_pd(_mm256_sub_pd(_mm256_min_pd(hi, lo), eps), zero);
        g2[a] = _mm256_mul_pd(g, g);
        const __m128i k0 = _mm256_cvtpd_epi32(K);
        // the neighbour on the side of the nearer face: k0 - 1 (lower) or k0 + 1
        const __m128i k1 = _mm_mask_sub_epi32(_mm_add_epi32(k0, one), down, k0, one);
        const __m128i dlo = _mm_set1_epi32(dir_lo_[a]), dn = _mm_set1_epi32(dir_n_[a]);
        const __m128i D0 = _mm_sub_epi32(_mm_and_si128(_mm_add_epi32(_mm_srai_epi32(k0, kBrickBits), off), mask), dlo);
        const __m128i D1 = _mm_sub_epi32(_mm_and_si128(_mm_add_epi32(_mm_srai_epi32(k1, kBrickBits), off), mask), dlo);
        in &= _mm_cmpgt_epi32_mask(D0, _mm_set1_epi32(-1)) & _mm_cmpgt_epi32_mask(dn, D0) &
              _mm_cmpgt_epi32_mask(D1, _mm_set1_epi32(-1)) & _mm_cmpgt_epi32_mask(dn, D1);
        const __m128i st = _mm_set1_epi32(stride[a]);
        t[0][a] = _mm_mullo_epi32(D0, st);
        t[1][a] = _mm_mullo_epi32(D1, st);
        const int sh = (2 - a) * kBrickBits;
        lc[0][a] = _mm_slli_epi32(_mm_and_si128(k0, lmask), sh);
        lc[1][a] = _mm_slli_epi32(_mm_and_si128(k1, lmask), sh);
      }
      if (__builtin_expect(in != 0xf, 0)) {
        candidates8_rows_avx2(p, 4, r, slots + b);
        continue;
      }
      // g2m[c] in candidates8()'s order of additions: 0, gz, gy, gy + gz, gx, gx + gz, gx + gy, gx + gy + gz.
      const __m256d gxy = _mm256_add_pd(g2[0], g2[1]);
      const __m256d g2m[8] = {zero, g2[2], g2[1], _mm256_add_pd(g2[1], g2[2]), g2[0], _mm256_add_pd(g2[0], g2[2]), gxy,
                              _mm256_add_pd(gxy, g2[2])};
      __m256i v[8];
#pragma GCC unroll 8
      for (int c = 0; c < 8; ++c) {
        const int bx = (c >> 2) & 1, by = (c >> 1) & 1, bz = c & 1;
        const __m128i di = _mm_add_epi32(_mm_add_epi32(t[bx][0], t[by][1]), t[bz][2]);
        const __m128i local = _mm_or_si128(_mm_or_si128(lc[bx][0], lc[by][1]), lc[bz][2]);
        const __mmask8 near = _mm256_cmp_pd_mask(g2m[c], R2, _CMP_LE_OQ);
        const __m256i row = _mm256_mask_blend_epi64(near, empty, _mm256_i32gather_epi64(dir, di, 8));
        v[c] = _mm256_add_epi64(row, _mm256_slli_epi64(_mm256_cvtepu32_epi64(local), 2));  // int32 slots
        alignas(32) const int32_t* q[4];
        _mm256_store_si256(reinterpret_cast<__m256i*>(q), v[c]);
        for (int j = 0; j < 4; ++j) __builtin_prefetch(q[j]);
      }
      // Transpose: v[c] lane j = slot c of row b + j.
      for (int h = 0; h < 2; ++h) {  // c = 4h .. 4h + 3
        const __m256i l0 = _mm256_unpacklo_epi64(v[4 * h], v[4 * h + 1]), h0 = _mm256_unpackhi_epi64(v[4 * h], v[4 * h + 1]);
        const __m256i l1 = _mm256_unpacklo_epi64(v[4 * h + 2], v[4 * h + 3]), h1 = _mm256_unpackhi_epi64(v[4 * h + 2], v[4 * h + 3]);
        // l0: (r0: c0 c1) (r2: c0 c1); h0: r1, r3; l1, h1: c2 c3
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(slots[b] + 4 * h), _mm256_permute2x128_si256(l0, l1, 0x20));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(slots[b + 1] + 4 * h), _mm256_permute2x128_si256(h0, h1, 0x20));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(slots[b + 2] + 4 * h), _mm256_permute2x128_si256(l0, l1, 0x31));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(slots[b + 3] + 4 * h), _mm256_permute2x128_si256(h0, h1, 0x31));
      }
    }
    if (b < m) candidates8_rows_avx2(points + 3 * b, m - b, r, slots + b);
  }
#endif

#if defined(__x86_64__) && defined(__GNUC__)
  // The per-axis set-up of for_each_chunk_in_radius for AVX2 machines, when the ball spans at
  // most 4 blocks per axis: lo, hi = block_of(p -/+ re) and g2[a][t] = axis_gap(p[a], lo[a] +
  // t)^2 for t <= hi - lo, the three axes in the lanes of one register (the same double
  // operations, so the same values). Returns false (nothing written that matters) otherwise.
  template <int kMaxSpan>
  __attribute__((target("avx2"))) bool radius_setup_avx2(float px, float py, float pz, double re, int64_t* lo,
                                                         int64_t* hi, double (*g2)[kMaxSpan]) const {
    const __m256d P = _mm256_set_pd(0.0, double(pz), double(py), double(px));
    const __m256d R = _mm256_set1_pd(re), inv = _mm256_set1_pd(inv_block_), B = _mm256_set1_pd(block_size_);
    const __m256d L = _mm256_floor_pd(_mm256_mul_pd(_mm256_sub_pd(P, R), inv));
    const __m256d H = _mm256_floor_pd(_mm256_mul_pd(_mm256_add_pd(P, R), inv));
    alignas(32) double span[4];
    _mm256_store_pd(span, _mm256_sub_pd(H, L));
    if (span[0] > 3.0 || span[1] > 3.0 || span[2] > 3.0) return false;
    alignas(16) int32_t li[4], hii[4];
    _mm_store_si128(reinterpret_cast<__m128i*>(li), _mm256_cvtpd_epi32(L));
    _mm_store_si128(reinterpret_cast<__m128i*>(hii), _mm256_cvtpd_epi32(H));
    const __m256d zero = _mm256_setzero_pd(), eps = _mm256_set1_pd(kEps);
    for (int t = 0; t < 4; ++t) {
      // axis_gap: max(lo - v, v - hi, 0), shrunk by kEps, clamped at 0 (a -0.0 squares to 0)
      const __m256d blo = _mm256_mul_pd(_mm256_add_pd(L, _mm256_set1_pd(double(t))), B);
      const __m256d bhi = _mm256_add_pd(blo, B);
      const __m256d g0 = _mm256_max_pd(_mm256_max_pd(_mm256_sub_pd(blo, P), _mm256_sub_pd(P, bhi)), zero);
      const __m256d g = _mm256_max_pd(_mm256_sub_pd(g0, eps), zero);
      alignas(32) double gg[4];
      _mm256_store_pd(gg, _mm256_mul_pd(g, g));
      for (int a = 0; a < 3; ++a) g2[a][t] = gg[a];
    }
    for (int a = 0; a < 3; ++a) {
      lo[a] = li[a];
      hi[a] = hii[a];
    }
    return true;
  }
#endif

  const Chunk& chunk(int32_t c) const { return chunks_.item(c); }
  void prefetch_chunk(int32_t c) const { __builtin_prefetch(&chunks_.item(c)); }

  size_t nbytes() const {
    return bricks_.nbytes() + chunks_.nbytes() + table_keys_.capacity() * sizeof(int64_t) +
           table_vals_.capacity() * sizeof(int32_t) + dir_.capacity() * sizeof(const int32_t*);
  }

  void clear() {
    bricks_.clear();
    chunks_.clear();
    add_empty_chunk();
    table_keys_.assign(kInitialTable, kEmptyKey);
    table_vals_.assign(kInitialTable, -1);
    std::fill(cache_keys_, cache_keys_ + (1 << kCacheBits), kEmptyKey);
    dir_reset();
  }

 private:
  static constexpr size_t kInitialTable = 64;
  static constexpr int64_t kEmptyKey = -1;
  static constexpr double kEps = 1e-6;  // metres; guards block bounds against rounding

  // Appends a chunk with no points (all slots at +inf) and returns its index. Chunk 0 is such
  // a chunk forever, in no block: queries read it in place of a missing block (kNoChunk).
  int32_t add_empty_chunk() {
    const int32_t c = static_cast<int32_t>(chunks_.size());
    Chunk& fresh = *chunks_.push_row();
    const float inf = std::numeric_limits<float>::infinity();
    std::fill(fresh.x, fresh.x + Chunk::kCapacity, inf);
    std::fill(fresh.y, fresh.y + Chunk::kCapacity, inf);
    std::fill(fresh.z, fresh.z + Chunk::kCapacity, inf);
    std::fill(fresh.id, fresh.id + Chunk::kCapacity, -1);
    fresh.count = 0;
    fresh.next = -1;
    return c;
  }

  // Head chunk of a block, -1 if the block holds nothing.
  int32_t head_of(int64_t bx, int64_t by, int64_t bz) const {
    const int32_t brick = find_brick(pack(bx >> kBrickBits, by >> kBrickBits, bz >> kBrickBits));
    return brick < 0 ? -1 : bricks_.row(brick)[local_index(bx, by, bz)];
  }

  template <class Fn>
  void scan_chain(int32_t c, Fn& fn) const {
    for (; c >= 0; c = chunks_[c].next) fn(chunks_[c]);
  }

  // Visits the chains of all blocks within r of p whose gap to p is within limit2(), except
  // the chain starting at `skip`.
  template <class Limit, class Fn>
  void visit(float px, float py, float pz, double r, Limit& limit2, Fn& fn, int32_t skip = -1) const {
    const double re = r + kEps;
    const int64_t x0 = block_of(px - re), x1 = block_of(px + re);
    const int64_t y0 = block_of(py - re), y1 = block_of(py + re);
    const int64_t z0 = block_of(pz - re), z1 = block_of(pz + re);
    int64_t cached_key = -1;
    int32_t cached_brick = -1;
    for (int64_t bx = x0; bx <= x1; ++bx) {
      const double gx = axis_gap(px, bx);
      const double gx2 = gx * gx;
      if (gx2 > limit2()) continue;
      for (int64_t by = y0; by <= y1; ++by) {
        const double gy = axis_gap(py, by);
        const double gxy2 = gx2 + gy * gy;
        if (gxy2 > limit2()) continue;
        for (int64_t bz = z0; bz <= z1; ++bz) {
          const double gz = axis_gap(pz, bz);
          if (gxy2 + gz * gz > limit2()) continue;
          const int64_t key = pack(bx >> kBrickBits, by >> kBrickBits, bz >> kBrickBits);
          if (key != cached_key) {
            cached_key = key;
            cached_brick = find_brick(key);
          }
          if (cached_brick < 0) continue;
          const int32_t head = bricks_.row(cached_brick)[local_index(bx, by, bz)];
          if (head != skip) scan_chain(head, fn);
        }
      }
    }
  }

  // Distance along one axis from v to the block interval [k*b, (k+1)*b] (0 inside), shrunk by
  // kEps so that rounding never prunes a block holding a point within range.
  double axis_gap(double v, int64_t k) const {
    const double lo = k * block_size_, hi = lo + block_size_;
    // max(lo - v, v - hi, 0) shrunk by kEps and clamped at 0: the same values as the selects
    // v < lo ? lo - v : v > hi ? v - hi : 0 and g > kEps ? g - kEps : 0, without branches
    // (where p lies among the blocks of a query is unpredictable).
    const double g = std::max(std::max(lo - v, v - hi), 0.0);
    return std::max(g - kEps, 0.0);
  }

  static int local_index(int64_t bx, int64_t by, int64_t bz) {
    const int m = kBrickSide - 1;
    return ((int(bx) & m) << (2 * kBrickBits)) | ((int(by) & m) << kBrickBits) | (int(bz) & m);
  }

  static int64_t pack(int64_t kx, int64_t ky, int64_t kz) {
    const int64_t off = int64_t(1) << 20, mask = (int64_t(1) << 21) - 1;
    return ((kx + off) & mask) << 42 | ((ky + off) & mask) << 21 | ((kz + off) & mask);
  }

  static uint64_t mix(uint64_t k) {
    k ^= k >> 33;
    k *= 0xff51afd7ed558ccdULL;
    k ^= k >> 33;
    k *= 0xc4ceb9fe1a85ec53ULL;
    k ^= k >> 33;
    return k;
  }

  // The slot row of a brick (the empty brick's if it is absent) behind a small direct-mapped
  // cache of lookups: one multiply and an L1 read instead of the mix and the probe of a table
  // that outgrows L1, and the row pointer itself, so no page lookup. Bricks never move and
  // are only removed by clear(), which empties the cache; absences are cached too (the bricks
  // beyond a floor or a wall are asked for by every query next to it) and a brick's creation
  // overwrites its entry. It is state changed by a const query: used only from integrate(),
  // which mutates anyway.
  const int32_t* find_brick_row_cached(int64_t key) const {
    const size_t h = cache_slot(key);
    if (cache_keys_[h] == key) return cache_rows_[h];
    const int32_t b = find_brick(key);
    cache_keys_[h] = key;
    cache_rows_[h] = b >= 0 ? bricks_.row(b) : empty_brick_;
    return cache_rows_[h];
  }
  static size_t cache_slot(int64_t key) {
    return size_t((uint64_t(key) * 0x9e3779b97f4a7c15ULL) >> (64 - kCacheBits));
  }

  int32_t find_brick(int64_t key) const {
    const size_t mask = table_keys_.size() - 1;
    for (size_t i = mix(uint64_t(key)) & mask;; i = (i + 1) & mask) {
      if (table_keys_[i] == key) return table_vals_[i];
      if (table_keys_[i] == kEmptyKey) return -1;
    }
  }

  int32_t find_or_add_brick(int64_t kx, int64_t ky, int64_t kz) {
    const int64_t key = pack(kx, ky, kz);
    int32_t b = find_brick(key);
    if (b >= 0) return b;
    if (2 * (bricks_.size() + 1) > table_keys_.size()) rehash(2 * table_keys_.size());
    b = static_cast<int32_t>(bricks_.size());
    int32_t* slots = bricks_.push_row();
    std::fill(slots, slots + kBrickBlocks, -1);
    place(key, b);
    dir_add(key, slots);
    const size_t h = cache_slot(key);  // a cached absence of this brick ends here
    cache_keys_[h] = key;
    cache_rows_[h] = slots;
    return b;
  }

  void place(int64_t key, int32_t val) {
    const size_t mask = table_keys_.size() - 1;
    size_t i = mix(uint64_t(key)) & mask;
    while (table_keys_[i] != kEmptyKey) i = (i + 1) & mask;
    table_keys_[i] = key;
    table_vals_[i] = val;
  }

  // The brick directory: a dense box of slot-row pointers (the empty brick's where there is
  // none), indexed by brick coordinates in pack()'s offset form u = (k + 2^20) mod 2^21 per
  // axis: dir_[(ux - lo_x) * n_y * n_z + (uy - lo_y) * n_z + (uz - lo_z)]. Every brick lies
  // in the box, so a coordinate outside it is a missing brick. The box covers the bricks with
  // a margin (a quarter of their extent + 1 per side, so that growth rebuilds it a logarithmic
  // number of times); a map whose box would need more than dir_cap() entries (bricks scattered
  // far apart) has no directory from then on (n = 0: every lookup takes the hash path, as
  // without it). The benchmark stream's: ~6,500 entries for 1,097 bricks.
  static int64_t dir_cap(size_t bricks) { return 4096 + 16 * int64_t(bricks); }
  void dir_add(int64_t key, const int32_t* row) {
    const int64_t mask = (int64_t(1) << 21) - 1;
    const int64_t u[3] = {(key >> 42) & mask, (key >> 21) & mask, key & mask};
    bool in = !dir_off_ && dir_n_[0] > 0;
    for (int a = 0; a < 3; ++a) in = in && u[a] >= dir_lo_[a] && u[a] < dir_lo_[a] + dir_n_[a];
    if (in) {
      for (int a = 0; a < 3; ++a) {
        dir_blo_[a] = std::min<int32_t>(dir_blo_[a], int32_t(u[a]));
        dir_bhi_[a] = std::max<int32_t>(dir_bhi_[a], int32_t(u[a]));
      }
      dir_[size_t(((u[0] - dir_lo_[0]) * dir_n_[1] + (u[1] - dir_lo_[1])) * dir_n_[2] + (u[2] - dir_lo_[2]))] = row;
      return;
    }
    if (dir_off_) return;
    int64_t lo[3], hi[3];  // the bricks' own box, then with the margin
    for (int a = 0; a < 3; ++a) {
      lo[a] = dir_n_[0] > 0 ? std::min<int64_t>(dir_blo_[a], u[a]) : u[a];
      hi[a] = dir_n_[0] > 0 ? std::max<int64_t>(dir_bhi_[a], u[a]) : u[a];
      dir_blo_[a] = int32_t(lo[a]);
      dir_bhi_[a] = int32_t(hi[a]);
    }
    int64_t n[3], vol = 1;
    for (int a = 0; a < 3; ++a) {
      const int64_t m = 1 + (hi[a] - lo[a] + 1) / 4;
      const int64_t l = std::max<int64_t>(0, lo[a] - m), h = std::min<int64_t>(mask, hi[a] + m);
      n[a] = h - l + 1;
      dir_lo_[a] = int32_t(l);
      vol *= n[a];
    }
    if (vol > dir_cap(bricks_.size())) {  // too sparse for a dense box: the hash path only
      dir_off_ = true;
      dir_n_[0] = dir_n_[1] = dir_n_[2] = 0;
      std::vector<const int32_t*>().swap(dir_);
      return;
    }
    for (int a = 0; a < 3; ++a) dir_n_[a] = int32_t(n[a]);
    dir_.assign(size_t(vol), empty_brick_);
    for (size_t i = 0; i < table_keys_.size(); ++i)
      if (table_keys_[i] != kEmptyKey) {
        const int64_t k = table_keys_[i];
        const int64_t v[3] = {(k >> 42) & mask, (k >> 21) & mask, k & mask};
        dir_[size_t(((v[0] - dir_lo_[0]) * dir_n_[1] + (v[1] - dir_lo_[1])) * dir_n_[2] + (v[2] - dir_lo_[2]))] =
            bricks_.row(size_t(table_vals_[i]));
      }
  }
  // The slot row of the existing brick (kx, ky, kz) from the directory, or nullptr (outside
  // its box, or no such brick).
  int32_t* dir_slots(int64_t kx, int64_t ky, int64_t kz) {
    const int64_t off = int64_t(1) << 20, mask = (int64_t(1) << 21) - 1;  // as in pack()
    const int64_t u[3] = {(kx + off) & mask, (ky + off) & mask, (kz + off) & mask};
    int64_t d[3];
    for (int a = 0; a < 3; ++a) {
      d[a] = u[a] - dir_lo_[a];
      if (d[a] < 0 || d[a] >= dir_n_[a]) return nullptr;
    }
    const int32_t* row = dir_[size_t((d[0] * dir_n_[1] + d[1]) * dir_n_[2] + d[2])];
    return row == empty_brick_ ? nullptr : const_cast<int32_t*>(row);
  }
  void dir_reset() {
    dir_off_ = false;
    dir_n_[0] = dir_n_[1] = dir_n_[2] = 0;
    dir_lo_[0] = dir_lo_[1] = dir_lo_[2] = 0;
    std::vector<const int32_t*>().swap(dir_);
  }

  void rehash(size_t capacity) {
    std::vector<int64_t> keys;
    std::vector<int32_t> vals;
    keys.swap(table_keys_);
    vals.swap(table_vals_);
    table_keys_.assign(capacity, kEmptyKey);
    table_vals_.assign(capacity, -1);
    for (size_t i = 0; i < keys.size(); ++i)
      if (keys[i] != kEmptyKey) place(keys[i], vals[i]);
  }

  double block_size_;
  double inv_block_;
  RowStore<int32_t, 4> bricks_;  // one row of 512 chunk heads per brick, 16 bricks a page
  RowStore<Chunk> chunks_;
  static constexpr int kCacheBits = 8;
  mutable int64_t cache_keys_[1 << kCacheBits];
  mutable const int32_t* cache_rows_[1 << kCacheBits];
  int32_t empty_brick_[kBrickBlocks];  // every block empty: the row of a missing brick
  std::vector<int64_t> table_keys_;
  std::vector<int32_t> table_vals_;
  std::vector<const int32_t*> dir_;  // the brick directory (dir_add)
  int32_t dir_lo_[3] = {0, 0, 0}, dir_n_[3] = {0, 0, 0};
  int32_t dir_blo_[3] = {0, 0, 0}, dir_bhi_[3] = {0, 0, 0};  // the box of the bricks themselves
  bool dir_off_ = false;
};

}  // namespace navfusion
