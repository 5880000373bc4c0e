// PointMap: the fused 3D semantic point map of the paper (Sec. 3.2 and appendix).
//
// Semantics (the brute-force reference in tests/ defines the same):
// * Points of one integrate() call are processed in row order; each sees every point stored
//   before it. Input probability rows are normalised to sum 1 first.
// * Distances are evaluated in float32 on the stored float32 coordinates:
//   d2 = dx*dx + dy*dy + dz*dz (no FMA), radii squared in float32.
// * If the nearest stored point q has d2 < merge_radius^2 the observation is fused into q:
//   q.probs = normalise(max(q.probs, p.probs)) per class; ties go to the lowest index; stored
//   positions never move. Otherwise p is appended.
// * links[i][o] = the nearest other point j with r0^2 <= d2 <= r1^2 in octant
//   o = 4*[x_j >= x_i] + 2*[y_j >= y_i] + [z_j >= z_i] (ties: lowest index), kept exact under
//   insertion because a new point updates the links of every point it is nearer to.
// * consistency[i] = max over linked j of KL(p_i || p_j) with
//   KL(p||q) = sum_k p_k (log(p_k + 1e-6) - log(q_k + 1e-6)); 0 without links. It is refreshed
//   lazily: integrate() only marks what changed, refresh_consistency() recomputes the logs of the
//   changed points and the KL of every point whose own probabilities, links or linked points'
//   probabilities changed. The KL reads the logs quantised to steps of 1/2048 (int16) and
//   the exact float self term sum_k p_k log(p_k + 1e-6): |error| <= 2.4e-4 (probabilities,
//   positions and links stay exact float32).
//
// integrate() runs in phases that give exactly the row-order result (point_map.cpp):
// (1) every row's nearest stored point against the map as it was before the call (rows are
// independent there, so their memory reads overlap); (2) rows in order against the points
// appended earlier in the same call, the only thing (1) cannot see because stored positions
// never move (searched from the few appends, which offer themselves to the later rows);
// (3) fusions and appends in row order; (4) the links of the new points: a link
// is the minimum of (d2, index) over its candidates, so the order of the updates is free.
// Phases (1)-(2) change nothing, so bad input and capacity are refused before any change.
//
// Memory per point: xyz (12 B) + probs (4 M B) + quantised log-probs and self term (64 B for
// M <= 30, one cache line) + links (32 B) + consistency (4 B) + flags (1 B) + its share of the
// grid (~20-50 B, its brick directory < 1 B) + the refresh's scratch (~5 B): 252.8 B at M = 21
// on the benchmark stream.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "block_grid.hpp"
#include "paged.hpp"

namespace navfusion {

struct PointMapConfig {
  int num_classes = 21;
  double block_size = 0.10;
  double merge_radius = 0.04;
  double link_radius_min = 0.04;
  double link_radius_max = 0.15;
  int64_t max_points = 2000000;
};

struct IntegrateStats {
  int64_t inserted = 0;
  int64_t fused = 0;
};

// Thrown for bad input; the map is unchanged when it is thrown.
class InputError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};
// Thrown when an integrate() call would exceed max_points; the map is unchanged.
class CapacityError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class IdentifyRule { kTwoRing = 0, kRelease = 1 };

class PointMap {
 public:
  static constexpr int kOctants = 8;
  static constexpr float kLogEps = 1e-6f;

  explicit PointMap(const PointMapConfig& config);

  const PointMapConfig& config() const { return cfg_; }
  int64_t size() const { return static_cast<int64_t>(xyz_.size()); }

  // Fuses n observations. points: n*3 floats (xyz, metres); probs: n*M floats (>= 0, rows with
  // a positive sum). Validates everything before changing anything.
  IntegrateStats integrate(const float* points, const float* probs, int64_t n);

  // Back-projects `num_samples` valid pixels (depth > 0 and finite), drawn without replacement
  // in a random order fixed by `seed`, of an H x W planar depth image (metres) with a pinhole
  // camera (fx, fy, cx, cy; pixel centres at integers) and a row-major 4x4 camera-to-world
  // pose (OpenCV camera axes), and integrates them with their rows of `probs` (H*W*M) in the
  // drawn order. Fewer valid pixels: all of them, in a random order. With `index` (H*W rows
  // of `probs`, which then holds `table_rows` rows of M), pixel p's row is probs[index[p]]; an
  // index of a drawn pixel outside [0, table_rows) throws before anything changes.
  IntegrateStats integrate_depth(const float* depth, const float* probs, int64_t H, int64_t W,
                                 const double* intrinsics, const double* pose, int64_t num_samples,
                                 uint64_t seed, const int64_t* index = nullptr, int64_t table_rows = 0);

  // Adds the points of a saved map verbatim: rows must be normalised and points at least
  // merge_radius apart (checked; on failure a partly filled map is left, so use a fresh map).
  void insert_unmerged(const float* points, const float* probs, int64_t n);

  void refresh_consistency();
  // Links change only when points are added, and added points are dirty.
  bool consistency_dirty() const { return !dirty_probs_.empty(); }

  // Copies out (P*3), (P*M), (P*8) and (P) arrays. consistency refreshes first.
  void copy_positions(float* out) const;
  void copy_probs(float* out) const;
  void copy_links(int32_t* out) const;
  void copy_consistency(float* out);

  // Indices (ascending) of points accepted as the target `category` at threshold tau.
  std::vector<int64_t> identify(int category, double threshold, IdentifyRule rule) const;

  // k rows of (3 + M + 1) floats: xyz, probs, consistency of k distinct points drawn uniformly
  // without replacement (ascending index order); zero rows pad when fewer than k points exist.
  void sample(int64_t k, uint64_t seed, float* out);

  size_t nbytes() const;
  void clear();

  // Scratch of link_new_points() (public only for the kernels in point_map.cpp): the neighbours
  // of one new point in its link range, by field (the AVX2 path writes a chunk's kept slots to
  // each with one shuffle and one store).
  struct Candidates {
    std::vector<int32_t> j, o, oj, cur;  // o / oj: octant of j seen from the new point / of it from j
    std::vector<float> d2, qx, qy, qz;   // cur: j's link in octant oj
    size_t capacity() const { return j.size(); }
    void grow(size_t n) {
      for (auto* v : {&j, &o, &oj, &cur}) v->resize(n);
      for (auto* v : {&d2, &qx, &qy, &qz}) v->resize(n);
    }
    size_t nbytes() const { return 8 * j.capacity() * sizeof(int32_t); }
  };

 private:
  // Throws InputError for bad input; fills inv_sum[r] = 1 / (sum of row r) when given.
  void validate(const float* points, const float* probs, int64_t n, float* inv_sum = nullptr) const;
  int32_t nearest_within_merge(float px, float py, float pz) const;
  void nearest_stored(const float* points, int64_t n, int32_t* best, float* best_d2) const;
  int64_t resolve_within_call(const float* points, int64_t n, int32_t* target, float* target_d2);
  // Fuses input row `in` (1 / its sum: inv) into point q; returns whether q became dirty
  // (probabilities changed since the last refresh) now: the caller adds it to dirty_probs_.
  bool fuse_into(int32_t q, const float* in, float inv);
  // Appends a point with probabilities p[k] * scale (dirty: the caller adds it to
  // dirty_probs_) and returns its index.
  int32_t append(float px, float py, float pz, const float* p, float scale);
  void link_new_points(int32_t first, int32_t end);

  PointMapConfig cfg_;
  int M_;
  float merge2_, link_lo2_, link_hi2_;  // squared radii, float32
  BlockGrid grid_;
  RowStore<float> xyz_;          // P rows of 3
  RowStore<float> probs_;        // P rows of M, each sums to 1
  // P rows of W int16 (W = 32 for M <= 30: one cache line): round(log(probs + 1e-6) * 2048)
  // and, in the last 4 bytes, the float sum_k p_k log(p_k + 1e-6); valid unless probs-dirty.
  RowStore<int16_t> qlogp_;
  RowStore<int32_t> links_;      // P rows of 8, -1 = no link
  RowStore<float> consistency_;  // valid unless dirty
  RowStore<uint8_t> flags_;      // bit 0: probs changed, bit 1: links changed
  std::vector<int32_t> dirty_probs_;  // points whose probabilities changed since the last refresh
  std::vector<int32_t> stale_;    // scratch of refresh_consistency
  std::vector<uint8_t> changed_;  // scratch of refresh_consistency
  Candidates cand_;
  // Scratch of integrate(): per row the fuse target (or -1) and its d2.
  std::vector<int32_t> target_;
  std::vector<float> target_d2_;
  std::vector<float> inv_sum_;
  // The rows of the current integrate() call, hashed by cells of side > 2 * merge_radius
  // (resolve_within_call): bucket heads (-1 between calls), chain links, each row's bucket,
  // and the rows without a stored target.
  static constexpr int kCallBuckets = 4096;
  std::vector<int32_t> call_head_, call_next_, call_bucket_, call_open_;
  double call_cell_;
};

}  // namespace navfusion
