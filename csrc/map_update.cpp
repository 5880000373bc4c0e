// One frame's update of the 2D semantic map; see map_update.hpp. Each step names the numpy
// expression of SemanticMap2D.update_numpy it reproduces (same operations, same order, same
// precision: float32 where numpy computes in float32, double where it computes in float64).
#include "map_update.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "fan_fill.hpp"

namespace navfusion {
namespace {

// floor / ceil as an integer, clamped to +-2^40 (far beyond any map side): a finite but huge
// pose must not overflow the conversion (the numpy code's Python ints do not), and the callers
// clamp the result to the map anyway.
int64_t floor_clamped(double v) { return int64_t(std::floor(std::max(-0x1p40, std::min(0x1p40, v)))); }
int64_t ceil_clamped(double v) { return int64_t(std::ceil(std::max(-0x1p40, std::min(0x1p40, v)))); }

std::string format_float(float v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", double(v));
  return buf;
}

}  // namespace

MapUpdateResult update_map(const MapFrame& f, const MapParams& p, MapArrays& m) {
  const int h = f.h, w = f.w, n = m.n, M = m.num_categories;
  const size_t count = size_t(h) * size_t(w);
  const double s = p.cell_size;
  const double* T = f.T;
  MapUpdateResult out;

  // Semantic values first, so that bad input changes nothing: the index of every used pixel
  // (indexed semantics) and its background (`semantic[::k, ::k][..., M].min() >= 0`).
  auto sem = [&f, M](int r, int c) {
    if (f.sem_index) return f.semantic + f.sem_index[r * f.index_stride_row + c * f.index_stride_col] * (M + 1);
    return f.semantic + r * f.sem_stride_row + c * f.sem_stride_col;
  };
  if (f.semantic) {
    float lowest = std::numeric_limits<float>::infinity();
    bool nan = false;
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) {
        if (f.sem_index) {
          const int64_t row = f.sem_index[r * f.index_stride_row + c * f.index_stride_col];
          if (row < 0 || row >= f.sem_rows)
            throw std::invalid_argument("semantic index " + std::to_string(row) + " is outside the table's [0, " +
                                        std::to_string(f.sem_rows) + ") rows");
        }
        const float b = sem(r, c)[M * f.sem_stride_ch];
        nan |= std::isnan(b);
        lowest = std::min(lowest, b);
      }
    if (nan || !(lowest >= 0.0f))
      throw std::invalid_argument("semantic probabilities must lie in [0, 1], got " +
                                  (nan ? std::string("nan") : format_float(lowest)));
  }

  // Offsets of the points from the camera in world axes: R = T[:3, :3] as float32,
  // col_term = u[:, None] * R[:, 0] + R[:, 2], row_term = v[:, None] * R[:, 1],
  // d{x,y,z} = ranged * (col_term[c] + row_term[r]).
  float R[3][3];
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) R[a][b] = float(T[a * 4 + b]);
  std::vector<float> col(size_t(w) * 3), row(size_t(h) * 3);
  for (int c = 0; c < w; ++c)
    for (int a = 0; a < 3; ++a) {
      const float t = f.u[c] * R[a][0];
      col[size_t(c) * 3 + a] = t + R[a][2];
    }
  for (int r = 0; r < h; ++r)
    for (int a = 0; a < 3; ++a) row[size_t(r) * 3 + a] = f.v[r] * R[a][1];

  const float max_depth = float(p.max_depth);
  const float lo = float(p.obstacle_lo - p.camera_height), hi = float(p.obstacle_hi - p.camera_height);
  const float climb = hi;
  const float inv_s = float(1.0 / s);
  const double cam_r = T[1 * 4 + 3] / s + n / 2.0 - 0.5;
  const double cam_c = T[0 * 4 + 3] / s + n / 2.0 - 0.5;
  const float off_r = float(cam_r + 0.5), off_c = float(cam_c + 0.5);
  const float inf = std::numeric_limits<float>::infinity();

  // Per pixel: h_dist, cell coordinates and flags; per column the free range
  // (_free_range: min(nearest obstacle, max of how far each ray cleared the band)).
  enum : uint8_t { kHit = 1, kObstacle = 2, kInside = 4 };
  std::vector<float> hd(count), fr(count), fc(count);
  std::vector<uint8_t> flag(count);
  std::vector<float> nearest(size_t(w), inf), cleared(size_t(w), -inf);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const size_t i = size_t(r) * w + c;
      const float d = f.depth[i];
      const bool hit = (d > 0.0f) & (d < max_depth);
      const float ranged = std::min(d, max_depth);
      const float dx = ranged * (col[size_t(c) * 3 + 0] + row[size_t(r) * 3 + 0]);
      const float dy = ranged * (col[size_t(c) * 3 + 1] + row[size_t(r) * 3 + 1]);
      const float dz = ranged * (col[size_t(c) * 3 + 2] + row[size_t(r) * 3 + 2]);
      const float h_dist = std::sqrt(dx * dx + dy * dy);
      const bool obstacle = hit & (dz >= lo) & (dz <= hi);
      float clear;
      if (climb > 0.0f) {
        clear = h_dist * std::min(1.0f, climb / std::max(dz, climb));
      } else {
        clear = dz <= climb ? h_dist : 0.0f;
      }
      if (obstacle) nearest[c] = std::min(nearest[c], h_dist);
      cleared[c] = std::max(cleared[c], clear);
      const float pr = dy * inv_s + off_r, pc = dx * inv_s + off_c;
      const bool inside = hit & (pr >= 0.0f) & (pr < float(n)) & (pc >= 0.0f) & (pc < float(n));
      hd[i] = h_dist;
      fr[i] = pr;
      fc[i] = pc;
      flag[i] = uint8_t((hit ? kHit : 0) | (obstacle ? kObstacle : 0) | (inside ? kInside : 0));
      out.num_points += hit;
    }
  std::vector<double> free_range(static_cast<size_t>(w));  // cells
  for (int c = 0; c < w; ++c) free_range[c] = double(std::min(nearest[c], cleared[c])) / s;

  // The fan's corners (fan = [cam_r, cam_c] + free_range[:, None] * directions) and the points
  // beyond each column's free range (h_dist * inv_s > float32(free_range) - 1), marked one by
  // one; the agent's disc.
  double lo_r = cam_r, hi_r = cam_r, lo_c = cam_c, hi_c = cam_c;
  for (int c = 0; c < w; ++c) {
    const double a = cam_r + free_range[c] * f.directions[2 * c];
    const double b = cam_c + free_range[c] * f.directions[2 * c + 1];
    lo_r = std::min(lo_r, a);
    hi_r = std::max(hi_r, a);
    lo_c = std::min(lo_c, b);
    hi_c = std::max(hi_c, b);
  }
  std::vector<float> beyond_at(static_cast<size_t>(w));  // float32(free_range) - 1
  for (int c = 0; c < w; ++c) beyond_at[c] = float(free_range[c]) - 1.0f;
  std::vector<int64_t> beyond;  // flat pixel indices, ascending
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const size_t i = size_t(r) * w + c;
      if ((flag[i] & kInside) && hd[i] * inv_s > beyond_at[c]) beyond.push_back(int64_t(i));
    }
  const int64_t ar = floor_clamped(f.agent_y / s + n / 2.0);
  const int64_t ac = floor_clamped(f.agent_x / s + n / 2.0);
  const int fr_ = p.footprint_radius;
  lo_r = std::min(lo_r, double(ar - fr_));
  hi_r = std::max(hi_r, double(ar + fr_));
  lo_c = std::min(lo_c, double(ac - fr_));
  hi_c = std::max(hi_c, double(ac + fr_));
  for (int64_t i : beyond) {
    const double pr = double(int64_t(fr[i])), pc = double(int64_t(fc[i]));
    lo_r = std::min(lo_r, pr);
    hi_r = std::max(hi_r, pr);
    lo_c = std::min(lo_c, pc);
    hi_c = std::max(hi_c, pc);
  }
  // (Not-a-number corners cannot come from a checked frame; they count as outside.)
  if (std::isnan(lo_r) || std::isnan(hi_r) || std::isnan(lo_c) || std::isnan(hi_c)) return out;
  const int64_t r0l = std::max<int64_t>(0, floor_clamped(lo_r) - 1), c0l = std::max<int64_t>(0, floor_clamped(lo_c) - 1);
  const int64_t r1l = std::min<int64_t>(n, ceil_clamped(hi_r) + 2), c1l = std::min<int64_t>(n, ceil_clamped(hi_c) + 2);
  if (r0l >= r1l || c0l >= c1l) return out;  // the whole view lies outside the map
  const int r0 = int(r0l), c0 = int(c0l), r1 = int(r1l), c1 = int(c1l);

  // The category points (picked: inside, background <= 0.5; good: argmax not background,
  // p > 0, p >= category_min_prob), validated before anything changes.
  struct CategoryPoint {
    int64_t cell;
    int label;
    float p;
  };
  std::vector<CategoryPoint> points;
  if (f.semantic) {
    float lowest = inf, highest = -inf;
    bool nan = false;
    const float min_prob = float(p.category_min_prob);
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) {
        const size_t i = size_t(r) * w + c;
        if (!(flag[i] & kInside)) continue;
        const float* q = sem(r, c);
        if (!(q[M * f.sem_stride_ch] <= 0.5f)) continue;
        int label = 0;
        float best = q[0];
        for (int k = 0; k <= M; ++k) {
          const float v = q[k * f.sem_stride_ch];
          nan |= std::isnan(v);
          lowest = std::min(lowest, v);
          highest = std::max(highest, v);
          if (v > best) {  // the first maximum, as argmax
            best = v;
            label = k;
          }
        }
        if (label != M && best > 0.0f && best >= min_prob)
          points.push_back({int64_t(fr[i]) * n + int64_t(fc[i]), label, best});
      }
    if (nan || !(lowest >= 0.0f && highest <= float(1.0 + 1e-4)))
      throw std::invalid_argument("semantic probabilities must lie in [0, 1], got range [" +
                                  (nan ? std::string("nan") : format_float(lowest)) + ", " +
                                  (nan ? std::string("nan") : format_float(highest)) + "]");
  }

  // Explored: the fan, the points beyond it and the agent's disc in one crop, max-merged.
  const int ch = r1 - r0, cw = c1 - c0;
  std::vector<uint8_t> seen(size_t(ch) * size_t(cw), 0);
  fill_fan(seen.data(), ch, cw, cam_r - r0, cam_c - c0, f.directions, free_range.data(), w);
  for (int64_t i : beyond) seen[size_t(int64_t(fr[i]) - r0) * cw + size_t(int64_t(fc[i]) - c0)] = 1;
  for (int k = 0; k < p.num_footprint; ++k) {  // the disc's cells inside the map (all in the crop)
    const int64_t rr = p.footprint[2 * k] + ar, cc = p.footprint[2 * k + 1] + ac;
    if (rr >= 0 && rr < n && cc >= 0 && cc < n) seen[size_t(rr - r0) * cw + size_t(cc - c0)] = 1;
  }
  float* explored = m.full + size_t(n) * n;
  for (int r = 0; r < ch; ++r) {
    float* e = explored + size_t(r0 + r) * n + c0;
    const uint8_t* sr = seen.data() + size_t(r) * cw;
    for (int c = 0; c < cw; ++c) {
      const float v = float(sr[c]);
      out.new_explored += v > e[c];
      e[c] = std::max(e[c], v);
    }
  }

  // Obstacles: the cells of obstacle points inside the map not marked yet, each stamped
  // (inflated) into the traversability map.
  float* obstacle = m.full;
  std::vector<int64_t> fresh;
  for (size_t i = 0; i < count; ++i) {
    if ((flag[i] & (kObstacle | kInside)) != (kObstacle | kInside)) continue;
    const int64_t cell = int64_t(fr[i]) * n + int64_t(fc[i]);
    if (obstacle[cell] == 0.0f) fresh.push_back(cell);
  }
  std::sort(fresh.begin(), fresh.end());
  fresh.erase(std::unique(fresh.begin(), fresh.end()), fresh.end());
  for (int64_t cell : fresh) {
    obstacle[cell] = 1.0f;
    const int64_t r = cell / n, c = cell % n;
    for (int k = 0; k < p.num_inflation; ++k) {
      const int64_t rr = r + p.inflation[2 * k], cc = c + p.inflation[2 * k + 1];
      if (rr >= 0 && rr < n && cc >= 0 && cc < n) m.traversable[rr * n + cc] = 0;
    }
  }
  out.new_obstacles = int64_t(fresh.size());

  // Categories: per cell the highest probability of each point's argmax category.
  for (const CategoryPoint& q : points) {
    float& v = m.full[size_t(2 + q.label) * size_t(n) * n + size_t(q.cell)];
    v = std::max(v, q.p);
    m.category_max[q.label] = std::max(m.category_max[q.label], q.p);
  }
  out.touched = true;
  out.r0 = r0;
  out.r1 = r1;
  out.c0 = c0;
  out.c1 = c1;
  return out;
}

}  // namespace navfusion
