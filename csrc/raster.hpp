// A CPU triangle rasteriser for the simulated world's camera (no Python in here).
//
// It answers the question a ray caster answers — which triangle does the ray through each pixel
// centre hit first — by rasterising instead of tracing: every triangle in view is projected
// once and its pixels are found row by row, so a frame costs O(triangles + covered pixels)
// rather than O(pixels x BVH depth). Conventions are those of navfusion.camera: pinhole with
// pixel centres at integer (u, v) = (column, row), camera frame x right, y down, z forward, a
// row-major 4x4 camera-to-world pose, planar depth. Triangles are two-sided.
//
// Exactness: a pixel is covered when its centre lies inside the projected triangle (edges
// included). The edge function of a shared edge is always evaluated from its lower vertex index
// to its higher one and negated for the other triangle, so two triangles that share an edge
// never both miss a pixel centre on it (no cracks). Among covering triangles the one with the
// largest 1/z at the pixel centre, from the exact triangle plane, wins (ties: the lowest
// index). Triangles crossing the near plane z = kNearZ are clipped first. Speed: triangles are
// drawn nearest first and skipped when 8x8-pixel occlusion tiles prove they win no pixel, which
// leaves the answer unchanged.
#pragma once

#include <cstdint>
#include <vector>

namespace navfusion {

struct PinholeCamera {
  int width = 0;
  int height = 0;
  double fx = 1, fy = 1, cx = 0, cy = 0;
};

// Per-triangle tables for shading, each with a sentinel row at index F for "no hit"
// (navfusion/sim/render.py FaceTables builds the same arrays).
struct FaceShading {
  std::vector<double> normals;       // (F+1)*3 unit face normals (sentinel 0)
  std::vector<double> plane_offset;  // F+1: n . v0
  std::vector<int16_t> category;     // F+1 (sentinel -1)
  std::vector<int32_t> instance;     // F+1 (sentinel -1)
  std::vector<uint8_t> palette;      // 2*(F+1)*3: lit / dark checker tone colour per face
  float checker_cells_per_m = 4.0f;
  float checker_shift = 0.37f;
};

// Outputs of one frame, each H*W (rgb H*W*3), row-major; caller-owned.
struct FrameBuffers {
  int32_t* prim;
  float* depth;
  float* cos_incidence;
  uint8_t* rgb;  // null: no colour is computed
  int16_t* category;
  int32_t* instance;
};

class TriangleRasterizer {
 public:
  static constexpr double kNearZ = 1e-4;  // metres; the ray caster's tnear is 0

  // vertices: V*3 floats (world metres); faces: F*3 vertex indices in [0, V).
  TriangleRasterizer(const float* vertices, int64_t num_vertices, const int32_t* faces,
                     int64_t num_faces);

  int64_t num_faces() const { return static_cast<int64_t>(faces_.size() / 3); }

  // The visible triangle of every pixel centre (-1 where none) for a camera with row-major
  // 4x4 camera-to-world `pose`. prim: H*W. Not thread-safe (uses scratch buffers).
  // reference: draw every triangle in index order without the occlusion tiles (the plain
  // z-buffer the fast path must equal; for tests).
  void visible_faces(const double* pose, const PinholeCamera& cam, int32_t* prim, bool reference = false);

  // visible_faces, then per pixel: planar depth from the hit triangle's plane (0 outside
  // [min_depth, max_depth] or without a hit), |cos| of the incidence angle, the checker-toned
  // palette colour, category and instance — the same arithmetic as FaceIdRenderer.assemble.
  void render(const double* pose, const PinholeCamera& cam, const FaceShading& shading,
              float min_depth, float max_depth, const FrameBuffers& out);

 private:
  struct Edge {
    double au, av, du, dv;  // base point and direction of the edge in pixel coordinates
    double sign;            // +-1: inside is sign * orient >= 0
    double slack;           // tolerance of clipped (non-shared) edges, in orient units
  };
  void rasterize(int f, const Edge* edges, int n, double umin, double umax, double vmin,
                 double vmax, const double plane[3], const PinholeCamera& cam, int32_t* prim);
  // Whether every pixel centre of the box [c0, c1] x [r0, r1] already holds a 1/z above any
  // the plane can reach there: then the triangle would win no pixel and is skipped, which
  // leaves the result exactly as it was (the order of the triangles is unchanged).
  bool occluded(int c0, int c1, int r0, int r1, const double plane[3], int W, int H);
  bool reference_ = false;  // set for one visible_faces call
  void clip_and_rasterize(int f, const int32_t* idx, const double plane[3],
                          const PinholeCamera& cam, int32_t* prim);

  std::vector<float> vertices_;  // V*3 world
  std::vector<int32_t> faces_;   // F*3
  // Per-frame scratch: camera-frame vertices, their projections and outcodes; 1/z buffer.
  std::vector<double> cam_;      // V*3
  std::vector<double> uv_;       // V*2
  std::vector<uint8_t> code_;    // V
  std::vector<double> inv_z_;    // H*W: 1/z of the nearest triangle so far (0 = none)
  static constexpr int kBuckets = 512;  // depth buckets of 1/16 m for the near-to-far order
  std::vector<int32_t> order_, sorted_, bucket_start_;
  std::vector<uint16_t> bucket_of_;
  // Occlusion tiles of kTile x kTile pixels: the smallest 1/z in each (0 while a pixel is
  // uncovered), recomputed when a tile was written since (dirty).
  static constexpr int kTile = 8;
  int tiles_x_ = 0;
  std::vector<double> tile_min_;
  std::vector<uint8_t> tile_dirty_;  // per tile, as tile_min_
  // Per camera (rebuilt when it changes): ray slopes (W, H) and 1 / |ray| per pixel.
  void prepare_rays(const PinholeCamera& cam);
  PinholeCamera rays_for_;
  std::vector<float> ray_u_, ray_v_, inv_len_;
};

}  // namespace navfusion
