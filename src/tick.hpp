// The whole QP control tick of safe_traj (Ragaglia et al. eq. (66) with the brake of eq. (67))
// in one C++ call: forward kinematics (Pinocchio), joint box with braking look-ahead, coal
// distances, safety rows with exact pre-processing and alternatives, TCP limits, cost, ProxQP
// dense per row-capacity tier, verification, brake. A port of the numpy reference
// (safe_traj/robot/{model.py, constraints/*.py, controller/controller.py, qp.py, brake.py}),
// which stays the oracle: same operations in the same order wherever the result depends on it.
#pragma once

#include <pinocchio/multibody.hpp>

#include <coal/distance.h>
#include <coal/shape/convex.h>
#include <coal/shape/geometric_shapes.h>

#include <proxsuite/proxqp/dense/dense.hpp>

#include <array>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "verify.hpp"

namespace safe_traj {

using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic>;  // column-major (ProxQP)
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec = Eigen::VectorXd;

// status codes (names as in safe_traj.robot.controller.controller)
enum Status : int {
  SOLVED = 0,
  BRAKE_INVALID_INPUT = 1,
  BRAKE_INFEASIBLE = 2,
  BRAKE_SOLVER_FAILURE = 3,
  BRAKE_VERIFICATION = 4,
  BRAKE_NONFINITE = 5,
  BRAKE_EXCEPTION = 6,
};

// indices into the diagnostics vector (float64, exposed to Python without copies)
enum Diag : int {
  D_ROWS_BEFORE = 0,
  D_ROWS_AFTER,
  D_PAIRS_TOTAL,
  D_PAIRS_SKIPPED,
  D_DISTANCE_QUERIES,
  D_MIN_DISTANCE,
  D_MIN_DISTANCE_LINK,
  D_MIN_DISTANCE_VOLUME,
  D_MAX_VIOLATION,
  D_QP_ITERATIONS,
  D_RETRIED,
  D_ACTIVE_ROWS,
  D_QP_STATUS,  // ProxQP status enum value, -1 = not run
  D_T_KINEMATICS,
  D_T_DISTANCES,
  D_T_CONSTRAINTS,
  D_T_ASSEMBLY,
  D_T_SOLVE,
  D_T_TOTAL,
  D_STAGES_SET,  // bit mask of stage times set: 1 kin, 2 dist, 4 constraints, 8 assembly, 16 solve
  D_INVALID_WHAT,  // which input was rejected (for the Python-side reason text), see core.cpp
  D_INVALID_INDEX,
  D_TIER,
  D_CERT_ITERATIONS,
  D_CERT_EXITFLAG,
  D_FALLBACK,  // 1: ProxQP failed within its budget and DAQP's solution of the same QP was used
  D_COUNT
};

struct Params {
  double dt = 0.004;
  double braking_time = 0.377;
  double safety_margin = 0.02;
  bool coal_for_all = false;  // distance_backend == "coal"
  double tcp_velocity_max = 1.5;
  double tcp_acceleration_max = 12.0;
  double weight_velocity = 1.0, weight_position = 0.1, weight_orientation = 0.3;
  double position_gain = 8.0, orientation_gain = 8.0;
  double regularisation = 1e-4;
  bool position_lookahead = true;
  bool preprocess = true;
  double qp_eps_abs = 1e-9;
  int qp_max_iter = 100;      // ProxQP outer iterations, upper cap (the budget below sizes it per tier)
  int qp_max_iter_in = 2;     // ProxQP inner (semi-smooth Newton) iterations per outer iteration
  double qp_work_budget = 4000.0;  // ProxQP work per attempt, in iterations x (row capacity + 36)
  double weight_joint_velocity = 1e-3;  // W_q on |qdot_{k+1}|^2 (joint damping)
  double verify_tolerance = 1e-6;
  int max_safety_rows = 2048;
  int solver = 0;  // 0: ProxQP dense (the design's solver), 1: DAQP (dual active set, selectable)
};

// Most vertices of a volume the core takes (above: the Python reference runs the tick/check)
constexpr int kMaxCoreVertices = 255;
// subtracted from every coal (GJK) distance so that it is a lower bound of the exact one (m): coal
// was measured up to 1.2e-6 m above the exact distance; the same constant as the reference's
// safe_traj.geometry.distance.COAL_DISTANCE_SLACK_M (tighter rows, stricter stop verification)
constexpr double kCoalDistanceSlack = 1e-5;

// One reusable coal convex set of k <= kMaxCoreVertices points, no faces. k <= 32: coal's
// brute-force support (as coal.Convex(points, []) from Python). k > 32: coal hill-climbs along
// vertex neighbours; every vertex is given ALL vertices as neighbours, so one climbing step
// reaches the global maximum of <d, p> over the points: the exact support of conv(points), the
// same point as the reference's hull with faces (which climbs along the hull's edges).
class ReusableConvex : public coal::Convex<coal::Triangle> {
 public:
  ReusableConvex();
  // points in local coordinates
  void assign(const double* pts, int k);
};

struct VolumeSlot {  // cached coal shape of one volume, reused while its data do not change
  std::vector<double> key;  // radius, then vertices
  int kind = -1;            // 1 sphere, 2 capsule, 3 convex
  coal::Sphere sphere{0.0};
  coal::Capsule capsule{0.0, 0.0};
  std::shared_ptr<ReusableConvex> convex;
  coal::Transform3s tf;
  bool used = false;
};

struct Tier {
  int capacity = 0;
  Mat C;
  Vec l, u;
  int used = 0;
  bool initialised = false, has_result = false;
  std::unique_ptr<proxsuite::proxqp::dense::QP<double>> qp;
};

struct DaqpSlot;  // one persistent DAQP workspace per row-capacity tier (tick.cpp)

// ProxQP outer-iteration cap of a tier: total work per attempt <= qp_work_budget (iterations x
// (capacity + 36), the measured per-iteration cost model), at least 1, at most qp_max_iter
int outer_iterations(const Params& p, int capacity);
int inner_iterations(const Params& p, int capacity);
// ProxQP runs on a tier only if its budget allows >= kMinProxqpOuter outer iterations (fewer never
// converged in the measurements: every 256/512-row tick fell back); otherwise DAQP solves directly
constexpr int kMinProxqpOuter = 8;
bool proxqp_runs(const Params& p, int capacity);

class Tick {
 public:
  Tick(const std::string& urdf, const std::string& tcp_frame, const std::vector<int>& point_parent,
       const RowMat& point_local, const RowMat& support, const Vec& radii, const Vec& lengths,
       const std::vector<int>& moving, const Vec& qmin, const Vec& qmax, const Vec& vmax, const Vec& amax,
       const Params& params);
  ~Tick();
  Tick(const Tick&) = delete;
  Tick& operator=(const Tick&) = delete;

  // One tick. Inputs are raw pointers into caller arrays (shapes checked by the binding).
  int step(const double* q, const double* v, const double* ref_pos, const double* ref_vel, const double* ref_rot,
           const double* ref_angvel, const double* verts, int n_total_vertices, const int64_t* counts,
           const double* vol_radius, const int64_t* vol_group, int nvol);

  void reset();

  int nq() const { return n_; }
  int n_points() const { return np_; }

  // outputs of the last tick
  Vec u_out, q_next, qdot_next;
  std::array<double, D_COUNT> diag{};
  char reason[512] = {0};
  bool has_last = false;
  Vec last_q, last_v;
  // last tick's safety rows (kept rows, in the reference's order)
  RowMat rows_C;  // (N, n)
  Vec rows_f;
  std::vector<int64_t> rows_link, rows_volume;
  int n_rows = 0;
  // forward kinematics outputs (for tests)
  RowMat points;        // (np, 3)
  std::vector<double> point_jac;  // (np, 3, n) row-major
  Eigen::Vector3d tcp_position;
  Eigen::Matrix3d tcp_rotation;
  Eigen::Matrix<double, 6, Eigen::Dynamic> tcp_jacobian;
  Eigen::Matrix<double, 6, 1> tcp_velocity, tcp_drift;
  Vec box_lo, box_hi;

  // ---- stop verification (src/verify.cpp; the oracle is verification.py StopVerifier)
  // once: per moving link the axis reach R_l (m) and joint support (L, n); chunking; margin (m)
  void set_verifier(const Vec& reach, const RowMat& support, int chunk_ticks, double margin, double limit_tol);
  bool verifier_ready() const { return verifier_ready_; }
  int n_moving() const { return static_cast<int>(moving_.size()); }
  void link_endpoints(const double* q, double* A, double* B);  // moving links' ends at q (positions only)
  // plan: Q, V (K+1, n), U (K, n) row-major; u may be null; occupancy: edges (S+1), slices as
  // CSR (slice_ptr (S+1) into slice_idx) of packed volumes (vertices, counts, radii)
  VerifyResult verify_stop(const double* q, const double* qd, const double* u, const double* Q, const double* V,
                           const double* U, int K, const double* edges, int S, const int64_t* slice_ptr,
                           const int64_t* slice_idx, const double* verts, const int64_t* counts,
                           const double* radii, int nvol);

  // solver settings
  bool record_qp = false;
  // exposed for the verification of the feasibility certificate
  int certify(int m);

 private:
  void forward(const double* q, const double* v);
  bool joint_box();
  void build_rows(const double* verts, int K, const int64_t* counts, const double* vol_radius,
                  const int64_t* vol_group, int nvol, const double* w_lo, const double* w_hi);
  void separations(const double* verts, const int64_t* counts, const int64_t* starts, const double* vol_radius, int nvol,
                   const std::vector<uint8_t>& need, std::vector<double>& sep, int& queries);
  void assemble_cost(const double* ref_pos, const double* ref_vel, const double* ref_rot, const double* ref_angvel);
  int solve(int m, bool& retried, int& iterations, int& status);
  int solve_daqp(int m, int& iterations, int& status);
  int fill_daqp(int m, bool least_norm);
  int run_daqp(int m, bool least_norm, int& iters);
  void configure(Tier& t);
  int brake(const double* q, const double* v, int status);
  void finish(const double* q, const double* v);
  const coal::CollisionGeometry* volume_shape(int j, const double* verts, int64_t start, int64_t k, double radius,
                                              const coal::Transform3s*& tf);
  const coal::CollisionGeometry* volume_shape_in(std::vector<VolumeSlot>& slots, int j, const double* verts,
                                                 int64_t start, int64_t k, double radius, const coal::Transform3s*& tf);
  coal::Transform3s segment_transform(const double* a, const double* b, double* length) const;

  Params p_;
  int n_ = 0, m_caps_ = 0, np_ = 0;
  pinocchio::Model model_;
  pinocchio::Data data_;
  pinocchio::FrameIndex tcp_id_ = 0;
  std::vector<int> point_parent_;
  RowMat point_local_, support_;
  Vec radii_, lengths_;
  std::vector<int> moving_;
  Vec qmin_, qmax_, vmax_, amax_;
  Vec q_, v_, zero_;
  std::vector<std::shared_ptr<coal::Capsule>> link_geoms_;
  coal::DistanceRequest request_;
  coal::DistanceResult result_;
  // cost
  Mat H_;
  Vec g_;
  Eigen::Matrix<double, 9, Eigen::Dynamic> A_ls_;
  Eigen::Matrix<double, 9, 1> b_ls_;
  double sqrt_w_[3];
  // QP rows
  Mat C_;  // (capacity, n) scratch of this tick's rows (column-major as ProxQP wants)
  Vec lb_, ub_, Cu_, norms_;
  Vec x_;
  std::map<int, Tier> tiers_;
  std::map<int, std::unique_ptr<DaqpSlot>> daqp_;
  int last_tier_ = -1;
  // per-tick work buffers (grown to the high-water mark, never shrunk)
  std::vector<double> R1_, R2_, worst1_, worst2_, f_row_, sep_, sep_lb_, f_lb_, f_pair_, centres_, core_r_, lo_v_;
  std::vector<uint8_t> inactive_, provably_inactive_, live1_, live2_, chosen_, need_, one_, mandatory_;
  std::vector<int64_t> starts_, vid_, n_live_, order_, undecided_;
  std::vector<int> group_of_, group_members_, group_start_;
  std::vector<double> link_tf_len_;
  std::vector<coal::Transform3s> link_tf_;
  std::vector<uint8_t> link_tf_set_;
  std::vector<VolumeSlot> slots_;
  // stop verification state (allocated once, grown to the high-water mark)
  bool verifier_ready_ = false;
  pinocchio::Data vdata_;
  Vec vq_, v_reach_;
  RowMat v_support_;
  int v_chunk_ = 8;
  double v_margin_ = 0.0, v_limit_tol_ = 1e-6;
  std::vector<VolumeSlot> vslots_;
  std::shared_ptr<ReusableConvex> v_robot_;
  coal::Sphere v_robot_sphere_{0.0};
  coal::Capsule v_robot_capsule_{0.0, 0.0};
  std::vector<int> v_b_;
  std::vector<double> v_vel_, v_acc_, v_t_, v_A_, v_B_, v_lb_, v_rc_, v_rr_, v_rad_, v_hc_, v_hr_;
  std::vector<const double*> v_states_;
  std::vector<uint8_t> v_mask_, v_any_;
  std::vector<int64_t> v_start_;
  // DAQP certificate buffers
  std::vector<double> cert_A_, cert_bu_, cert_bl_, cert_H_, cert_f_, cert_x_, cert_lam_;
  std::vector<int> cert_sense_;
  std::vector<std::string> joint_names_;
  std::vector<char> status_name_;
 public:
  std::vector<std::string> names;  // joint names (model order), for reasons
  std::string qp_status_name;
};

}  // namespace safe_traj
