// Bindings of the human-side kernels into safe_traj._core (called from NB_MODULE in core.cpp).
//
// CartesianCore: the Cartesian occupancy models of one CartesianPredictor (tables built by its
// Python constructor), single frame into buffers it owns (allocated once) and batched into
// caller-owned arrays. Status codes instead of exceptions for bad input: the Python layer
// re-runs the reference validation, which raises the package's InputError with the message.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "human/balls.hpp"
#include "human/cartesian_occupancy.hpp"
#include "human/human_model.hpp"
#include "human/kalman.hpp"
#include "human/fusion.hpp"
#include "human/joint_space.hpp"
#include "human/ragaglia.hpp"

namespace nb = nanobind;
using namespace safe_traj::human;

namespace {

using In = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<double, nb::c_contig, nb::device::cpu>;

// An error bound argument: Python scalar / None, or a float64 array of shape (), (9,), (1, 9), (N, 9).
struct Bound {
  double scalar = 0.0;
  const double* data = &scalar;
  long fstride = 0, pstride = 0;
  In keep;  // holds a converted array alive
};

bool parse_bound(nb::handle h, long n, Bound& out) {
  PyObject* o = h.ptr();
  if (o == Py_None) {
    out.scalar = 0.0;
    return true;
  }
  if (PyFloat_Check(o)) {
    out.scalar = PyFloat_AS_DOUBLE(o);
    return true;
  }
  if (PyLong_Check(o)) {
    out.scalar = PyLong_AsDouble(o);
    if (PyErr_Occurred()) {
      PyErr_Clear();
      return false;
    }
    return true;
  }
  if (!nb::try_cast<In>(h, out.keep, true)) return false;
  const In& a = out.keep;
  out.data = a.data();
  if (a.ndim() == 0) {
    out.scalar = a.data()[0];
    out.data = &out.scalar;
    return true;
  }
  if (a.ndim() == 1 && a.shape(0) == kPoints) {
    out.pstride = 1;
    return true;
  }
  if (a.ndim() == 2 && a.shape(1) == kPoints && (a.shape(0) == 1 || static_cast<long>(a.shape(0)) == n)) {
    out.pstride = 1;
    out.fstride = a.shape(0) == 1 ? 0 : kPoints;
    return true;
  }
  return false;
}

bool points_shape(const In& a, long& n) {
  if (a.ndim() == 2 && a.shape(0) == kPoints && a.shape(1) == 3) {
    n = 1;
    return true;
  }
  if (a.ndim() == 3 && a.shape(1) == kPoints && a.shape(2) == 3) {
    n = static_cast<long>(a.shape(0));
    return true;
  }
  return false;
}

// Copies a float64 C-contiguous buffer of n values and shape (r, c) (or, with r = 0, any shape of
// n values) into out; returns n, or 0 when the object is not such a buffer (error cleared).
long read_doubles(PyObject* o, double* out, long n, long r, long c) {
  if (!PyObject_CheckBuffer(o)) return 0;
  Py_buffer view;
  if (PyObject_GetBuffer(o, &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
    PyErr_Clear();
    return 0;
  }
  const char* f = view.format;
  const bool dbl = view.itemsize == 8 && f != nullptr &&
                   (std::strcmp(f, "d") == 0 || std::strcmp(f, "<d") == 0 || std::strcmp(f, "=d") == 0);
  bool shape_ok = view.len == static_cast<Py_ssize_t>(n * 8);
  if (shape_ok && r > 0) shape_ok = view.ndim == 2 && view.shape[0] == r && view.shape[1] == c;
  long got = 0;
  if (dbl && shape_ok) {
    std::memcpy(out, view.buf, static_cast<size_t>(n) * 8);
    got = n;
  }
  PyBuffer_Release(&view);
  return got;
}

// An error bound: Python float (1 value, broadcast), or a float64 buffer of shape (), (9,) or (1, 9).
// Returns 1 (scalar in out[0]), 9, or 0 (anything else: the general path decides).
long read_bound(PyObject* o, double* out) {
  if (PyFloat_Check(o)) {
    out[0] = PyFloat_AS_DOUBLE(o);
    return 1;
  }
  if (!PyObject_CheckBuffer(o)) return 0;
  Py_buffer view;
  if (PyObject_GetBuffer(o, &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
    PyErr_Clear();
    return 0;
  }
  const char* f = view.format;
  const bool dbl = view.itemsize == 8 && f != nullptr &&
                   (std::strcmp(f, "d") == 0 || std::strcmp(f, "<d") == 0 || std::strcmp(f, "=d") == 0);
  long got = 0;
  if (dbl && view.ndim == 0 && view.len == 8) {
    std::memcpy(out, view.buf, 8);
    got = 1;
  } else if (dbl && view.len == 9 * 8 &&
             (view.ndim == 1 || (view.ndim == 2 && view.shape[0] == 1))) {
    std::memcpy(out, view.buf, 9 * 8);
    got = 9;
  }
  PyBuffer_Release(&view);
  return got;
}

template <class V, class A>
void fill(A& dst, const std::vector<V>& src, const char* what) {
  if (src.size() > dst.size()) throw std::invalid_argument(std::string("CartesianCore: too many ") + what);
  for (size_t i = 0; i < src.size(); ++i) dst[i] = src[i];
}

class CartesianCore {
 public:
  CartesianCore(const std::vector<int>& sets, const std::vector<int>& models, const std::vector<double>& v_max,
                const std::vector<double>& a_half, const std::vector<int>& gp, const std::vector<int>& gd,
                const std::vector<double>& thick, const std::vector<int>& th_slots, const std::vector<int>& th_idx,
                double thorax_radius, double dy_floor, double dv_floor, const std::vector<int>& pos_slots,
                const std::vector<int>& pos_sh_slots, const std::vector<int>& pos_len_slots,
                const std::vector<double>& len_map, const std::vector<double>& err_map,
                const std::vector<double>& pos_thick, const std::vector<double>& pos_vsh,
                const std::vector<int>& keep, double merge_tol) {
    T_.n_sets = static_cast<int>(sets.size());
    fill(T_.sets, sets, "sets");
    T_.n_models = static_cast<int>(models.size());
    fill(T_.models, models, "models");
    if (v_max.size() != kPoints || a_half.size() != kPoints) throw std::invalid_argument("CartesianCore: 9 points");
    fill(T_.v_max, v_max, "points");
    fill(T_.a_half, a_half, "points");
    const size_t S = static_cast<size_t>(T_.n_slots());
    if (gp.size() != S || gd.size() != S || thick.size() != S) throw std::invalid_argument("CartesianCore: slot tables");
    fill(T_.gp, gp, "slots");
    fill(T_.gd, gd, "slots");
    fill(T_.thick, thick, "slots");
    if (th_slots.size() != models.size() || th_idx.size() != 4 * models.size())
      throw std::invalid_argument("CartesianCore: thorax tables");
    fill(T_.th_slots, th_slots, "models");
    for (size_t m = 0; m < models.size(); ++m)
      for (int q = 0; q < 4; ++q) T_.th_idx[m][q] = th_idx[4 * m + q];
    T_.thorax_radius = thorax_radius;
    T_.dy_floor = dy_floor;
    T_.dv_floor = dv_floor;
    T_.has_pos = !pos_slots.empty();
    if (T_.has_pos) {
      if (pos_slots.size() != 6 || pos_sh_slots.size() != 6 || pos_len_slots.size() != 4 || len_map.size() != 24 ||
          err_map.size() != 6 * kPoints || pos_thick.size() != 6 || pos_vsh.size() != 6)
        throw std::invalid_argument("CartesianCore: position-model tables");
      fill(T_.pos_slots, pos_slots, "pos");
      fill(T_.pos_sh_slots, pos_sh_slots, "pos");
      fill(T_.pos_len_slots, pos_len_slots, "pos");
      fill(T_.pos_thick, pos_thick, "pos");
      fill(T_.pos_vsh, pos_vsh, "pos");
      for (int k = 0; k < 4; ++k)
        for (int j = 0; j < 6; ++j) T_.len_map[k][j] = len_map[6 * k + j];
      for (int q = 0; q < kPoints; ++q)
        for (int j = 0; j < 6; ++j) T_.err_map[q][j] = err_map[6 * q + j];
    }
    T_.n_keep = static_cast<int>(keep.size());
    fill(T_.keep, keep, "keep");
    for (int s = 0; s < T_.n_sets; ++s)
      for (int i = 0; i < static_cast<int>(S); ++i)
        if (T_.gp[i] < 0 || T_.gp[i] >= T_.n_sets * kPoints || T_.gd[i] < 0 || T_.gd[i] >= T_.n_sets * kPoints)
          throw std::invalid_argument("CartesianCore: ball index out of range");
    merge_tol_ = merge_tol;
    verts_.assign(static_cast<size_t>(T_.n_keep) * 4 * 3, 0.0);
    counts_.assign(T_.n_keep, 0);
    offsets_.assign(T_.n_keep + 1, 0);
    radii_.assign(T_.n_keep, 0.0);
  }

  int n_slots() const { return T_.n_slots(); }
  int n_keep() const { return T_.n_keep; }

  // One frame into the owned buffers. Returns the total vertex count K (>= 0) or -status.
  int single(In y, In v, double ta, double tb, nb::handle dy_h, nb::handle dv_h) {
    if (!interval_ok(ta, tb)) return -kBadInterval;
    long n = 0;
    if (!points_shape(y, n) || n != 1 || !points_shape(v, n) || n != 1) return -kBadShape;
    if (!finite_sum(y.data(), v.data(), 3 * kPoints)) return -kNonFinite;
    Bound bdy, bdv;
    if (!parse_bound(dy_h, 1, bdy) || !parse_bound(dv_h, 1, bdv)) return -kBadErrorBound;
    double dy[kPoints], dv[kPoints];
    if (!floored_bounds(bdy.data, 0, bdy.pstride, 0, T_.dy_floor, dy) ||
        !floored_bounds(bdv.data, 0, bdv.pstride, 0, T_.dv_floor, dv))
      return -kBadErrorBound;
    cartesian_frame(T_, y.data(), v.data(), ta, tb, dy, dv, a_, b_, rad_, ball_, tv_);
    return pack();
  }

  // single() on the attributes of a HumanEstimate (points, point_velocities, position_error_bound,
  // velocity_error_bound): one call from Python per frame.
  int single_estimate(nb::handle e, double ta, double tb) {
    static PyObject* k_points = PyUnicode_InternFromString("points");
    static PyObject* k_vel = PyUnicode_InternFromString("point_velocities");
    static PyObject* k_dy = PyUnicode_InternFromString("position_error_bound");
    static PyObject* k_dv = PyUnicode_InternFromString("velocity_error_bound");
    nb::object y = nb::steal(PyObject_GetAttr(e.ptr(), k_points));
    nb::object v = nb::steal(PyObject_GetAttr(e.ptr(), k_vel));
    nb::object dy = nb::steal(PyObject_GetAttr(e.ptr(), k_dy));
    nb::object dv = nb::steal(PyObject_GetAttr(e.ptr(), k_dv));
    if (!y.is_valid() || !v.is_valid() || !dy.is_valid() || !dv.is_valid()) {
      PyErr_Clear();
      return -kBadShape;
    }
    // fast path: float64 C-contiguous buffers of the expected shapes, read by the buffer protocol
    double Y[27], V[27], DY[kPoints], DV[kPoints];
    long sy = 0, sv = 0;
    if (read_doubles(y.ptr(), Y, 27, 9, 3) == 27 && read_doubles(v.ptr(), V, 27, 9, 3) == 27 &&
        (sy = read_bound(dy.ptr(), DY)) > 0 && (sv = read_bound(dv.ptr(), DV)) > 0) {
      if (!interval_ok(ta, tb)) return -kBadInterval;
      if (!finite_sum(Y, V, 27)) return -kNonFinite;
      double fdy[kPoints], fdv[kPoints];
      if (!floored_bounds(DY, 0, sy == 9 ? 1 : 0, 0, T_.dy_floor, fdy) ||
          !floored_bounds(DV, 0, sv == 9 ? 1 : 0, 0, T_.dv_floor, fdv))
        return -kBadErrorBound;
      cartesian_frame(T_, Y, V, ta, tb, fdy, fdv, a_, b_, rad_, ball_, tv_);
      return pack();
    }
    In ya, va;
    if (!nb::try_cast<In>(y, ya, true) || !nb::try_cast<In>(v, va, true)) return -kBadShape;
    return single(ya, va, ta, tb, dy, dv);
  }

  // Batched into verts_out (N, S, 4, 3) and rad_out (N, S). Returns 0 or the status.
  int batched(In y, In v, double ta, double tb, nb::handle dy_h, nb::handle dv_h, Out verts_out, Out rad_out) {
    if (!interval_ok(ta, tb)) return kBadInterval;
    long n = 0, nv = 0;
    if (!points_shape(y, n) || !points_shape(v, nv) || n != nv) return kBadShape;
    const long S = T_.n_slots();
    if (verts_out.size() != static_cast<size_t>(n * S * 12) || rad_out.size() != static_cast<size_t>(n * S))
      return kBadShape;
    if (!finite_sum(y.data(), v.data(), 3 * kPoints * n)) return kNonFinite;
    Bound bdy, bdv;
    if (!parse_bound(dy_h, n, bdy) || !parse_bound(dv_h, n, bdv)) return kBadErrorBound;
    const double* Y = y.data();
    const double* Vv = v.data();
    double* VO = verts_out.data();
    double* RO = rad_out.data();
    {
      nb::gil_scoped_release release;
      double dy[kPoints], dv[kPoints];
      for (long f = 0; f < n; ++f) {
        if (!floored_bounds(bdy.data, bdy.fstride, bdy.pstride, f, T_.dy_floor, dy) ||
            !floored_bounds(bdv.data, bdv.fstride, bdv.pstride, f, T_.dv_floor, dv))
          return kBadErrorBound;
        double a[kMaxSlots * 3], b[kMaxSlots * 3], tv[kMaxModels * 12];
        uint8_t ball[kMaxSlots];
        cartesian_frame(T_, Y + 27 * f, Vv + 27 * f, ta, tb, dy, dv, a, b, RO + S * f, ball, tv);
        double* out = VO + f * S * 12;
        for (long s = 0; s < S; ++s) {
          double* o = out + 12 * s;
          for (int c = 0; c < 3; ++c) {
            o[c] = a[3 * s + c];
            o[3 + c] = o[6 + c] = o[9 + c] = b[3 * s + c];
          }
        }
        for (int m = 0; m < T_.n_models; ++m) {
          double* o = out + 12 * T_.th_slots[m];
          for (int k = 0; k < 12; ++k) o[k] = tv[12 * m + k];
        }
      }
    }
    return kOk;
  }

  // Views of the single-frame buffers (valid until the next call of single()).
  nb::ndarray<nb::numpy, double, nb::ndim<2>> vertices_buffer(nb::handle self) {
    size_t shape[2] = {verts_.size() / 3, 3};
    return nb::ndarray<nb::numpy, double, nb::ndim<2>>(verts_.data(), 2, shape, self);
  }
  nb::ndarray<nb::numpy, int64_t, nb::ndim<1>> counts_buffer(nb::handle self) {
    size_t shape[1] = {counts_.size()};
    return nb::ndarray<nb::numpy, int64_t, nb::ndim<1>>(counts_.data(), 1, shape, self);
  }
  nb::ndarray<nb::numpy, int64_t, nb::ndim<1>> offsets_buffer(nb::handle self) {
    size_t shape[1] = {offsets_.size()};
    return nb::ndarray<nb::numpy, int64_t, nb::ndim<1>>(offsets_.data(), 1, shape, self);
  }
  nb::ndarray<nb::numpy, double, nb::ndim<1>> radii_buffer(nb::handle self) {
    size_t shape[1] = {radii_.size()};
    return nb::ndarray<nb::numpy, double, nb::ndim<1>>(radii_.data(), 1, shape, self);
  }

  // The volumes of the last single() call as a Python list of SweptVolume objects, built without
  // running the validating constructor (the values come from this kernel on validated input):
  // one read-only (K, 3) array, each volume's vertices a view of it. Any volume whose vertex
  // set has coincident vertices was already merged by pack() as the constructor would.
  nb::list volumes(nb::handle sv_type, nb::handle buffer, nb::list models, nb::list parts, nb::list groups) {
    if (nb::len(models) != static_cast<size_t>(T_.n_keep) || nb::len(parts) != static_cast<size_t>(T_.n_keep) ||
        nb::len(groups) != static_cast<size_t>(T_.n_keep))
      throw std::invalid_argument("CartesianCore.volumes: one model, part and group per kept volume");
    const long K = static_cast<long>(offsets_[T_.n_keep]);
    // a read-only owned copy of the packed vertices (buffer[:K].copy()); volumes hold views of it
    static PyObject* k_copy = PyUnicode_InternFromString("copy");
    static PyObject* k_flags = PyUnicode_InternFromString("flags");
    static PyObject* k_writeable = PyUnicode_InternFromString("writeable");
    nb::object head = nb::steal(PySequence_GetSlice(buffer.ptr(), 0, K));
    if (!head.is_valid()) throw nb::python_error();
    nb::object base = nb::steal(PyObject_CallMethodNoArgs(head.ptr(), k_copy));
    if (!base.is_valid()) throw nb::python_error();
    {
      nb::object flags = nb::steal(PyObject_GetAttr(base.ptr(), k_flags));
      if (!flags.is_valid() || PyObject_SetAttr(flags.ptr(), k_writeable, Py_False)) throw nb::python_error();
    }
    PyTypeObject* tp = reinterpret_cast<PyTypeObject*>(sv_type.ptr());
    static PyObject* k_vertices = PyUnicode_InternFromString("vertices");
    static PyObject* k_radius = PyUnicode_InternFromString("radius");
    static PyObject* k_part = PyUnicode_InternFromString("part");
    static PyObject* k_model = PyUnicode_InternFromString("model");
    static PyObject* k_group = PyUnicode_InternFromString("group");
    static PyObject* k_checked = PyUnicode_InternFromString("_checked");
    PyObject* lst = PyList_New(T_.n_keep);
    if (!lst) throw nb::python_error();
    nb::list out = nb::steal<nb::list>(lst);
    for (int i = 0; i < T_.n_keep; ++i) {
      nb::object view = nb::steal(PySequence_GetSlice(base.ptr(), offsets_[i], offsets_[i + 1]));
      if (!view.is_valid()) throw nb::python_error();
      PyObject* o = tp->tp_alloc(tp, 0);
      if (!o) throw nb::python_error();
      nb::object obj = nb::steal(o);
      // object.__setattr__ semantics (the frozen dataclass's own __setattr__ refuses): the
      // instance keeps Python's shared-key attribute storage
      nb::object r = nb::steal(PyFloat_FromDouble(radii_[i]));
      if (PyObject_GenericSetAttr(o, k_vertices, view.ptr()) || PyObject_GenericSetAttr(o, k_radius, r.ptr()) ||
          PyObject_GenericSetAttr(o, k_part, PyList_GET_ITEM(parts.ptr(), i)) ||
          PyObject_GenericSetAttr(o, k_model, PyList_GET_ITEM(models.ptr(), i)) ||
          PyObject_GenericSetAttr(o, k_group, PyList_GET_ITEM(groups.ptr(), i)) ||
          PyObject_GenericSetAttr(o, k_checked, Py_True))
        throw nb::python_error();
      PyList_SET_ITEM(lst, i, obj.release().ptr());
    }
    return out;
  }

 private:
  // Emits the kept slots into verts_/counts_/offsets_/radii_; returns the vertex count.
  int pack() {
    int K = 0;
    for (int i = 0; i < T_.n_keep; ++i) {
      const int s = T_.keep[i];
      double* o = verts_.data() + 3 * K;
      int k = 0;
      int th = -1;
      for (int m = 0; m < T_.n_models; ++m)
        if (T_.th_slots[m] == s) th = m;
      if (th >= 0) {
        for (int j = 0; j < 12; ++j) o[j] = tv_[12 * th + j];
        k = 4;
        // the reference lets the constructor merge when two vertices are within the tolerance
        double dmin = INFINITY;
        for (int p = 0; p < 4; ++p)
          for (int q = p + 1; q < 4; ++q) {
            const double e0 = o[3 * p] - o[3 * q], e1 = o[3 * p + 1] - o[3 * q + 1], e2 = o[3 * p + 2] - o[3 * q + 2];
            dmin = std::fmin(dmin, e0 * e0 + e1 * e1 + e2 * e2);
          }
        if (dmin <= merge_tol_ * merge_tol_) k = merge_coincident(o, 4, merge_tol_);
      } else {
        for (int c = 0; c < 3; ++c) o[c] = a_[3 * s + c];
        k = 1;
        if (!ball_[s]) {
          for (int c = 0; c < 3; ++c) o[3 + c] = b_[3 * s + c];
          k = 2;
        }
      }
      counts_[i] = k;
      offsets_[i] = K;
      radii_[i] = rad_[s];
      K += k;
    }
    offsets_[T_.n_keep] = K;
    return K;
  }

  CartesianTables T_;
  double merge_tol_ = 1e-9;
  double a_[kMaxSlots * 3]{}, b_[kMaxSlots * 3]{}, rad_[kMaxSlots]{}, tv_[kMaxModels * 12]{};
  uint8_t ball_[kMaxSlots]{};
  std::vector<double> verts_;
  std::vector<int64_t> counts_, offsets_;
  std::vector<double> radii_;
};

// CE/BE terms over n ball pairs (inputs already broadcast and C-contiguous; outputs caller-owned).

// A new read-only numpy array (K, 3) holding a copy of v (the volumes' one vertex array).
nb::object readonly_vertex_array(const std::vector<double>& v) {
  const size_t K = v.size() / 3;
  double* data = new double[std::max<size_t>(3 * K, 3)];
  std::memcpy(data, v.data(), 3 * K * sizeof(double));
  nb::capsule owner(data, [](void* q) noexcept { delete[] static_cast<double*>(q); });
  size_t shape[2] = {K, 3};
  nb::object arr = nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<2>>(data, 2, shape, owner));
  static PyObject* k_flags = PyUnicode_InternFromString("flags");
  static PyObject* k_writeable = PyUnicode_InternFromString("writeable");
  nb::object flags = nb::steal(PyObject_GetAttr(arr.ptr(), k_flags));
  if (!flags.is_valid() || PyObject_SetAttr(flags.ptr(), k_writeable, Py_False)) throw nb::python_error();
  return arr;
}

// n SweptVolume objects (views of one read-only copy of v, offsets (n + 1,), radii (n,)) filled
// in without the validating constructor: the kernels' output is finite, (k, 3), merged.
nb::list kernel_volumes(nb::handle sv_type, const std::vector<double>& v, const long* offs, const double* radii,
                        int n, nb::list parts, nb::handle model, nb::list groups) {
  if (nb::len(parts) != size_t(n) || nb::len(groups) != size_t(n))
    throw std::invalid_argument("volumes: one part and group per volume");
  nb::object base = readonly_vertex_array(v);
  PyTypeObject* tp = reinterpret_cast<PyTypeObject*>(sv_type.ptr());
  static PyObject* k_vertices = PyUnicode_InternFromString("vertices");
  static PyObject* k_radius = PyUnicode_InternFromString("radius");
  static PyObject* k_part = PyUnicode_InternFromString("part");
  static PyObject* k_model = PyUnicode_InternFromString("model");
  static PyObject* k_group = PyUnicode_InternFromString("group");
  static PyObject* k_checked = PyUnicode_InternFromString("_checked");
  PyObject* lst = PyList_New(n);
  if (!lst) throw nb::python_error();
  nb::list out = nb::steal<nb::list>(lst);
  for (int i = 0; i < n; ++i) {
    nb::object view = nb::steal(PySequence_GetSlice(base.ptr(), offs[i], offs[i + 1]));
    if (!view.is_valid()) throw nb::python_error();
    PyObject* o = tp->tp_alloc(tp, 0);
    if (!o) throw nb::python_error();
    nb::object obj = nb::steal(o);
    nb::object r = nb::steal(PyFloat_FromDouble(radii[i]));
    if (PyObject_GenericSetAttr(o, k_vertices, view.ptr()) || PyObject_GenericSetAttr(o, k_radius, r.ptr()) ||
        PyObject_GenericSetAttr(o, k_part, PyList_GET_ITEM(parts.ptr(), i)) ||
        PyObject_GenericSetAttr(o, k_model, model.ptr()) ||
        PyObject_GenericSetAttr(o, k_group, PyList_GET_ITEM(groups.ptr(), i)) ||
        PyObject_GenericSetAttr(o, k_checked, Py_True))
      throw nb::python_error();
    PyList_SET_ITEM(lst, i, obj.release().ptr());
  }
  return out;
}

// The estimate's p, pdot (12,), position/velocity error bounds (9,) and, with vel, its
// point_velocities (9, 3); false when an attribute is not such a float64 buffer / scalar.
bool read_estimate(nb::handle e, double* P, double* PD, double* DY, double* DV, double* VEL) {
  static PyObject* k_p = PyUnicode_InternFromString("p");
  static PyObject* k_pd = PyUnicode_InternFromString("pdot");
  static PyObject* k_dy = PyUnicode_InternFromString("position_error_bound");
  static PyObject* k_dv = PyUnicode_InternFromString("velocity_error_bound");
  static PyObject* k_vel = PyUnicode_InternFromString("point_velocities");
  nb::object p = nb::steal(PyObject_GetAttr(e.ptr(), k_p));
  nb::object pd = nb::steal(PyObject_GetAttr(e.ptr(), k_pd));
  nb::object dy = nb::steal(PyObject_GetAttr(e.ptr(), k_dy));
  nb::object dv = nb::steal(PyObject_GetAttr(e.ptr(), k_dv));
  nb::object vl = VEL ? nb::steal(PyObject_GetAttr(e.ptr(), k_vel)) : nb::none();
  if (!p.is_valid() || !pd.is_valid() || !dy.is_valid() || !dv.is_valid() || !vl.is_valid()) {
    PyErr_Clear();
    return false;
  }
  long sy = 0, sv = 0;
  if (read_doubles(p.ptr(), P, kDof, 0, 0) != kDof || read_doubles(pd.ptr(), PD, kDof, 0, 0) != kDof ||
      (sy = read_bound(dy.ptr(), DY)) == 0 || (sv = read_bound(dv.ptr(), DV)) == 0)
    return false;
  if (VEL && read_doubles(vl.ptr(), VEL, 27, 9, 3) != 27) return false;
  if (sy == 1)
    for (int i = 1; i < kPoints; ++i) DY[i] = DY[0];
  if (sv == 1)
    for (int i = 1; i < kPoints; ++i) DV[i] = DV[0];
  return true;
}

RagagliaConfig hull_config(double qhull_slack, double jitter_slack, const std::vector<double>& jitter, bool own_hull) {
  if (jitter.size() % 3 != 0) throw std::invalid_argument("jitter (n, 3)");
  RagagliaConfig c{};
  c.qhull_slack = qhull_slack;
  c.jitter_slack = jitter_slack;
  c.jitter = jitter;
  c.own_hull = own_hull;
  c.dedup_hull = true;
  return c;
}

// JointSpaceCore: the compiled JointSpacePredictor.predict (src/human/joint_space.hpp).
class JointSpaceCore {
 public:
  JointSpaceCore(const std::vector<double>& joints, const std::vector<double>& scalars, int hull_threshold,
                 double qhull_slack, double jitter_slack, const std::vector<double>& jitter, bool own_hull)
      : K_(hull_config(qhull_slack, jitter_slack, jitter, own_hull), make_js(joints, scalars, hull_threshold)) {}

  int predict(nb::handle e, In d, double ta, double tb) {
    if (d.size() != 6) return kRagUnsupported;
    double P[kDof], PD[kDof], DY[kPoints], DV[kPoints], VEL[27];
    if (!read_estimate(e, P, PD, DY, DV, VEL)) return kRagUnsupported;
    return K_.predict_js(P, PD, d.data(), VEL, DY, ta, tb);
  }
  int n_parts() const { return K_.n_parts(); }
  std::vector<long> hull_stats() const { return std::vector<long>(K_.hull_stats(), K_.hull_stats() + 15); }
  nb::list volumes(nb::handle sv_type, nb::list parts, nb::handle model, nb::list groups) {
    return kernel_volumes(sv_type, K_.verts(), K_.js_offsets(), K_.js_radii(), K_.n_out(), parts, model, groups);
  }

 private:
  static JointSpaceConfig make_js(const std::vector<double>& joints, const std::vector<double>& sc, int hthr) {
    if (joints.size() != 24 || sc.size() != 15)
      throw std::invalid_argument("JointSpaceCore: joints (6, 4), scalars (15,)");
    JointSpaceConfig c;
    for (int j = 0; j < 4; ++j) {
      c.pos_min[j] = joints[j];
      c.pos_max[j] = joints[4 + j];
      c.vel_min[j] = joints[8 + j];
      c.vel_max[j] = joints[12 + j];
      c.acc_min[j] = joints[16 + j];
      c.acc_max[j] = joints[20 + j];
    }
    double* dst[15] = {&c.dq, &c.dv, &c.shoulder_dy, &c.shoulder_dv, &c.frame_angle, &c.frame_rate,
                       &c.shoulder_acc_max, &c.frame_angular_acc_max, &c.arm_radius, &c.hand_radius,
                       &c.head_radius, &c.thorax_radius, &c.max_arc, &c.sagitta_tol, &c.sagitta_rel};
    for (int k = 0; k < 15; ++k) *dst[k] = sc[k];
    c.hull_threshold = hthr;
    return c;
  }
  JointSpaceKernel K_;
};

// RagagliaCore: the compiled RagagliaPredictor.predict (src/human/ragaglia.hpp) of one
// RagagliaParams. Status codes, no exceptions, for bad input: the Python layer then runs the
// reference, which raises the package's errors with their messages.
class RagagliaCore {
 public:
  RagagliaCore(const std::vector<double>& limits, const std::vector<int>& periodic, bool coupled_shoulder,
               const std::vector<double>& radius, double max_arc, bool velocity_only, int hull_threshold,
               int tail_hull_threshold, int output_hull_threshold, double sagitta_tol, double base_capsule_tol,
               double qhull_slack, double jitter_slack, const std::vector<double>& jitter, bool own_hull)
      : K_(make_config(limits, periodic, coupled_shoulder, radius, max_arc, velocity_only, hull_threshold,
                       tail_hull_threshold, output_hull_threshold, sagitta_tol, base_capsule_tol, qhull_slack,
                       jitter_slack, jitter, own_hull)) {}

  // One prediction from a HumanEstimate (attributes p, pdot, position_error_bound,
  // velocity_error_bound) and the dimensions vector d (6,); returns 0 or a status.
  int predict(nb::handle e, In d, double ta, double tb) {
    if (d.size() != 6) return kRagUnsupported;
    double P[kDof], PD[kDof], DY[kPoints], DV[kPoints];
    if (!read_estimate(e, P, PD, DY, DV, nullptr)) return kRagUnsupported;
    return K_.predict(P, PD, d.data(), DY, DV, ta, tb);
  }

  // The raw kernel call (tests, benchmarks): p, pd (12,), d (6,), err, verr (9,).
  int predict_arrays(In p, In pd, In d, In err, In verr, double ta, double tb) {
    if (p.size() != kDof || pd.size() != kDof || d.size() != 6 || err.size() != kPoints || verr.size() != kPoints)
      return kRagUnsupported;
    return K_.predict(p.data(), pd.data(), d.data(), err.data(), verr.data(), ta, tb);
  }

  // The last prediction as flat arrays: vertices (K, 3) (a new read-only array), offsets (7,), radii (6,).
  nb::tuple arrays() {
    nb::object v = vertex_array();
    const long* o = K_.offsets();
    nb::list offs, rad;
    for (int k = 0; k <= RagagliaKernel::kParts; ++k) offs.append(o[k]);
    for (int k = 0; k < RagagliaKernel::kParts; ++k) rad.append(K_.radii()[k]);
    return nb::make_tuple(v, offs, rad);
  }

  // The last prediction as six SweptVolume objects (views of one read-only vertex array).
  nb::list volumes(nb::handle sv_type, nb::list parts, nb::handle model, nb::list groups) {
    return kernel_volumes(sv_type, K_.verts(), K_.offsets(), K_.radii(), RagagliaKernel::kParts, parts, model, groups);
  }

  std::vector<long> hull_stats() const { return std::vector<long>(K_.hull_stats(), K_.hull_stats() + 15); }

  std::vector<double> joint_intervals(In p, In pd, double ta, double tb) {
    if (p.size() != kDof || pd.size() != kDof) throw std::invalid_argument("joint_intervals: p, pd (12,)");
    std::vector<double> out(2 * kDof);
    K_.joint_intervals(p.data(), pd.data(), ta, tb, out.data(), out.data() + kDof);
    return out;
  }

 private:
  static RagagliaConfig make_config(const std::vector<double>& limits, const std::vector<int>& periodic,
                                    bool coupled_shoulder, const std::vector<double>& radius, double max_arc,
                                    bool velocity_only, int hull_threshold, int tail_hull_threshold,
                                    int output_hull_threshold, double sagitta_tol, double base_capsule_tol,
                                    double qhull_slack, double jitter_slack, const std::vector<double>& jitter,
                                    bool own_hull) {
    if (limits.size() != 6 * kDof || periodic.size() != kDof || radius.size() != 6 || jitter.size() % 3 != 0)
      throw std::invalid_argument("RagagliaCore: limits (6, 12), periodic (12,), radius (6,), jitter (n, 3)");
    RagagliaConfig c;
    for (int j = 0; j < kDof; ++j) {
      c.pos_min[j] = limits[j];
      c.pos_max[j] = limits[kDof + j];
      c.vel_min[j] = limits[2 * kDof + j];
      c.vel_max[j] = limits[3 * kDof + j];
      c.acc_min[j] = limits[4 * kDof + j];
      c.acc_max[j] = limits[5 * kDof + j];
      c.periodic[j] = periodic[j] != 0;
    }
    c.coupled_shoulder = coupled_shoulder;
    for (int k = 0; k < 6; ++k) c.radius[k] = radius[k];
    c.max_arc = max_arc;
    c.velocity_only = velocity_only;
    c.hull_threshold = hull_threshold;
    c.tail_hull_threshold = tail_hull_threshold;
    c.output_hull_threshold = output_hull_threshold;
    c.sagitta_tol = sagitta_tol;
    c.base_capsule_tol = base_capsule_tol;
    c.qhull_slack = qhull_slack;
    c.jitter_slack = jitter_slack;
    c.jitter = jitter;
    c.own_hull = own_hull;
    return c;
  }

  nb::object vertex_array() { return readonly_vertex_array(K_.verts()); }

  RagagliaKernel K_;
};

void ce_be_terms_py(In p1, In r1, In p2, In r2, Out p_i, Out p_k, Out r_i, Out r_j, Out alpha) {
  const size_t n = r1.size();
  if (r2.size() != n || p1.size() != 3 * n || p2.size() != 3 * n || p_i.size() != 3 * n || p_k.size() != 3 * n ||
      r_i.size() != n || r_j.size() != n || alpha.size() != n)
    throw std::invalid_argument("ce_be_terms: arrays of n balls (n, 3) / (n,) expected");
  safe_traj::human::ce_be_terms(static_cast<long>(n), p1.data(), r1.data(), p2.data(), r2.data(), p_i.data(),
                                p_k.data(), r_i.data(), r_j.data(), alpha.data());
}

// ---- human model (batched over N configurations; inputs validated by the Python layer) ----
long configs(const In& d, const In& q) {
  if (d.size() != 6 || q.size() % kDof != 0) throw std::invalid_argument("human model: d (6,), q (N, 12) expected");
  return static_cast<long>(q.size() / kDof);
}

void human_frames_py(In d, In q, Out pts, Out axes, Out orig, Out RT) {
  const long n = configs(d, q);
  if (pts.size() != size_t(n * 27) || axes.size() != size_t(n * 36) || orig.size() != size_t(n * 36) ||
      RT.size() != size_t(n * 9))
    throw std::invalid_argument("human_frames: output sizes");
  for (long k = 0; k < n; ++k)
    safe_traj::human::human_frames(d.data(), q.data() + kDof * k, pts.data() + 27 * k, axes.data() + 36 * k,
                                   orig.data() + 36 * k, RT.data() + 9 * k);
}

void human_jacobians_py(In d, In q, Out pts, Out J) {
  const long n = configs(d, q);
  if (pts.size() != size_t(n * 27) || J.size() != size_t(n * 27 * kDof))
    throw std::invalid_argument("human_jacobians: output sizes");
  double axes[36], orig[36], RT[9];
  for (long k = 0; k < n; ++k) {
    double* P = pts.data() + 27 * k;
    safe_traj::human::human_frames(d.data(), q.data() + kDof * k, P, axes, orig, RT);
    safe_traj::human::human_jacobians(P, axes, orig, J.data() + 27 * kDof * k);
  }
}

void human_jacobians_from_frames_py(In pts, In axes, In orig, Out J) {
  const size_t n = pts.size() / 27;
  if (pts.size() != n * 27 || axes.size() != n * 36 || orig.size() != n * 36 || J.size() != n * 27 * kDof)
    throw std::invalid_argument("human_jacobians_from_frames: sizes");
  for (size_t k = 0; k < n; ++k)
    safe_traj::human::human_jacobians(pts.data() + 27 * k, axes.data() + 36 * k, orig.data() + 36 * k,
                                      J.data() + 27 * kDof * k);
}

void human_point_kinematics_py(In d, In q, In qd, In qdd, Out pos, Out vel, Out acc) {
  const long n = configs(d, q);
  if (qd.size() != q.size() || qdd.size() != q.size() || pos.size() != size_t(n * 27) ||
      vel.size() != size_t(n * 27) || acc.size() != size_t(n * 27))
    throw std::invalid_argument("human_point_kinematics: sizes");
  for (long k = 0; k < n; ++k)
    safe_traj::human::human_point_kinematics(d.data(), q.data() + kDof * k, qd.data() + kDof * k,
                                             qdd.data() + kDof * k, pos.data() + 27 * k, vel.data() + 27 * k,
                                             acc.data() + 27 * k);
}

int human_ik_py(In P, double chart_lo, Out q, Out dims) {
  if (P.size() != 27 || q.size() != 12 || dims.size() != 6) return 1;
  return safe_traj::human::human_ik(P.data(), chart_lo, q.data(), dims.data());
}

// J may be an empty array (not wanted) or (18, 27); C is (18, 18).
int human_ik_noise_covariance_py(In P, double chart_lo, double eps, double sigma, Out C, Out J) {
  if (P.size() != 27 || C.size() != size_t(kIkOut * kIkOut) || (J.size() != 0 && J.size() != size_t(kIkOut * 27)))
    return 1;
  return safe_traj::human::human_ik_noise_covariance(P.data(), chart_lo, eps, sigma, C.data(),
                                                     J.size() ? J.data() : nullptr);
}

// ---- Kalman filter (in place on a TrackData's arrays) ----
using Bools = nb::ndarray<const bool, nb::c_contig, nb::device::cpu>;
using I64 = nb::ndarray<int64_t, nb::c_contig, nb::device::cpu>;

void kalman_predict_py(Out S, Out P, In FT, In FFT, In G, bool check_coast, double t_old, In channel_last_valid,
                       double coast_after, double decay) {
  using safe_traj::human::kCh;
  if (S.size() != kCh * 4 || P.size() != kCh * 16 || FT.size() != 16 || FFT.size() != 256 || G.size() != kCh * 16 ||
      channel_last_valid.size() != kCh)
    throw std::invalid_argument("kalman_predict: S (18, 4), P (18, 4, 4), FT (4, 4), FFT (16, 16), G (18, 16)");
  safe_traj::human::kalman_predict(S.data(), P.data(), FT.data(), FFT.data(), G.data(), check_coast, t_old,
                                   channel_last_valid.data(), coast_after, decay);
}

long kalman_update_py(Out S, Out P, In z, Bools z_valid, In z_t, I64 z_reuse, Out channel_last_valid, In sigma_z2,
                      In angular_f, double t, bool once, double max_age) {
  using safe_traj::human::kCh;
  const size_t n = z_t.size();
  if (S.size() != kCh * 4 || P.size() != kCh * 16 || z.size() != n * kCh || z_valid.size() != n * kCh ||
      z_reuse.size() != n || channel_last_valid.size() != kCh || sigma_z2.size() != kCh || angular_f.size() != kCh)
    throw std::invalid_argument("kalman_update: array sizes");
  static_assert(sizeof(bool) == 1, "bool arrays are bytes");
  return safe_traj::human::kalman_update(S.data(), P.data(), static_cast<long>(n), z.data(),
                                         reinterpret_cast<const uint8_t*>(z_valid.data()), z_t.data(), z_reuse.data(),
                                         channel_last_valid.data(), sigma_z2.data(), angular_f.data(), t, once,
                                         max_age);
}


// ---- fusion tick (src/human/fusion.hpp): FusionModelCore (constants of one FusionModel) and
// FusionTrackCore (one TrackData's arrays, held by reference; no copy, no allocation per tick) ----
using U8 = nb::ndarray<uint8_t, nb::c_contig, nb::device::cpu>;

class FusionModelCore {
 public:
  // vec: named constant arrays (see safe_traj/human/fusion/fusion_compiled.py _model_core)
  FusionModelCore(int n_sensors, int m, const std::vector<double>& sc, const std::vector<double>& FT,
                  const std::vector<double>& FFT, const std::vector<double>& G, const std::vector<double>& q_design,
                  const std::vector<double>& ch, const std::vector<double>& pts, const std::vector<double>& sat,
                  const std::vector<double>& margin, const std::vector<double>& dirs, bool theta_periodic,
                  bool coupled, bool once) {
    auto need = [](const std::vector<double>& v, size_t n, const char* what) {
      if (v.size() != n) throw std::invalid_argument(std::string("FusionModelCore: bad size of ") + what);
    };
    need(sc, 14, "scalars");
    need(FT, 16, "FT");
    need(FFT, 256, "FFT");
    need(G, kFCh * 16, "G");
    need(q_design, kDof, "q_design");
    need(ch, 4 * kFCh, "channel arrays");
    need(pts, 7 * kNPts, "point arrays");
    need(sat, 6 * kDof + 12 + 8, "saturation arrays");
    need(margin, 2 * 3 * kFCh, "margin boxes");
    if (dirs.size() % 3 != 0 || dirs.empty()) throw std::invalid_argument("FusionModelCore: dirs (n, 3)");
    if (n_sensors < 1 || m < 16) throw std::invalid_argument("FusionModelCore: n_sensors >= 1, m >= 16");
    FusionConsts& c = c_;
    c.n_sensors = n_sensors;
    c.m = m;
    double* dst[14] = {&c.dt, &c.sd_dim2, &c.coast_after, &c.coast_tau, &c.max_age, &c.theta_rate_bound,
                       &c.k_sigma, &c.inflation, &c.vel_model_error, &c.shrink_p, &c.shrink_v, &c.shrink_time,
                       &c.dirs_factor, &c.jdot_step};
    for (int k = 0; k < 14; ++k) *dst[k] = sc[k];
    std::copy(FT.begin(), FT.end(), c.FT);
    std::copy(FFT.begin(), FFT.end(), c.FFT);
    std::copy(G.begin(), G.end(), c.G);
    std::copy(q_design.begin(), q_design.end(), c.q_design);
    for (int k = 0; k < kFCh; ++k) {
      c.sigma_z2[k] = ch[k];
      c.angular_f[k] = ch[kFCh + k];
      c.vel_bound[k] = ch[2 * kFCh + k];
      c.acc_bound[k] = ch[3 * kFCh + k];
    }
    for (int k = 0; k < kNPts; ++k) c.model_error[k] = pts[k];
    for (int k = 0; k < 6 * kNPts; ++k) c.length_dep[k] = pts[kNPts + k];
    double* sd[6] = {c.plo, c.phi, c.vlo, c.vhi, c.alo, c.ahi};
    for (int a = 0; a < 6; ++a)
      for (int k = 0; k < kDof; ++k) sd[a][k] = sat[a * kDof + k];
    for (int k = 0; k < 6; ++k) {
      c.len_min[k] = sat[6 * kDof + k];
      c.len_max[k] = sat[6 * kDof + 6 + k];
    }
    for (int k = 0; k < 4; ++k) {
      c.walk_vel[k] = sat[6 * kDof + 12 + k];
      c.walk_acc[k] = sat[6 * kDof + 16 + k];
    }
    for (int k = 0; k < 3 * kFCh; ++k) {
      c.mlo[k] = margin[k];
      c.mhi[k] = margin[3 * kFCh + k];
    }
    const size_t nd = dirs.size() / 3;
    c.ux.resize(nd);
    c.uy.resize(nd);
    c.uz.resize(nd);
    for (size_t k = 0; k < nd; ++k) {
      c.ux[k] = dirs[3 * k];
      c.uy[k] = dirs[3 * k + 1];
      c.uz[k] = dirs[3 * k + 2];
    }
    c.theta_periodic = theta_periodic;
    c.coupled = coupled;
    c.once = once;
  }
  const FusionConsts& consts() const { return c_; }

 private:
  FusionConsts c_;
};

constexpr int kEstOut = 3 * kDof + 3 * 27 + 2 * kNPts + 2 * kDof + kDof * kDof;  // p v a, pos vel acc, dy dv, hist bp sd, p_cov

class FusionTrackCore {
 public:
  FusionTrackCore(const FusionModelCore& mc, Out S, Out P, Out Pn, Out Nf, Out Zc, Out ZG, Out z, U8 z_valid, Out z_t,
                  I64 z_reuse, Out z_R, Out clv, Out input_scale, Out bound_p, Out bound_v, Out sc, Out bias)
      : K_(mc.consts()), S_(S), P_(P), Pn_(Pn), Nf_(Nf), Zc_(Zc), ZG_(ZG), z_(z), zv_(z_valid), zt_(z_t),
        zr_(z_reuse), zR_(z_R), clv_(clv), is_(input_scale), bp_(bound_p), bv_(bound_v), sc_(sc), bias_(bias) {
    const FusionConsts& c = mc.consts();
    const size_t ns = static_cast<size_t>(c.n_sensors);
    if (S.size() != kFCh * 4 || P.size() != kFCh * 16 || Pn.size() != kFCh * 16 || Nf.size() != kFN * kFN ||
        Zc.size() != kFCh * 2 || ZG.size() != size_t(kFCh * 2 * c.m) || z.size() != ns * kFCh ||
        z_valid.size() != ns * kFCh || z_t.size() != ns || z_reuse.size() != ns || z_R.size() != ns * kFCh * kFCh ||
        clv.size() != kFCh || input_scale.size() != kFCh || bound_p.size() != kNPts || bound_v.size() != kNPts ||
        sc.size() != kScN || bias.size() != ns * 27)
      throw std::invalid_argument("FusionTrackCore: TrackData array sizes do not match the FusionModelCore");
    std::memset(out_, 0, sizeof out_);
  }

  // The filter part of one control tick of one track (tracker.step): the a-priori step only when
  // t > data.t, the update at max(t, data.t), the saturation if asked. Returns (used,
  // n_saturated, update time).
  nb::tuple advance(double t, bool do_saturate) {
    TrackView v = view();
    if (t > v.sc[kScT]) K_.predict(v, t);
    const double tu = t > v.sc[kScT] ? t : v.sc[kScT];
    const long used = K_.update(v, tu);
    const long nsat = do_saturate ? K_.saturate(v) : 0;
    return nb::make_tuple(used, nsat, tu);
  }
  // advance() and output() in one call when the estimated lengths are within tol of vec (the
  // ModelCache's vector, dims its model's dimensions): (used, n_saturated, update time, status),
  // status 0 / 1 as output(), 3 when the lengths moved (no output: the caller rebuilds its model
  // and calls output()).
  nb::tuple tick(double t, bool do_saturate, In vec, double tol, In dims, long ready_mask) {
    if (vec.size() != 6 || dims.size() != 6) throw std::invalid_argument("FusionTrackCore.tick: vec, dims (6,)");
    TrackView v = view();
    if (t > v.sc[kScT]) K_.predict(v, t);
    const double tu = t > v.sc[kScT] ? t : v.sc[kScT];
    const long used = K_.update(v, tu);
    const long nsat = do_saturate ? K_.saturate(v) : 0;
    if (lengths_moved(vec, tol)) return nb::make_tuple(used, nsat, tu, 3);
    double mis[kNPts];
    mismatch(ready_mask, mis);
    EstimateOut o;
    const int st = K_.estimate(v, t, dims.data(), mis, o);
    pack(o);
    return nb::make_tuple(used, nsat, tu, st);
  }
  // The output of the tick into out_buffer() (bounds.make_estimate with the mismatch of the
  // sensors in ready_mask, Track.mismatch). Returns 0, or 1 when a value is not finite.
  int output(double t, In dims, long ready_mask) {
    if (dims.size() != 6) throw std::invalid_argument("FusionTrackCore.output: dims (6,)");
    TrackView v = view();
    double mis[kNPts];
    mismatch(ready_mask, mis);
    EstimateOut o;
    const int st = K_.estimate(v, t, dims.data(), mis, o);
    pack(o);
    return st;
  }
  int predict(double t) {
    TrackView v = view();
    return K_.predict(v, t);
  }
  long update(double t) {
    TrackView v = view();
    return K_.update(v, t);
  }
  long saturate() {
    TrackView v = view();
    return K_.saturate(v);
  }
  int estimate(double t, In dims, nb::object mismatch) {
    if (dims.size() != 6) throw std::invalid_argument("FusionTrackCore.estimate: dims (6,)");
    TrackView v = view();
    double mis[kNPts];
    const double* mp = nullptr;
    if (!mismatch.is_none()) {
      In m = nb::cast<In>(mismatch);
      if (m.size() != kNPts) throw std::invalid_argument("FusionTrackCore.estimate: mismatch (9,)");
      std::copy(m.data(), m.data() + kNPts, mis);
      mp = mis;
    }
    EstimateOut o;
    const int st = K_.estimate(v, t, dims.data(), mp, o);
    pack(o);
    return st;
  }
  // The outlier gates of one frame of sensor sid (FusionKernel::gate) into gate_buffer():
  // pred (27), J2 (108), inside (9, 1.0 / 0.0). Returns 0, or 1 (singular system).
  int gate(double dtc, In dims, In meas, int sid, In iso, In prev, In gap, double noise_var, double acc_max,
           double thr) {
    if (dims.size() != 6 || meas.size() != 27 || iso.size() != kNPts || prev.size() != 27 || gap.size() != kNPts ||
        sid < 0 || sid >= K_.consts().n_sensors)
      throw std::invalid_argument("FusionTrackCore.gate: dims (6,), meas (9, 3), iso (9,), prev (9, 3), gap (9,)");
    return K_.gate(S_.data(), P_.data(), dtc, dims.data(), meas.data(), bias_.data() + 27 * sid, iso.data(),
                   prev.data(), gap.data(), noise_var, acc_max, thr, gate_, gate_ + 27, gate_ + 27 + 108);
  }
  nb::ndarray<nb::numpy, double> gate_buffer(nb::handle self) {
    size_t shape[1] = {27 + 108 + kNPts};
    return nb::ndarray<nb::numpy, double>(gate_, 1, shape, self);
  }
  // bounds.ModelCache.get's test: every estimated length finite and one farther than tol from vec.
  bool lengths_moved(In vec, double tol) {
    if (vec.size() != 6) throw std::invalid_argument("lengths_moved: vec (6,)");
    bool finite = true;
    double mx = 0.0;
    for (int l = 0; l < 6; ++l) {
      const double x = S_.data()[4 * (kDof + l)];
      finite &= std::isfinite(x);
      mx = nan_max(mx, std::fabs(x - vec.data()[l]));
    }
    return finite && mx > tol;
  }
  void deterministic_bounds(Out bp, Out bv) {
    if (bp.size() != kFCh || bv.size() != kFCh) throw std::invalid_argument("deterministic_bounds: (18,) each");
    TrackView v = view();
    K_.deterministic_bounds(v, bp.data(), bv.data());
  }
  double zonotope_norm_bound(In G) {
    if (G.size() % 3 != 0) throw std::invalid_argument("zonotope_norm_bound: G (n, 3)");
    return K_.zonotope_norm_bound(G.data(), static_cast<int>(G.size() / 3));
  }
  long saturate_state(Out S) {
    if (S.size() != kFCh * 4) throw std::invalid_argument("saturate_state: S (18, 4)");
    return K_.saturate_state(S.data());
  }
  nb::ndarray<nb::numpy, double> out_buffer(nb::handle self) {
    size_t shape[1] = {kEstOut};
    return nb::ndarray<nb::numpy, double>(out_, 1, shape, self);
  }

 private:
  TrackView view() {
    return TrackView{S_.data(),  P_.data(),  Pn_.data(),  Nf_.data(),  Zc_.data(),
                     ZG_.data(), z_.data(),  zv_.data(),  zt_.data(),  zr_.data(),
                     zR_.data(), clv_.data(), is_.data(), bp_.data(), bv_.data(), sc_.data()};
  }
  void mismatch(long mask, double* mis) const {
    for (int i = 0; i < kNPts; ++i) mis[i] = 0.0;
    const double* b = bias_.data();
    bool first = true;
    for (int s = 0; s < K_.consts().n_sensors; ++s) {
      if (!((mask >> s) & 1L)) continue;
      for (int i = 0; i < kNPts; ++i) {
        const double* x = b + 27 * s + 3 * i;
        const double n = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        mis[i] = first ? n : nan_max(mis[i], n);
      }
      first = false;
    }
  }
  void pack(const EstimateOut& o) {
    double* w = out_;
    auto put = [&w](const double* x, int n) {
      std::memcpy(w, x, sizeof(double) * n);
      w += n;
    };
    put(o.p, kDof);
    put(o.v, kDof);
    put(o.a, kDof);
    put(o.pos, 27);
    put(o.vel, 27);
    put(o.acc, 27);
    put(o.dy, kNPts);
    put(o.dv, kNPts);
    put(o.hist_bp, kDof);
    put(o.hist_sd, kDof);
    put(o.p_cov, kDof * kDof);
  }

  FusionKernel K_;
  Out S_, P_, Pn_, Nf_, Zc_, ZG_, z_;
  U8 zv_;
  Out zt_;
  I64 zr_;
  Out zR_, clv_, is_, bp_, bv_, sc_, bias_;
  double out_[kEstOut];
  double gate_[27 + 108 + kNPts] = {};
};
}  // namespace

void bind_human(nb::module_& m) {
  m.def("human_ik", &human_ik_py, nb::arg("points"), nb::arg("alpha1_chart_lo"), nb::arg("q"), nb::arg("dims"),
        "Closed-form human IK into q (12,), dims (6,); returns 0 or a status (see human_model.hpp).");
  m.def("human_ik_noise_covariance", &human_ik_noise_covariance_py, nb::arg("points"), nb::arg("alpha1_chart_lo"),
        nb::arg("eps"), nb::arg("sigma"), nb::arg("C"), nb::arg("J"),
        "sigma^2 J J^T (18, 18) of the forward-difference IK Jacobian J (18, 27) into C (and J unless empty); "
        "returns 0 or a status (see human_model.hpp).");
  m.def("kalman_predict", &kalman_predict_py, nb::arg("S"), nb::arg("P"), nb::arg("FT"), nb::arg("FFT"), nb::arg("G"),
        nb::arg("check_coast"), nb::arg("t_old"), nb::arg("channel_last_valid"), nb::arg("coast_after"),
        nb::arg("decay"), "Ragaglia et al. eqs. (48-49) in place on a TrackData's S and P.");
  m.def("kalman_update", &kalman_update_py, nb::arg("S"), nb::arg("P"), nb::arg("z"), nb::arg("z_valid"),
        nb::arg("z_t"), nb::arg("z_reuse"), nb::arg("channel_last_valid"), nb::arg("sigma_z2"), nb::arg("angular_f"),
        nb::arg("t"), nb::arg("once"), nb::arg("max_age"),
        "Ragaglia et al. eqs. (52-58) in place; returns the number of measurements used.");
  m.def("human_frames", &human_frames_py, nb::arg("d"), nb::arg("q"), nb::arg("points"), nb::arg("axes"),
        nb::arg("origins"), nb::arg("R_torso"), "HumanModel.frames for q (N, 12) into the given arrays.");
  m.def("human_jacobians", &human_jacobians_py, nb::arg("d"), nb::arg("q"), nb::arg("points"), nb::arg("J"),
        "Skeleton points (N, 9, 3) and point Jacobians (N, 9, 3, 12) into the given arrays.");
  m.def("human_jacobians_from_frames", &human_jacobians_from_frames_py, nb::arg("points"), nb::arg("axes"),
        nb::arg("origins"), nb::arg("J"), "Point Jacobians (N, 9, 3, 12) from a JointFrames batch's arrays.");
  m.def("human_point_kinematics", &human_point_kinematics_py, nb::arg("d"), nb::arg("q"), nb::arg("qd"),
        nb::arg("qdd"), nb::arg("pos"), nb::arg("vel"), nb::arg("acc"),
        "HumanModel.point_kinematics (positions, J qd, J qdd + Jdot qd) into the given arrays.");
  m.def("ce_be_terms", &ce_be_terms_py, nb::arg("p1"), nb::arg("r1"), nb::arg("p2"), nb::arg("r2"), nb::arg("p_i"),
        nb::arg("p_k"), nb::arg("r_i"), nb::arg("r_j"), nb::arg("alpha"),
        "Pereira & Althoff CE/BE terms for n ball pairs into the given output arrays.");
  nb::class_<CartesianCore>(m, "CartesianCore",
                            "Compiled Cartesian occupancy (Pereira & Althoff Γ_ACC/Γ_VEL/Γ_POS) of one "
                            "CartesianPredictor; built by safe_traj.human.occupancy.cartesian.")
      .def(nb::init<const std::vector<int>&, const std::vector<int>&, const std::vector<double>&,
                    const std::vector<double>&, const std::vector<int>&, const std::vector<int>&,
                    const std::vector<double>&, const std::vector<int>&, const std::vector<int>&, double, double,
                    double, const std::vector<int>&, const std::vector<int>&, const std::vector<int>&,
                    const std::vector<double>&, const std::vector<double>&, const std::vector<double>&,
                    const std::vector<double>&, const std::vector<int>&, double>(),
           nb::arg("sets"), nb::arg("models"), nb::arg("v_max"), nb::arg("a_half"), nb::arg("gp"), nb::arg("gd"),
           nb::arg("thick"), nb::arg("th_slots"), nb::arg("th_idx"), nb::arg("thorax_radius"), nb::arg("dy_floor"),
           nb::arg("dv_floor"), nb::arg("pos_slots"), nb::arg("pos_sh_slots"), nb::arg("pos_len_slots"),
           nb::arg("len_map"), nb::arg("err_map"), nb::arg("pos_thick"), nb::arg("pos_vsh"), nb::arg("keep"),
           nb::arg("merge_tol"))
      .def_prop_ro("n_slots", &CartesianCore::n_slots)
      .def_prop_ro("n_keep", &CartesianCore::n_keep)
      .def("single", &CartesianCore::single, nb::arg("points"), nb::arg("velocities"), nb::arg("t_a"),
           nb::arg("t_b"), nb::arg("dy").none(), nb::arg("dv").none(),
           "One frame into the owned buffers; returns the vertex count, or -status on bad input.")
      .def("single_estimate", &CartesianCore::single_estimate, nb::arg("estimate"), nb::arg("t_a"), nb::arg("t_b"),
           "single() on a HumanEstimate's points, point_velocities and error bounds.")
      .def("batched", &CartesianCore::batched, nb::arg("points"), nb::arg("velocities"), nb::arg("t_a"),
           nb::arg("t_b"), nb::arg("dy").none(), nb::arg("dv").none(), nb::arg("verts_out"), nb::arg("rad_out"),
           "Frames (N, 9, 3) into verts_out (N, S, 4, 3), rad_out (N, S); returns 0 or the status.")
      .def("vertices_buffer", [](nb::handle self) { return nb::cast<CartesianCore&>(self).vertices_buffer(self); },
           nb::rv_policy::reference_internal)
      .def("counts_buffer", [](nb::handle self) { return nb::cast<CartesianCore&>(self).counts_buffer(self); },
           nb::rv_policy::reference_internal)
      .def("offsets_buffer", [](nb::handle self) { return nb::cast<CartesianCore&>(self).offsets_buffer(self); },
           nb::rv_policy::reference_internal)
      .def("radii_buffer", [](nb::handle self) { return nb::cast<CartesianCore&>(self).radii_buffer(self); },
           nb::rv_policy::reference_internal)
      .def("volumes", &CartesianCore::volumes, nb::arg("sv_type"), nb::arg("buffer"), nb::arg("models"), nb::arg("parts"),
           nb::arg("groups"),
           "The last single() call's volumes as SweptVolume objects (one read-only vertex array, views).");
  nb::class_<RagagliaCore>(m, "RagagliaCore",
                           "Compiled Ragaglia et al. swept volumes (Algorithms 1-2) of one RagagliaParams; "
                           "built by safe_traj.human.occupancy.ragaglia.")
      .def(nb::init<const std::vector<double>&, const std::vector<int>&, bool, const std::vector<double>&, double,
                    bool, int, int, int, double, double, double, double, const std::vector<double>&, bool>(),
           nb::arg("limits"), nb::arg("periodic"), nb::arg("coupled_shoulder"), nb::arg("radius"), nb::arg("max_arc"),
           nb::arg("velocity_only"), nb::arg("hull_threshold"), nb::arg("tail_hull_threshold"),
           nb::arg("output_hull_threshold"), nb::arg("sagitta_tol"), nb::arg("base_capsule_tol"),
           nb::arg("qhull_slack"), nb::arg("jitter_slack"), nb::arg("jitter"), nb::arg("own_hull") = true)
      .def("predict", &RagagliaCore::predict, nb::arg("estimate"), nb::arg("d"), nb::arg("t_a"), nb::arg("t_b"),
           "One prediction into the owned buffers; returns 0 or a status (1 non-finite, 2 interval, 3 hull, 4 "
           "unsupported input).")
      .def("predict_arrays", &RagagliaCore::predict_arrays, nb::arg("p"), nb::arg("pdot"), nb::arg("d"),
           nb::arg("err"), nb::arg("verr"), nb::arg("t_a"), nb::arg("t_b"))
      .def("arrays", &RagagliaCore::arrays, "(vertices (K, 3) read-only copy, offsets (7,), radii (6,)) of the last call")
      .def("volumes", &RagagliaCore::volumes, nb::arg("sv_type"), nb::arg("parts"), nb::arg("model"),
           nb::arg("groups"), "The last prediction as six SweptVolume objects.")
      .def_prop_ro("hull_stats", &RagagliaCore::hull_stats,
                   "hull calls: own hull exact, own hull uncertain (Qhull used), Qhull refused the jittered copy")
      .def("joint_intervals", &RagagliaCore::joint_intervals, nb::arg("p"), nb::arg("pdot"), nb::arg("t_a"),
           nb::arg("t_b"), "Algorithm 1 (or ref. [26]) intervals: lo (12) then hi (12).");
  nb::class_<JointSpaceCore>(m, "JointSpaceCore",
                             "Compiled Pereira & Althoff joint-space occupancy (III-C) of one JointSpaceParams; "
                             "built by safe_traj.human.occupancy.joint_space.")
      .def(nb::init<const std::vector<double>&, const std::vector<double>&, int, double, double,
                    const std::vector<double>&, bool>(),
           nb::arg("joints"), nb::arg("scalars"), nb::arg("hull_threshold"), nb::arg("qhull_slack"),
           nb::arg("jitter_slack"), nb::arg("jitter"), nb::arg("own_hull") = true)
      .def("predict", &JointSpaceCore::predict, nb::arg("estimate"), nb::arg("d"), nb::arg("t_a"), nb::arg("t_b"),
           "One prediction into the owned buffers; returns 0 or a status (as RagagliaCore.predict).")
      .def_prop_ro("n_parts", &JointSpaceCore::n_parts)
      .def_prop_ro("hull_stats", &JointSpaceCore::hull_stats,
                   "hull calls: own hull exact, own hull uncertain (Qhull used), Qhull refused the jittered copy")
      .def("volumes", &JointSpaceCore::volumes, nb::arg("sv_type"), nb::arg("parts"), nb::arg("model"),
           nb::arg("groups"), "The last prediction as SweptVolume objects (6 or 8).");
  nb::class_<HullDistance>(m, "HullDistance",
                           "max distance of points to the hull of a vertex set (growth metric), within 1e-9 m")
      .def(nb::init<std::vector<double>>(), nb::arg("jitter"))
      .def(
          "max_distance",
          [](HullDistance& h, In pts, In V) {
            if (pts.size() % 3 != 0 || V.size() % 3 != 0) return -1.0;
            return h.max_distance(pts.data(), static_cast<int>(pts.size() / 3), V.data(),
                                  static_cast<int>(V.size() / 3));
          },
          nb::arg("points"), nb::arg("vertices"),
          "max_i d(points_i, conv(vertices)) (m), or -1 when the compiled hull cannot take the set")
      .def_prop_ro("qhull_calls", &HullDistance::qhull_calls, "sets handed to Qhull (own hull uncertain)");

  // ---- fusion tick (fusion.hpp) ----
  nb::class_<FusionModelCore>(m, "FusionModelCore",
                              "Constants of one FusionModel ('limits' process model) for FusionTrackCore; built by "
                              "safe_traj.human.fusion.fusion_compiled.")
      .def(nb::init<int, int, const std::vector<double>&, const std::vector<double>&, const std::vector<double>&,
                    const std::vector<double>&, const std::vector<double>&, const std::vector<double>&,
                    const std::vector<double>&, const std::vector<double>&, const std::vector<double>&,
                    const std::vector<double>&, bool, bool, bool>(),
           nb::arg("n_sensors"), nb::arg("m"), nb::arg("scalars"), nb::arg("FT"), nb::arg("FFT"), nb::arg("G"),
           nb::arg("q_design"), nb::arg("channels"), nb::arg("points"), nb::arg("saturation"), nb::arg("margin"),
           nb::arg("dirs"), nb::arg("theta_periodic"), nb::arg("coupled"), nb::arg("once"));
  nb::class_<FusionTrackCore>(m, "FusionTrackCore",
                              "The compiled fusion tick of one track, in place on its TrackData's arrays.")
      .def(nb::init<const FusionModelCore&, Out, Out, Out, Out, Out, Out, Out, U8, Out, I64, Out, Out, Out, Out, Out,
                    Out, Out>(),
           nb::arg("model"), nb::arg("S"), nb::arg("P"), nb::arg("Pn"), nb::arg("Nf"), nb::arg("Zc"), nb::arg("ZG"),
           nb::arg("z"), nb::arg("z_valid"), nb::arg("z_t"), nb::arg("z_reuse"), nb::arg("z_R"),
           nb::arg("channel_last_valid"), nb::arg("input_scale"), nb::arg("bound_p"), nb::arg("bound_v"),
           nb::arg("scalars"), nb::arg("bias"))
      .def("advance", &FusionTrackCore::advance, nb::arg("t"), nb::arg("do_saturate"),
           "predict + update + saturate of one tick: (used, n_saturated, update time)")
      .def("tick", &FusionTrackCore::tick, nb::arg("t"), nb::arg("do_saturate"), nb::arg("vec"), nb::arg("tol"),
           nb::arg("dims"), nb::arg("ready_mask"),
           "advance + output when the lengths stayed within tol of vec: (used, n_saturated, update time, status)")
      .def("output", &FusionTrackCore::output, nb::arg("t"), nb::arg("dims"), nb::arg("ready_mask"),
           "the tick's estimate into out_buffer(): 0, or 1 when not finite")
      .def("predict", &FusionTrackCore::predict, nb::arg("t"))
      .def("update", &FusionTrackCore::update, nb::arg("t"))
      .def("saturate", &FusionTrackCore::saturate)
      .def("estimate", &FusionTrackCore::estimate, nb::arg("t"), nb::arg("dims"), nb::arg("mismatch").none())
      .def("deterministic_bounds", &FusionTrackCore::deterministic_bounds, nb::arg("bp"), nb::arg("bv"))
      .def("lengths_moved", &FusionTrackCore::lengths_moved, nb::arg("vec"), nb::arg("tol"))
      .def("zonotope_norm_bound", &FusionTrackCore::zonotope_norm_bound, nb::arg("G"))
      .def("saturate_state", &FusionTrackCore::saturate_state, nb::arg("S"))
      .def("out_buffer", [](nb::handle self) { return nb::cast<FusionTrackCore&>(self).out_buffer(self); },
           nb::rv_policy::reference_internal)
      .def("gate", &FusionTrackCore::gate, nb::arg("dtc"), nb::arg("dims"), nb::arg("meas"), nb::arg("sid"),
           nb::arg("iso"), nb::arg("prev"), nb::arg("gap"), nb::arg("noise_var"), nb::arg("acc_max"), nb::arg("thr"),
           "the frame's prediction and outlier gates into gate_buffer(): 0, or 1 (singular)")
      .def("gate_buffer", [](nb::handle self) { return nb::cast<FusionTrackCore&>(self).gate_buffer(self); },
           nb::rv_policy::reference_internal);
}
