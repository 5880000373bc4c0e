// Python bindings of the simulated camera's C++ helpers (module navfusion._render, private):
// the triangle rasteriser (use navfusion.sim.render.RasterRenderer) and the frame
// segmentation of the semantic predictor (navfusion.sim.predictor). Shapes and dtypes are
// checked on the Python side.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "raster.hpp"
#include "segments.hpp"

namespace py = pybind11;
using navfusion::FaceShading;
using navfusion::PinholeCamera;
using navfusion::TriangleRasterizer;

namespace {

template <class T>
using Array = py::array_t<T, py::array::c_style | py::array::forcecast>;

template <class T>
std::vector<T> to_vector(const Array<T>& a) {
  return std::vector<T>(a.data(), a.data() + a.size());
}

// The rasteriser and the shading tables of one house.
struct Renderer {
  TriangleRasterizer raster;
  FaceShading shading;
};

}  // namespace

PYBIND11_MODULE(_render, m) {
  m.doc() = "navfusion simulated-camera helpers: rasteriser, frame segmentation (private)";

  m.def(
      "frame_combos",
      [](const py::array_t<int32_t, py::array::c_style>& instance,
         const py::array_t<int16_t, py::array::c_style>& category,
         const py::array_t<int64_t, py::array::c_style>& cell, int64_t cells, int32_t hi_id) {
        const int64_t n = instance.size();
        if (category.size() != n || cell.size() != n)
          throw std::invalid_argument("instance, category and cell must have one size");
        navfusion::FrameCombos c;
        py::array_t<int64_t> combo(static_cast<py::ssize_t>(n));
        int64_t* out = combo.mutable_data();
        bool ok;
        {
          py::gil_scoped_release release;
          ok = navfusion::frame_combos(instance.data(), category.data(), cell.data(), n, cells, hi_id, out, c);
        }
        auto arr = [](const std::vector<int64_t>& v) {
          return py::array_t<int64_t>(static_cast<py::ssize_t>(v.size()), v.data());
        };
        return py::make_tuple(ok, combo, arr(c.ids), arr(c.cell), arr(c.category), arr(c.pixel));
      },
      py::arg("instance"), py::arg("category"), py::arg("cell"), py::arg("cells"), py::arg("hi_id"),
      "(categories consistent, combo per pixel, then per combo: instance id, cell, category, last pixel)");

  m.def(
      "combo_view_sums",
      [](const py::array_t<int64_t, py::array::c_style>& combo, const py::array_t<float, py::array::c_style>& depth,
         const py::array_t<float, py::array::c_style>& cos_incidence, int64_t n_combo, float far) {
        if (depth.ndim() != 2 || cos_incidence.ndim() != 2 || depth.shape(0) != cos_incidence.shape(0) ||
            depth.shape(1) != cos_incidence.shape(1) || combo.size() != depth.size())
          throw std::invalid_argument("combo, depth and cos_incidence must cover one (H, W) frame");
        if (n_combo < 1) throw std::invalid_argument("n_combo must be >= 1");
        const int h = static_cast<int>(depth.shape(0)), w = static_cast<int>(depth.shape(1));
        py::array_t<double> n(n_combo), d(n_combo), c(n_combo);
        double *pn = n.mutable_data(), *pd = d.mutable_data(), *pc = c.mutable_data();
        {
          py::gil_scoped_release release;
          navfusion::combo_view_sums(combo.data(), depth.data(), cos_incidence.data(), h, w, n_combo, far, pn, pd, pc);
        }
        return py::make_tuple(n, d, c);
      },
      py::arg("combo"), py::arg("depth"), py::arg("cos_incidence"), py::arg("n_combo"), py::arg("far"),
      "Per combo over every other row and column: (pixel count, sum of depth (> 0, else far), sum of cos) float64");

  py::class_<Renderer>(m, "Rasterizer")
      .def(py::init([](const Array<float>& vertices, const Array<int32_t>& faces,
                       const Array<double>& normals, const Array<double>& plane_offset,
                       const Array<int16_t>& category, const Array<int32_t>& instance,
                       const Array<uint8_t>& palette, float cells, float shift) {
             const int64_t F = faces.shape(0);
             if (vertices.ndim() != 2 || vertices.shape(1) != 3 || faces.ndim() != 2 || faces.shape(1) != 3)
               throw std::invalid_argument("vertices and faces must have shape (V, 3) and (F, 3)");
             if (normals.size() != 3 * (F + 1) || plane_offset.size() != F + 1 ||
                 category.size() != F + 1 || instance.size() != F + 1 || palette.size() != 6 * (F + 1))
               throw std::invalid_argument("face tables must have F + 1 rows");
             FaceShading s{to_vector(normals), to_vector(plane_offset), to_vector(category),
                           to_vector(instance), to_vector(palette), cells, shift};
             return new Renderer{TriangleRasterizer(vertices.data(), vertices.shape(0), faces.data(), F),
                                 std::move(s)};
           }),
           py::arg("vertices"), py::arg("faces"), py::arg("normals"), py::arg("plane_offset"),
           py::arg("category"), py::arg("instance"), py::arg("palette"), py::arg("checker_cells_per_m"),
           py::arg("checker_shift"))
      .def_property_readonly("num_faces", [](const Renderer& r) { return r.raster.num_faces(); })
      .def("render",
           [](Renderer& r, const Array<double>& pose, int width, int height, double fx, double fy,
              double cx, double cy, float min_depth, float max_depth, bool with_rgb) {
             if (pose.size() != 16) throw std::invalid_argument("pose must be (4, 4)");
             const PinholeCamera cam{width, height, fx, fy, cx, cy};
             const py::ssize_t H = height, W = width;
             py::array_t<int32_t> prim({H, W});
             py::array_t<float> depth({H, W}), cosine({H, W});
             py::object rgb = py::none();  // no colour image unless asked for
             uint8_t* colour = nullptr;
             if (with_rgb) {
               py::array_t<uint8_t> image({H, W, py::ssize_t(3)});
               colour = image.mutable_data();
               rgb = image;
             }
             py::array_t<int16_t> category({H, W});
             py::array_t<int32_t> instance({H, W});
             navfusion::FrameBuffers out{prim.mutable_data(), depth.mutable_data(), cosine.mutable_data(),
                                         colour, category.mutable_data(), instance.mutable_data()};
             {
               py::gil_scoped_release release;
               r.raster.render(pose.data(), cam, r.shading, min_depth, max_depth, out);
             }
             return py::make_tuple(prim, depth, cosine, rgb, category, instance);
           },
           py::arg("pose"), py::arg("width"), py::arg("height"), py::arg("fx"), py::arg("fy"),
           py::arg("cx"), py::arg("cy"), py::arg("min_depth"), py::arg("max_depth"), py::arg("with_rgb") = true,
           "Render one frame: (prim, depth, cos_incidence, rgb or None, category, instance) arrays.")
      .def("visible_faces",
           [](Renderer& r, const Array<double>& pose, int width, int height, double fx, double fy,
              double cx, double cy, bool reference) {
             if (pose.size() != 16) throw std::invalid_argument("pose must be (4, 4)");
             py::array_t<int32_t> prim({py::ssize_t(height), py::ssize_t(width)});
             int32_t* out = prim.mutable_data();
             {
               py::gil_scoped_release release;
               r.raster.visible_faces(pose.data(), PinholeCamera{width, height, fx, fy, cx, cy}, out, reference);
             }
             return prim;
           },
           py::arg("pose"), py::arg("width"), py::arg("height"), py::arg("fx"), py::arg("fy"),
           py::arg("cx"), py::arg("cy"), py::arg("reference") = false,
           "(H, W) int32 id of the visible triangle per pixel, -1 for none (reference: index order, no occlusion tiles).");
}
