// safe_traj._core: nanobind bindings of the compiled control tick (tick.hpp).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <proxsuite/config.hpp>

#include <stdexcept>
#include <string>

#include "tick.hpp"

namespace nb = nanobind;
using safe_traj::Tick;

using In = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using InI = nb::ndarray<const int64_t, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<nb::numpy, double>;

static size_t numel(const In& a) {
  size_t s = 1;
  for (size_t i = 0; i < a.ndim(); ++i) s *= a.shape(i);
  return s;
}

static nb::tuple frame_position(const std::string& urdf, const std::string& frame, In q) {
  pinocchio::Model model;
  pinocchio::urdf::buildModel(urdf, model);
  if (static_cast<long>(numel(q)) != model.nq) throw std::invalid_argument("q has the wrong size");
  pinocchio::Data data(model);
  Eigen::Map<const Eigen::VectorXd> qm(q.data(), model.nq);
  pinocchio::framesForwardKinematics(model, data, qm);
  if (!model.existFrame(frame)) throw std::invalid_argument("unknown frame " + frame);
  const auto& t = data.oMf[model.getFrameId(frame)].translation();
  return nb::make_tuple(t[0], t[1], t[2]);
}

template <typename T>
static Out view(T* data, std::initializer_list<size_t> shape, nb::handle owner) {
  return Out(data, shape.size(), shape.begin(), owner);
}

void bind_human(nb::module_& m);  // src/human/bind_human.cpp
// ---- simulator checks (src/sim_check.cpp: ground truth + independent row re-check)
void bind_sim(nb::module_& m);

NB_MODULE(_core, m) {
  m.doc() = "safe_traj's compiled control tick (Pinocchio, coal, ProxQP and DAQP from C++).";
  m.attr("__version__") = SAFE_TRAJ_VERSION;
  bind_human(m);  // human-side kernels (src/human/bind_human.cpp)
  // ---- simulator checks (src/sim_check.cpp)
  bind_sim(m);
  m.attr("proxsuite_version") = PROXSUITE_VERSION;
  m.attr("DIAG_COUNT") = static_cast<int>(safe_traj::D_COUNT);
  m.attr("MAX_CORE_VERTICES") = safe_traj::kMaxCoreVertices;
  m.def("qp_iteration_caps",
        [](const safe_traj::Params& p, int capacity) {
          return nb::make_tuple(safe_traj::outer_iterations(p, capacity), safe_traj::inner_iterations(p, capacity),
                                safe_traj::proxqp_runs(p, capacity));
        },
        nb::arg("params"), nb::arg("capacity"), "ProxQP (outer, inner) iteration caps of a row-capacity tier and whether ProxQP runs there (as the reference).");
  m.def("frame_position", &frame_position, nb::arg("urdf"), nb::arg("frame"), nb::arg("q"),
        "World position (m) of a URDF frame at q (loads the URDF; a build/link smoke test).");

  nb::class_<safe_traj::Params>(m, "Params")
      .def(nb::init<>())
      .def_rw("dt", &safe_traj::Params::dt)
      .def_rw("braking_time", &safe_traj::Params::braking_time)
      .def_rw("safety_margin", &safe_traj::Params::safety_margin)
      .def_rw("coal_for_all", &safe_traj::Params::coal_for_all)
      .def_rw("tcp_velocity_max", &safe_traj::Params::tcp_velocity_max)
      .def_rw("tcp_acceleration_max", &safe_traj::Params::tcp_acceleration_max)
      .def_rw("weight_velocity", &safe_traj::Params::weight_velocity)
      .def_rw("weight_position", &safe_traj::Params::weight_position)
      .def_rw("weight_orientation", &safe_traj::Params::weight_orientation)
      .def_rw("position_gain", &safe_traj::Params::position_gain)
      .def_rw("orientation_gain", &safe_traj::Params::orientation_gain)
      .def_rw("regularisation", &safe_traj::Params::regularisation)
      .def_rw("position_lookahead", &safe_traj::Params::position_lookahead)
      .def_rw("preprocess", &safe_traj::Params::preprocess)
      .def_rw("qp_eps_abs", &safe_traj::Params::qp_eps_abs)
      .def_rw("qp_max_iter", &safe_traj::Params::qp_max_iter)
      .def_rw("qp_max_iter_in", &safe_traj::Params::qp_max_iter_in)
      .def_rw("qp_work_budget", &safe_traj::Params::qp_work_budget)
      .def_rw("weight_joint_velocity", &safe_traj::Params::weight_joint_velocity)
      .def_rw("verify_tolerance", &safe_traj::Params::verify_tolerance)
      .def_rw("max_safety_rows", &safe_traj::Params::max_safety_rows)
      .def_rw("solver", &safe_traj::Params::solver);

  nb::class_<Tick>(m, "Tick")
      .def(nb::init<const std::string&, const std::string&, const std::vector<int>&, const safe_traj::RowMat&,
                    const safe_traj::RowMat&, const safe_traj::Vec&, const safe_traj::Vec&, const std::vector<int>&,
                    const safe_traj::Vec&, const safe_traj::Vec&, const safe_traj::Vec&, const safe_traj::Vec&,
                    const safe_traj::Params&>(),
           nb::arg("urdf"), nb::arg("tcp_frame"), nb::arg("point_parent"), nb::arg("point_local"), nb::arg("support"),
           nb::arg("radii"), nb::arg("lengths"), nb::arg("moving"), nb::arg("qmin"), nb::arg("qmax"), nb::arg("vmax"),
           nb::arg("amax"), nb::arg("params"))
      .def(
          "step",
          [](Tick& t, In q, In v, In rp, In rv, In rr, In ra, In verts, InI counts, In radius, InI group) -> int {
            const size_t n = static_cast<size_t>(t.nq());
            // shape problems: status invalid input, what = 0 (the wrapper writes the reason)
            if (numel(q) != n || numel(v) != n || numel(rp) != 3 || numel(rv) != 3 || numel(rr) != 9 || numel(ra) != 3 ||
                (verts.ndim() != 2 && numel(verts) != 0) || (verts.ndim() == 2 && verts.shape(1) != 3) ||
                counts.size() != radius.size() || counts.size() != group.size()) {
              t.diag.fill(0.0);
              t.diag[safe_traj::D_INVALID_WHAT] = 0;
              return safe_traj::BRAKE_INVALID_INPUT;
            }
            const int K = verts.ndim() == 2 ? static_cast<int>(verts.shape(0)) : 0;
            return t.step(q.data(), v.data(), rp.data(), rv.data(), rr.data(), ra.data(), verts.data(), K,
                          counts.data(), radius.data(), group.data(), static_cast<int>(counts.size()));
          },
          nb::arg("q"), nb::arg("qdot"), nb::arg("ref_position"), nb::arg("ref_velocity"), nb::arg("ref_rotation"),
          nb::arg("ref_angular_velocity"), nb::arg("vertices"), nb::arg("counts"), nb::arg("radii"), nb::arg("groups"),
          "One control tick (no Python inside). Returns the status code; outputs in the views.")
      .def("set_verifier", &Tick::set_verifier, nb::arg("reach"), nb::arg("support"), nb::arg("chunk_ticks"),
           nb::arg("margin"), nb::arg("limit_tolerance"),
           "Configure stop verification: per moving link its axis reach (m) and joint support (L, n).")
      .def(
          "link_endpoints",
          [](Tick& t, In q) {
            if (numel(q) != static_cast<size_t>(t.nq())) throw std::invalid_argument("q has the wrong size");
            if (!t.verifier_ready()) throw std::invalid_argument("set_verifier was not called");
            const int L = t.n_moving();
            safe_traj::RowMat A(L, 3), B(L, 3);
            t.link_endpoints(q.data(), A.data(), B.data());
            return nb::make_tuple(A, B);
          },
          nb::arg("q"), "World end points (m) of the moving links at q (verification kinematics).")
      .def(
          "verify_stop",
          [](Tick& t, In q, In qd, In u, In Q, In V, In U, In edges, InI sptr, InI sidx, In verts, InI counts,
             In radii) {
            const size_t n = static_cast<size_t>(t.nq());
            if (!t.verifier_ready()) throw std::invalid_argument("set_verifier was not called");
            if (numel(q) != n || numel(qd) != n || (numel(u) != 0 && numel(u) != n))
              throw std::invalid_argument("verify_stop: q, qdot (n,) and u (n,) or empty expected");
            const size_t Kp1 = numel(Q) / std::max<size_t>(n, 1);
            if (Kp1 < 1 || numel(Q) != Kp1 * n || numel(V) != Kp1 * n || numel(U) != (Kp1 - 1) * n)
              throw std::invalid_argument("verify_stop: plan Q, V (K+1, n) and U (K, n) expected");
            const size_t S = numel(edges) >= 2 ? numel(edges) - 1 : 0;
            if (S < 1 || sptr.size() != S + 1 || sptr.data()[0] != 0 ||
                sptr.data()[S] != static_cast<int64_t>(sidx.size()))
              throw std::invalid_argument("verify_stop: edges (S+1,) and slice pointers (S+1,) expected");
            const size_t nvol = counts.size();
            if (radii.size() != nvol) throw std::invalid_argument("verify_stop: counts and radii disagree");
            for (size_t s = 0; s < S; ++s)
              if (sptr.data()[s + 1] < sptr.data()[s]) throw std::invalid_argument("verify_stop: slice pointers decrease");
            int64_t total = 0;
            for (size_t j = 0; j < nvol; ++j) {
              if (counts.data()[j] < 1 || counts.data()[j] > safe_traj::kMaxCoreVertices)
                throw std::invalid_argument("verify_stop: every volume needs 1..255 vertices");
              total += counts.data()[j];
            }
            if (numel(verts) != static_cast<size_t>(total) * 3)
              throw std::invalid_argument("verify_stop: vertices do not match the counts");
            for (size_t a = 0; a < sidx.size(); ++a)
              if (sidx.data()[a] < 0 || sidx.data()[a] >= static_cast<int64_t>(nvol))
                throw std::invalid_argument("verify_stop: slice member out of range");
            const safe_traj::VerifyResult r = t.verify_stop(
                q.data(), qd.data(), numel(u) ? u.data() : nullptr, Q.data(), V.data(), U.data(),
                static_cast<int>(Kp1 - 1), edges.data(), static_cast<int>(S), sptr.data(), sidx.data(), verts.data(),
                counts.data(), radii.data(), static_cast<int>(nvol));
            return nb::make_tuple(r.verified != 0, r.min_separation, r.duration, r.chunks, r.queries, r.code, r.joint,
                                  r.chunk, r.link, r.volume, r.t0, r.t1);
          },
          nb::arg("q"), nb::arg("qdot"), nb::arg("u"), nb::arg("Q"), nb::arg("V"), nb::arg("U"), nb::arg("edges"),
          nb::arg("slice_ptr"), nb::arg("slice_idx"), nb::arg("vertices"), nb::arg("counts"), nb::arg("radii"),
          "Verify [one tick of u] + the stop plan against the occupancy slices (src/verify.cpp).")
      .def("reset", &Tick::reset)
      .def_prop_ro("nq", &Tick::nq)
      .def_prop_ro("reason", [](const Tick& t) { return std::string(t.reason); })
      .def_prop_ro("qp_status", [](const Tick& t) { return t.qp_status_name; })
      .def_prop_ro("has_last", [](const Tick& t) { return t.has_last; })
      .def_prop_ro("joint_names", [](const Tick& t) { return t.names; })
      .def("views",
           [](nb::handle self) {
             Tick& t = nb::cast<Tick&>(self);
             const size_t n = static_cast<size_t>(t.nq());
             return nb::make_tuple(view(t.u_out.data(), {n}, self), view(t.q_next.data(), {n}, self),
                                   view(t.qdot_next.data(), {n}, self),
                                   view(t.diag.data(), {static_cast<size_t>(safe_traj::D_COUNT)}, self),
                                   view(t.last_q.data(), {n}, self), view(t.last_v.data(), {n}, self),
                                   view(t.box_lo.data(), {n}, self), view(t.box_hi.data(), {n}, self));
           })
      .def("last_rows",
           [](const Tick& t) {
             const int N = t.n_rows, n = t.nq();
             safe_traj::RowMat C = t.rows_C.topRows(N);
             safe_traj::Vec f = t.rows_f.head(N);
             std::vector<int64_t> link(t.rows_link.begin(), t.rows_link.begin() + N);
             std::vector<int64_t> vol(t.rows_volume.begin(), t.rows_volume.begin() + N);
             (void)n;
             return nb::make_tuple(C, f, link, vol);
           })
      .def("kinematics", [](const Tick& t) {
        const int np = t.n_points(), n = t.nq();
        safe_traj::RowMat P = t.points;
        Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> J(np * 3, n);
        for (int i = 0; i < np * 3; ++i)
          for (int c = 0; c < n; ++c) J(i, c) = t.point_jac[static_cast<size_t>(i) * n + c];
        Eigen::Matrix<double, 6, Eigen::Dynamic> TJ = t.tcp_jacobian;
        Eigen::Vector3d tp = t.tcp_position;
        Eigen::Matrix3d tr = t.tcp_rotation;
        Eigen::Matrix<double, 6, 1> tv = t.tcp_velocity, td = t.tcp_drift;
        return nb::make_tuple(P, J, tp, tr, TJ, tv, td);
      });
}
