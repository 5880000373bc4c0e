// Scanline fill of the 2D map's view fan (no Python in here): the cells whose centres lie in
// the polygon apex, p_0, ..., p_{k-1} (navfusion.mapping.fill_fan).
#pragma once

#include <cstdint>

namespace navfusion {

// Sets to 1 the cells of an h x w row-major mask whose centre (row, col), at integers, lies
// inside the polygon apex, p_0, ..., p_{k-1}, p_j = apex + ranges[j] * dirs[j] (continuous
// (row, col); dirs k x 2 unit vectors ordered by bearing, spanning < 180 degrees, ranges >= 0,
// in cells), or within half a cell of the apex. Inside means an odd number of the polygon's
// edges cross the row to the left of the centre, counting an edge on rows r with
// min(r0, r1) <= r < max(r0, r1) (a centre exactly on an edge may go either way). Cost
// O(rows x (k + 1)) plus the cells set.
void fill_fan(uint8_t* mask, int h, int w, double apex_r, double apex_c, const double* dirs,
              const double* ranges, int k);

}  // namespace navfusion
