#include "raster.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace navfusion {
namespace {

const uint8_t kBlack[3] = {0, 0, 0};

enum Outcode : uint8_t { kBehind = 1, kLeft = 2, kRight = 4, kAbove = 8, kBelow = 16 };

// Twice the signed area of (a, b, p): > 0 when p lies left of a -> b (pixel axes).
inline double orient(double au, double av, double du, double dv, double pu, double pv) {
  return du * (pv - av) - dv * (pu - au);
}

}  // namespace

TriangleRasterizer::TriangleRasterizer(const float* vertices, int64_t num_vertices,
                                       const int32_t* faces, int64_t num_faces)
    : vertices_(vertices, vertices + 3 * num_vertices), faces_(faces, faces + 3 * num_faces) {
  if (num_vertices <= 0 || num_faces <= 0) throw std::invalid_argument("mesh needs vertices and faces");
  for (int32_t i : faces_)
    if (i < 0 || i >= num_vertices) throw std::invalid_argument("face vertex index out of range");
  for (float v : vertices_)
    if (!std::isfinite(v)) throw std::invalid_argument("vertices contain NaN or inf");
  cam_.resize(3 * num_vertices);
  uv_.resize(2 * num_vertices);
  code_.resize(num_vertices);
}

void TriangleRasterizer::visible_faces(const double* T, const PinholeCamera& cam, int32_t* prim, bool reference) {
  reference_ = reference;
  const int W = cam.width, H = cam.height;
  std::fill(prim, prim + int64_t(W) * H, -1);
  inv_z_.assign(int64_t(W) * H, 0.0);
  tiles_x_ = (W + kTile - 1) / kTile;
  tile_min_.assign(size_t(tiles_x_) * ((H + kTile - 1) / kTile), 0.0);
  tile_dirty_.assign(tile_min_.size(), 0);

  // World -> camera: x_c = R^T (x_w - t), R's columns being the camera axes in the world.
  const double t0 = T[3], t1 = T[7], t2 = T[11];
  // Frustum slopes of the pixel area (centres +- half a pixel), widened a little.
  const double sx0 = (-0.5 - cam.cx) / cam.fx - 1e-3, sx1 = (W - 0.5 - cam.cx) / cam.fx + 1e-3;
  const double sy0 = (-0.5 - cam.cy) / cam.fy - 1e-3, sy1 = (H - 0.5 - cam.cy) / cam.fy + 1e-3;
  const int64_t V = static_cast<int64_t>(code_.size());
  for (int64_t i = 0; i < V; ++i) {
    const double d0 = vertices_[3 * i] - t0, d1 = vertices_[3 * i + 1] - t1, d2 = vertices_[3 * i + 2] - t2;
    const double x = T[0] * d0 + T[4] * d1 + T[8] * d2;
    const double y = T[1] * d0 + T[5] * d1 + T[9] * d2;
    const double z = T[2] * d0 + T[6] * d1 + T[10] * d2;
    cam_[3 * i] = x, cam_[3 * i + 1] = y, cam_[3 * i + 2] = z;
    uint8_t c = 0;
    if (z < kNearZ) c |= kBehind;
    if (x < sx0 * z) c |= kLeft;
    if (x > sx1 * z) c |= kRight;
    if (y < sy0 * z) c |= kAbove;
    if (y > sy1 * z) c |= kBelow;
    code_[i] = c;
    if (!(c & kBehind)) {
      uv_[2 * i] = cam.fx * x / z + cam.cx;
      uv_[2 * i + 1] = cam.fy * y / z + cam.cy;
    }
  }

  // The triangles not wholly outside one frustum plane, nearest first (by the nearest vertex,
  // in 1/16 m buckets): the occlusion tiles then skip most triangles behind others. Among
  // triangles with the same 1/z at a pixel the lowest index wins, so the order changes nothing
  // in the result (the same as drawing in index order with a strict depth test).
  const int F = static_cast<int>(num_faces());
  order_.clear();
  bucket_of_.clear();
  bucket_start_.assign(kBuckets + 1, 0);
  for (int f = 0; f < F; ++f) {
    const int32_t* idx = &faces_[3 * f];
    if (code_[idx[0]] & code_[idx[1]] & code_[idx[2]]) continue;  // wholly outside one plane
    const double z = std::min({cam_[3 * idx[0] + 2], cam_[3 * idx[1] + 2], cam_[3 * idx[2] + 2]});
    const int b = reference || z <= 0.0 ? 0 : static_cast<int>(std::min(z * 16.0, double(kBuckets - 1)));
    order_.push_back(f);
    bucket_of_.push_back(static_cast<uint16_t>(b));
    ++bucket_start_[b + 1];
  }
  for (int b = 0; b < kBuckets; ++b) bucket_start_[b + 1] += bucket_start_[b];
  sorted_.resize(order_.size());
  for (size_t k = 0; k < order_.size(); ++k) sorted_[bucket_start_[bucket_of_[k]]++] = order_[k];
  for (const int f : sorted_) {
    const int32_t* idx = &faces_[3 * f];
    const double* a = &cam_[3 * idx[0]];
    const double* b = &cam_[3 * idx[1]];
    const double* c = &cam_[3 * idx[2]];
    const double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const double e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                   e1[0] * e2[1] - e1[1] * e2[0]};
    const double h = n[0] * a[0] + n[1] * a[1] + n[2] * a[2];
    const double nn = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!(std::fabs(h) > 1e-12 * nn)) continue;  // degenerate, or seen exactly edge-on
    // 1/z along the ray through pixel (u, v) = n . (ray) / h with ray = ((u-cx)/fx, (v-cy)/fy, 1).
    const double plane[3] = {n[0] / (cam.fx * h), n[1] / (cam.fy * h),
                             (n[2] - n[0] * cam.cx / cam.fx - n[1] * cam.cy / cam.fy) / h};
    if ((code_[idx[0]] | code_[idx[1]] | code_[idx[2]]) & kBehind) {
      clip_and_rasterize(f, idx, plane, cam, prim);
      continue;
    }
    // Canonical edges: from the lower vertex index to the higher, the inside given by the side
    // of the opposite vertex, so a neighbour sharing the edge evaluates the same number.
    Edge edges[3];
    bool degenerate = false;
    for (int k = 0; k < 3; ++k) {
      int32_t i = idx[k], j = idx[(k + 1) % 3], o = idx[(k + 2) % 3];
      if (i > j) std::swap(i, j);
      Edge& e = edges[k];
      e.au = uv_[2 * i], e.av = uv_[2 * i + 1];
      e.du = uv_[2 * j] - e.au, e.dv = uv_[2 * j + 1] - e.av;
      const double s = orient(e.au, e.av, e.du, e.dv, uv_[2 * o], uv_[2 * o + 1]);
      if (s == 0.0) degenerate = true;
      e.sign = s > 0 ? 1.0 : -1.0;
      e.slack = 0.0;
    }
    if (degenerate) continue;
    const double us[3] = {uv_[2 * idx[0]], uv_[2 * idx[1]], uv_[2 * idx[2]]};
    const double vs[3] = {uv_[2 * idx[0] + 1], uv_[2 * idx[1] + 1], uv_[2 * idx[2] + 1]};
    rasterize(f, edges, 3, std::min({us[0], us[1], us[2]}), std::max({us[0], us[1], us[2]}),
              std::min({vs[0], vs[1], vs[2]}), std::max({vs[0], vs[1], vs[2]}), plane, cam, prim);
  }
}

void TriangleRasterizer::clip_and_rasterize(int f, const int32_t* idx, const double plane[3],
                                            const PinholeCamera& cam, int32_t* prim) {
  // Sutherland-Hodgman against z >= kNearZ: a triangle becomes a convex polygon of 3 or 4
  // vertices (or nothing).
  double poly[4][3];
  int n = 0;
  for (int k = 0; k < 3; ++k) {
    const double* p = &cam_[3 * idx[k]];
    const double* q = &cam_[3 * idx[(k + 1) % 3]];
    const bool pin = p[2] >= kNearZ, qin = q[2] >= kNearZ;
    if (pin) std::copy(p, p + 3, poly[n++]);
    if (pin != qin) {
      const double t = (kNearZ - p[2]) / (q[2] - p[2]);
      for (int a = 0; a < 3; ++a) poly[n][a] = p[a] + t * (q[a] - p[a]);
      poly[n][2] = kNearZ;
      ++n;
    }
  }
  if (n < 3) return;
  double u[4], v[4];
  for (int k = 0; k < n; ++k) {
    u[k] = cam.fx * poly[k][0] / poly[k][2] + cam.cx;
    v[k] = cam.fy * poly[k][1] / poly[k][2] + cam.cy;
  }
  double area = 0.0;
  for (int k = 0; k < n; ++k) area += u[k] * v[(k + 1) % n] - u[(k + 1) % n] * v[k];
  if (area == 0.0) return;
  Edge edges[4];
  for (int k = 0; k < n; ++k) {
    Edge& e = edges[k];
    e.au = u[k], e.av = v[k];
    e.du = u[(k + 1) % n] - u[k], e.dv = v[(k + 1) % n] - v[k];
    e.sign = area > 0 ? 1.0 : -1.0;
    // New vertices are not shared with the neighbour: accept centres within ~1e-9 px.
    e.slack = 1e-9 * (std::fabs(e.du) + std::fabs(e.dv));
  }
  rasterize(f, edges, n, *std::min_element(u, u + n), *std::max_element(u, u + n),
            *std::min_element(v, v + n), *std::max_element(v, v + n), plane, cam, prim);
}

void TriangleRasterizer::rasterize(int f, const Edge* edges, int n, double umin, double umax,
                                   double vmin, double vmax, const double plane[3],
                                   const PinholeCamera& cam, int32_t* prim) {
  const int W = cam.width, H = cam.height;
  if (!(umax >= 0.0 && umin <= W - 1.0 && vmax >= 0.0 && vmin <= H - 1.0)) return;
  // Clamped in double first: projections of clipped vertices can be far off screen.
  const int c0 = static_cast<int>(std::ceil(std::max(umin, 0.0)));
  const int c1 = static_cast<int>(std::floor(std::min(umax, W - 1.0)));
  const int r0 = static_cast<int>(std::ceil(std::max(vmin, 0.0)));
  const int r1 = static_cast<int>(std::floor(std::min(vmax, H - 1.0)));
  if (c0 > c1 || r0 > r1 || (!reference_ && occluded(c0, c1, r0, r1, plane, W, H))) return;
  // Per edge the inside value s * orient(...) at pixel (u, r) is slope * u + alpha * r + beta:
  // linear along a row, so each edge bounds the row's span analytically.
  double inv_slope[4], alpha[4], beta[4];
  for (int k = 0; k < n; ++k) {
    const Edge& e = edges[k];
    const double slope = -e.sign * e.dv;
    inv_slope[k] = slope != 0.0 ? 1.0 / slope : 0.0;
    alpha[k] = e.sign * e.du;
    beta[k] = e.sign * (e.dv * e.au - e.du * e.av) + e.slack;
  }
  auto inside = [&](int c, int r) {
    for (int k = 0; k < n; ++k) {
      const Edge& e = edges[k];
      if (e.sign * orient(e.au, e.av, e.du, e.dv, c, r) < -e.slack) return false;
    }
    return true;
  };
  for (int r = r0; r <= r1; ++r) {
    // The span from the analytic bounds, widened by 1e-6 px against rounding; its ends are then
    // tested exactly (the centres inside a convex polygon are contiguous along a row, and the
    // exact test alone decides coverage, which keeps shared edges crack-free).
    double lo = c0, hi = c1;
    bool empty = false;
    for (int k = 0; k < n; ++k) {
      const double at0 = alpha[k] * r + beta[k];  // inside value at u = 0
      if (inv_slope[k] > 0) lo = std::max(lo, -at0 * inv_slope[k] - 1e-6);
      else if (inv_slope[k] < 0) hi = std::min(hi, -at0 * inv_slope[k] + 1e-6);
      else empty |= at0 < 0;
    }
    if (empty || lo > hi) continue;
    // 0 <= lo <= hi <= W - 1 here, so truncation is floor and ceil is one compare away.
    int a = static_cast<int>(lo);
    a += a < lo;
    int b = static_cast<int>(hi);
    while (a <= b && !inside(a, r)) ++a;
    while (b > a && !inside(b, r)) --b;
    const double row_z = plane[1] * r + plane[2];
    int32_t* prow = prim + int64_t(r) * W;
    double* zrow = inv_z_.data() + int64_t(r) * W;
    for (int c = a; c <= b; ++c) {
      const double iz = plane[0] * c + row_z;
      if (iz > zrow[c] || (iz == zrow[c] && f < prow[c] && iz > 0.0)) zrow[c] = iz, prow[c] = f;
    }
    if (a <= b) {
      uint8_t* dirty = &tile_dirty_[size_t(r / kTile) * tiles_x_];
      for (int t = a / kTile; t <= b / kTile; ++t) dirty[t] = 1;
    }
  }
}

bool TriangleRasterizer::occluded(int c0, int c1, int r0, int r1, const double plane[3], int W, int H) {
  // The plane's 1/z is affine in (u, v): over the box it is largest at a corner. The margin
  // covers the rounding of the pixel loop's evaluation (~1e-16 of the terms) many times over.
  const double p0 = plane[0], p1 = plane[1], p2 = plane[2];
  const double top = p1 * r0 + p2, bottom = p1 * r1 + p2;
  double bound = std::max(std::max(p0 * c0 + top, p0 * c1 + top), std::max(p0 * c0 + bottom, p0 * c1 + bottom));
  bound += 1e-9 * (std::fabs(p0) * (c1 + 1) + std::fabs(p1) * (r1 + 1) + std::fabs(p2));
  if (!(bound == bound)) return false;  // NaN: rasterise (and let the exact test decide)
  for (int ty = r0 / kTile; ty <= r1 / kTile; ++ty)
    for (int tx = c0 / kTile; tx <= c1 / kTile; ++tx) {
      const size_t t = size_t(ty) * tiles_x_ + tx;
      if (tile_dirty_[t]) {
        const int ya = ty * kTile, yb = std::min(H, ya + kTile), xa = tx * kTile, xb = std::min(W, xa + kTile);
        double lo = std::numeric_limits<double>::infinity();
        for (int y = ya; y < yb; ++y) {
          const double* z = inv_z_.data() + int64_t(y) * W;
          for (int x = xa; x < xb; ++x) lo = std::min(lo, z[x]);
        }
        tile_min_[t] = lo;
        tile_dirty_[t] = 0;
      }
      if (!(tile_min_[t] > bound)) return false;
    }
  return true;
}

namespace {

// floor() of a float as an int without a libm call (baseline x86-64 has no SSE4.1 round).
inline int floor_int(float x) {
  const int t = static_cast<int>(x);
  return t - (x < static_cast<float>(t));
}

}  // namespace

void TriangleRasterizer::prepare_rays(const PinholeCamera& cam) {
  const bool same = rays_for_.width == cam.width && rays_for_.height == cam.height && rays_for_.fx == cam.fx &&
                    rays_for_.fy == cam.fy && rays_for_.cx == cam.cx && rays_for_.cy == cam.cy;
  if (same && !inv_len_.empty()) return;
  // Camera-frame rays (z = 1) in float32, as navfusion.camera.Intrinsics.rays computes them.
  const int W = cam.width, H = cam.height;
  ray_u_.resize(W), ray_v_.resize(H), inv_len_.resize(int64_t(W) * H);
  const float fcx = float(cam.cx), ffx = float(cam.fx), fcy = float(cam.cy), ffy = float(cam.fy);
  for (int c = 0; c < W; ++c) ray_u_[c] = (float(c) - fcx) / ffx;
  for (int r = 0; r < H; ++r) ray_v_[r] = (float(r) - fcy) / ffy;
  for (int r = 0; r < H; ++r)
    for (int c = 0; c < W; ++c)
      inv_len_[int64_t(r) * W + c] = 1.0f / std::sqrt(ray_u_[c] * ray_u_[c] + ray_v_[r] * ray_v_[r] + 1.0f);
  rays_for_ = cam;
}

void TriangleRasterizer::render(const double* T, const PinholeCamera& cam, const FaceShading& s,
                                float min_depth, float max_depth, const FrameBuffers& out) {
  visible_faces(T, cam, out.prim);
  const int W = cam.width, H = cam.height;
  const int64_t F = num_faces();
  prepare_rays(cam);
  const float R[9] = {float(T[0]), float(T[1]), float(T[2]), float(T[4]), float(T[5]),
                      float(T[6]), float(T[8]), float(T[9]), float(T[10])};
  const double o[3] = {T[3], T[7], T[11]};
  const float of[3] = {float(o[0]), float(o[1]), float(o[2])};
  const float cells = s.checker_cells_per_m, shift = s.checker_shift;
  // Consecutive pixels mostly see the same triangle: its per-frame constants are kept.
  int32_t last = -2;
  float nx = 0, ny = 0, nz = 0, num = 0;
  const uint8_t* palette = kBlack;
  int16_t category = -1;
  int32_t instance = -1;
  for (int r = 0; r < H; ++r) {
    const float ry = ray_v_[r];
    for (int c = 0; c < W; ++c) {
      const int64_t p = int64_t(r) * W + c;
      const int32_t f = out.prim[p];
      if (f != last) {
        const int64_t row = f < 0 ? F : f;
        const double* nrm = &s.normals[3 * row];
        nx = float(nrm[0]), ny = float(nrm[1]), nz = float(nrm[2]);
        num = float(s.plane_offset[row] - (nrm[0] * o[0] + nrm[1] * o[1] + nrm[2] * o[2]));
        palette = f < 0 ? nullptr : &s.palette[6 * row];
        category = s.category[row], instance = s.instance[row];
        last = f;
      }
      const float rx = ray_u_[c];
      // World direction of the ray with camera z = 1.
      const float dx = R[0] * rx + R[1] * ry + R[2];
      const float dy = R[3] * rx + R[4] * ry + R[5];
      const float dz = R[6] * rx + R[7] * ry + R[8];
      const float n_dot_d = nx * dx + ny * dy + nz * dz;
      float depth = 0.0f;
      const uint8_t* col = kBlack;
      if (palette) {
        depth = num / n_dot_d;
        if (out.rgb) {
          const float x = of[0] + depth * dx, y = of[1] + depth * dy, z = of[2] + depth * dz;
          const int tone = (floor_int(x * cells + shift) + floor_int(y * cells + shift) +
                            floor_int(z * cells + shift)) & 1;
          col = palette + 3 * tone;
        }
      }
      out.cos_incidence[p] = std::fabs(n_dot_d) * inv_len_[p];
      out.depth[p] = (depth < min_depth || depth > max_depth) ? 0.0f : depth;
      if (out.rgb) out.rgb[3 * p] = col[0], out.rgb[3 * p + 1] = col[1], out.rgb[3 * p + 2] = col[2];
      out.category[p] = category;
      out.instance[p] = instance;
    }
  }
}

}  // namespace navfusion
