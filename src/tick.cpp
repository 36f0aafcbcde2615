// The compiled control tick; see tick.hpp. Every block names the numpy code it ports.
#include "tick.hpp"

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/parsers/urdf.hpp>
#include <pinocchio/spatial.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numeric>
#include <stdexcept>

extern "C" {
#include "api.h"
#include "utils.h"
}

namespace safe_traj {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kBig = 1e20;
constexpr int kMinTier = 16;

inline double clip01(double x) { return std::min(std::max(x, 0.0), 1.0); }
inline double sq(double x) { return x * x; }

double now_ms() {
  using namespace std::chrono;
  return duration<double, std::milli>(steady_clock::now().time_since_epoch()).count();
}

// safe_traj.geometry.distance.segment_segment_distance (Ericson 5.1.9, branch-free form)
double segment_segment(const double* p1, const double* q1, const double* p2, const double* q2) {
  double d1[3], d2[3], r[3];
  for (int i = 0; i < 3; ++i) {
    d1[i] = q1[i] - p1[i];
    d2[i] = q2[i] - p2[i];
    r[i] = p1[i] - p2[i];
  }
  const double a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2];
  const double e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2];
  const double f = d2[0] * r[0] + d2[1] * r[1] + d2[2] * r[2];
  const double c = d1[0] * r[0] + d1[1] * r[1] + d1[2] * r[2];
  const double b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2];
  const double eps = 1e-15;
  const double denom = a * e - b * b;
  const bool par = denom <= 1e-12 * a * e + eps;
  double s = clip01((b * f - c * e) / (par ? kInf : denom));
  const double t = clip01((b * s + f) / (e > eps ? e : kInf));
  s = clip01((b * t - c) / (a > eps ? a : kInf));
  double d = 0.0;
  for (int i = 0; i < 3; ++i) {
    const double x = (r[i] + s * d1[i]) - t * d2[i];
    d += x * x;
  }
  return std::sqrt(d);
}

// safe_traj.geometry.distance.rotation_z_to
Eigen::Matrix3d rotation_z_to(double zx, double zy, double zz) {
  double n = std::pow(zx * zx + zy * zy + zz * zz, 0.5);
  zx /= n;
  zy /= n;
  zz /= n;
  double xx, xy, xz;
  if (std::fabs(zx) < 0.9) {
    xx = 0.0; xy = -zz; xz = zy;
  } else {
    xx = zz; xy = 0.0; xz = -zx;
  }
  double m = std::pow(xx * xx + xy * xy + xz * xz, 0.5);
  xx /= m;
  xy /= m;
  xz /= m;
  const double yx = zy * xz - zz * xy, yy = zz * xx - zx * xz, yz = zx * xy - zy * xx;
  Eigen::Matrix3d R;
  R << xx, yx, zx, xy, yy, zy, xz, yz, zz;
  return R;
}

const char* proxqp_status_name(int s) {
  switch (s) {
    case 0: return "PROXQP_SOLVED";
    case 1: return "PROXQP_MAX_ITER_REACHED";
    case 2: return "PROXQP_PRIMAL_INFEASIBLE";
    case 3: return "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE";
    case 4: return "PROXQP_DUAL_INFEASIBLE";
    case 5: return "PROXQP_NOT_RUN";
    default: return "PROXQP_UNKNOWN";
  }
}

template <typename T>
void grow(std::vector<T>& v, size_t n) {
  if (v.size() < n) v.resize(n);
}
}  // namespace

// ----------------------------------------------------------------------------- ReusableConvex
ReusableConvex::ReusableConvex() : coal::Convex<coal::Triangle>() {
  points = std::make_shared<std::vector<coal::Vec3s>>();
  points->reserve(32);
  polygons = std::make_shared<std::vector<coal::Triangle>>();
  num_polygons = 0;
  neighbors = std::make_shared<std::vector<Neighbors>>();
  neighbors->reserve(32);
  nneighbors_ = std::make_shared<std::vector<unsigned int>>();
}

void ReusableConvex::assign(const double* pts, int k) {
  // what coal.Convex(points, StdVec_Triangle()) does for k <= 32, without new storage:
  // points, num_points, center (mean of the points), one empty neighbour list per point;
  // no support warm starts (only built above 32 points)
  points->resize(static_cast<size_t>(k));
  coal::Vec3s c = coal::Vec3s::Zero();
  for (int i = 0; i < k; ++i) {
    (*points)[i] = coal::Vec3s(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
  }
  num_points = static_cast<unsigned int>(k);
  for (int i = 0; i < k; ++i) c += (*points)[i];
  center = c / static_cast<double>(k);
  neighbors->assign(static_cast<size_t>(k), Neighbors());
  support_warm_starts.points.clear();
  support_warm_starts.indices.clear();
  if (k > static_cast<int>(num_vertices_large_convex_threshold)) {
    // complete neighbour graph (one shared index list), then coal's own support warm starts
    nneighbors_->resize(static_cast<size_t>(k));
    for (int i = 0; i < k; ++i) (*nneighbors_)[i] = static_cast<unsigned int>(i);
    for (int i = 0; i < k; ++i) {
      (*neighbors)[i].count_ = static_cast<unsigned char>(k);
      (*neighbors)[i].n_ = nneighbors_->data();
    }
    buildSupportWarmStart();
  }
}

// ----------------------------------------------------------------------------- construction
Tick::Tick(const std::string& urdf, const std::string& tcp_frame, const std::vector<int>& point_parent,
           const RowMat& point_local, const RowMat& support, const Vec& radii, const Vec& lengths,
           const std::vector<int>& moving, const Vec& qmin, const Vec& qmax, const Vec& vmax, const Vec& amax,
           const Params& params)
    : p_(params) {
  pinocchio::urdf::buildModel(urdf, model_);
  data_ = pinocchio::Data(model_);
  n_ = model_.nq;
  if (n_ > 64) throw std::invalid_argument("at most 64 joints are supported");
  if (model_.nv != n_) throw std::invalid_argument("only robots with nq == nv are supported");
  if (!model_.existFrame(tcp_frame)) throw std::invalid_argument("unknown TCP frame " + tcp_frame);
  tcp_id_ = model_.getFrameId(tcp_frame);
  np_ = static_cast<int>(point_parent.size());
  m_caps_ = np_ / 2;
  if (point_local.rows() != np_ || point_local.cols() != 3 || support.rows() != np_ || support.cols() != n_ ||
      radii.size() != m_caps_ || lengths.size() != m_caps_ || qmin.size() != n_ || qmax.size() != n_ ||
      vmax.size() != n_ || amax.size() != n_)
    throw std::invalid_argument("Tick: inconsistent model arrays");
  point_parent_ = point_parent;
  point_local_ = point_local;
  support_ = support;
  radii_ = radii;
  lengths_ = lengths;
  moving_ = moving;
  qmin_ = qmin;
  qmax_ = qmax;
  vmax_ = vmax;
  amax_ = amax;
  for (int j = 1; j < static_cast<int>(model_.names.size()); ++j) names.push_back(model_.names[j]);
  q_ = Vec::Zero(n_);
  v_ = Vec::Zero(n_);
  zero_ = Vec::Zero(n_);
  u_out = Vec::Zero(n_);
  q_next = Vec::Zero(n_);
  qdot_next = Vec::Zero(n_);
  last_q = Vec::Zero(n_);
  last_v = Vec::Zero(n_);
  points = RowMat::Zero(np_, 3);
  point_jac.assign(static_cast<size_t>(np_) * 3 * n_, 0.0);
  tcp_jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, n_);
  box_lo = Vec::Zero(n_);
  box_hi = Vec::Zero(n_);
  for (int i = 0; i < m_caps_; ++i)
    link_geoms_.push_back(std::make_shared<coal::Capsule>(radii_[i], std::max(lengths_[i], 0.0)));
  H_ = Mat::Zero(n_, n_);
  g_ = Vec::Zero(n_);
  A_ls_ = Eigen::Matrix<double, 9, Eigen::Dynamic>::Zero(9, n_);
  sqrt_w_[0] = std::sqrt(p_.weight_velocity);
  sqrt_w_[1] = std::sqrt(p_.weight_position);
  sqrt_w_[2] = std::sqrt(p_.weight_orientation);
  x_ = Vec::Zero(n_);
  link_tf_.resize(m_caps_);
  link_tf_set_.assign(m_caps_, 0);
  link_tf_len_.assign(m_caps_, 0.0);
  diag.fill(0.0);
  reset();
}

int inner_iterations(const Params& p, int capacity) { return std::max(1, p.qp_max_iter_in); }

static int budget_outer(const Params& p, int capacity) {
  const double per = static_cast<double>(capacity) + 36.0;
  return static_cast<int>(p.qp_work_budget / (per * (inner_iterations(p, capacity) + 1)));
}

int outer_iterations(const Params& p, int capacity) {
  return std::max(2, std::min(p.qp_max_iter, budget_outer(p, capacity)));
}

bool proxqp_runs(const Params& p, int capacity) { return budget_outer(p, capacity) >= kMinProxqpOuter; }

// ProxQP settings of a tier (qp.py _Tier): tolerances, and the iteration caps sized to its capacity
void Tick::configure(Tier& t) {
  auto& s = t.qp->settings;
  s.eps_abs = p_.qp_eps_abs;
  s.eps_rel = 0.0;
  s.max_iter = outer_iterations(p_, t.capacity);
  s.max_iter_in = inner_iterations(p_, t.capacity);
  s.eps_primal_inf = 1e-12;
  s.verbose = false;
  s.initial_guess = proxsuite::proxqp::InitialGuessStatus::NO_INITIAL_GUESS;
}

void Tick::reset() {
  tiers_.clear();
  last_tier_ = -1;
  has_last = false;
  // pre-allocate the common tier (the reference's DenseQP(n, capacity=128))
  Tier& t = tiers_[128];
  t.capacity = 128;
  t.C = Mat::Zero(128, n_);
  t.l = Vec::Constant(128, -kBig);
  t.u = Vec::Constant(128, kBig);
  t.qp = std::make_unique<proxsuite::proxqp::dense::QP<double>>(n_, 0, 128, true);
  configure(t);
}

// ----------------------------------------------------------------------------- kinematics (model.py forward)
void Tick::forward(const double* q, const double* v) {
  for (int i = 0; i < n_; ++i) {
    q_[i] = q[i];
    v_[i] = v[i];
  }
  pinocchio::forwardKinematics(model_, data_, q_, v_, zero_);
  pinocchio::computeJointJacobians(model_, data_);
  const auto& Jw = data_.J;
  for (int k = 0; k < np_; ++k) {
    const auto& M = data_.oMi[point_parent_[k]];
    const Eigen::Vector3d loc(point_local_(k, 0), point_local_(k, 1), point_local_(k, 2));
    const Eigen::Matrix3d& R = M.rotation();
    const Eigen::Vector3d& t = M.translation();
    for (int r = 0; r < 3; ++r) points(k, r) = (R(r, 0) * loc[0] + R(r, 1) * loc[1] + R(r, 2) * loc[2]) + t[r];
    const double px = points(k, 0), py = points(k, 1), pz = points(k, 2);
    double* J = &point_jac[static_cast<size_t>(k) * 3 * n_];
    for (int c = 0; c < n_; ++c) {
      const double s = support_(k, c);
      const double wx = Jw(3, c), wy = Jw(4, c), wz = Jw(5, c);
      J[c] = ((wy * pz - wz * py) + Jw(0, c)) * s;
      J[n_ + c] = ((wz * px - wx * pz) + Jw(1, c)) * s;
      J[2 * n_ + c] = ((wx * py - wy * px) + Jw(2, c)) * s;
    }
  }
  const pinocchio::SE3& oMf = pinocchio::updateFramePlacement(model_, data_, tcp_id_);
  tcp_position = oMf.translation();
  tcp_rotation = oMf.rotation();
  tcp_jacobian.setZero();
  pinocchio::getFrameJacobian(model_, data_, tcp_id_, pinocchio::LOCAL_WORLD_ALIGNED, tcp_jacobian);
  tcp_velocity.noalias() = tcp_jacobian * v_;
  tcp_drift = pinocchio::getFrameClassicalAcceleration(model_, data_, tcp_id_, pinocchio::LOCAL_WORLD_ALIGNED).toVector();
}

// ----------------------------------------------------------------------------- joint box (joint_limits.py)
static double max_next_velocity(double R, double a, double dt) {
  const double half = 0.5 * a * dt;
  const double root = -half + std::sqrt(std::max(half * half + 2.0 * a * R, 0.0));
  return R >= 0.0 ? root : 2.0 * R / dt;
}

bool Tick::joint_box() {
  const double dt = p_.dt, h2 = 0.5 * dt * dt;
  bool ok = true;
  for (int i = 0; i < n_; ++i) {
    const double q = q_[i], v = v_[i], a = amax_[i];
    double lo = std::max(-a, (-vmax_[i] - v) / dt);
    double hi = std::min(a, (vmax_[i] - v) / dt);
    lo = std::max(lo, (qmin_[i] - q - dt * v) / h2);
    hi = std::min(hi, (qmax_[i] - q - dt * v) / h2);
    if (p_.position_lookahead) {
      const double w_hi = max_next_velocity(qmax_[i] - q - 0.5 * dt * v - 0.125 * a * dt * dt, a, dt);
      const double w_lo = -max_next_velocity(q - qmin_[i] + 0.5 * dt * v - 0.125 * a * dt * dt, a, dt);
      hi = std::min(hi, (w_hi - v) / dt);
      lo = std::max(lo, (w_lo - v) / dt);
    }
    box_lo[i] = lo;
    box_hi[i] = hi;
    if (lo > hi) ok = false;
  }
  return ok;
}

// ----------------------------------------------------------------------------- volume shapes (distance.py VolumeShape)
coal::Transform3s Tick::segment_transform(const double* a, const double* b, double* length) const {
  const double d0 = b[0] - a[0], d1 = b[1] - a[1], d2 = b[2] - a[2];
  const double L = std::sqrt(d0 * d0 + d1 * d1 + d2 * d2);
  if (length) *length = L;
  Eigen::Matrix3d R = L > 1e-12 ? rotation_z_to(d0, d1, d2) : Eigen::Matrix3d::Identity();
  const Eigen::Vector3d mid(0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2]));
  return coal::Transform3s(R, mid);
}

const coal::CollisionGeometry* Tick::volume_shape(int j, const double* verts, int64_t start, int64_t k, double radius,
                                                  const coal::Transform3s*& tf) {
  return volume_shape_in(slots_, j, verts, start, k, radius, tf);
}

const coal::CollisionGeometry* Tick::volume_shape_in(std::vector<VolumeSlot>& slots, int j, const double* verts,
                                                     int64_t start, int64_t k, double radius,
                                                     const coal::Transform3s*& tf) {
  grow(slots, static_cast<size_t>(j) + 1);
  VolumeSlot& s = slots[j];
  const double* v = verts + 3 * start;
  const size_t keylen = 1 + 3 * static_cast<size_t>(k);
  bool same = s.key.size() == keylen && s.key[0] == radius &&
              std::memcmp(s.key.data() + 1, v, sizeof(double) * 3 * k) == 0;
  if (!same) {
    s.key.resize(keylen);
    s.key[0] = radius;
    std::memcpy(s.key.data() + 1, v, sizeof(double) * 3 * k);
    if (k == 1) {
      s.kind = 1;
      s.sphere = coal::Sphere(radius);
      s.tf = coal::Transform3s(Eigen::Matrix3d::Identity(), Eigen::Vector3d(v[0], v[1], v[2]));
    } else if (k == 2) {
      s.kind = 2;
      double L;
      s.tf = segment_transform(v, v + 3, &L);
      s.capsule = coal::Capsule(radius, L);
    } else {
      s.kind = 3;
      double lo[3], hi[3], c[3];
      for (int a = 0; a < 3; ++a) {
        lo[a] = v[a];
        hi[a] = v[a];
      }
      for (int64_t i = 1; i < k; ++i)
        for (int a = 0; a < 3; ++a) {
          lo[a] = std::min(lo[a], v[3 * i + a]);
          hi[a] = std::max(hi[a], v[3 * i + a]);
        }
      for (int a = 0; a < 3; ++a) c[a] = 0.5 * (lo[a] + hi[a]);
      if (!s.convex) s.convex = std::make_shared<ReusableConvex>();
      grow(lo_v_, static_cast<size_t>(3 * k));
      for (int64_t i = 0; i < k; ++i)
        for (int a = 0; a < 3; ++a) lo_v_[3 * i + a] = v[3 * i + a] - c[a];
      s.convex->assign(lo_v_.data(), static_cast<int>(k));
      s.convex->setSweptSphereRadius(radius);
      s.tf = coal::Transform3s(Eigen::Matrix3d::Identity(), Eigen::Vector3d(c[0], c[1], c[2]));
    }
  }
  tf = &s.tf;
  if (s.kind == 1) return &s.sphere;
  if (s.kind == 2) return &s.capsule;
  return s.convex.get();
}

// ----------------------------------------------------------------------------- separations (safety.py _separations)
void Tick::separations(const double* verts, const int64_t* counts, const int64_t* starts, const double* vol_radius,
                       int nvol, const std::vector<uint8_t>& need, std::vector<double>& sep, int& queries) {
  const int L = static_cast<int>(moving_.size());
  for (int j = 0; j < nvol; ++j) {
    bool any = false;
    for (int li = 0; li < L; ++li) any |= need[li * nvol + j] != 0;
    if (!any) continue;
    const int64_t k = counts[j];
    const double* v = verts + 3 * starts[j];
    if (!p_.coal_for_all && k <= 2) {
      const double* P0 = v;
      const double* P1 = v + 3 * (k - 1);
      for (int li = 0; li < L; ++li) {
        if (!need[li * nvol + j]) continue;
        const int l = moving_[li];
        double dd = segment_segment(&points(l, 0), &points(m_caps_ + l, 0), P0, P1);
        dd -= radii_[l];
        dd -= vol_radius[j];
        sep[li * nvol + j] = dd;
      }
      continue;
    }
    const coal::Transform3s* vtf = nullptr;
    const coal::CollisionGeometry* shape = volume_shape(j, verts, starts[j], k, vol_radius[j], vtf);
    for (int li = 0; li < L; ++li) {
      if (!need[li * nvol + j]) continue;
      const int l = moving_[li];
      if (!link_tf_set_[l]) {
        link_tf_[l] = segment_transform(&points(l, 0), &points(m_caps_ + l, 0), nullptr);
        link_tf_set_[l] = 1;
      }
      result_.clear();
      sep[li * nvol + j] = coal::distance(link_geoms_[l].get(), link_tf_[l], shape, *vtf, request_, result_) - kCoalDistanceSlack;
      ++queries;
    }
  }
}

// ----------------------------------------------------------------------------- safety rows (safety.py build)
void Tick::build_rows(const double* verts, int K, const int64_t* counts, const double* vol_radius,
                      const int64_t* vol_group, int nvol, const double* w_lo, const double* w_hi) {
  const double Ts = p_.braking_time, margin = p_.safety_margin;
  const int L = static_cast<int>(moving_.size());
  const int n = n_;
  n_rows = 0;
  for (int l = 0; l < m_caps_; ++l) link_tf_set_[l] = 0;
  for (auto& s : slots_) s.used = false;
  diag[D_ROWS_BEFORE] = 0;
  diag[D_PAIRS_TOTAL] = 0;
  diag[D_PAIRS_SKIPPED] = 0;
  diag[D_DISTANCE_QUERIES] = 0;
  diag[D_MIN_DISTANCE] = kInf;
  diag[D_MIN_DISTANCE_LINK] = -1;
  diag[D_MIN_DISTANCE_VOLUME] = -1;
  diag[D_T_DISTANCES] = 0.0;
  if (nvol == 0 || L == 0) return;

  const size_t LK = static_cast<size_t>(L) * K, LV = static_cast<size_t>(L) * nvol;
  grow(starts_, nvol);
  grow(vid_, K);
  grow(centres_, 3 * static_cast<size_t>(nvol));
  grow(core_r_, nvol);
  {
    int64_t s = 0;
    for (int j = 0; j < nvol; ++j) {
      starts_[j] = s;
      for (int64_t i = 0; i < counts[j]; ++i) vid_[s + i] = j;
      s += counts[j];
    }
  }
  for (int j = 0; j < nvol; ++j) {
    const double* v = verts + 3 * starts_[j];
    double lo[3] = {v[0], v[1], v[2]}, hi[3] = {v[0], v[1], v[2]};
    for (int64_t i = 1; i < counts[j]; ++i)
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], v[3 * i + a]);
        hi[a] = std::max(hi[a], v[3 * i + a]);
      }
    double* c = &centres_[3 * j];
    for (int a = 0; a < 3; ++a) c[a] = 0.5 * (lo[a] + hi[a]);
    double best = -kInf;
    for (int64_t i = 0; i < counts[j]; ++i) {
      const double s = ((sq(v[3 * i] - c[0]) + sq(v[3 * i + 1] - c[1])) + sq(v[3 * i + 2] - c[2]));
      best = std::max(best, s);
    }
    core_r_[j] = std::sqrt(best);
  }

  // ---- all rows (L, K, n): eq. (12) at every vertex for every link
  grow(R1_, LK * n);
  grow(R2_, LK * n);
  grow(worst1_, LK);
  grow(worst2_, LK);
  double w_mid[64], w_rad[64];
  for (int c = 0; c < n; ++c) {
    w_mid[c] = 0.5 * (w_lo[c] + w_hi[c]);
    w_rad[c] = 0.5 * (w_hi[c] - w_lo[c]);
  }
  for (int li = 0; li < L; ++li) {
    const int l = moving_[li];
    const double* A = &points(l, 0);
    const double* B = &points(m_caps_ + l, 0);
    const double* Ja = &point_jac[static_cast<size_t>(l) * 3 * n];
    const double* Jb = &point_jac[static_cast<size_t>(m_caps_ + l) * 3 * n];
    const double AB[3] = {B[0] - A[0], B[1] - A[1], B[2] - A[2]};
    double ABJa[64];
    for (int c = 0; c < n; ++c) ABJa[c] = AB[0] * Ja[c] + AB[1] * Ja[n + c] + AB[2] * Ja[2 * n + c];
    for (int k = 0; k < K; ++k) {
      const double* V = verts + 3 * k;
      const double D[3] = {V[0] - A[0], V[1] - A[1], V[2] - A[2]};
      double* r1 = &R1_[(static_cast<size_t>(li) * K + k) * n];
      double* r2 = &R2_[(static_cast<size_t>(li) * K + k) * n];
      double wr1 = 0.0, wr1a = 0.0, wr2 = 0.0, wr2a = 0.0;
      for (int c = 0; c < n; ++c) {
        r1[c] = (D[0] * Ja[c] + D[1] * Ja[n + c] + D[2] * Ja[2 * n + c]) * Ts;
        r2[c] = ((D[0] * Jb[c] + D[1] * Jb[n + c] + D[2] * Jb[2 * n + c]) - ABJa[c]) * Ts;
        wr1 += r1[c] * w_mid[c];
        wr1a += std::fabs(r1[c]) * w_rad[c];
        wr2 += r2[c] * w_mid[c];
        wr2a += std::fabs(r2[c]) * w_rad[c];
      }
      worst1_[li * K + k] = wr1 + wr1a;
      worst2_[li * K + k] = wr2 + wr2a;
    }
  }

  // ---- lower bound on each pair's separation (bounding spheres)
  grow(sep_lb_, LV);
  grow(f_lb_, LV);
  grow(provably_inactive_, LV);
  grow(inactive_, LV);
  for (int li = 0; li < L; ++li) {
    const int l = moving_[li];
    const double* A = &points(l, 0);
    const double* B = &points(m_caps_ + l, 0);
    const double AB[3] = {B[0] - A[0], B[1] - A[1], B[2] - A[2]};
    const double L2 = (AB[0] * AB[0] + AB[1] * AB[1]) + AB[2] * AB[2];
    for (int j = 0; j < nvol; ++j) {
      const double* c = &centres_[3 * j];
      const double AC[3] = {c[0] - A[0], c[1] - A[1], c[2] - A[2]};
      const double t = clip01((AC[0] * AB[0] + AC[1] * AB[1] + AC[2] * AB[2]) / (L2 > 0 ? L2 : 1.0));
      const double e0 = AC[0] - t * AB[0], e1 = AC[1] - t * AB[1], e2 = AC[2] - t * AB[2];
      const double dseg = std::sqrt((e0 * e0 + e1 * e1) + e2 * e2);
      const double slb = (std::max(dseg - core_r_[j], 0.0) - radii_[l]) - vol_radius[j];
      sep_lb_[li * nvol + j] = slb;
      const double flb = sq(std::max(slb - margin, 0.0));
      f_lb_[li * nvol + j] = flb;
      double wp = -kInf;
      for (int64_t i = starts_[j]; i < starts_[j] + counts[j]; ++i)
        wp = std::max(wp, std::max(worst1_[li * K + i], worst2_[li * K + i]));
      const bool pi = wp <= flb;
      provably_inactive_[li * nvol + j] = pi;
      inactive_[li * nvol + j] = p_.preprocess ? pi : 0;
    }
  }

  // ---- exact separations where needed
  grow(sep_, LV);
  grow(need_, LV);
  for (size_t i = 0; i < LV; ++i) {
    sep_[i] = kInf;
    need_[i] = !inactive_[i];
  }
  int queries = 0;
  double t_d = now_ms();
  separations(verts, counts, starts_.data(), vol_radius, nvol, need_, sep_, queries);
  double dist_ms = now_ms() - t_d;

  // ---- exact f and the row-level test
  grow(f_row_, LK);
  grow(live1_, LK);
  grow(live2_, LK);
  grow(f_pair_, LV);
  for (size_t i = 0; i < LV; ++i) f_pair_[i] = std::isfinite(sep_[i]) ? sq(std::max(sep_[i] - margin, 0.0)) : 0.0;
  for (int li = 0; li < L; ++li)
    for (int k = 0; k < K; ++k) {
      const double f = f_pair_[li * nvol + vid_[k]];
      f_row_[li * K + k] = f;
      live1_[li * K + k] = worst1_[li * K + k] > f;
      live2_[li * K + k] = worst2_[li * K + k] > f;
    }

  // ---- alternatives: per link and group keep the least restrictive member
  grow(chosen_, LV);
  grow(mandatory_, nvol);
  std::fill(chosen_.begin(), chosen_.begin() + LV, 1);
  int64_t max_group = -1;
  for (int j = 0; j < nvol; ++j) {
    mandatory_[j] = vol_group[j] < 0;
    max_group = std::max(max_group, vol_group[j]);
  }
  grow(n_live_, LV);
  if (max_group >= 0) {
    for (int li = 0; li < L; ++li)
      for (int j = 0; j < nvol; ++j) {
        int64_t cnt = 0;
        for (int64_t i = starts_[j]; i < starts_[j] + counts[j]; ++i)
          cnt += (live1_[li * K + i] | live2_[li * K + i]) ? 1 : 0;
        n_live_[li * nvol + j] = provably_inactive_[li * nvol + j] ? 0 : cnt;
      }
  }
  int64_t rows_before = 0;
  // groups in order of first appearance = ascending ids (the wrapper numbers them that way)
  grow(group_members_, nvol);
  for (int64_t gid = 0; gid <= max_group; ++gid) {
    int nm = 0;
    for (int j = 0; j < nvol; ++j)
      if (vol_group[j] == gid) group_members_[nm++] = j;
    if (nm == 0) continue;
    for (int li = 0; li < L; ++li) {
      int best = group_members_[0];
      if (nm > 1) {
        int64_t bc = 0;
        double bt = 0.0;
        int64_t bn = 0;
        for (int a = 0; a < nm; ++a) {
          const int j = group_members_[a];
          const int64_t cnt = n_live_[li * nvol + j];
          const double tie = cnt == 0 ? sep_lb_[li * nvol + j] : sep_[li * nvol + j];
          const double ntie = -tie;
          const int64_t nv = counts[j];
          if (a == 0 || cnt < bc || (cnt == bc && (ntie < -bt || (ntie == -bt && nv < bn)))) {
            best = j;
            bc = cnt;
            bt = tie;
            bn = nv;
          }
        }
      }
      for (int a = 0; a < nm; ++a) chosen_[li * nvol + group_members_[a]] = 0;
      chosen_[li * nvol + best] = 1;
      rows_before += 2 * counts[best];
    }
  }
  {
    int64_t mand = 0;
    for (int j = 0; j < nvol; ++j)
      if (mandatory_[j]) mand += counts[j];
    rows_before += 2 * static_cast<int64_t>(L) * mand;
  }

  // ---- kept rows: s = 0 rows by (link, vertex), then s = 1 rows
  int N = 0;
  for (int pass = 0; pass < 2; ++pass) {
    const std::vector<uint8_t>& live = pass == 0 ? live1_ : live2_;
    for (int li = 0; li < L; ++li)
      for (int k = 0; k < K; ++k) {
        const size_t pv = static_cast<size_t>(li) * nvol + vid_[k];
        const bool act = chosen_[pv] && !inactive_[pv];
        if (act && (!p_.preprocess || live[li * K + k])) ++N;
      }
  }
  if (rows_C.rows() < N) {
    rows_C.resize(std::max<Eigen::Index>(N, 2 * rows_C.rows()), n);
    rows_f.resize(rows_C.rows());
  }
  grow(rows_link, N);
  grow(rows_volume, N);
  int r = 0;
  for (int pass = 0; pass < 2; ++pass) {
    const std::vector<uint8_t>& live = pass == 0 ? live1_ : live2_;
    const std::vector<double>& R = pass == 0 ? R1_ : R2_;
    for (int li = 0; li < L; ++li)
      for (int k = 0; k < K; ++k) {
        const size_t pv = static_cast<size_t>(li) * nvol + vid_[k];
        const bool act = chosen_[pv] && !inactive_[pv];
        if (!(act && (!p_.preprocess || live[li * K + k]))) continue;
        const double* src = &R[(static_cast<size_t>(li) * K + k) * n];
        for (int c = 0; c < n; ++c) rows_C(r, c) = src[c];
        rows_f[r] = f_row_[li * K + k];
        rows_link[r] = moving_[li];
        rows_volume[r] = vid_[k];
        ++r;
      }
  }
  n_rows = N;
  int64_t skipped = 0;
  for (size_t i = 0; i < LV; ++i) skipped += inactive_[i];

  // ---- smallest separation robot <-> occupancy
  double min_d = kInf;
  int64_t flat = 0;
  {
    // masked(li, j): mandatory: exact or inf; a group's first member: largest member distance
    bool first = true;
    for (int li = 0; li < L; ++li)
      for (int j = 0; j < nvol; ++j) {
        double val = kInf;
        const size_t pv = static_cast<size_t>(li) * nvol + j;
        if (mandatory_[j]) {
          val = std::isfinite(sep_[pv]) ? sep_[pv] : kInf;
        } else {
          int first_member = -1;
          for (int a = 0; a < nvol; ++a)
            if (vol_group[a] == vol_group[j]) {
              first_member = a;
              break;
            }
          if (first_member == j) {
            double g = -kInf;
            for (int a = 0; a < nvol; ++a)
              if (vol_group[a] == vol_group[j]) {
                const size_t pa = static_cast<size_t>(li) * nvol + a;
                const double known = std::isfinite(sep_[pa]) ? sep_[pa] : sep_lb_[pa];
                g = std::max(g, known);
              }
            val = g;
          }
        }
        if (first || val < min_d) {
          min_d = val;
          flat = static_cast<int64_t>(pv);
          first = false;
        }
      }
  }
  grow(undecided_, LV);
  int nund = 0;
  for (int li = 0; li < L; ++li)
    for (int j = 0; j < nvol; ++j) {
      const size_t pv = static_cast<size_t>(li) * nvol + j;
      if (mandatory_[j] && !std::isfinite(sep_[pv]) && sep_lb_[pv] < min_d) undecided_[nund++] = static_cast<int64_t>(pv);
    }
  if (nund > 0) {
    t_d = now_ms();
    // stable insertion sort by the lower bound (std::stable_sort would allocate a buffer)
    for (int a = 1; a < nund; ++a) {
      const int64_t key = undecided_[a];
      int b = a - 1;
      while (b >= 0 && sep_lb_[undecided_[b]] > sep_lb_[key]) {
        undecided_[b + 1] = undecided_[b];
        --b;
      }
      undecided_[b + 1] = key;
    }
    grow(one_, LV);
    std::fill(one_.begin(), one_.begin() + LV, 0);
    for (int u = 0; u < nund; ++u) {
      const int64_t idx = undecided_[u];
      if (sep_lb_[idx] >= min_d) break;
      one_[idx] = 1;
      separations(verts, counts, starts_.data(), vol_radius, nvol, one_, sep_, queries);
      one_[idx] = 0;
      if (sep_[idx] < min_d) {
        min_d = sep_[idx];
        flat = idx;
      }
    }
    dist_ms += now_ms() - t_d;
  }
  diag[D_ROWS_BEFORE] = static_cast<double>(rows_before);
  diag[D_PAIRS_TOTAL] = static_cast<double>(LV);
  diag[D_PAIRS_SKIPPED] = static_cast<double>(skipped);
  diag[D_DISTANCE_QUERIES] = queries;
  diag[D_MIN_DISTANCE] = min_d;
  if (std::isfinite(min_d)) {
    diag[D_MIN_DISTANCE_LINK] = moving_[flat / nvol];
    diag[D_MIN_DISTANCE_VOLUME] = static_cast<double>(flat % nvol);
  }
  diag[D_T_DISTANCES] = dist_ms;
}

// ----------------------------------------------------------------------------- cost (controller.py _assemble_cost)
void Tick::assemble_cost(const double* ref_pos, const double* ref_vel, const double* ref_rot, const double* ref_angvel) {
  const double dt = p_.dt, kp = p_.position_gain, ko = p_.orientation_gain;
  const auto Jl = tcp_jacobian.topRows<3>();
  const auto Ja = tcp_jacobian.bottomRows<3>();
  const Eigen::Vector3d c_l = tcp_drift.head<3>(), c_a = tcp_drift.tail<3>();
  const Eigen::Vector3d v_l = tcp_velocity.head<3>(), v_a = tcp_velocity.tail<3>();
  const Eigen::Vector3d x = tcp_position;
  Eigen::Vector3d x_pred, b_v, b_p, b_o;
  for (int i = 0; i < 3; ++i) x_pred[i] = (x[i] + dt * v_l[i]) + 0.5 * dt * dt * c_l[i];
  for (int i = 0; i < 3; ++i)
    b_v[i] = -(((v_l[i] + dt * c_l[i]) - ref_vel[i]) - kp * (ref_pos[i] - x_pred[i])) / dt;
  for (int i = 0; i < 3; ++i) b_p[i] = -(x_pred[i] - ref_pos[i]) / dt;
  Eigen::Matrix3d Rref;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Rref(r, c) = ref_rot[3 * r + c];
  const Eigen::Matrix3d Rerr = Rref * tcp_rotation.transpose();
  const Eigen::Vector3d e_R = pinocchio::log3(Rerr);
  for (int i = 0; i < 3; ++i) b_o[i] = -(((v_a[i] + dt * c_a[i]) - ref_angvel[i]) - ko * e_R[i]) / dt;
  const double sv = sqrt_w_[0], sp = sqrt_w_[1], so = sqrt_w_[2];
  const double gv = 1.0 + 0.5 * kp * dt;
  for (int c = 0; c < n_; ++c)
    for (int i = 0; i < 3; ++i) {
      A_ls_(i, c) = (gv * Jl(i, c)) * sv;
      A_ls_(3 + i, c) = (0.5 * dt * Jl(i, c)) * sp;
      A_ls_(6 + i, c) = Ja(i, c) * so;
    }
  for (int i = 0; i < 3; ++i) {
    b_ls_[i] = b_v[i] * sv;
    b_ls_[3 + i] = b_p[i] * sp;
    b_ls_[6 + i] = b_o[i] * so;
  }
  H_.noalias() = A_ls_.transpose() * A_ls_;
  for (int i = 0; i < n_; ++i) H_(i, i) += p_.regularisation;
  g_.noalias() = A_ls_.transpose() * b_ls_;
  g_ *= -1.0;
  // joint damping 1/2 W_q |qdot + dt u|^2 / dt^2 = 1/2 W_q |u + qdot/dt|^2 (+ const)
  const double wq = p_.weight_joint_velocity;
  if (wq > 0.0)
    for (int i = 0; i < n_; ++i) {
      H_(i, i) += wq;
      g_[i] += (wq * v_[i]) / dt;
    }
}

// ----------------------------------------------------------------------------- QP (qp.py DenseQP.solve)
int Tick::solve(int m, bool& retried, int& iterations, int& status) {
  using proxsuite::proxqp::InitialGuessStatus;
  using proxsuite::proxqp::QPSolverOutput;
  int cap = kMinTier;
  while (cap < m) cap *= 2;
  retried = false;
  if (!proxqp_runs(p_, cap)) {  // the budget leaves ProxQP too few iterations here: DAQP solves
    last_tier_ = cap;
    iterations = 0;
    status = static_cast<int>(QPSolverOutput::PROXQP_NOT_RUN);
    diag[D_TIER] = cap;
    return 0;
  }
  auto it = tiers_.find(cap);
  if (it == tiers_.end()) {
    Tier& t = tiers_[cap];
    t.capacity = cap;
    t.C = Mat::Zero(cap, n_);
    t.l = Vec::Constant(cap, -kBig);
    t.u = Vec::Constant(cap, kBig);
    t.qp = std::make_unique<proxsuite::proxqp::dense::QP<double>>(n_, 0, cap, true);
    configure(t);
    it = tiers_.find(cap);
  }
  Tier& t = it->second;
  t.C.topRows(m) = C_.topRows(m);
  t.l.head(m) = lb_.head(m);
  t.u.head(m) = ub_.head(m);
  if (t.used > m) {
    t.C.middleRows(m, t.used - m).setZero();
    t.l.segment(m, t.used - m).setConstant(-kBig);
    t.u.segment(m, t.used - m).setConstant(kBig);
  }
  t.used = m;
  auto& qp = *t.qp;
  Mat A0n = Mat::Zero(0, n_);
  Vec b0 = Vec::Zero(0);
  if (!t.initialised) {
    qp.init(H_, g_, A0n, b0, t.C, t.l, t.u, box_lo, box_hi, true);
    t.initialised = true;
  } else {
    qp.update(H_, g_, A0n, b0, t.C, t.l, t.u, box_lo, box_hi, false);
  }
  const bool warm = t.has_result && last_tier_ == cap;
  qp.settings.initial_guess = warm ? InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT : InitialGuessStatus::NO_INITIAL_GUESS;
  qp.solve();
  retried = false;
  // cold retry only after a warm start that ended in a (possibly false) infeasibility verdict; an
  // attempt that ran out of its budget goes straight to DAQP
  if (qp.results.info.status != QPSolverOutput::PROXQP_SOLVED && warm &&
      qp.results.info.status != QPSolverOutput::PROXQP_MAX_ITER_REACHED) {
    retried = true;
    qp.settings.initial_guess = InitialGuessStatus::NO_INITIAL_GUESS;
    qp.solve();
  }
  // (no third attempt with a recomputed preconditioner: DAQP solves what ProxQP does not)
  const bool solved = qp.results.info.status == QPSolverOutput::PROXQP_SOLVED;
  t.has_result = solved;
  last_tier_ = cap;
  if (solved) x_ = qp.results.x;
  iterations = static_cast<int>(qp.results.info.iter);
  status = static_cast<int>(qp.results.info.status);
  diag[D_TIER] = cap;
  return solved ? 1 : 0;
}

// One DAQP workspace per row-capacity tier, set up once (DAQP allocates in its setup) and then
// updated in place every call: a failed tick (certificate, fallback solve) allocates nothing.
// Rows beyond this tick's are zero with infinite bounds (never active).
struct DaqpSlot {
  int n = 0, cap = 0, used = 0;
  std::vector<double> H, f, A, bu, bl, x, lam;
  std::vector<int> sense;
  DAQPProblem qp;
  DAQPWorkspace work;
  DAQPSettings settings;
  bool ready = false;
  DaqpSlot(int n_, int cap_) : n(n_), cap(cap_) {
    const int mt = n + cap;
    H.assign(static_cast<size_t>(n) * n, 0.0);
    for (int i = 0; i < n; ++i) H[i * n + i] = 1.0;
    f.assign(n, 0.0);
    A.assign(static_cast<size_t>(cap) * n, 0.0);
    bu.assign(mt, DAQP_INF);
    bl.assign(mt, -DAQP_INF);
    for (int i = 0; i < n; ++i) {
      bu[i] = 1.0;
      bl[i] = -1.0;
    }
    x.assign(n, 0.0);
    lam.assign(mt, 0.0);
    sense.assign(mt, 0);
    std::memset(&qp, 0, sizeof(qp));
    qp.n = n;
    qp.m = mt;
    qp.ms = n;
    qp.H = H.data();
    qp.f = f.data();
    qp.A = A.data();
    qp.bupper = bu.data();
    qp.blower = bl.data();
    qp.sense = sense.data();
    qp.break_points = nullptr;
    qp.nh = 0;
    qp.problem_type = 0;
    std::memset(&work, 0, sizeof(work));
    daqp_default_settings(&settings);
    work.settings = &settings;
    ready = setup_daqp(&qp, &work, nullptr) >= 0;
  }
  ~DaqpSlot() {
    if (!ready) return;
    work.settings = nullptr;
    free_daqp_workspace(&work);
    free_daqp_ldp(&work);
  }
  DaqpSlot(const DaqpSlot&) = delete;
  DaqpSlot& operator=(const DaqpSlot&) = delete;
};

Tick::~Tick() = default;

// DAQP on this tick's QP (box first, then the rows); least_norm: H = I, f = 0 (feasibility only).
// Returns DAQP's exit flag (>= 1 solved: x in cert_x_; -1 infeasible, certified).
int Tick::run_daqp(int m, bool least_norm, int& iters) {
  const int n = n_;
  int cap = kMinTier;
  while (cap < m) cap *= 2;
  auto it = daqp_.find(cap);
  if (it == daqp_.end()) it = daqp_.emplace(cap, std::make_unique<DaqpSlot>(n, cap)).first;  // once per tier
  DaqpSlot& d = *it->second;
  if (!d.ready) return DAQP_EXIT_UNSUPPORTED;
  for (int i = 0; i < n; ++i) {
    d.bu[i] = box_hi[i];
    d.bl[i] = box_lo[i];
    d.f[i] = least_norm ? 0.0 : g_[i];
    for (int j = 0; j < n; ++j) d.H[i * n + j] = least_norm ? (i == j ? 1.0 : 0.0) : H_(i, j);
  }
  for (int r = 0; r < m; ++r) {
    for (int c = 0; c < n; ++c) d.A[static_cast<size_t>(r) * n + c] = C_(r, c);
    d.bu[n + r] = ub_[r];
    d.bl[n + r] = lb_[r] > -1e19 ? lb_[r] : -DAQP_INF;
  }
  for (int r = m; r < d.used; ++r) {  // clear what an earlier call left beyond this call's rows
    for (int c = 0; c < n; ++c) d.A[static_cast<size_t>(r) * n + c] = 0.0;
    d.bu[n + r] = DAQP_INF;
    d.bl[n + r] = -DAQP_INF;
  }
  d.used = m;
  std::fill(d.sense.begin(), d.sense.end(), 0);
  reset_daqp_workspace(&d.work);  // cold start, as a one-shot daqp_quadprog
  const int mask = DAQP_UPDATE_Rinv | DAQP_UPDATE_M | DAQP_UPDATE_v | DAQP_UPDATE_d | DAQP_UPDATE_sense |
                   DAQP_UPDATE_unconstrained;
  int flag = daqp_update_ldp(mask, &d.work, &d.qp);
  if (flag < 0) {
    reset_daqp_workspace(&d.work);
    return flag;
  }
  DAQPResult res;
  std::memset(&res, 0, sizeof(res));
  res.x = d.x.data();
  res.lam = d.lam.data();
  daqp_solve(&res, &d.work);
  iters += res.iter;
  if (res.exitflag >= 1)
    for (int i = 0; i < n; ++i) cert_x_[i] = d.x[i];
  return res.exitflag;
}

int Tick::fill_daqp(int m, bool least_norm) { return n_ + m; }  // kept for the header; data live in DaqpSlot

// DAQP (exact dual active set): 1 feasible, 0 infeasible, -1 undecided. Feasibility does not
// depend on the cost: the least-norm problem (H = I, f = 0) is the best conditioned question.
int Tick::certify(int m) {
  int iters = 0;
  grow(cert_x_, n_);
  const int flag = run_daqp(m, true, iters);
  diag[D_CERT_ITERATIONS] += iters;
  diag[D_CERT_EXITFLAG] = flag;
  if (flag == DAQP_EXIT_INFEASIBLE) return 0;
  if (flag >= 1) return 1;
  return -1;
}

// The tick's QP solved by DAQP (the selectable solver, and ProxQP's fallback); no allocation
int Tick::solve_daqp(int m, int& iterations, int& status) {
  iterations = 0;
  grow(cert_x_, n_);
  status = run_daqp(m, false, iterations);
  diag[D_CERT_EXITFLAG] = status;
  if (status >= 1) {
    for (int i = 0; i < n_; ++i) x_[i] = cert_x_[i];
    return 1;
  }
  return 0;
}

// ----------------------------------------------------------------------------- brake / finish
void Tick::finish(const double* q, const double* v) {
  const double dt = p_.dt;
  for (int i = 0; i < n_; ++i) {
    qdot_next[i] = v[i] + dt * u_out[i];
    q_next[i] = (q[i] + dt * v[i]) + 0.5 * dt * dt * u_out[i];
  }
  last_q = q_next;
  last_v = qdot_next;
  has_last = true;
}

int Tick::brake(const double* q, const double* v, int status) {
  if (diag[D_MIN_DISTANCE] == kInf && !(static_cast<int>(diag[D_STAGES_SET]) & 4)) diag[D_MIN_DISTANCE] = kNaN;
  const double dt = p_.dt;
  for (int i = 0; i < n_; ++i) u_out[i] = std::min(std::max(-v[i] / dt, -amax_[i]), amax_[i]);
  finish(q, v);
  return status;
}

// ----------------------------------------------------------------------------- the tick (controller.py _step)
int Tick::step(const double* q, const double* v, const double* ref_pos, const double* ref_vel, const double* ref_rot,
               const double* ref_angvel, const double* verts, int K, const int64_t* counts, const double* vol_radius,
               const int64_t* vol_group, int nvol) {
  const double t0 = now_ms();
  diag.fill(0.0);
  diag[D_MIN_DISTANCE] = kInf;
  diag[D_MIN_DISTANCE_LINK] = -1;
  diag[D_MIN_DISTANCE_VOLUME] = -1;
  diag[D_QP_STATUS] = -1;
  reason[0] = 0;
  qp_status_name.clear();
  n_rows = 0;
  // ---- input checks (the reason text is written by the Python wrapper, from D_INVALID_WHAT)
  auto invalid = [&](int what, int index) {
    diag[D_INVALID_WHAT] = what;
    diag[D_INVALID_INDEX] = index;
    diag[D_MIN_DISTANCE] = kNaN;
    diag[D_T_TOTAL] = now_ms() - t0;
    return static_cast<int>(BRAKE_INVALID_INPUT);
  };
  for (int i = 0; i < n_; ++i)
    if (!std::isfinite(q[i])) return invalid(1, i);
  for (int i = 0; i < n_; ++i)
    if (!std::isfinite(v[i])) return invalid(2, i);
  for (int i = 0; i < n_; ++i)
    if (q[i] < qmin_[i] - 1e-6 || q[i] > qmax_[i] + 1e-6) return invalid(3, i);
  for (int i = 0; i < 3; ++i)
    if (!std::isfinite(ref_pos[i])) return invalid(4, 0);
  for (int i = 0; i < 3; ++i)
    if (!std::isfinite(ref_vel[i])) return invalid(4, 1);
  for (int i = 0; i < 9; ++i)
    if (!std::isfinite(ref_rot[i])) return invalid(4, 2);
  for (int i = 0; i < 3; ++i)
    if (!std::isfinite(ref_angvel[i])) return invalid(4, 3);
  {
    const double* R = ref_rot;
    const double det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) +
                       R[2] * (R[3] * R[7] - R[4] * R[6]);
    double dev = 0.0;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        double s = 0.0;
        for (int k = 0; k < 3; ++k) s += R[3 * k + a] * R[3 * k + b];
        dev = std::max(dev, std::fabs(s - (a == b ? 1.0 : 0.0)));
      }
    if (det < 0.0 || dev > 1e-6) return invalid(5, 0);
  }
  {
    int64_t total = 0;
    for (int j = 0; j < nvol; ++j) {
      if (counts[j] < 1) return invalid(6, j);
      if (!(std::isfinite(vol_radius[j]) && vol_radius[j] >= 0.0)) return invalid(7, j);
      total += counts[j];
    }
    if (total != K) return invalid(8, 0);
    for (int j = 0; j < nvol; ++j)
      if (counts[j] > kMaxCoreVertices) return invalid(10, j);  // too many: the wrapper uses the reference
    for (int j = 0, k = 0; j < nvol; ++j)
      for (int64_t i = 0; i < counts[j]; ++i, ++k)
        for (int a = 0; a < 3; ++a)
          if (!std::isfinite(verts[3 * k + a])) return invalid(9, j);
  }
  const double dt = p_.dt;
  int stages = 0;
  auto finish_time = [&]() {
    diag[D_STAGES_SET] = stages;
    diag[D_T_TOTAL] = now_ms() - t0;
  };

  // 1. kinematics
  double t = now_ms();
  forward(q, v);
  const double t_kin = now_ms();
  diag[D_T_KINEMATICS] = t_kin - t;
  stages |= 1;

  // 2. joint box
  if (!joint_box()) {
    int i = 0;
    while (!(box_lo[i] > box_hi[i])) ++i;
    std::snprintf(reason, sizeof(reason), "joint limits infeasible on %s: u in [%.4g, %.4g]", names[i].c_str(),
                  box_lo[i], box_hi[i]);
    diag[D_STAGES_SET] = stages;
    const int st = brake(q, v, BRAKE_INFEASIBLE);
    finish_time();
    return st;
  }
  double w_lo[64], w_hi[64];
  for (int i = 0; i < n_; ++i) {
    w_lo[i] = v[i] + dt * box_lo[i];
    w_hi[i] = v[i] + dt * box_hi[i];
  }

  // 3. distances + safety rows
  build_rows(verts, K, counts, vol_radius, vol_group, nvol, w_lo, w_hi);
  const double t_rows = now_ms();
  diag[D_ROWS_AFTER] = n_rows;
  diag[D_T_CONSTRAINTS] = (t_rows - t_kin) - diag[D_T_DISTANCES];
  stages |= 2 | 4;
  if (n_rows > p_.max_safety_rows) {
    std::snprintf(reason, sizeof(reason), "%d safety rows after pre-processing exceed max_safety_rows=%d", n_rows,
                  p_.max_safety_rows);
    diag[D_STAGES_SET] = stages;
    const int st = brake(q, v, BRAKE_INFEASIBLE);
    finish_time();
    return st;
  }

  // 4. QP assembly
  assemble_cost(ref_pos, ref_vel, ref_rot, ref_angvel);
  const int m = 6 + n_rows;
  if (C_.rows() < m) {
    const Eigen::Index cap = std::max<Eigen::Index>(m, 2 * C_.rows());
    C_.resize(cap, n_);
    lb_.resize(cap);
    ub_.resize(cap);
    Cu_.resize(cap);
    norms_.resize(cap);
  }
  {  // tcp_rows (cartesian.py)
    const double vmax = p_.tcp_velocity_max, amax = p_.tcp_acceleration_max;
    for (int i = 0; i < 3; ++i) {
      for (int c = 0; c < n_; ++c) {
        C_(i, c) = dt * tcp_jacobian(i, c);
        C_(3 + i, c) = tcp_jacobian(i, c);
      }
      const double base = tcp_velocity[i] + dt * tcp_drift[i];
      lb_[i] = -vmax - base;
      ub_[i] = vmax - base;
      lb_[3 + i] = -amax - tcp_drift[i];
      ub_[3 + i] = amax - tcp_drift[i];
    }
  }
  for (int r = 0; r < n_rows; ++r) {
    double cq = 0.0;
    for (int c = 0; c < n_; ++c) {
      C_(6 + r, c) = dt * rows_C(r, c);
      cq += rows_C(r, c) * v[c];
    }
    ub_[6 + r] = rows_f[r] - cq;
    lb_[6 + r] = -1e20;
  }
  for (int r = 0; r < m; ++r) {
    double s = 0.0;
    for (int c = 0; c < n_; ++c) s += C_(r, c) * C_(r, c);
    double nr = std::sqrt(s);
    if (nr == 0.0) nr = 1.0;
    for (int c = 0; c < n_; ++c) C_(r, c) /= nr;
    ub_[r] /= nr;
    if (r < 6) lb_[r] /= nr;
  }
  const double t_asm = now_ms();
  bool retried = false;
  int iters = 0, qst = -1;
  const int ok = p_.solver == 1 ? solve_daqp(m, iters, qst) : solve(m, retried, iters, qst);
  const double t_solve = now_ms();
  diag[D_T_ASSEMBLY] = t_asm - t_rows;
  diag[D_T_SOLVE] = t_solve - t_asm;
  stages |= 8 | 16;
  diag[D_RETRIED] = retried;
  diag[D_QP_STATUS] = qst;
  diag[D_QP_ITERATIONS] = iters;
  if (p_.solver == 1) {
    static const char* names[] = {"DAQP_EXIT_UNSUPPORTED", "DAQP_EXIT_TIMELIMIT", "DAQP_EXIT_OVERDETERMINED_INITIAL",
                                  "DAQP_EXIT_NONCONVEX", "DAQP_EXIT_ITERLIMIT", "DAQP_EXIT_UNBOUNDED", "DAQP_EXIT_CYCLE",
                                  "DAQP_EXIT_INFEASIBLE", "DAQP_EXIT_UNKNOWN", "DAQP_EXIT_OPTIMAL", "DAQP_EXIT_SOFT_OPTIMAL",
                                  "DAQP_EXIT_CONSTRAINED_POINT", "DAQP_EXIT_OPTIMAL_INEXACT", "DAQP_EXIT_FEASIBLE"};
    qp_status_name = (qst >= -8 && qst <= 5) ? names[qst + 8] : "DAQP_EXIT_UNKNOWN";
    diag[D_QP_STATUS] = -1;
  } else {
    qp_status_name = proxqp_status_name(qst);
  }
  int ok2 = ok;
  int dflag = 1;
  if (!ok && p_.solver == 0) {
    // ProxQP failed within its iteration budget: the same QP by DAQP (exact, microseconds, no
    // allocation); its solution is verified below like ProxQP's
    int diters = 0, dst = 0;
    ok2 = solve_daqp(m, diters, dst);
    dflag = dst;
    diag[D_CERT_ITERATIONS] = diters;
    if (ok2) diag[D_FALLBACK] = 1;
  } else if (!ok) {
    dflag = qst;
  }
  if (!ok2) {
    // DAQP's infeasibility verdict on the tick's own QP is a certificate; anything else: ask the
    // least-norm feasibility question
    const int feasible = dflag == DAQP_EXIT_INFEASIBLE ? 0 : certify(m);
    const bool infeasible = feasible == 0;
    std::snprintf(reason, sizeof(reason), "QP %s after %s: %s", qp_status_name.c_str(),
                  retried ? "cold retry" : "first solve",
                  dflag == DAQP_EXIT_INFEASIBLE ? "infeasible problem (DAQP certificate)"
                  : infeasible ? "infeasible problem (LP certificate)"
                               : (feasible == 1 ? "feasible problem" : "feasibility undecided (DAQP did not converge)"));
    diag[D_STAGES_SET] = stages;
    const int st = brake(q, v, infeasible ? BRAKE_INFEASIBLE : BRAKE_SOLVER_FAILURE);
    finish_time();
    return st;
  }
  for (int i = 0; i < n_; ++i) u_out[i] = x_[i];
  for (int i = 0; i < n_; ++i)
    if (!std::isfinite(u_out[i])) {
      std::snprintf(reason, sizeof(reason), "QP returned a non-finite command");
      diag[D_STAGES_SET] = stages;
      const int st = brake(q, v, BRAKE_NONFINITE);
      finish_time();
      return st;
    }
  // 5. verification
  for (int i = 0; i < n_; ++i) u_out[i] = std::min(std::max(u_out[i], box_lo[i]), box_hi[i]);
  double viol = 0.0;
  int active = 0;
  for (int r = 0; r < m; ++r) {
    double s = 0.0;
    for (int c = 0; c < n_; ++c) s += C_(r, c) * u_out[c];
    Cu_[r] = s;
    viol = std::max(viol, std::max(s - ub_[r], lb_[r] - s));
    if (r >= 6 && ub_[r] - s <= 1e-7 * std::max(1.0, std::fabs(ub_[r]))) ++active;
  }
  diag[D_MAX_VIOLATION] = viol;
  if (viol > p_.verify_tolerance) {
    std::snprintf(reason, sizeof(reason), "solution violates a constraint by %.3g", viol);
    diag[D_STAGES_SET] = stages;
    const int st = brake(q, v, BRAKE_VERIFICATION);
    finish_time();
    return st;
  }
  diag[D_ACTIVE_ROWS] = active;
  finish(q, v);
  finish_time();
  return SOLVED;
}

}  // namespace safe_traj
