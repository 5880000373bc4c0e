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
constexpr size_t kKeepCells = size_t(1) << 22;  // ~70 MB of grids kept between calls at most

// The grid padded by two blocked cells on every side, so that neighbour reads need no bounds
// checks. frozen[i] is the final value of a frozen cell and +inf for every other cell, so an
// upwind neighbour is simply the smaller of two reads and an unfrozen one never wins.
struct Marcher {
  int order;
  int64_t stride;              // padded row length
  std::vector<uint8_t> open;   // passable and not yet frozen
  std::vector<double> frozen;  // final values (+inf where not frozen)
  std::vector<double> tentative;

  // Tentative value of padded cell i from its frozen neighbours: sum_k a_k (T - t_k)^2 = 1 over
  // the axes with a frozen upwind neighbour, second order (a = 9/4, t = (4 t1 - t2) / 3) where
  // the next cell along the same direction is frozen and not larger.
  double update(int64_t i) const {
    double a = 0, b = 0, cc = -1;  // quadratic a T^2 + b T + cc = 0
    double first_a = 0, first_b = 0, first_c = -1;
    double lowest = kInf;
    for (const int64_t step : {stride, int64_t(1)}) {
      const double lo = frozen[i - step], hi = frozen[i + step];
      const bool left = lo <= hi;  // ties: the lower index, as a scan from -1 to +1 would
      const double best = left ? lo : hi;
      if (best == kInf) continue;
      const double best2 = left ? frozen[i - 2 * step] : frozen[i + 2 * step];
      lowest = std::min(lowest, best);
      first_a += 1, first_b -= 2 * best, first_c += best * best;
      if (order >= 2 && best2 <= best) {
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
    return lowest + 1;
  }
};

// A monotone priority queue of (non-negative float key, cell): bucket b > 0 holds the keys
// whose highest bit differing from the last popped key is bit b - 1; popping refills bucket 0
// from the lowest non-empty bucket. Pushes are O(1), pops amortised O(32), with none of a
// binary heap's unpredictable branches. Equal keys pop last-in first-out.
class RadixHeap {
 public:
  // Empties the heap, keeping the buckets' memory for the next march.
  void clear() {
    for (auto& b : buckets_) b.clear();
    last_ = 0;
    nonempty_ = 0;
  }
  void push(float key, int32_t cell) {
    uint32_t k = bits(key);
    if (k < last_) k = last_;
    const int b = bucket(k);
    buckets_[b].push_back({k, cell});
    nonempty_ |= uint64_t(1) << b;
  }
  // The next entry whose cell is still open (-1 once none is left). Entries of cells frozen
  // meanwhile are dropped as their bucket is redistributed: the others keep their keys and
  // their order, so the cells come out exactly as if every entry were popped and the stale
  // ones skipped.
  int32_t pop(const uint8_t* open) {
    while (!(nonempty_ & 1)) {
      if (nonempty_ == 0) return -1;
      const int b = __builtin_ctzll(nonempty_);  // the lowest non-empty bucket
      auto& from = buckets_[b];
      uint32_t lo = UINT32_MAX;
      size_t live = 0;
      for (const auto& e : from) {
        if (!open[e.second]) continue;
        lo = std::min(lo, e.first);
        from[live++] = e;
      }
      from.resize(live);
      nonempty_ &= ~(uint64_t(1) << b);
      if (live == 0) continue;
      last_ = lo;
      for (const auto& e : from) {  // every key now differs from last_ below bit b - 1
        const int to = bucket(e.first);
        buckets_[to].push_back(e);
        nonempty_ |= uint64_t(1) << to;
      }
      from.clear();
    }
    auto& zero = buckets_[0];
    const int32_t cell = zero.back().second;
    zero.pop_back();
    if (zero.empty()) nonempty_ &= ~uint64_t(1);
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
  uint64_t nonempty_ = 0;  // bit b: bucket b holds an entry
};

// The march itself, on grids passed in: fmm_distance keeps them thread_local, and in a shared
// library (-fPIC) GCC recomputes a thread_local's address (a __tls_get_addr call) at every
// use, even through a reference, which made the loop ~50 % slower than in an executable.
__attribute__((noipa)) int64_t march(Marcher& m, RadixHeap& heap, const uint8_t* domain,
                                        const uint8_t* sources, int h, int w, double band,
                                        int order, double* out, int64_t stop_cell,
                                        double stop_margin) {
  const int64_t n = int64_t(h) * w;
  double limit = band > 0 ? band : kInf;
  const int64_t W = w + 4;
  const size_t cells = size_t(h + 4) * W;
  m.order = order;
  m.stride = W;
  m.open.assign(cells, 0);
  m.frozen.assign(cells, kInf);
  m.tentative.assign(cells, kInf);
  heap.clear();
  auto padded = [W](int64_t i, int w) { return (i / w + 2) * W + i % w + 2; };
  // The narrow band as a radix heap keyed by the float32 bits of the tentative value
  // (non-negative floats order like their bit patterns). Fast Marching is monotone — a value
  // computed from a frozen cell is never below it — which is all a radix heap needs; keys are
  // clamped to the last popped one against rounding. A cell may be pushed again with a
  // smaller value; the stale entry is dropped or skipped (RadixHeap::pop).
  for (int r = 0; r < h; ++r) {
    const uint8_t* dom = domain + int64_t(r) * w;
    const uint8_t* src = sources + int64_t(r) * w;
    const int64_t row = (r + 2) * W + 2;
    uint8_t* open = &m.open[row];
    for (int c = 0; c < w; ++c) open[c] = dom[c] != 0;
    for (int c = 0; c < w; ++c)
      if (dom[c] && src[c]) m.tentative[row + c] = 0.0, heap.push(0.0f, static_cast<int32_t>(row + c));
  }
  const int64_t stop = stop_cell >= 0 && stop_cell < n ? padded(stop_cell, w) : -1;
  int64_t count = 0;
  for (;;) {
    const int64_t i = heap.pop(m.open.data());
    if (i < 0) break;
    if (!m.open[i]) continue;  // stale entry of a cell frozen earlier, pushed to bucket 0
    const double t = m.tentative[i];
    if (t > limit) break;
    m.open[i] = 0;
    m.frozen[i] = t;
    ++count;
    if (i == stop) limit = std::min(limit, t + stop_margin);
    for (const int64_t j : {i - W, i + W, i - 1, i + 1}) {
      if (!m.open[j]) continue;
      const double v = m.update(j);
      if (v < m.tentative[j]) m.tentative[j] = v, heap.push(static_cast<float>(v), static_cast<int32_t>(j));
    }
  }
  for (int r = 0; r < h; ++r)
    std::memcpy(out + int64_t(r) * w, &m.frozen[(r + 2) * W + 2], sizeof(double) * w);
  if (cells > kKeepCells) {
    m = Marcher{};
    heap = RadixHeap{};
  }
  return count;
}

}  // namespace

int64_t fmm_distance(const uint8_t* domain, const uint8_t* sources, int h, int w, double band,
                     int order, double* out, int64_t stop_cell, double stop_margin) {
  if (h <= 0 || w <= 0) throw std::invalid_argument("grid must be non-empty");
  if (order != 1 && order != 2) throw std::invalid_argument("order must be 1 or 2");
  if (int64_t(h + 4) * (w + 4) > INT32_MAX) throw std::invalid_argument("grid too large");
  // The grids and the heap's buckets are kept from one call to the next in the same thread
  // (a planner calls this every few steps on grids of similar size): no allocation and no
  // page faults in the common case. Grids above kKeepCells are given back after the call.
  thread_local Marcher marcher;
  thread_local RadixHeap heap;
  return march(marcher, heap, domain, sources, h, w, band, order, out, stop_cell, stop_margin);
}

void descent_path(const double* T, int h, int w, int64_t start, std::vector<int64_t>& path) {
  static constexpr int kSteps[8][2] = {{-1, 0}, {1, 0}, {0, -1}, {0, 1}, {-1, -1}, {-1, 1}, {1, -1}, {1, 1}};
  const double diagonal = std::sqrt(2.0);
  const int64_t n = int64_t(h) * w;
  path.clear();
  if (start < 0 || start >= n || !(T[start] < kInf)) return;
  int64_t i = start;
  path.push_back(i);
  for (int64_t guard = 0; guard < n; ++guard) {
    const int r = static_cast<int>(i / w), c = static_cast<int>(i % w);
    const double here = T[i];
    double best = 0.0;
    int64_t choice = i;
    for (const auto& s : kSteps) {
      const int rr = r + s[0], cc = c + s[1];
      if (rr < 0 || rr >= h || cc < 0 || cc >= w) continue;
      const int64_t j = i + int64_t(s[0]) * w + s[1];
      const double there = T[j];
      const bool diag = s[0] != 0 && s[1] != 0;
      if (there == kInf || (diag && (T[i + int64_t(s[0]) * w] == kInf || T[i + s[1]] == kInf))) continue;
      const double slope = (here - there) / (diag ? diagonal : 1.0);
      if (slope > best) best = slope, choice = j;
    }
    if (choice == i) break;
    path.push_back(choice);
    i = choice;
  }
}

bool path_cells_changed(const int64_t* path, int64_t L, int h, int w, const uint8_t* now, int64_t now_stride,
                        int r0, int c0, const uint8_t* then) {
  static constexpr int kAround[5][2] = {{0, 0}, {-1, 0}, {1, 0}, {0, -1}, {0, 1}};
  for (int64_t k = 0; k < L; ++k) {
    const int r = static_cast<int>(path[k] / w), c = static_cast<int>(path[k] % w);
    for (const auto& d : kAround) {
      const int rr = r + d[0], cc = c + d[1];
      if (rr < 0 || rr >= h || cc < 0 || cc >= w) continue;
      if (now[int64_t(rr + r0) * now_stride + cc + c0] != then[int64_t(rr) * w + cc]) return true;
    }
  }
  return false;
}

}  // namespace navfusion
