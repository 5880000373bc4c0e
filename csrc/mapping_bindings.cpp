// Python bindings of the 2D map's helpers (module navfusion._mapping, private; use
// navfusion.mapping).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstdint>
#include <stdexcept>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "fan_fill.hpp"
#include "map_update.hpp"

namespace py = pybind11;

PYBIND11_MODULE(_mapping, m) {
  m.doc() = "navfusion 2D map helpers (private; use navfusion.mapping)";
  m.def(
      "fill_fan",
      [](py::array_t<uint8_t, py::array::c_style> mask, double apex_r, double apex_c,
         const py::array_t<double, py::array::c_style | py::array::forcecast>& dirs,
         const py::array_t<double, py::array::c_style | py::array::forcecast>& ranges) {
        if (mask.ndim() != 2) throw std::invalid_argument("mask must be a 2D uint8 array");
        if (!mask.writeable()) throw std::invalid_argument("mask must be writeable");
        if (dirs.ndim() != 2 || dirs.shape(1) != 2 || ranges.ndim() != 1 || ranges.shape(0) != dirs.shape(0))
          throw std::invalid_argument("directions must be (k, 2) and ranges (k,)");
        const int h = int(mask.shape(0)), w = int(mask.shape(1)), k = int(ranges.shape(0));
        uint8_t* out = mask.mutable_data();
        py::gil_scoped_release release;
        navfusion::fill_fan(out, h, w, apex_r, apex_c, dirs.data(), ranges.data(), k);
      },
      py::arg("mask"), py::arg("apex_r"), py::arg("apex_c"), py::arg("directions"), py::arg("ranges"),
      "Set to 1 the cells of `mask` inside the view fan (see navfusion.mapping.fill_fan)");
  m.def(
      "update_map",
      [](const py::array_t<float, py::array::c_style>& depth, const py::object& semantic,
         const py::object& semantic_index,
         const py::array_t<float, py::array::c_style>& u, const py::array_t<float, py::array::c_style>& v,
         const py::array_t<double, py::array::c_style>& T, const py::array_t<double, py::array::c_style>& directions,
         double agent_x, double agent_y, py::array_t<float, py::array::c_style> full,
         py::array_t<bool, py::array::c_style> traversable, py::array_t<float, py::array::c_style> category_max,
         double cell_size, double max_depth, double obstacle_lo, double obstacle_hi, double camera_height,
         double category_min_prob, const py::array_t<int64_t, py::array::c_style>& inflation,
         const py::array_t<int64_t, py::array::c_style>& footprint, int footprint_radius) {
        // Shapes are the caller's (navfusion.mapping) to get right; these checks only keep a
        // wrong call from reading or writing out of bounds.
        const int h = int(depth.shape(0)), w = int(depth.ndim() == 2 ? depth.shape(1) : 0);
        if (depth.ndim() != 2 || u.size() != w || v.size() != h || T.size() != 16 || directions.size() != 2 * w)
          throw std::invalid_argument("update_map: inconsistent frame arrays");
        if (full.ndim() != 3 || full.shape(1) != full.shape(2) || traversable.ndim() != 2 ||
            traversable.shape(0) != full.shape(1) || traversable.shape(1) != full.shape(2) ||
            category_max.size() != full.shape(0) - 2 || inflation.ndim() != 2 || inflation.shape(1) != 2 ||
            footprint.ndim() != 2 || footprint.shape(1) != 2)
          throw std::invalid_argument("update_map: inconsistent map arrays");
        if (!full.writeable() || !traversable.writeable() || !category_max.writeable())
          throw std::invalid_argument("update_map: the map arrays must be writeable");
        navfusion::MapFrame f;
        f.depth = depth.data();
        f.h = h;
        f.w = w;
        py::array_t<float> sem;  // a view of the caller's array (kept alive here)
        py::array_t<int64_t> sem_index;
        if (!semantic_index.is_none()) {
          // Indexed: semantic is the (P, M + 1) table, semantic_index the (h, w) rows (any strides).
          if (semantic.is_none() || !py::isinstance<py::array_t<float>>(semantic) ||
              !py::isinstance<py::array_t<int64_t>>(semantic_index))
            throw std::invalid_argument("update_map: indexed semantics need a float32 table and an int64 index");
          sem = py::reinterpret_borrow<py::array_t<float>>(semantic);
          sem_index = py::reinterpret_borrow<py::array_t<int64_t>>(semantic_index);
          if (sem.ndim() != 2 || sem.shape(1) != full.shape(0) - 1 || sem.strides(1) != sizeof(float) ||
              sem.strides(0) != int64_t(sizeof(float)) * sem.shape(1))
            throw std::invalid_argument("update_map: the semantic table must be a C-contiguous (P, M + 1) float32 array");
          if (sem_index.ndim() != 2 || sem_index.shape(0) != h || sem_index.shape(1) != w)
            throw std::invalid_argument("update_map: the semantic index must be an (h, w) int64 array");
          f.semantic = sem.data();
          f.sem_stride_ch = 1;
          f.sem_rows = sem.shape(0);
          f.sem_index = sem_index.data();
          f.index_stride_row = sem_index.strides(0) / int64_t(sizeof(int64_t));
          f.index_stride_col = sem_index.strides(1) / int64_t(sizeof(int64_t));
        } else if (!semantic.is_none()) {
          if (!py::isinstance<py::array_t<float>>(semantic))
            throw std::invalid_argument("update_map: semantic must be a float32 array");
          sem = py::reinterpret_borrow<py::array_t<float>>(semantic);  // any strides
          if (sem.ndim() != 3 || sem.shape(0) != h ||
              sem.shape(1) != w || sem.shape(2) != full.shape(0) - 1)
            throw std::invalid_argument("update_map: semantic must be a float32 (h, w, M + 1) array");
          f.semantic = sem.data();
          f.sem_stride_row = sem.strides(0) / int64_t(sizeof(float));
          f.sem_stride_col = sem.strides(1) / int64_t(sizeof(float));
          f.sem_stride_ch = sem.strides(2) / int64_t(sizeof(float));
        }
        f.u = u.data();
        f.v = v.data();
        f.T = T.data();
        f.directions = directions.data();
        f.agent_x = agent_x;
        f.agent_y = agent_y;
        navfusion::MapParams p;
        p.cell_size = cell_size;
        p.max_depth = max_depth;
        p.obstacle_lo = obstacle_lo;
        p.obstacle_hi = obstacle_hi;
        p.camera_height = camera_height;
        p.category_min_prob = category_min_prob;
        p.inflation = inflation.data();
        p.num_inflation = int(inflation.shape(0));
        p.footprint = footprint.data();
        p.num_footprint = int(footprint.shape(0));
        p.footprint_radius = footprint_radius;
        navfusion::MapArrays a;
        a.full = full.mutable_data();
        a.traversable = reinterpret_cast<uint8_t*>(traversable.mutable_data());
        a.category_max = category_max.mutable_data();
        a.n = int(full.shape(1));
        a.num_categories = int(full.shape(0)) - 2;
        navfusion::MapUpdateResult r;
        {
          py::gil_scoped_release release;
          r = navfusion::update_map(f, p, a);
        }
        return py::make_tuple(r.touched, r.new_explored, r.new_obstacles, r.num_points, r.r0, r.r1, r.c0, r.c1);
      },
      "One frame's 2D map update (see navfusion.mapping.SemanticMap2D.update)");
  m.def(
      "to_bytes",
      [](const py::array_t<float>& src, py::array_t<uint8_t> dst) {
        // dst = rint(src * 255) as numpy computes it (a float32 product, rounded half to
        // even); both are 3D views of any strides (a crop of the map, a crop of the window).
        if (src.ndim() != 3 || dst.ndim() != 3 || src.shape(0) != dst.shape(0) || src.shape(1) != dst.shape(1) ||
            src.shape(2) != dst.shape(2))
          throw std::invalid_argument("to_bytes: src and dst must be 3D arrays of one shape");
        if (!dst.writeable()) throw std::invalid_argument("to_bytes: dst must be writeable");
        const int64_t n0 = src.shape(0), n1 = src.shape(1), n2 = src.shape(2);
        const int64_t s0 = src.strides(0) / 4, s1 = src.strides(1) / 4, s2 = src.strides(2) / 4;
        const int64_t d0 = dst.strides(0), d1 = dst.strides(1), d2 = dst.strides(2);
        const float* in = src.data();
        uint8_t* out = dst.mutable_data();
        // Clamped to [0, 255], then rounded half to even by the float32 addition of 2^23
        // (exact below 2^23; the build keeps IEEE order, no fast-math): as np.rint, without
        // a libm call per value, and vectorised where the rows are contiguous.
        auto byte = [](float v) {
          float x = v * 255.0f;
          x = x > 0.0f ? (x < 255.0f ? x : 255.0f) : 0.0f;  // NaN -> 0, as the SSE2 path
          return static_cast<uint8_t>((x + 8388608.0f) - 8388608.0f);
        };
        py::gil_scoped_release release;
        for (int64_t a = 0; a < n0; ++a)
          for (int64_t b = 0; b < n1; ++b) {
            const float* row = in + a * s0 + b * s1;
            uint8_t* to = out + a * d0 + b * d1;
            if (s2 == 1 && d2 == 1) {
              int64_t c = 0;
#if defined(__SSE2__)
              // 16 values a step: the same clamp, then cvtps rounds half to even (the
              // default MXCSR mode), and two saturating packs narrow to bytes.
              const __m128 k255 = _mm_set1_ps(255.0f), zero = _mm_setzero_ps();
              auto clamp = [&](const float* p) {
                return _mm_cvtps_epi32(_mm_min_ps(_mm_max_ps(_mm_mul_ps(_mm_loadu_ps(p), k255), zero), k255));
              };
              for (; c + 16 <= n2; c += 16) {
                const __m128i lo = _mm_packs_epi32(clamp(row + c), clamp(row + c + 4));
                const __m128i hi = _mm_packs_epi32(clamp(row + c + 8), clamp(row + c + 12));
                _mm_storeu_si128(reinterpret_cast<__m128i*>(to + c), _mm_packus_epi16(lo, hi));
              }
#endif
              for (; c < n2; ++c) to[c] = byte(row[c]);
            } else {
              for (int64_t c = 0; c < n2; ++c) to[c * d2] = byte(row[c * s2]);
            }
          }
      },
      py::arg("src"), py::arg("dst"),
      "dst[...] = rint(src * 255) for float32 values in [0, 1] (see SemanticMap2D.local_window)");
}
