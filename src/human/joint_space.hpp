// Pereira & Althoff section III-C joint-space occupancy Γ_JS (predictor "js"), compiled.
//
// The same operations, in the same order, as safe_traj/human/occupancy/joint_space.py
// (JointSpacePredictor.predict), which stays the reference oracle:
//   - per arm the position, velocity and acceleration interval models intersected (III-C.3,
//     reachability/joint.py pereira_intervals) with the measurement uncertainties;
//   - the arm chain alpha4..alpha1 as level maps (ragaglia.hpp arm_chain / elbow_chain);
//   - the moving shoulder frame (III-C.5): a revolute sweep about the torso's angular velocity
//     axis (sweep.sweep_rot_enclosure: tangent triangles or chords + sagitta ball) and a prismatic
//     sweep along the frame point's velocity (sweep.sweep_lin), each followed by a hull when the set
//     exceeds hull_threshold, and a final hull (sweep.SweptSet);
//   - the error ball (III-C.5 plus the uncertainty terms of the Python docstring).
// Hulls as in ragaglia.hpp (own exact hull of the jittered copy, Qhull when uncertain; a set both
// refuse makes the call report kRagHullFailed and the Python layer runs the reference).
// Conservative under the assumptions of the Python module docstring.
#pragma once

#include "human/ragaglia.hpp"

namespace safe_traj {
namespace human {

struct JointSpaceConfig {
  double pos_min[4], pos_max[4], vel_min[4], vel_max[4], acc_min[4], acc_max[4];
  double dq = 0.01, dv = 0.1, shoulder_dy = 0.002, shoulder_dv = 0.02, frame_angle = 0.01, frame_rate = 0.1;
  double shoulder_acc_max = 15.0, frame_angular_acc_max = 50.0;
  double arm_radius = 0.1, hand_radius = 0.205, head_radius = 0.12, thorax_radius = 0.15;
  double max_arc = M_PI / 4, sagitta_tol = 0.005, sagitta_rel = 0.05;
  int hull_threshold = 400;
};

class JointSpaceKernel : public RagagliaKernel {
 public:
  static constexpr int kMaxParts = 8;

  JointSpaceKernel(RagagliaConfig hull_cfg, JointSpaceConfig js) : RagagliaKernel(std::move(hull_cfg)), J_(js) {}

  int n_parts() const { return J_.hand_radius > 0.0 ? 8 : 6; }

  // p, pd (12,), dims (6,), vel (9, 3) point velocities, err (9,); output as RagagliaKernel.
  int predict_js(const double* p, const double* pd, const double* dims, const double* vel, const double* err,
                 double ta, double tb) {
    if (!(std::isfinite(ta) && std::isfinite(tb)) || ta < 0.0 || tb < ta) return kRagBadInterval;
    for (int i = 0; i < kDof; ++i)
      if (!std::isfinite(p[i]) || !std::isfinite(pd[i])) return kRagNonFinite;
    for (int i = 0; i < 27; ++i)
      if (!std::isfinite(vel[i])) return kRagNonFinite;
    for (int i = 0; i < 9; ++i)
      if (!std::isfinite(err[i])) return kRagNonFinite;
    arc_ = J_.max_arc;
    hthr_ = J_.hull_threshold;
    double pts[27], axes[36], orig[36], RT[9];
    human_frames(dims, p, pts, axes, orig, RT);
    double w[3];
    for (int c = 0; c < 3; ++c) w[c] = pd[kTheta] * axes[3 * kTheta + c] + pd[kRho] * axes[3 * kRho + c];
    verts_.clear();
    off_out_[0] = 0;
    nout_ = 0;
    const double* neck = pts + 3 * kNeck;
    // head and thorax: rigid in the torso frame at the neck
    for (int part = 0; part < 2; ++part) {
      static const int kHeadIdx[2] = {kNeck, kHead}, kThIdx[4] = {kHip, kNeck, kRSh, kLSh};
      const int* idx = part == 0 ? kHeadIdx : kThIdx;
      const int ni = part == 0 ? 2 : 4;
      S_.clear();
      for (int i = 0; i < ni; ++i) {
        if (part == 1 && i == 1) continue;  // the thorax core's neck is the shoulders' midpoint
        S_.insert(S_.end(), pts + 3 * idx[i], pts + 3 * idx[i] + 3);
      }
      double r2 = -INFINITY, e = -INFINITY;
      for (int i = 0; i < ni; ++i) {
        const double* x = pts + 3 * idx[i];
        const double a = x[0] - neck[0], b = x[1] - neck[1], c = x[2] - neck[2];
        r2 = std::max(r2, a * a + b * b + c * c);
        e = std::max(e, err[idx[i]]);
      }
      const double r_max = std::sqrt(r2);
      const double rad = part == 0 ? J_.head_radius : J_.thorax_radius;
      const double r0 = rad + error_radius(r_max, tb) + e;
      slack_ = 0.0;
      is_hull_ = false;
      if (!frame_motion(neck, w, vel + 3 * kNeck, ta, tb, tol(r0, 1))) return kRagHullFailed;
      if (!emit(r0)) return kRagHullFailed;
    }
    const double lu = dims[4], arm = dims[4] + dims[5];
    for (int side = 0; side < 2; ++side) {
      const int i1 = side == 0 ? kR1 : kL1, ish = side == 0 ? kRSh : kLSh, iel = ish + 1, iwr = ish + 2;
      double lo[4], hi[4];
      pereira(p + i1, pd + i1, ta, tb, lo, hi);
      const double* sh = pts + 3 * ish;
      const bool hand = J_.hand_radius > 0.0;
      const int nspec = hand ? 3 : 2;
      const double rmax[3] = {lu, arm, arm}, rads[3] = {J_.arm_radius, J_.arm_radius, J_.hand_radius};
      const int nsw[3] = {3, 5, 5};
      const double e_up = std::max(err[ish], err[iel]), e_fo = std::max(err[iel], err[iwr]), e_ha = err[iwr];
      const double es[3] = {e_up, e_fo, e_ha};
      double r0s[3], tols[3];
      for (int k = 0; k < nspec; ++k) {
        r0s[k] = rads[k] + error_radius(rmax[k], tb) + es[k];
        tols[k] = tol(r0s[k], nsw[k]);
      }
      double ax[12], dlo[4], dhi[4];
      for (int j = 0; j < 4; ++j) {
        for (int c = 0; c < 3; ++c) ax[3 * j + c] = axes[3 * (i1 + j) + c];
        dlo[j] = lo[j] - p[i1 + j];
        dhi[j] = hi[j] - p[i1 + j];
      }
      // forearm and hand: one chain at the smaller of their sagitta tolerances
      sag_ = hand ? std::min(tols[1], tols[2]) : tols[1];
      double s_el = 0.0, s_wr = 0.0;
      int ne = 0;
      if (!arm_chain(sh, pts + 3 * iel, pts + 3 * iwr, ax, dlo, dhi, s_el, s_wr, ne)) return kRagHullFailed;
      fore_.assign(Y_.begin(), Y_.end());  // E then W: the forearm set
      hand_.assign(Y_.begin() + 3 * ne, Y_.end());
      const double s_fore = std::max(s_el, s_wr), s_hand = s_wr;
      sag_ = tols[0];
      double s_up = 0.0;
      elbow_chain(sh, pts + 3 * iel, ax, dlo, dhi, s_up);
      up_.assign({0.0, 0.0, 0.0});
      up_.insert(up_.end(), Y_.begin(), Y_.end());
      for (int k = 0; k < nspec; ++k) {
        const std::vector<double>& V = k == 0 ? up_ : (k == 1 ? fore_ : hand_);
        S_.resize(V.size());
        for (size_t i = 0; i < V.size(); ++i) S_[i] = sh[i % 3] + V[i];
        slack_ = k == 0 ? s_up : (k == 1 ? s_fore : s_hand);
        is_hull_ = false;
        if (!frame_motion(sh, w, vel + 3 * ish, ta, tb, tols[k])) return kRagHullFailed;
        if (!emit(r0s[k])) return kRagHullFailed;
      }
    }
    return kRagOk;
  }

  int n_out() const { return nout_; }

 private:
  double tol(double r0, int n) const {
    if (J_.sagitta_tol <= 0.0) return 0.0;
    return std::max(J_.sagitta_tol, J_.sagitta_rel * r0 / n);
  }
  double error_radius(double r_max, double tb) const {
    return (J_.shoulder_dy + J_.shoulder_dv * tb + (J_.shoulder_acc_max + J_.frame_angular_acc_max * r_max) * tb * tb / 2.0 +
            r_max * (J_.frame_angle + J_.frame_rate * tb));
  }
  // reachability/joint.py pereira_intervals for one arm's four DOFs
  void pereira(const double* q0, const double* v0, double ta, double tb, double* lo, double* hi) const {
    const double dq = J_.dq, dv = J_.dv;
    for (int j = 0; j < 4; ++j) {
      const double v_lo = q0[j] - dq + std::min(J_.vel_min[j] * ta, J_.vel_min[j] * tb);
      const double v_hi = q0[j] + dq + std::max(J_.vel_max[j] * ta, J_.vel_max[j] * tb);
      double la, ha, lb, hb;
      acc_model(q0[j], v0[j], dq, dv, J_.acc_min[j], J_.acc_max[j], ta, la, ha);
      acc_model(q0[j], v0[j], dq, dv, J_.acc_min[j], J_.acc_max[j], tb, lb, hb);
      const double a_lo = std::min(la, lb), a_hi = std::max(ha, hb);
      double l = std::max(std::max(J_.pos_min[j], v_lo), a_lo);
      double h = std::min(std::min(J_.pos_max[j], v_hi), a_hi);
      if (l > h) {
        l = std::min(v_lo, a_lo);
        h = std::max(v_hi, a_hi);
      }
      lo[j] = l;
      hi[j] = h;
    }
  }
  static void acc_model(double q0, double v0, double dq, double dv, double amin, double amax, double t, double& lo,
                        double& hi) {
    lo = q0 - dq + std::min((v0 - dv) * t, (v0 + dv) * t) + amin * t * t / 2;
    hi = q0 + dq + std::max((v0 - dv) * t, (v0 + dv) * t) + amax * t * t / 2;
  }
  // JointSpacePredictor._frame_motion on S_ (a SweptSet: S_, slack_, is_hull_)
  bool frame_motion(const double* origin, const double* w, const double* v, double ta, double tb, double stol) {
    const double wn = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    if (wn > 0.0) {
      const double u[3] = {w[0] / wn, w[1] / wn, w[2] / wn};
      const double lo = wn * ta, hi = wn * tb;
      if (hi > lo || lo != 0.0) {
        slack_ += rot_enclosure(u, origin, lo, hi, stol);
        is_hull_ = false;
      }
      if (!reduce(false)) return false;
    }
    const double vn = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (vn > 0.0) {
      const double d[3] = {v[0] / vn, v[1] / vn, v[2] / vn};
      const double lo = vn * ta, hi = vn * tb;
      const int n = static_cast<int>(S_.size() / 3);
      S2_.clear();
      for (int i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) S2_.push_back(S_[3 * i + c] + lo * d[c]);
      if (!(hi - lo <= 0.0))
        for (int i = 0; i < n; ++i)
          for (int c = 0; c < 3; ++c) S2_.push_back(S_[3 * i + c] + hi * d[c]);
      S_.swap(S2_);
      is_hull_ = false;
      if (!reduce(false)) return false;
    }
    return true;
  }
  bool reduce(bool force) {
    if ((force && !is_hull_) || static_cast<int>(S_.size() / 3) > J_.hull_threshold) {
      const double hs = hull(S_, S2_);
      if (hs < 0.0) return false;
      S_.swap(S2_);
      slack_ += hs;
      is_hull_ = true;
    }
    return true;
  }
  bool emit(double r0) {
    if (!reduce(true)) return false;
    radii_out_[nout_] = r0 + slack_;
    merge_into(S_, verts_);
    off_out_[++nout_] = static_cast<long>(verts_.size() / 3);
    return true;
  }
  // sweep.sweep_rot_enclosure of S_ (in place); returns the extra radius
  double rot_enclosure(const double* u, const double* o, double lo, double hi, double stol) {
    const double span = hi - lo;
    const int n = static_cast<int>(S_.size() / 3);
    par_.resize(3 * n);
    perp_.resize(3 * n);
    cr_.resize(3 * n);
    rr_.resize(n);
    for (int i = 0; i < n; ++i) {
      const double r[3] = {S_[3 * i] - o[0], S_[3 * i + 1] - o[1], S_[3 * i + 2] - o[2]};
      const double d = r[0] * u[0] + r[1] * u[1] + r[2] * u[2];
      for (int c = 0; c < 3; ++c) {
        par_[3 * i + c] = d * u[c];
        perp_[3 * i + c] = r[c] - par_[3 * i + c];
      }
      const double* pp = &perp_[3 * i];
      cr_[3 * i] = -u[2] * pp[1] + u[1] * pp[2];
      cr_[3 * i + 1] = u[2] * pp[0] - u[0] * pp[2];
      cr_[3 * i + 2] = -u[1] * pp[0] + u[0] * pp[1];
      rr_[i] = pp[0] * pp[0] + pp[1] * pp[1] + pp[2] * pp[2];
    }
    S2_.clear();
    auto emit_arc = [&](int i, double a, double sc) {
      const double c = std::cos(a) * sc, s = std::sin(a) * sc;
      for (int k = 0; k < 3; ++k)
        S2_.push_back((o[k] + par_[3 * i + k]) + c * perp_[3 * i + k] + s * cr_[3 * i + k]);
    };
    auto triangles = [&]() {  // sweep.sweep_rot
      if (span == 0.0) {
        for (int i = 0; i < n; ++i) emit_arc(i, lo, 1.0);
        return;
      }
      for (int i = 0; i < n; ++i)
        if (rr_[i] <= kOnAxis2) S2_.insert(S2_.end(), S_.begin() + 3 * i, S_.begin() + 3 * i + 3);
      const int nt = std::max(1, static_cast<int>(std::ceil(std::fabs(span) / arc_ - 1e-12)));
      const double h = 0.5 * span / nt, sc = 1.0 / std::cos(h);
      for (int i = 0; i < n; ++i) {
        if (rr_[i] <= kOnAxis2) continue;
        for (int k = 0; k <= nt; ++k) emit_arc(i, lo + 2.0 * h * k, 1.0);
        for (int k = 0; k < nt; ++k) emit_arc(i, lo + 2.0 * h * (k + 0.5), sc);
      }
    };
    double extra = 0.0;
    bool all_on = true;
    double rmax2 = -INFINITY;
    for (int i = 0; i < n; ++i) {
      all_on = all_on && rr_[i] <= kOnAxis2;
      rmax2 = std::max(rmax2, rr_[i]);
    }
    if (span == 0.0 || stol <= 0.0) {
      triangles();
    } else if (all_on) {
      return 0.0;  // S_ unchanged (a copy in the reference)
    } else {
      const double rmax = std::sqrt(rmax2);
      const int nt = std::max(1, static_cast<int>(std::ceil(std::fabs(span) / arc_ - 1e-12)));
      const int m = rmax <= stol ? 1 : std::max(1, static_cast<int>(std::ceil(0.5 * span / std::acos(1.0 - stol / rmax) - 1e-12)));
      if (m > 2 * nt) {
        triangles();
      } else {
        const double h = 0.5 * span / m;
        for (int i = 0; i < n; ++i)
          if (rr_[i] <= kOnAxis2) S2_.insert(S2_.end(), S_.begin() + 3 * i, S_.begin() + 3 * i + 3);
        for (int i = 0; i < n; ++i) {
          if (rr_[i] <= kOnAxis2) continue;
          for (int k = 0; k <= m; ++k) emit_arc(i, lo + 2.0 * h * k, 1.0);
        }
        extra = rmax * (1.0 - std::cos(h));
      }
    }
    S_.swap(S2_);
    return extra;
  }

  JointSpaceConfig J_;
  std::vector<double> S_, S2_, fore_, hand_, up_, par_, perp_, cr_, rr_;
  double slack_ = 0.0;
  bool is_hull_ = false;
  int nout_ = 0;

 public:
  const long* js_offsets() const { return off_out_; }
  const double* js_radii() const { return radii_out_; }

 private:
  double radii_out_[kMaxParts]{};
};

}  // namespace human
}  // namespace safe_traj
