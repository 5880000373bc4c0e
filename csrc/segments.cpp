#include "segments.hpp"

#include <algorithm>
#include <stdexcept>

namespace navfusion {

bool frame_combos(const int32_t* instance, const int16_t* category, const int64_t* cell, int64_t n,
                  int64_t cells, int32_t hi_id, int64_t* combo, FrameCombos& out) {
  if (hi_id < -1 || cells < 1) throw std::invalid_argument("need hi_id >= -1 and cells >= 1");
  // Instance ids -> dense ranks in increasing id order, times `cells`.
  std::vector<int64_t> rank(static_cast<size_t>(hi_id) + 2, -1);
  for (int64_t p = 0; p < n; ++p) {
    const int32_t id = instance[p];
    if (id < -1 || id > hi_id) throw std::invalid_argument("instance id out of range");
    rank[id + 1] = 0;
  }
  std::vector<int64_t> present;
  for (size_t i = 0; i < rank.size(); ++i)
    if (rank[i] == 0) rank[i] = static_cast<int64_t>(present.size()) * cells, present.push_back(int64_t(i) - 1);
  // (rank, cell) keys -> combo indices in key order.
  std::vector<int64_t> index(present.size() * cells, -1);
  for (int64_t p = 0; p < n; ++p) {
    const int64_t c = cell[p];
    if (c < 0 || c >= cells) throw std::invalid_argument("cell out of range");
    const int64_t key = rank[instance[p] + 1] + c;
    index[key] = 0;
    combo[p] = key;
  }
  out.ids.clear(), out.cell.clear();
  for (size_t key = 0; key < index.size(); ++key) {
    if (index[key] < 0) continue;
    index[key] = static_cast<int64_t>(out.ids.size());
    out.ids.push_back(present[key / cells]);
    out.cell.push_back(static_cast<int64_t>(key % cells));
  }
  // Keys -> combo indices, each combo's last pixel (as numpy's fancy assignment keeps the last
  // write) and the category check in the same pass: all pixels of a combo agree exactly when
  // each agrees with the combo's first pixel, and then the last pixel's category is that one.
  const size_t m = out.ids.size();
  out.pixel.assign(m, -1);
  std::vector<int16_t> first(m);
  bool same = true;
  for (int64_t p = 0; p < n; ++p) {
    const int64_t k = index[combo[p]];
    combo[p] = k;
    if (out.pixel[k] < 0) first[k] = category[p];
    else same &= category[p] == first[k];
    out.pixel[k] = p;
  }
  out.category.resize(m);
  for (size_t k = 0; k < m; ++k) out.category[k] = category[out.pixel[k]];
  return same;
}

void combo_view_sums(const int64_t* combo, const float* depth, const float* cos_incidence, int h, int w,
                     int64_t n_combo, float far, double* n, double* d, double* c) {
  std::fill(n, n + n_combo, 0.0), std::fill(d, d + n_combo, 0.0), std::fill(c, c + n_combo, 0.0);
  for (int r = 0; r < h; r += 2) {
    for (int col = 0; col < w; col += 2) {
      const int64_t p = int64_t(r) * w + col, k = combo[p];
      if (k < 0 || k >= n_combo) throw std::invalid_argument("combo index out of range");
      const float z = depth[p];
      n[k] += 1.0;
      d[k] += static_cast<double>(z > 0 ? z : far);
      c[k] += static_cast<double>(cos_incidence[p]);
    }
  }
}

}  // namespace navfusion
