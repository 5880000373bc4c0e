// The only file that knows about Python: converts arrays, releases the GIL, maps exceptions.
// Argument checking (dtypes, shapes, contiguity) lives in navfusion/fusion.py; the core
// re-checks values (NaN, ranges) itself.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "point_map.hpp"

namespace py = pybind11;
using navfusion::PointMap;
using navfusion::PointMapConfig;

namespace {

using FloatArray = py::array_t<float, py::array::c_style>;

void check_rows(const py::array& a, py::ssize_t cols, const char* name) {
  if (a.ndim() != 2 || a.shape(1) != cols)
    throw navfusion::InputError(std::string(name) + " must have shape (N, " + std::to_string(cols) + ")");
}

// points (N, 3) and probs (N, M) with the same N; returns N.
int64_t check_points(const PointMap& m, const FloatArray& points, const FloatArray& probs) {
  check_rows(points, 3, "points");
  check_rows(probs, m.config().num_classes, "probs");
  if (points.shape(0) != probs.shape(0))
    throw navfusion::InputError("points and probs must have the same number of rows");
  return points.shape(0);
}

}  // namespace

PYBIND11_MODULE(_fusion, m) {
  m.doc() = "navfusion C++ point-fusion core (private; use navfusion.PointMap)";
  py::register_exception<navfusion::CapacityError>(m, "CapacityError", PyExc_RuntimeError);

  py::class_<navfusion::IntegrateStats>(m, "IntegrateStats")
      .def_readonly("inserted", &navfusion::IntegrateStats::inserted)
      .def_readonly("fused", &navfusion::IntegrateStats::fused)
      .def("__repr__", [](const navfusion::IntegrateStats& s) {
        return "IntegrateStats(inserted=" + std::to_string(s.inserted) + ", fused=" + std::to_string(s.fused) + ")";
      });

  py::class_<PointMap>(m, "PointMap")
      .def(py::init([](int num_classes, double block_size, double merge_radius, double link_min,
                       double link_max, int64_t max_points) {
             PointMapConfig c;
             c.num_classes = num_classes;
             c.block_size = block_size;
             c.merge_radius = merge_radius;
             c.link_radius_min = link_min;
             c.link_radius_max = link_max;
             c.max_points = max_points;
             return new PointMap(c);
           }),
           py::arg("num_classes"), py::arg("block_size"), py::arg("merge_radius"),
           py::arg("link_radius_min"), py::arg("link_radius_max"), py::arg("max_points"))
      .def("__len__", &PointMap::size)
      // (inserted, fused) when points and probs are C-contiguous native float32 arrays of shapes
      // (N, 3) and (N, M); else None and nothing is done: nothing is converted here, the Python
      // wrapper then checks, converts (or names the problem) and calls again. Bad values raise
      // InputError from the core before anything changes.
      .def("integrate",
           [](PointMap& self, py::handle points, py::handle probs) -> py::object {
             if (!py::isinstance<FloatArray>(points) || !py::isinstance<FloatArray>(probs)) return py::none();
             const auto a = py::reinterpret_borrow<py::array>(points);
             const auto b = py::reinterpret_borrow<py::array>(probs);
             if (a.ndim() != 2 || a.shape(1) != 3 || b.ndim() != 2 || b.shape(1) != self.config().num_classes ||
                 a.shape(0) != b.shape(0))
               return py::none();
             const float* pp = static_cast<const float*>(a.data());
             const float* pr = static_cast<const float*>(b.data());
             const int64_t n = a.shape(0);
             navfusion::IntegrateStats s;
             {
               py::gil_scoped_release nogil;
               s = self.integrate(pp, pr, n);
             }
             return py::make_tuple(s.inserted, s.fused);
           })
      .def("integrate_depth",
           // probs: the (H, W, num_classes) image, or with `index` ((H, W) int64 rows) a
           // (P, num_classes) table of rows (navfusion.probabilities.IndexedProbabilities).
           [](PointMap& self, FloatArray depth, FloatArray probs, const py::object& index,
              py::array_t<double, py::array::c_style> K, py::array_t<double, py::array::c_style> T,
              int64_t num_samples, uint64_t seed) {
             if (depth.ndim() != 2) throw navfusion::InputError("depth must have shape (H, W)");
             const int64_t H = depth.shape(0), W = depth.shape(1), C = self.config().num_classes;
             py::array_t<int64_t, py::array::c_style> rows_of;  // kept alive for the call
             if (index.is_none()) {
               if (probs.ndim() != 3 || probs.shape(0) != H || probs.shape(1) != W || probs.shape(2) != C)
                 throw navfusion::InputError("probs_image must have shape (H, W, num_classes)");
             } else {
               rows_of = index.cast<py::array_t<int64_t, py::array::c_style>>();
               if (probs.ndim() != 2 || probs.shape(1) != C)
                 throw navfusion::InputError("the probability table must have shape (P, num_classes)");
               if (rows_of.ndim() != 2 || rows_of.shape(0) != H || rows_of.shape(1) != W)
                 throw navfusion::InputError("the probability index must have the depth's shape (H, W)");
             }
             if (K.size() != 4) throw navfusion::InputError("intrinsics must be (fx, fy, cx, cy)");
             if (T.ndim() != 2 || T.shape(0) != 4 || T.shape(1) != 4)
               throw navfusion::InputError("pose must be a (4, 4) matrix");
             const float* d = depth.data();
             const float* p = probs.data();
             const int64_t* i = index.is_none() ? nullptr : rows_of.data();
             const int64_t table_rows = index.is_none() ? 0 : probs.shape(0);
             const double* k = K.data();
             const double* t = T.data();
             py::gil_scoped_release nogil;
             return self.integrate_depth(d, p, H, W, k, t, num_samples, seed, i, table_rows);
           })
      .def("insert_unmerged",
           [](PointMap& self, FloatArray points, FloatArray probs) {
             const int64_t n = check_points(self, points, probs);
             const float* pp = points.data();
             const float* pr = probs.data();
             py::gil_scoped_release nogil;
             self.insert_unmerged(pp, pr, n);
           })
      .def("positions",
           [](const PointMap& self) {
             FloatArray out({self.size(), py::ssize_t(3)});
             self.copy_positions(out.mutable_data());
             return out;
           })
      .def("probs",
           [](const PointMap& self) {
             FloatArray out({self.size(), py::ssize_t(self.config().num_classes)});
             self.copy_probs(out.mutable_data());
             return out;
           })
      .def("links",
           [](const PointMap& self) {
             py::array_t<int32_t> out({self.size(), py::ssize_t(PointMap::kOctants)});
             self.copy_links(out.mutable_data());
             return out;
           })
      .def("consistency",
           [](PointMap& self) {
             FloatArray out(self.size());
             float* o = out.mutable_data();
             py::gil_scoped_release nogil;
             self.copy_consistency(o);
             return out;
           })
      .def("refresh_consistency", [](PointMap& self) {
        py::gil_scoped_release nogil;
        self.refresh_consistency();
      })
      .def("identify",
           [](const PointMap& self, int category, double threshold, int rule) {
             std::vector<int64_t> idx;
             {
               py::gil_scoped_release nogil;
               idx = self.identify(category, threshold, static_cast<navfusion::IdentifyRule>(rule));
             }
             py::array_t<int64_t> out(py::ssize_t(idx.size()));
             std::copy(idx.begin(), idx.end(), out.mutable_data());
             return out;
           })
      .def("sample",
           [](PointMap& self, int64_t k, uint64_t seed) {
             if (k < 0) throw navfusion::InputError("k must be non-negative");
             FloatArray out({py::ssize_t(k), py::ssize_t(3 + self.config().num_classes + 1)});
             float* o = out.mutable_data();
             py::gil_scoped_release nogil;
             self.sample(k, seed, o);
             return out;
           })
      .def_property_readonly("nbytes", &PointMap::nbytes)
      .def("clear", &PointMap::clear);
}
