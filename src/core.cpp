// safe_traj._core: nanobind module of the compiled control tick.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <coal/collision_object.h>
#include <coal/distance.h>
#include <coal/shape/geometric_shapes.h>

#include <proxsuite/proxqp/dense/dense.hpp>

#include <stdexcept>
#include <string>

namespace nb = nanobind;

using Vec = nb::ndarray<double, nb::numpy, nb::shape<-1>, nb::c_contig, nb::device::cpu>;

static nb::tuple frame_position(const std::string& urdf, const std::string& frame,
                                nb::ndarray<const double, nb::shape<-1>, nb::c_contig, nb::device::cpu> q) {
  pinocchio::Model model;
  pinocchio::urdf::buildModel(urdf, model);
  if (static_cast<long>(q.shape(0)) != model.nq) throw std::invalid_argument("q has the wrong size");
  pinocchio::Data data(model);
  Eigen::Map<const Eigen::VectorXd> qm(q.data(), model.nq);
  pinocchio::framesForwardKinematics(model, data, qm);
  if (!model.existFrame(frame)) throw std::invalid_argument("unknown frame " + frame);
  const auto& t = data.oMf[model.getFrameId(frame)].translation();
  return nb::make_tuple(t[0], t[1], t[2]);
}

static double capsule_sphere_distance(double r_capsule, double length, double r_sphere, double z) {
  coal::Capsule cap(r_capsule, length);
  coal::Sphere sph(r_sphere);
  coal::Transform3s tf1 = coal::Transform3s::Identity();
  coal::Transform3s tf2 = coal::Transform3s::Identity();
  tf2.setTranslation(coal::Vec3s(0.0, 0.0, z));
  coal::DistanceRequest req;
  coal::DistanceResult res;
  return coal::distance(&cap, tf1, &sph, tf2, req, res);
}

void bind_human(nb::module_& m);  // src/human/bind_human.cpp

NB_MODULE(_core, m) {
  m.doc() = "safe_traj's compiled control tick (Pinocchio, coal and ProxQP from C++).";
  m.attr("__version__") = SAFE_TRAJ_VERSION;
  bind_human(m);  // human-side kernels (src/human/bind_human.cpp)
  m.attr("proxsuite_version") = PROXSUITE_VERSION;
  m.def("frame_position", &frame_position, nb::arg("urdf"), nb::arg("frame"), nb::arg("q"),
        "World position (m) of a URDF frame at q (loads the URDF; a build/link smoke test).");
  m.def("capsule_sphere_distance", &capsule_sphere_distance,
        "coal distance between a z-axis capsule at the origin and a sphere at (0, 0, z) (smoke test).");
}
