// Python bindings of the grid Fast Marching solver (module navfusion._fmm, private; use
// navfusion.fmm.distance).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <vector>

#include "fmm.hpp"

namespace py = pybind11;

PYBIND11_MODULE(_fmm, m) {
  m.doc() = "navfusion grid Fast Marching (private; use navfusion.fmm.distance)";
  m.def(
      "distance",
      [](const py::array_t<uint8_t, py::array::c_style>& domain,
         const py::array_t<uint8_t, py::array::c_style>& sources, double band, int order,
         int64_t stop_cell, double stop_margin) {
        if (domain.ndim() != 2 || sources.ndim() != 2 || domain.shape(0) != sources.shape(0) ||
            domain.shape(1) != sources.shape(1))
          throw std::invalid_argument("domain and sources must be 2D arrays of one shape");
        const int h = static_cast<int>(domain.shape(0)), w = static_cast<int>(domain.shape(1));
        py::array_t<double> out({py::ssize_t(h), py::ssize_t(w)});
        double* o = out.mutable_data();
        int64_t frozen;
        {
          py::gil_scoped_release release;
          frozen = navfusion::fmm_distance(domain.data(), sources.data(), h, w, band, order, o,
                                           stop_cell, stop_margin);
        }
        return py::make_tuple(out, frozen);
      },
      py::arg("domain"), py::arg("sources"), py::arg("band") = 0.0, py::arg("order") = 2,
      py::arg("stop_cell") = -1, py::arg("stop_margin") = 0.0,
      "(distance (h, w) float64 in cells, inf where unreachable; number of frozen cells)");
  m.def(
      "descent_path",
      [](const py::array_t<double, py::array::c_style>& dist, int64_t start) {
        if (dist.ndim() != 2) throw std::invalid_argument("dist must be a 2D array");
        std::vector<int64_t> path;
        {
          py::gil_scoped_release release;
          navfusion::descent_path(dist.data(), static_cast<int>(dist.shape(0)), static_cast<int>(dist.shape(1)),
                                  start, path);
        }
        return py::array_t<int64_t>(static_cast<py::ssize_t>(path.size()), path.data());
      },
      py::arg("dist"), py::arg("start"),
      "(L,) int64 flat indices of the steepest-descent path from `start` (empty if unreachable)");
  m.def(
      "path_cells_changed",
      [](const py::array_t<int64_t, py::array::c_style>& path, const py::array_t<bool, py::array::c_style>& now,
         int r0, int c0, const py::array_t<bool, py::array::c_style>& then) {
        if (now.ndim() != 2 || then.ndim() != 2 || path.ndim() != 1)
          throw std::invalid_argument("path must be 1D, now and then 2D");
        const int h = static_cast<int>(then.shape(0)), w = static_cast<int>(then.shape(1));
        if (r0 < 0 || c0 < 0 || r0 + h > now.shape(0) || c0 + w > now.shape(1))
          throw std::invalid_argument("the crop (r0, c0, then.shape) must lie inside now");
        const int64_t L = path.size(), n = int64_t(h) * w;
        const int64_t* p = path.data();
        for (int64_t k = 0; k < L; ++k)
          if (p[k] < 0 || p[k] >= n) throw std::invalid_argument("path index outside the crop");
        const auto* a = reinterpret_cast<const uint8_t*>(now.data());
        const auto* b = reinterpret_cast<const uint8_t*>(then.data());
        py::gil_scoped_release release;
        return navfusion::path_cells_changed(p, L, h, w, a, now.shape(1), r0, c0, b);
      },
      py::arg("path"), py::arg("now"), py::arg("r0"), py::arg("c0"), py::arg("then"),
      "Whether a path cell or a 4-neighbour of one (in the crop) differs between now[r0:, c0:] and then");
}
