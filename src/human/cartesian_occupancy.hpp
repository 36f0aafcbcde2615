// Pereira & Althoff (2017) Cartesian reachable occupancy (Γ_ACC, Γ_VEL, Γ_POS), compiled.
//
// The same arithmetic, in the same order, as safe_traj/human/occupancy/cartesian.py
// (CartesianPredictor._point_ball_arrays / _kernel), which stays the reference oracle:
//
//   acc set, eq. (1) at t_a and t_b enclosed by BE (section III-B.1):
//     x = ẏ(0)(t_b - t_a), dr = r_b - r_a = δẏ h + a_max/2 (t_b² - t_a²) >= 0,
//     centre = y + ẏ (t_a + h/2 (1 + min(dr, |x|)/|x|)),
//     radius = r_a + (dr + max(dr, |x|))/2,   r_a = δy + δẏ t_a + a_max/2 t_a²
//   vel set, eq. (4): B(y(0); δy + v_max t_b)
//   parts, eq. (2)/(3): CE(R_prox, R_dist) ⊕ B(thickness); thorax conv(hip, neck, shoulders)
//   ⊕ B(max r_q + thorax_radius); Γ_POS (III-B.4) arm parts B(x_S; v_S t_b + δ_S + lengths).
//
// Every approximation errs on the large side exactly where the reference does (see its module
// docstring for the conservativeness argument); this file adds none. No allocation per call:
// the caller owns every output buffer. The per-frame function never throws; input validation
// returns a status code (the Python layer re-runs the reference validation for the message).
//
// Floating point: no -march / FMA (baseline x86-64 has none), so with the same operation order
// the results are bit-identical to numpy's except for the two small matrix products of the
// position model (summation order of three error terms), which differ by at most 1 ulp.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

namespace safe_traj {
namespace human {

constexpr int kPoints = 9;  // POINTS of safe_traj.human.model
constexpr int kParts = 8;   // PARTS of safe_traj.human.occupancy.cartesian
constexpr int kMaxModels = 3;
constexpr int kMaxSlots = kMaxModels * kParts;
constexpr int kMaxSets = 2;

enum Status : int {
  kOk = 0,
  kBadInterval = 1,
  kBadShape = 2,
  kNonFinite = 3,
  kBadErrorBound = 4,
};

// The predictor's constant tables, exactly those CartesianPredictor.__init__ builds.
struct CartesianTables {
  int n_sets = 0;                          // point-ball sets: 0 = acc, 1 = vel
  std::array<int, kMaxSets> sets{};
  int n_models = 0;                        // model of each block of kParts slots (0 acc 1 vel 2 pos)
  std::array<int, kMaxModels> models{};
  std::array<double, kPoints> v_max{};     // m/s
  std::array<double, kPoints> a_half{};    // a_max / 2, m/s²
  std::array<int, kMaxSlots> gp{}, gd{};   // proximal / distal ball of each slot
  std::array<double, kMaxSlots> thick{};   // part thickness of each slot, m
  std::array<int, kMaxModels> th_slots{};  // thorax slot of each model
  std::array<std::array<int, 4>, kMaxModels> th_idx{};  // its four point balls
  double thorax_radius = 0.0;
  double dy_floor = 0.0, dv_floor = 0.0;   // parameter floors δy (m), δẏ (m/s)
  bool has_pos = false;
  std::array<int, 6> pos_slots{}, pos_sh_slots{}, pos_sh{};
  std::array<int, 4> pos_len_slots{};
  std::array<std::array<double, 6>, 4> len_map{};
  std::array<std::array<double, 6>, kPoints> err_map{};
  std::array<double, 6> pos_thick{}, pos_vsh{};
  int n_keep = 0;                          // slots emitted by the single-frame output
  std::array<int, kMaxSlots> keep{};

  int n_slots() const { return n_models * kParts; }
};

// np.minimum / np.maximum for the finite operands here (std::fmin/fmax are library calls
// without -ffast-math; equal operands give the same value either way).
inline double mn(double a, double b) { return b < a ? b : a; }
inline double mx(double a, double b) { return b > a ? b : a; }

// One frame, all slots. Inputs point-major: y, v (9, 3); dy, dv (9,) already floored.
// Outputs: a, b (S, 3) capsule ends, rad (S,), ball (S,) [a == b], tv (M, 4, 3) thorax vertices.
inline void cartesian_frame(const CartesianTables& T, const double* y, const double* v, double ta, double tb,
                            const double* dy, const double* dv, double* a, double* b, double* rad,
                            uint8_t* ball, double* tv) {
  double C[kMaxSets * kPoints][3];
  double R[kMaxSets * kPoints];
  const double h = tb - ta;
  for (int s = 0; s < T.n_sets; ++s) {
    const int off = s * kPoints;
    if (T.sets[s] == 0) {
      const double ta_half = 0.5 * h + ta;
      const double hh = 0.5 * h;
      const double dt2 = tb * tb - ta * ta;
      const double ta2 = ta * ta;
      for (int p = 0; p < kPoints; ++p) {
        const double* vp = v + 3 * p;
        double nx = std::sqrt(vp[0] * vp[0] + vp[1] * vp[1] + vp[2] * vp[2]);
        nx *= h;
        const double dr = dv[p] * h + T.a_half[p] * dt2;
        const double ratio = mn(dr, nx) / mx(nx, 1e-300);
        const double k = ratio * hh + ta_half;
        for (int c = 0; c < 3; ++c) C[off + p][c] = vp[c] * k + y[3 * p + c];
        double r = mx(dr, nx);
        r += dr;
        r *= 0.5;
        r += dy[p];
        r += dv[p] * ta + T.a_half[p] * ta2;
        R[off + p] = r;
      }
    } else {
      for (int p = 0; p < kPoints; ++p) {
        for (int c = 0; c < 3; ++c) C[off + p][c] = y[3 * p + c];
        R[off + p] = dy[p] + T.v_max[p] * tb;
      }
    }
  }
  const int S = T.n_slots();
  double nd[kMaxSlots];
  for (int i = 0; i < S; ++i) {
    const double* p1 = C[T.gp[i]];
    const double* p2 = C[T.gd[i]];
    const double d0 = p2[0] - p1[0], d1 = p2[1] - p1[1], d2 = p2[2] - p1[2];
    const double r1 = R[T.gp[i]], r2 = R[T.gd[i]];
    const double n = std::sqrt(d0 * d0 + d1 * d1 + d2 * d2);
    nd[i] = n;
    const bool s = r2 > r1;
    double r = mx(r1, r2);
    const double dr = r - mn(r1, r2);
    const double f = mn(dr, n) / mx(n, 1e-300);
    const double coef = s ? f : 1.0 - f;
    const double sf = s ? 1.0 : 0.0;
    a[3 * i + 0] = d0 * sf + p1[0];
    a[3 * i + 1] = d1 * sf + p1[1];
    a[3 * i + 2] = d2 * sf + p1[2];
    b[3 * i + 0] = d0 * coef + p1[0];
    b[3 * i + 1] = d1 * coef + p1[1];
    b[3 * i + 2] = d2 * coef + p1[2];
    r += T.thick[i];
    rad[i] = r;
    ball[i] = dr >= n;
  }
  for (int m = 0; m < T.n_models; ++m) {
    double rmax = -INFINITY;
    for (int q = 0; q < 4; ++q) {
      const int bi = T.th_idx[m][q];
      for (int c = 0; c < 3; ++c) tv[(m * 4 + q) * 3 + c] = C[bi][c];
      rmax = mx(rmax, R[bi]);
    }
    const int sl = T.th_slots[m];
    rad[sl] = rmax + T.thorax_radius;
    ball[sl] = 0;
  }
  if (T.has_pos) {
    double lens[4];
    for (int k = 0; k < 4; ++k) lens[k] = nd[T.pos_len_slots[k]];
    for (int j = 0; j < 6; ++j) {
      double reach = 0.0;
      for (int k = 0; k < 4; ++k) reach += lens[k] * T.len_map[k][j];
      double e = 0.0;
      for (int q = 0; q < kPoints; ++q) e += dy[q] * T.err_map[q][j];
      reach += e;
      reach += T.pos_thick[j] + T.pos_vsh[j] * tb;
      const int sl = T.pos_slots[j];
      const double* sh = C[T.gp[T.pos_sh_slots[j]]];
      for (int c = 0; c < 3; ++c) {
        a[3 * sl + c] = sh[c];
        b[3 * sl + c] = sh[c];
      }
      rad[sl] = reach;
      ball[sl] = 1;
    }
  }
}

// max(floor, bound) of one frame's error bounds; base/stride describe a scalar ((0, 0)),
// (9,) ((0, 1)) or (N, 9) ((9, 1)) array. Returns false on a negative or non-finite bound.
inline bool floored_bounds(const double* base, long frame_stride, long point_stride, long n, double floor,
                           double* out) {
  const double* p = base + n * frame_stride;
  for (int q = 0; q < kPoints; ++q) {
    const double x = p[q * point_stride];
    if (!(x >= 0.0) || !std::isfinite(x)) return false;
    out[q] = mx(x, floor);
  }
  return true;
}

inline bool interval_ok(double ta, double tb) {
  return std::isfinite(ta) && std::isfinite(tb) && ta >= 0.0 && tb >= ta;
}

// Sum-of-inputs finiteness, as the reference's one-pass check.
inline bool finite_sum(const double* y, const double* v, long n) {
  double s = 0.0, t = 0.0;
  for (long i = 0; i < n; ++i) {
    s += y[i];
    t += v[i];
  }
  return std::isfinite(s + t);
}

// Merge of coincident vertices as SweptVolume's constructor does it (MERGE_TOLERANCE_M grid,
// first occurrence kept, original order). Returns the kept count; verts compacted in place.
inline int merge_coincident(double* verts, int k, double tol) {
  double key[8][3];
  int kept = 0;
  for (int i = 0; i < k; ++i) {
    for (int c = 0; c < 3; ++c) key[i][c] = std::nearbyint(verts[3 * i + c] / tol);
  }
  bool keep[8];
  for (int i = 0; i < k; ++i) {
    keep[i] = true;
    for (int j = 0; j < i && keep[i]; ++j) {
      if (keep[j] && key[j][0] == key[i][0] && key[j][1] == key[i][1] && key[j][2] == key[i][2]) keep[i] = false;
    }
  }
  for (int i = 0; i < k; ++i) {
    if (!keep[i]) continue;
    if (kept != i) std::memmove(verts + 3 * kept, verts + 3 * i, 3 * sizeof(double));
    ++kept;
  }
  return kept;
}

}  // namespace human
}  // namespace safe_traj
