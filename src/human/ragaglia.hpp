// Ragaglia et al. swept-volume occupancy (section 3.3, Algorithms 1-2, eq. 41, Table 2), compiled.
//
// The same operations, in the same order, as safe_traj/human/occupancy/ragaglia.py
// (RagagliaPredictor.predict), which stays the reference oracle:
//   - Algorithm 1 joint intervals (acceleration bound + velocity saturation, clipped to eqs. 34-35,
//     eq. 40 at t_a = 0) or the positions-only intervals of their ref. [26]
//     (reachability/joint.py);
//   - the sound walking displacement polygon (reachability/walking.py) and its capsule /
//     rectangle enclosure (RagagliaPredictor._base_offsets);
//   - every revolute sweep as a stack of linear level maps (geometry/sweep.py rotation_levels:
//     arc points + tangent-triangle apexes, or chords + a sagitta ball), the arm chains
//     (arm_chain), the shared rho/theta tail, the base offsets;
//   - hulls by Qhull's reentrant C library with the options of sweep.hull_vertices: a copy moved
//     by the same deterministic jitter (<= JITTER_M per coordinate) hulled with "Qt Q0", the
//     ORIGINAL points at the selected indices returned with the slack 1e-10 + 2 sqrt(3) JITTER_M;
//     if Qhull refuses, "Qt" on the original points (slack 1e-10); if that fails too the call
//     reports kHullFailed and the Python layer runs the reference (its SVD/flat-set path).
// Each step is exact or an enlargement (see the Python docstrings for the proofs): conservative
// under the same assumptions as the reference (each DOF within its own bounds, estimate exact up to
// its error bounds, body within the Table 2 radii of the skeleton).
//
// Buffers: the object owns all scratch arrays (reserved at construction; they only grow when a
// prediction needs more points than ever before). Qhull itself allocates per call.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <vector>

extern "C" {
#include "libqhull_r/qhull_ra.h"
}

#include "human/human_model.hpp"
#include "human/limits.hpp"

namespace safe_traj {
namespace human {

struct RagagliaConfig {
  double pos_min[kDof], pos_max[kDof], vel_min[kDof], vel_max[kDof], acc_min[kDof], acc_max[kDof];
  bool periodic[kDof];
  bool coupled_shoulder = true;
  double radius[6];  // head, thorax, r_upper_arm, r_forearm, l_upper_arm, l_forearm (Table 2)
  double max_arc = M_PI / 4;
  bool velocity_only = false;
  int hull_threshold = 400, tail_hull_threshold = 48, output_hull_threshold = 24;
  double sagitta_tol = 0.005, base_capsule_tol = 0.02;
  double qhull_slack = 1e-10, jitter_slack = 1e-10;  // QHULL_SLACK_M, QHULL_SLACK_M + 2 sqrt(3) JITTER_M
  std::vector<double> jitter;                          // JITTER_M * _JITTER, (n_jit, 3)
  bool own_hull = true;  // the incremental hull below first; Qhull when it reports a near-degenerate test
  // when the own hull is uncertain, retry it on one point per 1e-12 m cell before Qhull (see
  // run_unique): faster on sets with repeated points, but its vertex set may differ from Qhull's
  // on coplanar points, and so may the reference's later hull-threshold decisions (js only)
  bool dedup_hull = false;
};

// Exact 3-D convex hull of points in general position (Quickhull, Barber et al. 1996, without
// merging), for the jittered copies hull_vertices hands to Qhull ("Qt Q0"). Every orientation
// test n.x - off (n = e1 x e2 of the face) is compared with a bound on its own floating-point
// error, 1e-15 S (|e1|^2 + |e2|^2) (S the largest coordinate; >= 2x the usual bound
// ~4 eps S (|e1||e2| + |n|)): when a point is that close to a face plane the answer is not
// certain and the caller falls back to Qhull. Otherwise every decision is exact, so the vertex set is THE vertex set of the hull of
// the jittered points -- the one Qhull returns for points in general position (tested). Buffers
// are kept between calls (no allocation once they have grown).
class IncrementalHull {
 public:
  // q (n, 3): marks the hull vertices in mark (size n); false = degenerate / uncertain (no result)
  int fail_ = 0;  // why the last run gave up (debugging / tests)
  bool run(const double* q, int n, std::vector<char>& mark) {
    fail_ = 0;
    mark.assign(n, 0);
    if (n < 4) { fail_ = 1; return false; }
    double S = 0.0;
    for (int i = 0; i < 3 * n; ++i) S = std::max(S, std::fabs(q[i]));
    S = std::max(S, 1e-300);
    q_ = q;
    S_ = S;
    faces_.clear();
    free_.clear();
    // initial simplex: extreme x, farthest from it, farthest from that line, farthest from that plane
    int i0 = 0;
    for (int i = 1; i < n; ++i)
      if (q[3 * i] < q[3 * i0]) i0 = i;
    int i1 = -1;
    double best = -1.0;
    for (int i = 0; i < n; ++i) {
      const double d = sq(q + 3 * i, q + 3 * i0);
      if (d > best) best = d, i1 = i;
    }
    if (!(best > 1e-18 * S * S)) { fail_ = 2; return false; }
    int i2 = -1;
    best = -1.0;
    double e[3];
    sub(q + 3 * i1, q + 3 * i0, e);
    for (int i = 0; i < n; ++i) {
      double w[3], c[3];
      sub(q + 3 * i, q + 3 * i0, w);
      cross(e, w, c);
      const double d = dot(c, c);
      if (d > best) best = d, i2 = i;
    }
    if (!(best > 1e-18 * S * S * dot(e, e))) { fail_ = 3; return false; }
    double nrm[3], f[3];
    sub(q + 3 * i2, q + 3 * i0, f);
    cross(e, f, nrm);
    int i3 = -1;
    best = -1.0;
    for (int i = 0; i < n; ++i) {
      double w[3];
      sub(q + 3 * i, q + 3 * i0, w);
      const double d = std::fabs(dot(nrm, w));
      if (d > best) best = d, i3 = i;
    }
    if (!(best > 1e-9 * S * std::sqrt(dot(nrm, nrm)))) { fail_ = 4; return false; }
    {
      double w[3];
      sub(q + 3 * i3, q + 3 * i0, w);
      if (dot(nrm, w) > 0.0) std::swap(i1, i2);  // i3 below face (i0, i1, i2)
    }
    // faces: (i0,i1,i2), (i0,i3,i1), (i1,i3,i2), (i2,i3,i0) -- outward with i3 below the first
    const int F0 = add_face(i0, i1, i2), F1 = add_face(i0, i3, i1), F2 = add_face(i1, i3, i2), F3 = add_face(i2, i3, i0);
    if (F0 < 0 || F1 < 0 || F2 < 0 || F3 < 0) { fail_ = 5; return false; }
    link_all();
    stamp_.assign(faces_.size(), -1);
    start_.assign(n, -1);
    end_.assign(n, -1);
    nxt_.assign(n, -1);
    head_.assign(faces_.size(), -1);
    far_.assign(faces_.size(), -1);
    fard_.assign(faces_.size(), 0.0);
    work_.clear();
    // Quickhull (Barber et al. 1996): every point in the outside set of one face it is above
    const int init[4] = {F0, F1, F2, F3};
    for (int p = 0; p < n; ++p) {
      if (p == i0 || p == i1 || p == i2 || p == i3) continue;
      if (!assign(p, init, 4)) { fail_ = 6; return false; }
    }
    for (int f : init)
      if (head_[f] >= 0) work_.push_back(f);
    while (!work_.empty()) {
      const int seed = work_.back();
      if (!faces_[seed].alive || head_[seed] < 0) {
        work_.pop_back();
        continue;
      }
      const int p = far_[seed];  // the farthest point above a face is a vertex of the hull
      const double* x = q + 3 * p;
      // visible region (connected): flood fill from the seed
      vis_.clear();
      stack_.clear();
      stack_.push_back(seed);
      stamp_[seed] = 2 * p + 1;
      while (!stack_.empty()) {
        const int fi = stack_.back();
        stack_.pop_back();
        vis_.push_back(fi);
        for (int k = 0; k < 3; ++k) {
          const int g = faces_[fi].nb[k];
          if (stamp_[g] == 2 * p + 1 || stamp_[g] == 2 * p) continue;
          const double d = dist(faces_[g], x);
          if (std::fabs(d) <= faces_[g].tol) { fail_ = 7; return false; }
          if (d > 0.0) {
            stamp_[g] = 2 * p + 1;
            stack_.push_back(g);
          } else {
            stamp_[g] = 2 * p;
          }
        }
      }
      // horizon edges -> new faces (a, b, p)
      newf_.clear();
      for (int fi : vis_) {
        for (int k = 0; k < 3; ++k) {
          const int g = faces_[fi].nb[k];
          if (stamp_[g] == 2 * p + 1) continue;
          const int a = faces_[fi].v[k], b = faces_[fi].v[(k + 1) % 3];
          const int h = add_face(a, b, p);
          if (h < 0) { fail_ = 8; return false; }
          faces_[h].nb[0] = g;
          Face& G = faces_[g];
          for (int j = 0; j < 3; ++j)
            if (G.nb[j] == fi) G.nb[j] = h;
          start_[a] = h;
          end_[b] = h;
          newf_.push_back(h);
        }
      }
      for (int h : newf_) {
        Face& H = faces_[h];
        H.nb[1] = start_[H.v[1]];
        H.nb[2] = end_[H.v[0]];
      }
      // the visible faces' outside points go to the new faces (or are inside the new hull)
      for (int fi : vis_) {
        for (int r = head_[fi]; r >= 0;) {
          const int nx = nxt_[r];
          if (r != p && !assign(r, newf_.data(), static_cast<int>(newf_.size()))) { fail_ = 9; return false; }
          r = nx;
        }
        head_[fi] = -1;
        faces_[fi].alive = false;
        free_.push_back(fi);
      }
      for (int h : newf_)
        if (head_[h] >= 0) work_.push_back(h);
    }
    for (const Face& F : faces_)
      if (F.alive)
        for (int k = 0; k < 3; ++k) mark[F.v[k]] = 1;
    return true;
  }

  // the triangles of the last successful run (vertex indices, outward orientation)
  template <class Fn>
  void for_each_face(Fn fn) const {
    for (const Face& F : faces_)
      if (F.alive) fn(F.v[0], F.v[1], F.v[2]);
  }

 private:
  struct Face {
    int v[3];
    int nb[3];
    double n[3];
    double off, tol;
    bool alive;
  };
  static double dot(const double* a, const double* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  static void sub(const double* a, const double* b, double* o) {
    o[0] = a[0] - b[0], o[1] = a[1] - b[1], o[2] = a[2] - b[2];
  }
  static void cross(const double* a, const double* b, double* o) {
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
  }
  static double sq(const double* a, const double* b) {
    const double x = a[0] - b[0], y = a[1] - b[1], z = a[2] - b[2];
    return x * x + y * y + z * z;
  }
  // signed distance of x above the face plane times |n| (same order for the points of one face)
  static double dist(const Face& F, const double* x) { return dot(F.n, x) - F.off; }
  int add_face(int a, int b, int c) {
    int id;
    if (!free_.empty()) {
      id = free_.back();
      free_.pop_back();
    } else {
      id = static_cast<int>(faces_.size());
      faces_.emplace_back();
    }
    if (head_.size() < faces_.size()) {
      head_.resize(faces_.size(), -1);
      far_.resize(faces_.size(), -1);
      fard_.resize(faces_.size(), 0.0);
      stamp_.resize(faces_.size(), -1);
    }
    head_[id] = -1;
    far_[id] = -1;
    if (static_cast<size_t>(id) < stamp_.size()) stamp_[id] = -1;
    Face& F = faces_[id];
    F.v[0] = a, F.v[1] = b, F.v[2] = c;
    F.nb[0] = F.nb[1] = F.nb[2] = -1;
    double e1[3], e2[3];
    sub(q_ + 3 * b, q_ + 3 * a, e1);
    sub(q_ + 3 * c, q_ + 3 * a, e2);
    cross(e1, e2, F.n);
    if (!(dot(F.n, F.n) > 0.0)) return -1;
    F.off = dot(F.n, q_ + 3 * a);
    // bound on the rounding error of n.x - off (n unnormalised): 1e-15 S (|e1||e2| + |n|) <=
    // 1e-15 S (|e1|^2 + |e2|^2) since |n| <= |e1||e2| <= (|e1|^2 + |e2|^2) / 2
    F.tol = 1e-15 * S_ * (dot(e1, e1) + dot(e2, e2));
    F.alive = true;
    return id;
  }
  // puts point r in the outside set of the first face of fs it is above; false when uncertain
  bool assign(int r, const int* fs, int nf) {
    const double* x = q_ + 3 * r;
    for (int i = 0; i < nf; ++i) {
      const int f = fs[i];
      const double d = dist(faces_[f], x);
      if (std::fabs(d) <= faces_[f].tol) { fail_ = 10; return false; }
      if (d > 0.0) {
        nxt_[r] = head_[f];
        head_[f] = r;
        if (far_[f] < 0 || d > fard_[f]) far_[f] = r, fard_[f] = d;
        return true;
      }
    }
    return true;  // below every face: inside
  }
  void link_all() {  // neighbours of the initial four faces by matching reversed edges
    for (int f = 0; f < 4; ++f)
      for (int k = 0; k < 3; ++k) {
        const int a = faces_[f].v[k], b = faces_[f].v[(k + 1) % 3];
        for (int g = 0; g < 4; ++g)
          for (int j = 0; j < 3; ++j)
            if (faces_[g].v[j] == b && faces_[g].v[(j + 1) % 3] == a) faces_[f].nb[k] = g;
      }
  }
  const double* q_ = nullptr;
  double S_ = 1.0;
  std::vector<Face> faces_;
  std::vector<int> free_, stamp_, start_, end_, vis_, stack_, newf_, nxt_, head_, far_, work_;
  std::vector<double> fard_;
};

enum : int { kRagOk = 0, kRagNonFinite = 1, kRagBadInterval = 2, kRagHullFailed = 3, kRagUnsupported = 4 };

class RagagliaKernel {
 public:
  static constexpr int kParts = 6;
  static constexpr double kOnAxis2 = 1e-24;
  static constexpr double kDeg = M_PI / 180.0;

  explicit RagagliaKernel(RagagliaConfig cfg) : C_(std::move(cfg)) {
    errfile_ = std::fopen("/dev/null", "w");
    const size_t cap = 8192 * 3;
    for (auto* v : {&W_, &W2_, &Y_, &Y2_, &P_, &X_, &V_, &hv_, &hbuf_, &verts_, &tmp_}) v->reserve(cap);
    for (auto& s : sets_) s.reserve(cap);
    mark_.reserve(8192);
    A_.reserve(9 * 64);
    T_.reserve(9 * 256);
    T2_.reserve(9 * 256);
  }
  ~RagagliaKernel() {
    if (errfile_) std::fclose(errfile_);
  }
  RagagliaKernel(const RagagliaKernel&) = delete;
  RagagliaKernel& operator=(const RagagliaKernel&) = delete;

  const RagagliaConfig& config() const { return C_; }

  // One prediction over [ta, tb]: p, pd (12,), dims (6,), err, verr (9,) per skeleton point.
  // Output: verts() (K, 3) concatenated per part, offsets() (7,), radii() (6,). Returns a status.
  int predict(const double* p, const double* pd, const double* dims, const double* err, const double* verr,
              double ta, double tb) {
    if (!(std::isfinite(ta) && std::isfinite(tb)) || ta < 0.0 || tb < ta) return kRagBadInterval;
    for (int i = 0; i < kDof; ++i)
      if (!std::isfinite(p[i]) || !std::isfinite(pd[i])) return kRagNonFinite;
    for (int i = 0; i < 9; ++i)
      if (!std::isfinite(err[i]) || !std::isfinite(verr[i])) return kRagNonFinite;
    if (C_.base_capsule_tol <= 0.0) return kRagUnsupported;  // exact polygon: 2-D hull path, reference only
    arc_ = C_.max_arc;
    sag_ = C_.sagitta_tol;
    hthr_ = C_.hull_threshold;
    double lo[kDof], hi[kDof];
    joint_intervals(p, pd, ta, tb, lo, hi);
    double dlo[kDof], dhi[kDof];
    for (int i = 0; i < kDof; ++i) {
      dlo[i] = lo[i] - p[i];
      dhi[i] = hi[i] - p[i];
    }
    base_polygon(p[kTheta], pd[kX], pd[kY], pd[kTheta], ta, tb);
    double pts[27], axes[36], orig[36], RT[9];
    human_frames(dims, p, pts, axes, orig, RT);
    const double* hip = pts + 3 * kHip;
    double slack[kParts] = {0, 0, 0, 0, 0, 0};
    // limb point sets relative to the hip
    for (auto& s : sets_) s.clear();
    for (int c = 0; c < 3; ++c) sets_[0].push_back(pts[3 * kNeck + c] - hip[c]);
    for (int c = 0; c < 3; ++c) sets_[0].push_back(pts[3 * kHead + c] - hip[c]);
    for (int c = 0; c < 3; ++c) sets_[1].push_back(pts[3 * kRSh + c] - hip[c]);
    for (int c = 0; c < 3; ++c) sets_[1].push_back(pts[3 * kLSh + c] - hip[c]);
    for (int k = 0; k < 2; ++k) {
      const int ish = k == 0 ? kRSh : kLSh, i1 = k == 0 ? kR1 : kL1;
      const double* sh = pts + 3 * ish;
      double ax[12], alo[4], ahi[4];
      for (int j = 0; j < 4; ++j) {
        for (int c = 0; c < 3; ++c) ax[3 * j + c] = axes[3 * (i1 + j) + c];
        alo[j] = dlo[i1 + j];
        ahi[j] = dhi[i1 + j];
      }
      double s_up = 0.0, s_wr = 0.0;
      int ne = 0;
      if (!arm_chain(sh, pts + 3 * (ish + 1), pts + 3 * (ish + 2), ax, alo, ahi, s_up, s_wr, ne)) return kRagHullFailed;
      const double s_fore = std::max(s_up, s_wr);
      const double off[3] = {sh[0] - hip[0], sh[1] - hip[1], sh[2] - hip[2]};
      std::vector<double>& up = sets_[2 + 2 * k];
      std::vector<double>& fo = sets_[3 + 2 * k];
      const int ny = static_cast<int>(Y_.size() / 3);
      for (int c = 0; c < 3; ++c) up.push_back(off[c]);
      for (int i = 0; i < ne; ++i)
        for (int c = 0; c < 3; ++c) up.push_back(Y_[3 * i + c] + off[c]);
      for (int i = 0; i < ny; ++i)
        for (int c = 0; c < 3; ++c) fo.push_back(Y_[3 * i + c] + off[c]);
      slack[2 + 2 * k] = s_up;
      slack[3 + 2 * k] = s_fore;
    }
    for (int k = 0; k < kParts; ++k) {
      if (static_cast<int>(sets_[k].size() / 3) > C_.tail_hull_threshold) {
        const double hs = hull(sets_[k], tmp_);
        if (hs < 0.0) return kRagHullFailed;
        sets_[k].swap(tmp_);
        slack[k] += hs;
      }
    }
    int counts[kParts], starts[kParts];
    P_.clear();
    for (int k = 0; k < kParts; ++k) {
      starts[k] = static_cast<int>(P_.size() / 3);
      counts[k] = static_cast<int>(sets_[k].size() / 3);
      P_.insert(P_.end(), sets_[k].begin(), sets_[k].end());
    }
    const int n = static_cast<int>(P_.size() / 3);
    // shared tail: rho then theta about axes through the hip
    int nT = 0;
    for (int jj = 0; jj < 2; ++jj) {
      const int j = jj == 0 ? kRho : kTheta;
      const double* u = axes + 3 * j;
      double r_limb[kParts];
      for (int k = 0; k < kParts; ++k) {
        double best = -INFINITY;
        for (int i = starts[k]; i < starts[k] + counts[k]; ++i) {
          const int L = nT == 0 ? 1 : nT;
          for (int l = 0; l < L; ++l) {
            double q[3];
            const double* x = &P_[3 * i];
            if (nT == 0) {
              q[0] = x[0], q[1] = x[1], q[2] = x[2];
            } else {
              apply(&T_[9 * l], x, q);
            }
            const double d = q[0] * u[0] + q[1] * u[1] + q[2] * u[2];
            const double p0 = q[0] - d * u[0], p1 = q[1] - d * u[1], p2 = q[2] - d * u[2];
            best = std::max(best, p0 * p0 + p1 * p1 + p2 * p2);
          }
        }
        r_limb[k] = std::sqrt(best);
      }
      double rmax = r_limb[0];
      for (int k = 1; k < kParts; ++k) rmax = std::max(rmax, r_limb[k]);
      const double f = levels(u, dlo[j], dhi[j], rmax);
      for (int k = 0; k < kParts; ++k) slack[k] += r_limb[k] * f;
      const int La = static_cast<int>(A_.size() / 9);
      if (nT == 0) {
        T_.assign(A_.begin(), A_.end());
        nT = La;
      } else {
        T2_.resize(static_cast<size_t>(9) * La * nT);
        for (int a = 0; a < La; ++a)
          for (int t = 0; t < nT; ++t) mat3(&A_[9 * a], &T_[9 * t], &T2_[9 * (a * nT + t)]);
        T_.swap(T2_);
        nT *= La;
      }
    }
    X_.resize(static_cast<size_t>(3) * nT * n);
    for (int l = 0; l < nT; ++l)
      for (int i = 0; i < n; ++i) apply(&T_[9 * l], &P_[3 * i], &X_[3 * (static_cast<size_t>(l) * n + i)]);
    double offs[4 * 3];
    int noff = 0;
    const double bs = base_offsets(offs, noff);
    for (int k = 0; k < kParts; ++k) slack[k] += bs;
    for (int o = 0; o < noff; ++o)
      for (int c = 0; c < 3; ++c) offs[3 * o + c] += hip[c];
    static const int kIdx[kParts][4] = {{kNeck, kHead, -1, -1}, {kHip, kNeck, kRSh, kLSh}, {kRSh, kREl, -1, -1},
                                        {kREl, kRWr, -1, -1},   {kLSh, kLEl, -1, -1},       {kLEl, kLWr, -1, -1}};
    verts_.clear();
    off_out_[0] = 0;
    for (int k = 0; k < kParts; ++k) {
      V_.clear();
      if (k == 1) V_.insert(V_.end(), offs, offs + 3 * noff);
      for (int o = 0; o < noff; ++o)
        for (int l = 0; l < nT; ++l)
          for (int i = starts[k]; i < starts[k] + counts[k]; ++i) {
            const double* x = &X_[3 * (static_cast<size_t>(l) * n + i)];
            for (int c = 0; c < 3; ++c) V_.push_back(offs[3 * o + c] + x[c]);
          }
      double hs = 0.0;
      if (static_cast<int>(V_.size() / 3) > C_.output_hull_threshold) {
        hs = hull(V_, tmp_);
        if (hs < 0.0) return kRagHullFailed;
        V_.swap(tmp_);
      }
      double e = -INFINITY, ve = -INFINITY;
      for (int q = 0; q < 4 && kIdx[k][q] >= 0; ++q) {
        e = std::max(e, err[kIdx[k][q]]);
        ve = std::max(ve, verr[kIdx[k][q]]);
      }
      double r = C_.radius[k] + slack[k] + hs + e;
      if (!C_.velocity_only) r += ve * tb;
      radii_[k] = r;
      merge_into(V_, verts_);
      off_out_[k + 1] = static_cast<long>(verts_.size() / 3);
    }
    return kRagOk;
  }

  const std::vector<double>& verts() const { return verts_; }
  // hull calls so far: own hull exact, own hull uncertain (-> Qhull), Qhull refused (-> "Qt" / failure)
  const long* hull_stats() const { return stats_; }
  const long* offsets() const { return off_out_; }
  const double* radii() const { return radii_; }

  // ---- pieces (public for tests of the binding)
  void joint_intervals(const double* q0, const double* v0, double ta, double tb, double* lo, double* hi) const {
    for (int i = 0; i < kDof; ++i) {
      if (C_.velocity_only) {
        lo[i] = q0[i] + std::min(C_.vel_min[i] * ta, C_.vel_min[i] * tb);
        hi[i] = q0[i] + std::max(C_.vel_max[i] * ta, C_.vel_max[i] * tb);
      } else {
        const double ua = extreme(q0[i], v0[i], ta, C_.acc_max[i], C_.vel_max[i]);
        const double ub = extreme(q0[i], v0[i], tb, C_.acc_max[i], C_.vel_max[i]);
        const double la = extreme(q0[i], v0[i], ta, C_.acc_min[i], C_.vel_min[i]);
        const double lb = extreme(q0[i], v0[i], tb, C_.acc_min[i], C_.vel_min[i]);
        lo[i] = std::min(la, lb);
        hi[i] = std::max(ua, ub);
      }
      const double pmin = C_.periodic[i] ? -INFINITY : C_.pos_min[i];
      const double pmax = C_.periodic[i] ? INFINITY : C_.pos_max[i];
      clip(lo[i], hi[i], pmin, pmax);
    }
    if (C_.coupled_shoulder) {
      for (int s = 0; s < 2; ++s) {
        const int i1 = s == 0 ? kR1 : kL1, i2 = i1 + 1, i3 = i1 + 2;
        const double a1min = std::min(lo[i1], hi[i1]);
        double m2, M2;
        alpha2_range(a1min, m2, M2);
        clip(lo[i2], hi[i2], m2, M2);
        const double A1[4] = {lo[i1], lo[i1], hi[i1], hi[i1]}, A2[4] = {lo[i2], hi[i2], lo[i2], hi[i2]};
        double m3 = INFINITY, M3 = -INFINITY;
        for (int c = 0; c < 4; ++c) {
          double l3, h3;
          alpha3_range(A1[c], A2[c], l3, h3);
          m3 = std::min(m3, l3);
          M3 = std::max(M3, h3);
        }
        clip(lo[i3], hi[i3], m3, M3);
      }
    }
    if (ta == 0.0)
      for (int i = 0; i < kDof; ++i) {
        lo[i] = std::min(lo[i], q0[i]);
        hi[i] = std::max(hi[i], q0[i]);
      }
  }

 protected:
  double arc_ = M_PI / 4, sag_ = 0.0;  // max_arc, sagitta_tol of the sweep being built
  int hthr_ = 400;                      // hull_threshold of the arm chain being built
  static double extreme(double q0, double v0, double t, double acc, double vel_limit) {
    const double sign = acc < 0.0 ? -1.0 : 1.0;
    const double a = std::fabs(acc);
    const double vlim = std::max(sign * vel_limit, sign * v0);
    const double sv0 = sign * v0;
    double tstar = a > 0.0 ? (vlim - sv0) / a : t;
    tstar = std::min(std::max(tstar, 0.0), t);
    const double d = sv0 * tstar + 0.5 * a * (tstar * tstar) + vlim * (t - tstar);
    return q0 + sign * d;
  }
  static void clip(double& lo, double& hi, double pmin, double pmax) {
    const double clo = std::max(lo, pmin), chi = std::min(hi, pmax);
    if (!(clo > chi)) {
      lo = clo;
      hi = chi;
    }
  }
  static void apply(const double* A, const double* x, double* y) {
    for (int i = 0; i < 3; ++i) y[i] = A[3 * i] * x[0] + A[3 * i + 1] * x[1] + A[3 * i + 2] * x[2];
  }

  // walking.py base_displacement_polygon(hull=False) into base_ (k points, z = 0)
  void base_polygon(double theta0, double vx0, double vy0, double omega0, double ta, double tb) {
    base_.clear();
    if (tb == 0.0) {
      base_.assign(3, 0.0);
      return;
    }
    double f_lo, f_hi, l_lo, l_hi, th_lo, th_hi;
    if (C_.velocity_only) {
      f_lo = C_.vel_min[kX], f_hi = C_.vel_max[kX];
      l_lo = C_.vel_min[kY], l_hi = C_.vel_max[kY];
      th_lo = theta0 + std::min(0.0, C_.vel_min[kTheta] * tb);
      th_hi = theta0 + std::max(0.0, C_.vel_max[kTheta] * tb);
    } else {
      const double c = std::cos(theta0), s = std::sin(theta0);
      const double v = c * vx0 + s * vy0, vp = -s * vx0 + c * vy0;
      vel_interval(v, kX, tb, f_lo, f_hi);
      vel_interval(vp, kY, tb, l_lo, l_hi);
      th_hi = std::max(extreme_scalar(theta0, omega0, 0.0, C_.acc_max[kTheta], C_.vel_max[kTheta]),
                       extreme_scalar(theta0, omega0, tb, C_.acc_max[kTheta], C_.vel_max[kTheta]));
      th_lo = std::min(extreme_scalar(theta0, omega0, 0.0, C_.acc_min[kTheta], C_.vel_min[kTheta]),
                       extreme_scalar(theta0, omega0, tb, C_.acc_min[kTheta], C_.vel_min[kTheta]));
      th_lo = std::min(th_lo, theta0);
      th_hi = std::max(th_hi, theta0);
    }
    const double c = std::cos(theta0), s = std::sin(theta0);
    double corners[4][2];
    int k = 0;
    for (double f : {f_lo, f_hi})
      for (double l : {l_lo, l_hi}) {
        corners[k][0] = f * c - l * s;
        corners[k][1] = f * s + l * c;
        ++k;
      }
    // sweep_rot about z through the origin by [th_lo - theta0, th_hi - theta0]
    const double lo = th_lo - theta0, span = (th_hi - theta0) - lo;
    std::vector<double>& W = W2_;
    W.clear();
    if (span == 0.0) {
      const double cl = std::cos(lo), sl = std::sin(lo);
      for (int i = 0; i < 4; ++i) {
        const double x = corners[i][0], y = corners[i][1];
        push3(W, cl * x + sl * -y, cl * y + sl * x, 0.0);
      }
    } else {
      for (int i = 0; i < 4; ++i) {  // on-axis points first, once each
        const double x = corners[i][0], y = corners[i][1];
        if (x * x + y * y <= kOnAxis2) push3(W, x, y, 0.0);
      }
      const int n = std::max(1, static_cast<int>(std::ceil(std::fabs(span) / C_.max_arc - 1e-12)));
      const double h = 0.5 * span / n;
      const double sc = 1.0 / std::cos(h);
      for (int i = 0; i < 4; ++i) {
        const double x = corners[i][0], y = corners[i][1];
        if (x * x + y * y <= kOnAxis2) continue;
        for (int a = 0; a < 2 * n + 1; ++a) {
          const double ang = a <= n ? lo + 2.0 * h * a : lo + 2.0 * h * ((a - n - 1) + 0.5);
          const double cs = std::cos(ang) * (a <= n ? 1.0 : sc), sn = std::sin(ang) * (a <= n ? 1.0 : sc);
          push3(W, cs * x + sn * -y, cs * y + sn * x, 0.0);
        }
      }
    }
    const int nw = static_cast<int>(W.size() / 3);
    if (ta > 0.0) {
      for (int i = 0; i < nw; ++i) push3(base_, ta * W[3 * i], ta * W[3 * i + 1], ta * W[3 * i + 2]);
    } else {
      push3(base_, 0.0, 0.0, 0.0);
    }
    for (int i = 0; i < nw; ++i) push3(base_, tb * W[3 * i], tb * W[3 * i + 1], tb * W[3 * i + 2]);
  }
  void vel_interval(double v0, int j, double t, double& lo, double& hi) const {
    hi = std::max(v0, std::min(C_.vel_max[j], v0 + C_.acc_max[j] * t));
    lo = std::min(v0, std::max(C_.vel_min[j], v0 + C_.acc_min[j] * t));
  }
  static double extreme_scalar(double q0, double v0, double t, double acc, double vel_limit) {
    const double sign = acc < 0.0 ? -1.0 : 1.0;
    const double a = std::fabs(acc);
    const double sv0 = sign * v0;
    const double vlim = std::max(sign * vel_limit, sv0);
    const double tstar = a > 0.0 ? std::min(std::max((vlim - sv0) / a, 0.0), t) : t;
    return q0 + sign * (sv0 * tstar + 0.5 * a * tstar * tstar + vlim * (t - tstar));
  }
  static void push3(std::vector<double>& v, double x, double y, double z) {
    v.push_back(x);
    v.push_back(y);
    v.push_back(z);
  }

  // RagagliaPredictor._base_offsets (base_capsule_tol > 0): offsets (z = 0) and the ball radius
  double base_offsets(double* offs, int& noff) const {
    const int k = static_cast<int>(base_.size() / 3);
    double mx = 0.0, my = 0.0;
    for (int i = 0; i < k; ++i) {
      mx += base_[3 * i];
      my += base_[3 * i + 1];
    }
    mx /= k;
    my /= k;
    double sxx = 0.0, syy = 0.0, sxy = 0.0;
    for (int i = 0; i < k; ++i) {
      const double x = base_[3 * i] - mx, y = base_[3 * i + 1] - my;
      sxx += x * x;
      syy += y * y;
      sxy += x * y;
    }
    const double ang = 0.5 * std::atan2(2.0 * sxy, sxx - syy);
    const double e[3] = {std::cos(ang), std::sin(ang), 0.0};
    const double nn[3] = {-e[1], e[0], 0.0};
    double s0 = INFINITY, s1 = -INFINITY, t0 = INFINITY, t1 = -INFINITY;
    for (int i = 0; i < k; ++i) {
      const double* b = &base_[3 * i];
      const double s = b[0] * e[0] + b[1] * e[1] + b[2] * e[2];
      const double t = b[0] * nn[0] + b[1] * nn[1] + b[2] * nn[2];
      s0 = std::min(s0, s), s1 = std::max(s1, s), t0 = std::min(t0, t), t1 = std::max(t1, t);
    }
    const double rb = 0.5 * (t1 - t0);
    auto put = [&](int o, double s, double t) {
      for (int c = 0; c < 3; ++c) offs[3 * o + c] = s * e[c] + t * nn[c];
    };
    if (rb <= C_.base_capsule_tol) {
      const double tm = 0.5 * (t0 + t1);
      if (s1 - s0 <= 1e-12) {
        noff = 1;
        put(0, 0.5 * (s0 + s1), tm);
        return rb + 0.5 * (s1 - s0);
      }
      noff = 2;
      put(0, s0, tm);
      put(1, s1, tm);
      return rb;
    }
    noff = 4;
    put(0, s0, t0);
    put(1, s1, t0);
    put(2, s1, t1);
    put(3, s0, t1);
    return 0.0;
  }

  // sweep.rotation_levels into A_ (L, 3, 3); returns the sagitta factor f
  double levels(const double* u, double lo, double hi, double r_max) {
    const double span = hi - lo;
    double f = 0.0;
    A_.clear();
    const double x = u[0], y = u[1], z = u[2];
    const double B0[9] = {x * x, x * y, x * z, x * y, y * y, y * z, x * z, y * z, z * z};
    const double B1[9] = {1.0 - x * x, -x * y, -x * z, -x * y, 1.0 - y * y, -y * z, -x * z, -y * z, 1.0 - z * z};
    const double B2[9] = {0.0, -z, y, z, 0.0, -x, -y, x, 0.0};
    auto add = [&](double a, double sc) {
      const double c = std::cos(a) * sc, s = std::sin(a) * sc;
      for (int k = 0; k < 9; ++k) A_.push_back(B0[k] + c * B1[k] + s * B2[k]);
    };
    if (span == 0.0 || r_max * r_max <= kOnAxis2) {
      add(lo, 1.0);
      return 0.0;
    }
    const int n_tri = std::max(1, static_cast<int>(std::ceil(std::fabs(span) / arc_ - 1e-12)));
    int m = 0;
    if (sag_ > 0.0)
      m = r_max <= sag_
              ? 1
              : std::max(1, static_cast<int>(std::ceil(0.5 * span / std::acos(1.0 - sag_ / r_max) - 1e-12)));
    if (0 < m && m <= 2 * n_tri) {
      const double h = 0.5 * span / m;
      for (int k = 0; k <= m; ++k) add(lo + 2.0 * h * k, 1.0);
      f = 1.0 - std::cos(h);
    } else {
      const double h = 0.5 * span / n_tri;
      for (int k = 0; k <= n_tri; ++k) add(lo + 2.0 * h * k, 1.0);
      const double sc = 1.0 / std::cos(h);
      for (int k = 0; k < n_tri; ++k) add(lo + 2.0 * h * (k + 0.5), sc);
    }
    return f;
  }

  // ragaglia.arm_chain (wrist=True) into Y_ (elbows [0, ne), then wrists)
  bool arm_chain(const double* sh, const double* el, const double* wr, const double* ax, const double* dlo,
                 const double* dhi, double& s_el, double& s_wr, int& ne) {
    const double w0[3] = {wr[0] - el[0], wr[1] - el[1], wr[2] - el[2]};
    const double* u = ax + 9;
    double d = w0[0] * u[0] + w0[1] * u[1] + w0[2] * u[2];
    double r = std::sqrt(std::max(w0[0] * w0[0] + w0[1] * w0[1] + w0[2] * w0[2] - d * d, 0.0));
    double f = levels(u, dlo[3], dhi[3], r);
    s_wr = r * f;
    int L = static_cast<int>(A_.size() / 9);
    W_.resize(3 * L);
    for (int l = 0; l < L; ++l) apply(&A_[9 * l], w0, &W_[3 * l]);
    u = ax + 6;
    double rr = -INFINITY;
    for (int i = 0; i < L; ++i) {
      const double* w = &W_[3 * i];
      d = w[0] * u[0] + w[1] * u[1] + w[2] * u[2];
      rr = std::max(rr, (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) - d * d);
    }
    r = std::sqrt(std::max(rr, 0.0));
    f = levels(u, dlo[2], dhi[2], r);
    s_wr += r * f;
    const int nw = L;
    L = static_cast<int>(A_.size() / 9);
    W2_.resize(static_cast<size_t>(3) * L * nw);
    for (int l = 0; l < L; ++l)
      for (int i = 0; i < nw; ++i) apply(&A_[9 * l], &W_[3 * i], &W2_[3 * (l * nw + i)]);
    W_.swap(W2_);
    if (static_cast<int>(W_.size() / 3) > hthr_) {
      const double hs = hull(W_, W2_);
      if (hs < 0.0) return false;
      W_.swap(W2_);
      s_wr += hs;
    }
    const double e0[3] = {el[0] - sh[0], el[1] - sh[1], el[2] - sh[2]};
    Y_.clear();
    Y_.insert(Y_.end(), e0, e0 + 3);
    for (size_t i = 0; i < W_.size() / 3; ++i)
      for (int c = 0; c < 3; ++c) Y_.push_back(e0[c] + W_[3 * i + c]);
    ne = 1;
    s_el = 0.0;
    for (int k = 1; k >= 0; --k) {
      u = ax + 3 * k;
      const int ny = static_cast<int>(Y_.size() / 3);
      double re2 = -INFINITY, rw2 = -INFINITY;
      for (int i = 0; i < ny; ++i) {
        const double* y = &Y_[3 * i];
        d = y[0] * u[0] + y[1] * u[1] + y[2] * u[2];
        const double q = (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) - d * d;
        if (i < ne)
          re2 = std::max(re2, q);
        else
          rw2 = std::max(rw2, q);
      }
      const double re = std::sqrt(std::max(re2, 0.0)), rw = std::sqrt(std::max(rw2, 0.0));
      f = levels(u, dlo[k], dhi[k], std::max(re, rw));
      s_el += re * f;
      s_wr += rw * f;
      L = static_cast<int>(A_.size() / 9);
      Y2_.resize(static_cast<size_t>(3) * L * ny);
      size_t o = 0;
      for (int l = 0; l < L; ++l)
        for (int i = 0; i < ne; ++i, o += 3) apply(&A_[9 * l], &Y_[3 * i], &Y2_[o]);
      for (int l = 0; l < L; ++l)
        for (int i = ne; i < ny; ++i, o += 3) apply(&A_[9 * l], &Y_[3 * i], &Y2_[o]);
      Y_.swap(Y2_);
      ne *= L;
      const int nwr = static_cast<int>(Y_.size() / 3) - ne;
      if (nwr > hthr_) {
        W_.assign(Y_.begin() + 3 * ne, Y_.end());
        const double hs = hull(W_, W2_);
        if (hs < 0.0) return false;
        s_wr += hs;
        Y_.resize(3 * ne);
        Y_.insert(Y_.end(), W2_.begin(), W2_.end());
      }
    }
    return true;
  }

  // ragaglia.arm_chain(wrist=False): the elbow only, into Y_ (levels chosen for the elbow)
  void elbow_chain(const double* sh, const double* el, const double* ax, const double* dlo, const double* dhi,
                   double& s_el) {
    Y_.assign({el[0] - sh[0], el[1] - sh[1], el[2] - sh[2]});
    s_el = 0.0;
    for (int k = 1; k >= 0; --k) {
      const double* u = ax + 3 * k;
      const int ny = static_cast<int>(Y_.size() / 3);
      double rr = -INFINITY;
      for (int i = 0; i < ny; ++i) {
        const double* y = &Y_[3 * i];
        const double d = y[0] * u[0] + y[1] * u[1] + y[2] * u[2];
        rr = std::max(rr, (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) - d * d);
      }
      const double re = std::sqrt(std::max(rr, 0.0));
      const double f = levels(u, dlo[k], dhi[k], re);
      s_el += re * f;
      const int L = static_cast<int>(A_.size() / 9);
      Y2_.resize(static_cast<size_t>(3) * L * ny);
      for (int l = 0; l < L; ++l)
        for (int i = 0; i < ny; ++i) apply(&A_[9 * l], &Y_[3 * i], &Y2_[3 * (l * ny + i)]);
      Y_.swap(Y2_);
    }
  }

  // sweep.hull_vertices(P, jitter=True) for > 4 points: vertices into out (index order); slack or -1
  double hull(const std::vector<double>& P, std::vector<double>& out) {
    const int n = static_cast<int>(P.size() / 3);
    out.clear();
    if (n <= 4) {  // _unique_rows
      for (int i = 0; i < n; ++i) {
        bool dup = false;
        for (size_t j = 0; j < out.size() / 3 && !dup; ++j) {
          const double a = P[3 * i] - out[3 * j], b = P[3 * i + 1] - out[3 * j + 1], c = P[3 * i + 2] - out[3 * j + 2];
          dup = a * a + b * b + c * c <= 1e-24;
        }
        if (!dup) out.insert(out.end(), P.begin() + 3 * i, P.begin() + 3 * i + 3);
      }
      return 0.0;
    }
    const int njit = static_cast<int>(C_.jitter.size() / 3);
    if (n <= njit) {
      hbuf_.resize(3 * n);
      for (int i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) hbuf_[3 * i + c] = (P[3 * i + c] - P[c]) + C_.jitter[3 * i + c];
      bool own = false;
      if (C_.own_hull && C_.dedup_hull) {
        const int r = run_unique(P, n);  // 1 done, 0 uncertain, -1 no repeated points
        own = r > 0 || (r < 0 && ih_.run(hbuf_.data(), n, mark_));
      } else if (C_.own_hull) {
        own = ih_.run(hbuf_.data(), n, mark_);
      }
      ++stats_[own ? 0 : 1];
      if (!own && C_.own_hull) ++stats_[3 + std::min(ih_.fail_, 11)];
      if (own || qhull(n, "qhull i Qt Q0")) {
        gather(P, n, out);
        return C_.jitter_slack;
      }
    }
    ++stats_[2];
    hbuf_.assign(P.begin(), P.end());
    if (qhull(n, "qhull i Qt")) {
      gather(P, n, out);
      return C_.qhull_slack;
    }
    return -1.0;
  }
  // The own hull on the jittered copies of one point per 1e-12 m grid cell of P only. Repeated
  // points (a point on a sweep axis kept by two sweeps, the same point reached by two level-map
  // products up to rounding, ~1e-16 m apart) make slivers of jitter size that no rounding bound
  // can decide. A dropped point is within sqrt(3) 1e-12 m of the kept first point of its cell,
  // so the result stays inside the slack returned (its QHULL_SLACK_M = 1e-10 m part budgets
  // Qhull's precision, which the exact hull does not need).
  int run_unique(const std::vector<double>& P, int n) {
    keys_.resize(3 * n);
    for (int i = 0; i < 3 * n; ++i) keys_[i] = std::nearbyint(P[i] * 1e12);
    // first point of each cell, in index order (open addressing, table reused between calls)
    size_t cap = 16;
    while (cap < 2 * static_cast<size_t>(n)) cap <<= 1;
    table_.assign(cap, -1);
    keep_.clear();
    const double* p = keys_.data();
    for (int i = 0; i < n; ++i) {
      const double* x = p + 3 * i;
      size_t slot = cell_hash(x) & (cap - 1);
      bool dup = false;
      while (table_[slot] >= 0) {
        const double* y = p + 3 * table_[slot];
        if (x[0] == y[0] && x[1] == y[1] && x[2] == y[2]) {
          dup = true;
          break;
        }
        slot = (slot + 1) & (cap - 1);
      }
      if (dup) continue;
      table_[slot] = i;
      keep_.push_back(i);
    }
    if (static_cast<int>(keep_.size()) == n) return -1;  // no repeated points
    const int m = static_cast<int>(keep_.size());
    ubuf_.resize(3 * m);
    for (int k = 0; k < m; ++k)
      for (int c = 0; c < 3; ++c) ubuf_[3 * k + c] = hbuf_[3 * keep_[k] + c];
    if (!ih_.run(ubuf_.data(), m, umark_)) return 0;
    mark_.assign(n, 0);
    for (int k = 0; k < m; ++k) mark_[keep_[k]] = umark_[k];
    ++stats_[14];
    return 1;
  }
  void gather(const std::vector<double>& P, int n, std::vector<double>& out) const {
    for (int i = 0; i < n; ++i)
      if (mark_[i]) out.insert(out.end(), P.begin() + 3 * i, P.begin() + 3 * i + 3);
  }
  // Qhull on hbuf_ (n, 3); marks the hull vertices in mark_; true on success
  bool qhull(int n, const char* opts) {
    qhT* qh = &qh_;
    qh_zero(qh, errfile_);
    char cmd[32];
    std::snprintf(cmd, sizeof cmd, "%s", opts);
    const int code = qh_new_qhull(qh, 3, n, hbuf_.data(), False, cmd, nullptr, errfile_);
    mark_.assign(n, 0);
    if (code == 0) {
      facetT* facet;
      vertexT *vertex, **vertexp;
      FORALLfacets {
        FOREACHvertex_(facet->vertices) {
          const int id = qh_pointid(qh, vertex->point);
          if (id >= 0 && id < n) mark_[id] = 1;
        }
      }
    }
    qh_freeqhull(qh, !qh_ALL);
    int curlong = 0, totlong = 0;
    qh_memfreeshort(qh, &curlong, &totlong);
    return code == 0;
  }

  // SweptVolume's _merge_coincident: drop a vertex whose MERGE_TOLERANCE grid key equals an
  // earlier one's (first occurrence kept, order kept); appends to out
  void merge_into(const std::vector<double>& V, std::vector<double>& out) {
    const int n = static_cast<int>(V.size() / 3);
    keys_.resize(3 * n);
    for (int i = 0; i < 3 * n; ++i) keys_[i] = std::nearbyint(V[i] / 1e-9);
    size_t cap = 16;
    while (cap < 2 * static_cast<size_t>(n)) cap <<= 1;
    table_.assign(cap, -1);
    const double* p = keys_.data();
    for (int i = 0; i < n; ++i) {
      const double* x = p + 3 * i;
      size_t slot = cell_hash(x) & (cap - 1);
      bool dup = false;
      while (table_[slot] >= 0) {
        const double* y = p + 3 * table_[slot];
        if (x[0] == y[0] && x[1] == y[1] && x[2] == y[2]) {
          dup = true;
          break;
        }
        slot = (slot + 1) & (cap - 1);
      }
      if (dup) continue;
      table_[slot] = i;
      out.insert(out.end(), V.begin() + 3 * i, V.begin() + 3 * i + 3);
    }
  }
 public:
  static size_t cell_hash(const double* x) {
    uint64_t h = 1469598103934665603ull;
    for (int c = 0; c < 3; ++c) {
      const double v = x[c] == 0.0 ? 0.0 : x[c];  // -0 and +0: the same cell
      uint64_t b;
      std::memcpy(&b, &v, 8);
      h = (h ^ b) * 1099511628211ull;
      h ^= h >> 29;
    }
    return static_cast<size_t>(h);
  }

 protected:

  RagagliaConfig C_;
  FILE* errfile_ = nullptr;
  IncrementalHull ih_;
  qhT qh_{};
  std::vector<double> A_, T_, T2_, W_, W2_, Y_, Y2_, P_, X_, V_, hv_, hbuf_, verts_, tmp_, base_, keys_;
  std::vector<double> sets_[kParts];
  std::vector<char> mark_, umark_;
  std::vector<int> order_, keep_, table_;
  std::vector<double> ubuf_;
  long off_out_[9]{};
  long stats_[15]{};  // up to 8 volumes (the joint-space kernel's)
  double radii_[kParts]{};
};

// Ericson's closest point on triangle (a, b, c) to p (Real-Time Collision Detection 5.1.5):
// the squared distance.
inline double point_triangle_dist2(const double* p, const double* a, const double* b, const double* c) {
  double ab[3], ac[3], ap[3], bp[3], cp[3], q[3];
  for (int k = 0; k < 3; ++k) {
    ab[k] = b[k] - a[k], ac[k] = c[k] - a[k], ap[k] = p[k] - a[k], bp[k] = p[k] - b[k], cp[k] = p[k] - c[k];
  }
  auto dot3 = [](const double* x, const double* y) { return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]; };
  auto d2 = [&](const double* x) {
    const double u = p[0] - x[0], v = p[1] - x[1], w = p[2] - x[2];
    return u * u + v * v + w * w;
  };
  const double d1 = dot3(ab, ap), d2_ = dot3(ac, ap);
  if (d1 <= 0.0 && d2_ <= 0.0) return d2(a);
  const double d3 = dot3(ab, bp), d4 = dot3(ac, bp);
  if (d3 >= 0.0 && d4 <= d3) return d2(b);
  const double vc = d1 * d4 - d3 * d2_;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    for (int k = 0; k < 3; ++k) q[k] = a[k] + v * ab[k];
    return d2(q);
  }
  const double d5 = dot3(ab, cp), d6 = dot3(ac, cp);
  if (d6 >= 0.0 && d5 <= d6) return d2(c);
  const double vb = d5 * d2_ - d1 * d6;
  if (vb <= 0.0 && d2_ >= 0.0 && d6 <= 0.0) {
    const double w = d2_ / (d2_ - d6);
    for (int k = 0; k < 3; ++k) q[k] = a[k] + w * ac[k];
    return d2(q);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    for (int k = 0; k < 3; ++k) q[k] = b[k] + w * (c[k] - b[k]);
    return d2(q);
  }
  const double den = 1.0 / (va + vb + vc);
  const double v = vb * den, w = vc * den;
  for (int k = 0; k < 3; ++k) q[k] = a[k] + ab[k] * v + ac[k] * w;
  return d2(q);
}

// max over the points of their distance (m) to conv(V) (0 inside), for the growth metric of
// safe_traj.human.occupancy.growth: the hull of V's copy (one vertex per 1e-12 m cell) moved by
// the hull jitter (exact Quickhull above), points within 2 sqrt(3) JITTER_M of it counted inside,
// so every distance is within 2 sqrt(3) JITTER_M + 2e-12 (< 1e-9 m) of the exact one. Returns
// -1 when the hull cannot be built (fewer than 4 points, flat or uncertain sets: the caller uses
// its exact numpy path).
class HullDistance {
 public:
  ~HullDistance() {
    if (errfile_) std::fclose(errfile_);
  }
  HullDistance(const HullDistance&) = delete;
  HullDistance& operator=(const HullDistance&) = delete;
  explicit HullDistance(std::vector<double> jitter) : jit_(std::move(jitter)) {
    double m = 0.0;
    for (double x : jit_) m = std::max(m, std::fabs(x));
    // every vertex is within sqrt(3) m of the moved hull: such points count as inside (a set's
    // growth over itself is 0), as the reference's 1e-12 m tolerance does for its exact hull
    inside_tol_ = 2.0 * std::sqrt(3.0) * m + 1e-12;
  }
  double max_distance(const double* pts, int m, const double* V, int n) {
    if (n < 4 || n > static_cast<int>(jit_.size() / 3)) return -1.0;
    // one vertex per 1e-12 m cell (repeated vertices make undecidable slivers), then jitter
    keys_.resize(3 * n);
    for (int i = 0; i < 3 * n; ++i) keys_[i] = std::nearbyint(V[i] * 1e12);
    size_t cap = 16;
    while (cap < 2 * static_cast<size_t>(n)) cap <<= 1;
    table_.assign(cap, -1);
    q_.clear();
    for (int i = 0; i < n; ++i) {
      const double* x = &keys_[3 * i];
      size_t slot = RagagliaKernel::cell_hash(x) & (cap - 1);
      bool dup = false;
      while (table_[slot] >= 0) {
        const double* y = &keys_[3 * table_[slot]];
        if (x[0] == y[0] && x[1] == y[1] && x[2] == y[2]) {
          dup = true;
          break;
        }
        slot = (slot + 1) & (cap - 1);
      }
      if (dup) continue;
      table_[slot] = i;
      for (int c = 0; c < 3; ++c) q_.push_back((V[3 * i + c] - V[c]) + jit_[3 * i + c]);
    }
    const int nu = static_cast<int>(q_.size() / 3);
    if (nu < 4) return -1.0;
    tri_.clear();
    if (!ih_.run(q_.data(), nu, mark_)) {  // uncertain: Qhull's facets of the same moved copy
      ++qhull_calls_;
      if (!qhull_triangles(nu, "qhull Qt Q0") && !qhull_triangles(nu, "qhull Qt")) return -1.0;
    } else ih_.for_each_face([&](int a, int b, int c) {
      const double* A = &q_[3 * a];
      const double* B = &q_[3 * b];
      const double* C = &q_[3 * c];
      double e1[3], e2[3], nn[3];
      for (int k = 0; k < 3; ++k) e1[k] = B[k] - A[k], e2[k] = C[k] - A[k];
      nn[0] = e1[1] * e2[2] - e1[2] * e2[1];
      nn[1] = e1[2] * e2[0] - e1[0] * e2[2];
      nn[2] = e1[0] * e2[1] - e1[1] * e2[0];
      const double len = std::sqrt(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]);
      tri_.insert(tri_.end(), {A[0], A[1], A[2], B[0], B[1], B[2], C[0], C[1], C[2], nn[0] / len, nn[1] / len,
                               nn[2] / len, (nn[0] * A[0] + nn[1] * A[1] + nn[2] * A[2]) / len});
    });
    const size_t T = tri_.size() / 13;
    if (T == 0) return -1.0;
    double best = 0.0;
    for (int i = 0; i < m; ++i) {
      const double x[3] = {pts[3 * i] - V[0], pts[3 * i + 1] - V[1], pts[3 * i + 2] - V[2]};
      bool inside = true;
      for (size_t t = 0; t < T && inside; ++t) {
        const double* f = &tri_[13 * t];
        inside = f[9] * x[0] + f[10] * x[1] + f[11] * x[2] - f[12] <= inside_tol_;
      }
      if (inside) continue;
      double d2 = INFINITY;
      for (size_t t = 0; t < T; ++t) {
        const double* f = &tri_[13 * t];
        d2 = std::min(d2, point_triangle_dist2(x, f, f + 3, f + 6));
      }
      best = std::max(best, std::sqrt(d2));
    }
    return best;
  }

 private:
 public:
  long qhull_calls() const { return qhull_calls_; }

 private:
  // Qhull's triangulated facets of q_ (nu, 3) into tri_ (as the own hull's: a, b, c, unit normal,
  // offset); false when Qhull refuses the set
  bool qhull_triangles(int nu, const char* opts) {
    qhT* qh = &qh_;
    if (!errfile_) errfile_ = std::fopen("/dev/null", "w");
    qh_zero(qh, errfile_);
    char cmd[32];
    std::snprintf(cmd, sizeof cmd, "%s", opts);
    hbuf_.assign(q_.begin(), q_.end());
    const int code = qh_new_qhull(qh, 3, nu, hbuf_.data(), False, cmd, nullptr, errfile_);
    if (code == 0) {
      facetT* facet;
      vertexT *vertex, **vertexp;
      FORALLfacets {
        double abc[9];
        int k = 0;
        FOREACHvertex_(facet->vertices) {
          if (k < 3) {
            const int id = qh_pointid(qh, vertex->point);
            for (int c = 0; c < 3; ++c) abc[3 * k + c] = q_[3 * id + c];
          }
          ++k;
        }
        if (k != 3) continue;  // "Qt" triangulates: every facet is a triangle
        tri_.insert(tri_.end(), abc, abc + 9);
        tri_.insert(tri_.end(), {facet->normal[0], facet->normal[1], facet->normal[2], -facet->offset});
      }
    }
    qh_freeqhull(qh, !qh_ALL);
    int curlong = 0, totlong = 0;
    qh_memfreeshort(qh, &curlong, &totlong);
    return code == 0 && !tri_.empty();
  }

  std::vector<double> jit_, q_, tri_, keys_, hbuf_;
  std::vector<int> table_;
  qhT qh_{};
  FILE* errfile_ = nullptr;
  long qhull_calls_ = 0;
  std::vector<char> mark_;
  IncrementalHull ih_;
  double inside_tol_ = 1e-12;
};

}  // namespace human
}  // namespace safe_traj
