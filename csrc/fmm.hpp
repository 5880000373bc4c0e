// Fast Marching on a 2D grid (no Python in here): the geodesic distance, in cells, from a set
// of source cells through the passable cells, solving |grad T| = 1 with upwind differences
// (Sethian 1996; second order where the upwind cells allow it, as scikit-fmm's default).
#pragma once

#include <cstdint>
#include <vector>

namespace navfusion {

// domain, sources: h*w row-major (nonzero = passable / source; sources outside the domain are
// ignored). out: h*w, the distance in cells; +inf where unreachable, outside the domain, or
// farther than `band` (band <= 0: no limit). order: 1 or 2. stop_cell >= 0: once that cell is
// reached, march only `stop_margin` cells farther (a planner needs the field up to the agent).
// Returns the number of cells frozen.
int64_t fmm_distance(const uint8_t* domain, const uint8_t* sources, int h, int w, double band,
                     int order, double* out, int64_t stop_cell = -1, double stop_margin = 0.0);

// The steepest-descent path of a distance field from cell `start` (flat index into h*w, +inf
// = unreachable): from each cell to the 8-neighbour with the largest (T_here - T_there) /
// step length, ties to the first of (-1,0), (1,0), (0,-1), (0,1), (-1,-1), (-1,1), (1,-1),
// (1,1); a diagonal step needs both side cells reachable; the path ends where no neighbour is
// lower. Appends the flat indices, start first, to `path` (empty if T[start] is not finite).
void descent_path(const double* T, int h, int w, int64_t start, std::vector<int64_t>& path);

// Whether a cell on the path or one of its 4-neighbours (inside the h x w crop) reads
// differently in `now` (the full map, row stride now_stride, the crop at (r0, c0)) than in
// `then` (the crop as planned, h x w). path: L flat crop indices in [0, h * w).
bool path_cells_changed(const int64_t* path, int64_t L, int h, int w, const uint8_t* now, int64_t now_stride,
                        int r0, int c0, const uint8_t* then);

}  // namespace navfusion
