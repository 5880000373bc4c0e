// Python bindings of the 2D map's helpers (module navfusion._mapping, private; use
// navfusion.mapping).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <stdexcept>

#include "fan_fill.hpp"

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
}
