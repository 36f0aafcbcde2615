// Stop verification in C++: a port of safe_traj/robot/controller/verification.py
// StopVerifier.verify (the oracle; see its module docstring for the derivation of the per-link
// bound eps_l and for why the check is conservative). Every block names the numpy code it ports;
// the order of the coal queries (chunk, link, volume) is the reference's, so the first contact
// found, and therefore the verdict, the separation and the reason, are the same.
#include "tick.hpp"

#include <pinocchio/algorithm/kinematics.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace safe_traj {

namespace {
constexpr double kInfV = std::numeric_limits<double>::infinity();
template <typename T>
void grow_to(std::vector<T>& v, size_t n) {
  if (v.size() < n) v.resize(n);
}
}  // namespace

void Tick::set_verifier(const Vec& reach, const RowMat& support, int chunk_ticks, double margin, double limit_tol) {
  const int L = static_cast<int>(moving_.size());
  if (reach.size() != L || support.rows() != L || support.cols() != n_)
    throw std::invalid_argument("set_verifier: reach must be (L,) and support (L, n) for the L moving links");
  if (chunk_ticks < 1) throw std::invalid_argument("set_verifier: chunk_ticks must be >= 1");
  v_reach_ = reach;
  v_support_ = support;
  v_chunk_ = chunk_ticks;
  v_margin_ = margin;
  v_limit_tol_ = limit_tol;
  vdata_ = pinocchio::Data(model_);
  vq_ = Vec::Zero(n_);
  v_robot_ = std::make_shared<ReusableConvex>();
  verifier_ready_ = true;
}

// model.py capsule_endpoints: one forwardKinematics(q) pass, positions only
void Tick::link_endpoints(const double* q, double* A, double* B) {
  for (int i = 0; i < n_; ++i) vq_[i] = q[i];
  pinocchio::forwardKinematics(model_, vdata_, vq_);
  const int L = static_cast<int>(moving_.size());
  for (int li = 0; li < L; ++li) {
    const int l = moving_[li];
    for (int e = 0; e < 2; ++e) {
      const int k = e == 0 ? l : m_caps_ + l;
      const auto& M = vdata_.oMi[point_parent_[k]];
      const Eigen::Matrix3d& R = M.rotation();
      const Eigen::Vector3d& t = M.translation();
      double* out = (e == 0 ? A : B) + 3 * li;
      for (int r = 0; r < 3; ++r)
        out[r] = (R(r, 0) * point_local_(k, 0) + R(r, 1) * point_local_(k, 1) + R(r, 2) * point_local_(k, 2)) + t[r];
    }
  }
}

VerifyResult Tick::verify_stop(const double* q, const double* qd, const double* u, const double* Q, const double* V,
                               const double* U, int K, const double* edges, int S, const int64_t* slice_ptr,
                               const int64_t* slice_idx, const double* verts, const int64_t* counts,
                               const double* radii, int nvol) {
  VerifyResult res;
  const int n = n_, L = static_cast<int>(moving_.size());
  const double dt = p_.dt;
  // ---- chunk boundaries: states, times, per-joint |qd| and |qdd| bounds (verification.py)
  v_b_.clear();
  if (K > 0) {
    for (int i = 0; i < K; i += v_chunk_) v_b_.push_back(i);
    v_b_.push_back(K);
  } else {
    v_b_.push_back(0);
  }
  const int nb = static_cast<int>(v_b_.size());
  const int Cplan = K > 0 ? nb - 1 : 1;
  const int off = u ? 1 : 0;
  const int C = K > 0 ? Cplan + off : 1;
  grow_to(v_vel_, static_cast<size_t>(C) * n);
  grow_to(v_acc_, static_cast<size_t>(C) * n);
  grow_to(v_t_, static_cast<size_t>(C) + 1);
  v_states_.assign(static_cast<size_t>(C) + 1, nullptr);
  if (K > 0) {
    for (int c = 0; c < Cplan; ++c) {
      double* vel = &v_vel_[static_cast<size_t>(c + off) * n];
      double* acc = &v_acc_[static_cast<size_t>(c + off) * n];
      for (int i = 0; i < n; ++i) {
        double mv = 0.0, ma = 0.0;
        for (int r = v_b_[c]; r <= v_b_[c + 1]; ++r) mv = std::max(mv, std::fabs(V[static_cast<size_t>(r) * n + i]));
        for (int r = v_b_[c]; r < v_b_[c + 1]; ++r) ma = std::max(ma, std::fabs(U[static_cast<size_t>(r) * n + i]));
        vel[i] = mv;
        acc[i] = ma;
      }
    }
    for (int i = 0; i < nb; ++i) {
      v_states_[i + off] = Q + static_cast<size_t>(v_b_[i]) * n;
      v_t_[i + off] = u ? dt + dt * static_cast<double>(v_b_[i]) : dt * static_cast<double>(v_b_[i]);
    }
    if (u) {
      for (int i = 0; i < n; ++i) {
        v_vel_[i] = std::max(std::fabs(qd[i]), std::fabs(V[i]));
        v_acc_[i] = std::fabs(u[i]);
      }
      v_states_[0] = q;
      v_t_[0] = 0.0;
    }
  } else {  // at rest: the robot standing still over one tick (or the command's tick, then rest)
    for (int i = 0; i < n; ++i) {
      v_vel_[i] = u ? std::max(std::fabs(qd[i]), std::fabs(V[i])) : 0.0;
      v_acc_[i] = u ? std::fabs(u[i]) : 0.0;
    }
    v_states_[0] = u ? q : Q;
    v_states_[1] = Q;
    v_t_[0] = 0.0;
    v_t_[1] = dt;
  }
  const double duration = v_t_[C];
  res.duration = duration;
  res.chunks = C;
  // ---- the stop must be executable: every joint within its position limits (any plan row)
  for (int i = 0; i < n; ++i)
    for (int r = 0; r <= K; ++r) {
      const double x = Q[static_cast<size_t>(r) * n + i];
      if (x > qmax_[i] + v_limit_tol_ || x < qmin_[i] - v_limit_tol_) {
        res.code = 1;
        res.joint = i;
        res.min_separation = -kInfV;
        return res;
      }
    }
  // ---- human volumes per chunk (TimedOccupancy.during)
  if (duration > edges[S] + 1e-12) {
    res.code = 2;
    res.min_separation = -kInfV;
    return res;
  }
  grow_to(v_mask_, static_cast<size_t>(C) * nvol);
  grow_to(v_any_, static_cast<size_t>(nvol));
  std::fill(v_mask_.begin(), v_mask_.begin() + static_cast<size_t>(C) * nvol, 0);
  std::fill(v_any_.begin(), v_any_.begin() + nvol, 0);
  bool any = false;
  for (int c = 0; c < C; ++c) {
    const double t0 = v_t_[c], t1 = v_t_[c + 1];
    int lo = static_cast<int>(std::upper_bound(edges, edges + S + 1, t0) - edges) - 1;  // searchsorted right
    int hi = static_cast<int>(std::lower_bound(edges, edges + S + 1, t1) - edges);      // searchsorted left
    lo = std::max(lo, 0);
    hi = std::max(std::min(hi, S), lo + 1);
    for (int s = lo; s < hi; ++s)
      for (int64_t a = slice_ptr[s]; a < slice_ptr[s + 1]; ++a) {
        const int64_t j = slice_idx[a];
        v_mask_[static_cast<size_t>(c) * nvol + j] = 1;
        v_any_[j] = 1;
        any = true;
      }
  }
  if (!any) {
    res.verified = 1;
    res.min_separation = kInfV;
    return res;
  }
  // human bounding spheres (VolumeShape centre / core_radius) of the volumes any chunk sees
  grow_to(v_hc_, 3 * static_cast<size_t>(nvol));
  grow_to(v_hr_, static_cast<size_t>(nvol));
  grow_to(v_start_, static_cast<size_t>(nvol));
  {
    int64_t s0 = 0;
    for (int j = 0; j < nvol; ++j) {
      v_start_[j] = s0;
      s0 += counts[j];
    }
  }
  for (int j = 0; j < nvol; ++j) {
    if (!v_any_[j]) continue;
    const double* v = verts + 3 * v_start_[j];
    double lo[3] = {v[0], v[1], v[2]}, hi[3] = {v[0], v[1], v[2]};
    for (int64_t i = 1; i < counts[j]; ++i)
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], v[3 * i + a]);
        hi[a] = std::max(hi[a], v[3 * i + a]);
      }
    double* c = &v_hc_[3 * j];
    for (int a = 0; a < 3; ++a) c[a] = 0.5 * (lo[a] + hi[a]);
    double best = -kInfV;
    for (int64_t i = 0; i < counts[j]; ++i) {
      const double dx = v[3 * i] - c[0], dy = v[3 * i + 1] - c[1], dz = v[3 * i + 2] - c[2];
      best = std::max(best, (dx * dx + dy * dy) + dz * dz);
    }
    v_hr_[j] = std::sqrt(best) + radii[j];
  }
  // ---- robot chunk volumes: link ends at every chunk boundary
  grow_to(v_A_, static_cast<size_t>(C + 1) * L * 3);
  grow_to(v_B_, static_cast<size_t>(C + 1) * L * 3);
  for (int i = 0; i <= C; ++i)
    link_endpoints(v_states_[i], &v_A_[static_cast<size_t>(i) * L * 3], &v_B_[static_cast<size_t>(i) * L * 3]);
  grow_to(v_rc_, static_cast<size_t>(C) * L * 3);
  grow_to(v_rr_, static_cast<size_t>(C) * L);
  grow_to(v_rad_, static_cast<size_t>(C) * L);
  for (int c = 0; c < C; ++c) {
    const double tau = v_t_[c + 1] - v_t_[c];
    const double* vel = &v_vel_[static_cast<size_t>(c) * n];
    const double* acc = &v_acc_[static_cast<size_t>(c) * n];
    for (int li = 0; li < L; ++li) {
      double sa = 0.0, sv = 0.0;
      for (int i = 0; i < n; ++i) {
        sa += acc[i] * v_support_(li, i);
        sv += vel[i] * v_support_(li, i);
      }
      const double eps = (tau * tau / 8.0) * v_reach_[li] * (sa + sv * sv);
      const double rad = radii_[moving_[li]] + eps;
      const double* pts[4] = {&v_A_[(static_cast<size_t>(c) * L + li) * 3], &v_B_[(static_cast<size_t>(c) * L + li) * 3],
                              &v_A_[(static_cast<size_t>(c + 1) * L + li) * 3],
                              &v_B_[(static_cast<size_t>(c + 1) * L + li) * 3]};
      double* rc = &v_rc_[(static_cast<size_t>(c) * L + li) * 3];
      for (int a = 0; a < 3; ++a) {
        double lo = pts[0][a], hi = pts[0][a];
        for (int k = 1; k < 4; ++k) {
          lo = std::min(lo, pts[k][a]);
          hi = std::max(hi, pts[k][a]);
        }
        rc[a] = 0.5 * (lo + hi);
      }
      double best = -kInfV;
      for (int k = 0; k < 4; ++k) {
        const double dx = pts[k][0] - rc[0], dy = pts[k][1] - rc[1], dz = pts[k][2] - rc[2];
        best = std::max(best, (dx * dx + dy * dy) + dz * dz);
      }
      v_rr_[static_cast<size_t>(c) * L + li] = std::sqrt(best) + rad;
      v_rad_[static_cast<size_t>(c) * L + li] = rad;
    }
  }
  // ---- bounding-sphere lower bounds (C, L, V); inf where the chunk does not see the volume
  const size_t CLV = static_cast<size_t>(C) * L * nvol;
  grow_to(v_lb_, CLV);
  double min_sep = kInfV;
  for (int c = 0; c < C; ++c)
    for (int li = 0; li < L; ++li) {
      const double* rc = &v_rc_[(static_cast<size_t>(c) * L + li) * 3];
      const double rr = v_rr_[static_cast<size_t>(c) * L + li];
      for (int j = 0; j < nvol; ++j) {
        double lb = kInfV;
        if (v_mask_[static_cast<size_t>(c) * nvol + j]) {
          const double* hc = &v_hc_[3 * j];
          const double dx = rc[0] - hc[0], dy = rc[1] - hc[1], dz = rc[2] - hc[2];
          lb = ((std::sqrt((dx * dx + dy * dy) + dz * dz) - rr) - v_hr_[j]);
        }
        v_lb_[(static_cast<size_t>(c) * L + li) * nvol + j] = lb;
        min_sep = std::min(min_sep, lb);
      }
    }
  // ---- coal GJK where the spheres cannot separate, in (chunk, link, volume) order
  int queries = 0;
  bool close_any = false;
  for (int c = 0; c < C; ++c)
    for (int li = 0; li < L; ++li) {
      bool robot_built = false;
      coal::Transform3s rtf;
      const coal::CollisionGeometry* robot = nullptr;
      for (int j = 0; j < nvol; ++j) {
        double& lb = v_lb_[(static_cast<size_t>(c) * L + li) * nvol + j];
        if (!(lb <= v_margin_)) continue;
        close_any = true;
        if (!robot_built) {
          // VolumeShape(SweptVolume(corners, rad)): SweptVolume merges coincident corners (equal on
          // the MERGE_TOLERANCE_M = 1e-9 m grid, first occurrence kept), then 1 point: a sphere,
          // 2: a capsule, 3-4: a convex set around its box centre (as Tick::volume_shape)
          const double* pts[4] = {&v_A_[(static_cast<size_t>(c) * L + li) * 3],
                                  &v_B_[(static_cast<size_t>(c) * L + li) * 3],
                                  &v_A_[(static_cast<size_t>(c + 1) * L + li) * 3],
                                  &v_B_[(static_cast<size_t>(c + 1) * L + li) * 3]};
          double kept[12];
          double keys[12];
          int nk = 0;
          for (int k = 0; k < 4; ++k) {
            double key[3];
            for (int a = 0; a < 3; ++a) key[a] = std::nearbyint(pts[k][a] / 1e-9);
            bool dup = false;
            for (int e = 0; e < nk && !dup; ++e)
              dup = keys[3 * e] == key[0] && keys[3 * e + 1] == key[1] && keys[3 * e + 2] == key[2];
            if (dup) continue;
            for (int a = 0; a < 3; ++a) {
              keys[3 * nk + a] = key[a];
              kept[3 * nk + a] = pts[k][a];
            }
            ++nk;
          }
          const double rad = v_rad_[static_cast<size_t>(c) * L + li];
          if (nk == 1) {
            v_robot_sphere_ = coal::Sphere(rad);
            rtf = coal::Transform3s(Eigen::Matrix3d::Identity(), Eigen::Vector3d(kept[0], kept[1], kept[2]));
            robot = &v_robot_sphere_;
          } else if (nk == 2) {
            double len;
            rtf = segment_transform(kept, kept + 3, &len);
            v_robot_capsule_ = coal::Capsule(rad, len);
            robot = &v_robot_capsule_;
          } else {
            double lo[3], hi[3], cen[3];
            for (int a = 0; a < 3; ++a) {
              lo[a] = kept[a];
              hi[a] = kept[a];
              for (int k = 1; k < nk; ++k) {
                lo[a] = std::min(lo[a], kept[3 * k + a]);
                hi[a] = std::max(hi[a], kept[3 * k + a]);
              }
              cen[a] = 0.5 * (lo[a] + hi[a]);
            }
            double local[12];
            for (int k = 0; k < nk; ++k)
              for (int a = 0; a < 3; ++a) local[3 * k + a] = kept[3 * k + a] - cen[a];
            v_robot_->assign(local, nk);
            v_robot_->setSweptSphereRadius(rad);
            rtf = coal::Transform3s(Eigen::Matrix3d::Identity(), Eigen::Vector3d(cen[0], cen[1], cen[2]));
            robot = v_robot_.get();
          }
          robot_built = true;
        }
        const coal::Transform3s* htf = nullptr;
        const coal::CollisionGeometry* h = volume_shape_in(vslots_, j, verts, v_start_[j], counts[j], radii[j], htf);
        result_.clear();
        const double d = coal::distance(robot, rtf, h, *htf, request_, result_) - kCoalDistanceSlack;
        ++queries;
        if (d <= v_margin_) {
          res.code = 3;
          res.chunk = c;
          res.link = li;
          res.volume = j;
          res.t0 = v_t_[c];
          res.t1 = v_t_[c + 1];
          res.min_separation = d;
          res.queries = queries;
          return res;
        }
        lb = d;
      }
    }
  if (close_any) {
    min_sep = kInfV;
    for (size_t i = 0; i < CLV; ++i) min_sep = std::min(min_sep, v_lb_[i]);
  }
  res.verified = 1;
  res.min_separation = min_sep;
  res.queries = queries;
  return res;
}

}  // namespace safe_traj
