// One frame's update of the 2D semantic map (navfusion.mapping.SemanticMap2D.update), no
// Python in here. The float operations are numpy's, in numpy's order and precision (the build
// sets -ffp-contract=off), so the map is bit for bit the one of the numpy reference
// (SemanticMap2D.update_numpy, kept for the tests).
#pragma once

#include <cstdint>

namespace navfusion {

// The map the frame is written into (all row-major, n x n cells per channel).
struct MapArrays {
  float* full;            // (2 + M) x n x n: obstacle, explored, the M categories
  uint8_t* traversable;   // n x n, 0/1 (numpy bool)
  float* category_max;    // M: the highest probability seen per category
  int n = 0;
  int num_categories = 0;
};

// The frame: the used pixels' depth (every k-th pixel of rows and columns, h x w, validated
// >= 0 by the caller) and their semantics (h x w x (M + 1) floats with the given element
// strides, background last; null for none), with the camera geometry.
struct MapFrame {
  const float* depth = nullptr;  // h x w, contiguous
  int h = 0, w = 0;
  const float* semantic = nullptr;
  int64_t sem_stride_row = 0, sem_stride_col = 0, sem_stride_ch = 0;
  // Indexed semantics: `semantic` is a table of sem_rows contiguous rows of M + 1 floats and
  // pixel (r, c) reads row sem_index[r * index_stride_row + c * index_stride_col].
  const int64_t* sem_index = nullptr;
  int64_t index_stride_row = 0, index_stride_col = 0, sem_rows = 0;
  const float* u = nullptr;  // w: (column - cx) / fx of the used columns
  const float* v = nullptr;  // h: (row - cy) / fy of the used rows
  const double* T = nullptr;           // 4 x 4 camera (OpenCV axes) to episode frame
  const double* directions = nullptr;  // w x 2 unit (row, col) bearing of each column's ray
  double agent_x = 0, agent_y = 0;     // metres
};

struct MapParams {
  double cell_size = 0.05;      // metres
  double max_depth = 5.0;       // metres; >= this is "no return"
  double obstacle_lo = 0.1, obstacle_hi = 1.5;  // metres above the floor
  double camera_height = 0.88;  // metres above the floor
  double category_min_prob = 0.0;
  const int64_t* inflation = nullptr;  // (k, 2) cell offsets stamped around a new obstacle
  int num_inflation = 0;
  const int64_t* footprint = nullptr;  // (f, 2) cell offsets of the agent's disc
  int num_footprint = 0;
  int footprint_radius = 0;
};

struct MapUpdateResult {
  int64_t new_explored = 0, new_obstacles = 0, num_points = 0;
  bool touched = false;  // false: the view lies outside the map (nothing changed)
  int r0 = 0, r1 = 0, c0 = 0, c1 = 0;  // the crop of the map the frame wrote
};

// Projects the frame: explored cells (the view fan, the points beyond it, the agent's disc),
// obstacle cells (inflated into `traversable`) and per-cell category maxima. Throws
// std::invalid_argument, before changing anything, when a used pixel that counts (inside the
// map, background <= 0.5) has a semantic value outside [0, 1 + 1e-4] or NaN, or a used
// pixel's index lies outside the table.
MapUpdateResult update_map(const MapFrame& frame, const MapParams& params, MapArrays& map);

}  // namespace navfusion
