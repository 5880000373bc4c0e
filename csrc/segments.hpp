// Frame segmentation for the simulated semantic predictor (no Python in here): the pieces of
// a frame that share one instance id and one coarse noise cell ("combos").
#pragma once

#include <cstdint>
#include <vector>

namespace navfusion {

struct FrameCombos {
  std::vector<int64_t> ids;       // per combo: instance id (-1 = structure)
  std::vector<int64_t> cell;      // per combo: noise cell
  std::vector<int64_t> pixel;     // per combo: its last pixel (flat index)
  std::vector<int64_t> category;  // per combo: the category of its pixels
};

// Combos of an n-pixel frame sorted by instance id, then cell. instance: ids in [-1, hi_id];
// cell: each pixel's noise cell in [0, cells); category: each pixel's category; combo: n
// entries, overwritten with each pixel's combo. Returns false when the pixels of one combo
// disagree on the category. Cost O(n + (hi_id + 2) + present ids x cells).
bool frame_combos(const int32_t* instance, const int16_t* category, const int64_t* cell, int64_t n,
                  int64_t cells, int32_t hi_id, int64_t* combo, FrameCombos& out);

// Per combo, over the pixels of every other row and column (rows 0, 2, ..., cols 0, 2, ...):
// their count, the sum of their depths (depth > 0, else `far`) and of their cos_incidence, each
// summed in float64 in row-major pixel order (numpy.bincount's order and precision). combo:
// h x w combo indices in [0, n_combo); n, d, c: n_combo entries each, overwritten.
void combo_view_sums(const int64_t* combo, const float* depth, const float* cos_incidence, int h, int w,
                     int64_t n_combo, float far, double* n, double* d, double* c);

}  // namespace navfusion
