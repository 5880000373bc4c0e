#include "fan_fill.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

namespace navfusion {

void fill_fan(uint8_t* mask, int h, int w, double ar, double ac, const double* dirs, const double* ranges, int k) {
  if (h <= 0 || w <= 0) return;
  // The half-cell disc around the apex (the agent's own cell is always seen).
  for (int r = std::max(0, int(std::ceil(ar - 0.5))); r <= std::min(h - 1, int(std::floor(ar + 0.5))); ++r)
    for (int c = std::max(0, int(std::ceil(ac - 0.5))); c <= std::min(w - 1, int(std::floor(ac + 0.5))); ++c) {
      const double dr = r - ar, dc = c - ac;
      if (std::sqrt(dr * dr + dc * dc) <= 0.5) mask[size_t(r) * w + c] = 1;
    }
  if (k < 1) return;
  const int n = k + 1;  // vertices: the apex, then the fan's end points
  std::vector<double> vr(n), vc(n);
  vr[0] = ar;
  vc[0] = ac;
  double lo = ar, hi = ar;
  for (int j = 0; j < k; ++j) {
    vr[j + 1] = ar + ranges[j] * dirs[2 * j];
    vc[j + 1] = ac + ranges[j] * dirs[2 * j + 1];
    lo = std::min(lo, vr[j + 1]);
    hi = std::max(hi, vr[j + 1]);
  }
  const int r0 = std::max(0, int(std::ceil(lo))), r1 = std::min(h - 1, int(std::floor(hi)));
  std::vector<double> xs;
  xs.reserve(n);
  for (int r = r0; r <= r1; ++r) {
    xs.clear();
    for (int a = 0; a < n; ++a) {
      const int b = a + 1 == n ? 0 : a + 1;
      // Half-open in rows, so a vertex on the row is counted once (or twice at a turn).
      if ((vr[a] <= r) != (vr[b] <= r)) xs.push_back(vc[a] + (r - vr[a]) * (vc[b] - vc[a]) / (vr[b] - vr[a]));
    }
    std::sort(xs.begin(), xs.end());
    uint8_t* row = mask + size_t(r) * w;
    for (size_t i = 0; i + 1 < xs.size(); i += 2) {
      const double x0 = std::max(xs[i], -1.0), x1 = std::min(xs[i + 1], double(w));
      const int c0 = std::max(0, int(std::ceil(x0))), c1 = std::min(w - 1, int(std::floor(x1)));
      if (c0 <= c1) std::memset(row + c0, 1, size_t(c1 - c0 + 1));
    }
  }
}

}  // namespace navfusion
