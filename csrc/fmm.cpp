#include "fmm.hpp"

#include <cmath>
#include <cstring>
#include <limits>
#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <utility>

namespace navfusion {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

struct Marcher {
  const uint8_t* domain;
  int h, w, order;
  double* T;
  std::vector<uint8_t> frozen;

  bool passable(int r, int c) const { return r >= 0 && r < h && c >= 0 && c < w && domain[r * w + c]; }
  bool is_frozen(int r, int c) const { return r >= 0 && r < h && c >= 0 && c < w && frozen[r * w + c]; }

  // Tentative value of (r, c) from its frozen neighbours: sum_k a_k (T - t_k)^2 = 1 over the
  // axes with a frozen upwind neighbour, second order (a = 9/4, t = (4 t1 - t2) / 3) where the
  // next cell along the same direction is frozen and not larger.
  double update(int r, int c) const {
    double a = 0, b = 0, cc = -1;  // quadratic a T^2 + b T + cc = 0
    double first_a = 0, first_b = 0, first_c = -1;
    for (int axis = 0; axis < 2; ++axis) {
      double best = kInf, best2 = kInf;
      for (int s = -1; s <= 1; s += 2) {
        const int r1 = r + (axis == 0 ? s : 0), c1 = c + (axis == 1 ? s : 0);
        if (!is_frozen(r1, c1)) continue;
        const double t1 = T[r1 * w + c1];
        if (t1 < best) {
          best = t1;
          best2 = kInf;
          const int r2 = r1 + (axis == 0 ? s : 0), c2 = c1 + (axis == 1 ? s : 0);
          if (order >= 2 && is_frozen(r2, c2) && T[r2 * w + c2] <= t1) best2 = T[r2 * w + c2];
        }
      }
      if (best == kInf) continue;
      first_a += 1, first_b -= 2 * best, first_c += best * best;
      if (best2 < kInf) {
        const double t = (4 * best - best2) / 3, k = 9.0 / 4.0;
        a += k, b -= 2 * k * t, cc += k * t * t;
      } else {
        a += 1, b -= 2 * best, cc += best * best;
      }
    }
    double disc = b * b - 4 * a * cc;
    if (a > 0 && disc >= 0) return (-b + std::sqrt(disc)) / (2 * a);
    // Second order failed: first order, and if that fails too, the smallest upwind value + 1.
    disc = first_b * first_b - 4 * first_a * first_c;
    if (first_a > 0 && disc >= 0) return (-first_b + std::sqrt(disc)) / (2 * first_a);
    double m = kInf;
    for (auto [dr, dc] : {std::pair{-1, 0}, {1, 0}, {0, -1}, {0, 1}})
      if (is_frozen(r + dr, c + dc)) m = std::min(m, T[(r + dr) * w + c + dc]);
    return m + 1;
  }
};

// A monotone priority queue of (non-negative float key, cell): bucket b > 0 holds the keys
// whose highest bit differing from the last popped key is bit b - 1; popping refills bucket 0
// from the lowest non-empty bucket. Pushes are O(1), pops amortised O(32), with none of a
// binary heap's unpredictable branches. Equal keys pop last-in first-out.
class RadixHeap {
 public:
  bool empty() const { return size_ == 0; }
  void push(float key, int32_t cell) {
    uint32_t k = bits(key);
    if (k < last_) k = last_;
    buckets_[bucket(k)].push_back({k, cell});
    ++size_;
  }
  int32_t pop() {
    if (buckets_[0].empty()) {
      int b = 1;
      while (buckets_[b].empty()) ++b;
      uint32_t lo = UINT32_MAX;
      for (const auto& e : buckets_[b]) lo = std::min(lo, e.first);
      last_ = lo;
      for (const auto& e : buckets_[b]) buckets_[bucket(e.first)].push_back(e);
      buckets_[b].clear();
    }
    const int32_t cell = buckets_[0].back().second;
    buckets_[0].pop_back();
    --size_;
    return cell;
  }

 private:
  static uint32_t bits(float f) {
    uint32_t u;
    std::memcpy(&u, &f, sizeof u);
    return u;
  }
  int bucket(uint32_t k) const { return k == last_ ? 0 : 32 - __builtin_clz(k ^ last_); }
  std::vector<std::pair<uint32_t, int32_t>> buckets_[33];
  uint32_t last_ = 0;
  size_t size_ = 0;
};

}  // namespace

int64_t fmm_distance(const uint8_t* domain, const uint8_t* sources, int h, int w, double band,
                     int order, double* out, int64_t stop_cell, double stop_margin) {
  if (h <= 0 || w <= 0) throw std::invalid_argument("grid must be non-empty");
  if (order != 1 && order != 2) throw std::invalid_argument("order must be 1 or 2");
  if (int64_t(h) * w > INT32_MAX) throw std::invalid_argument("grid too large");
  const int64_t n = int64_t(h) * w;
  double limit = band > 0 ? band : kInf;
  Marcher m{domain, h, w, order, out, std::vector<uint8_t>(n, 0)};
  // The narrow band as a radix heap keyed by the float32 bits of the tentative value
  // (non-negative floats order like their bit patterns). Fast Marching is monotone — a value
  // computed from a frozen cell is never below it — which is all a radix heap needs; keys are
  // clamped to the last popped one against rounding. A cell may be pushed again with a
  // smaller value; the stale entry is skipped when popped.
  RadixHeap heap;
  for (int64_t i = 0; i < n; ++i) {
    out[i] = kInf;
    if (domain[i] && sources[i]) out[i] = 0.0, heap.push(0.0f, static_cast<int32_t>(i));
  }
  int64_t count = 0;
  while (!heap.empty()) {
    const int64_t i = heap.pop();
    if (m.frozen[i]) continue;  // stale entry of a cell frozen earlier
    const double t = out[i];
    if (t > limit) break;
    m.frozen[i] = 1;
    ++count;
    if (i == stop_cell) limit = std::min(limit, t + stop_margin);
    const int r = static_cast<int>(i / w), c = static_cast<int>(i % w);
    for (auto [dr, dc] : {std::pair{-1, 0}, {1, 0}, {0, -1}, {0, 1}}) {
      const int rr = r + dr, cc = c + dc;
      if (!m.passable(rr, cc) || m.frozen[int64_t(rr) * w + cc]) continue;
      const double v = m.update(rr, cc);
      double& cur = out[int64_t(rr) * w + cc];
      if (v < cur) cur = v, heap.push(static_cast<float>(v), static_cast<int32_t>(int64_t(rr) * w + cc));
    }
  }
  // Cells tentatively valued but never frozen lie beyond the band.
  for (int64_t i = 0; i < n; ++i)
    if (!m.frozen[i]) out[i] = kInf;
  return count;
}

}  // namespace navfusion
