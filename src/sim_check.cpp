// The simulator's independent checks (sim_check.hpp) and their nanobind bindings (bind_sim).
#include "sim_check.hpp"

#include "human/limits.hpp"

#ifndef SIM_CHECK_NO_BINDINGS
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#endif

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace safe_traj {
namespace sim {
namespace {

struct V3 {
  double x, y, z;
};
inline V3 ld(const double* p) { return {p[0], p[1], p[2]}; }
inline V3 operator-(const V3& a, const V3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 operator+(const V3& a, const V3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 operator*(double s, const V3& a) { return {s * a.x, s * a.y, s * a.z}; }
inline double dot(const V3& a, const V3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline V3 cross(const V3& a, const V3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double norm(const V3& a) { return std::sqrt(dot(a, a)); }
inline double clamp01(double v) { return v < 0.0 ? 0.0 : (v > 1.0 ? 1.0 : v); }
constexpr double kInf = std::numeric_limits<double>::infinity();

double point_segment(const V3& p, const V3& a, const V3& b) {
  const V3 ab = b - a, ap = p - a;
  const double L2 = dot(ab, ab);
  const double t = L2 > 0 ? clamp01(dot(ap, ab) / L2) : 0.0;
  return norm(ap - t * ab);
}

double seg_seg(const V3& p1, const V3& q1, const V3& p2, const V3& q2) {
  // Ericson sec. 5.1.9 in the branch-free form of geometry/exact.segment_segment_distance
  const V3 d1 = q1 - p1, d2 = q2 - p2, r = p1 - p2;
  const double a = dot(d1, d1), e = dot(d2, d2), f = dot(d2, r), c = dot(d1, r), b = dot(d1, d2);
  const double eps = 1e-15;
  const double denom = a * e - b * b;
  const bool par = denom <= 1e-12 * a * e + eps;
  double s = par ? 0.0 : clamp01((b * f - c * e) / denom);
  const double t = e > eps ? clamp01((b * s + f) / e) : 0.0;
  s = a > eps ? clamp01((b * t - c) / a) : 0.0;
  return norm(r + s * d1 - t * d2);
}

double point_tri(const V3& p, const V3& a, const V3& b, const V3& c) {
  // Ericson sec. 5.1.5 (Voronoi regions)
  const V3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return norm(ap);
  const V3 bp = p - b;
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return norm(bp);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return norm(p - (a + (d1 / (d1 - d3)) * ab));
  const V3 cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return norm(cp);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return norm(p - (a + (d2 / (d2 - d6)) * ac));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return norm(p - (b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b)));
  const double den = va + vb + vc;
  if (!(den != 0.0))  // degenerate triangle: its edges
    return std::min({point_segment(p, a, b), point_segment(p, b, c), point_segment(p, c, a)});
  const double v = vb / den, w = vc / den;
  return norm(p - (a + v * ab + w * ac));
}

double seg_tri(const V3& p, const V3& q, const V3& a, const V3& b, const V3& c) {
  double d = std::min(point_tri(p, a, b, c), point_tri(q, a, b, c));
  d = std::min({d, seg_seg(p, q, a, b), seg_seg(p, q, b, c), seg_seg(p, q, c, a)});
  V3 n = cross(b - a, c - a);
  const double nn = norm(n);
  if (nn > 1e-12 && d > 0.0) {  // the segment crossing the triangle's interior
    n = (1.0 / nn) * n;
    const double sp = dot(p - a, n), sq = dot(q - a, n);
    if (sp * sq <= 0) {
      const double den = std::fabs(sp - sq) > 1e-15 ? sp - sq : 1.0;
      const V3 x = p + (sp / den) * (q - p);
      const V3 v0 = b - a, v1 = c - a, v2 = x - a;
      const double d00 = dot(v0, v0), d01 = dot(v0, v1), d11 = dot(v1, v1), d20 = dot(v2, v0), d21 = dot(v2, v1);
      const double dn = d00 * d11 - d01 * d01;
      const double bv = (d11 * d20 - d01 * d21) / dn, bw = (d00 * d21 - d01 * d20) / dn;
      if (bv >= 0 && bw >= 0 && bv + bw <= 1) return 0.0;
    }
  }
  return d;
}

// ---------------------------------------------------------------- GJK: min-norm point of conv(M)
// closest point to the origin of conv(W) (|W| <= 4) by enumerating its faces: the affine
// min-norm point of each face, kept when all its barycentric coordinates are > 0; the smallest
// such point is the exact answer (the optimum lies in the relative interior of some face).
bool affine_min_norm(const V3* w, int m, double* lam, V3& x) {
  if (m == 1) {
    lam[0] = 1.0;
    x = w[0];
    return true;
  }
  V3 E[3];
  for (int i = 1; i < m; ++i) E[i - 1] = w[i] - w[0];
  const int k = m - 1;
  double G[3][3], r[3], mu[3];
  for (int i = 0; i < k; ++i) {
    r[i] = -dot(E[i], w[0]);
    for (int j = 0; j < k; ++j) G[i][j] = dot(E[i], E[j]);
  }
  if (k == 1) {
    if (!(G[0][0] > 1e-300)) return false;
    mu[0] = r[0] / G[0][0];
  } else if (k == 2) {
    const double det = G[0][0] * G[1][1] - G[0][1] * G[1][0];
    if (!(det > 1e-14 * G[0][0] * G[1][1])) return false;
    mu[0] = (r[0] * G[1][1] - G[0][1] * r[1]) / det;
    mu[1] = (G[0][0] * r[1] - r[0] * G[1][0]) / det;
  } else {
    const double c00 = G[1][1] * G[2][2] - G[1][2] * G[2][1], c01 = G[1][2] * G[2][0] - G[1][0] * G[2][2],
                 c02 = G[1][0] * G[2][1] - G[1][1] * G[2][0];
    const double det = G[0][0] * c00 + G[0][1] * c01 + G[0][2] * c02;
    if (!(det > 1e-14 * G[0][0] * G[1][1] * G[2][2])) return false;
    // Cramer's rule
    auto det3 = [](const double A[3][3]) {
      return A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
             A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
    };
    for (int c = 0; c < 3; ++c) {
      double A[3][3];
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) A[i][j] = j == c ? r[i] : G[i][j];
      mu[c] = det3(A) / det;
    }
  }
  double s = 0.0;
  x = w[0];
  for (int i = 0; i < k; ++i) {
    lam[i + 1] = mu[i];
    s += mu[i];
    x = x + mu[i] * E[i];
  }
  lam[0] = 1.0 - s;
  for (int i = 0; i < m; ++i)
    if (!(lam[i] > 0.0)) return false;
  return true;
}

// reduces W (size m) to the support set of its closest point; returns the new size
int closest_on_simplex(V3* W, int m, V3& x) {
  double best = kInf;
  int best_mask = 1;
  V3 best_x = W[0];
  for (int mask = 1; mask < (1 << m); ++mask) {
    V3 sub[4];
    int c = 0;
    for (int i = 0; i < m; ++i)
      if (mask & (1 << i)) sub[c++] = W[i];
    double lam[4];
    V3 y;
    if (!affine_min_norm(sub, c, lam, y)) continue;
    const double n2 = dot(y, y);
    if (n2 < best) {
      best = n2;
      best_mask = mask;
      best_x = y;
    }
  }
  int c = 0;
  V3 out[4];
  for (int i = 0; i < m; ++i)
    if (best_mask & (1 << i)) out[c++] = W[i];
  for (int i = 0; i < c; ++i) W[i] = out[i];
  x = best_x;
  return c;
}

}  // namespace

double segment_segment_distance(const double* p1, const double* q1, const double* p2, const double* q2) {
  return seg_seg(ld(p1), ld(q1), ld(p2), ld(q2));
}
double point_triangle_distance(const double* p, const double* a, const double* b, const double* c) {
  return point_tri(ld(p), ld(a), ld(b), ld(c));
}
double segment_triangle_distance(const double* p, const double* q, const double* a, const double* b, const double* c) {
  return seg_tri(ld(p), ld(q), ld(a), ld(b), ld(c));
}

double segment_flat_part_distance(const double* p, const double* q, const double* V, int k) {
  const V3 P = ld(p), Q = ld(q);
  if (k <= 2) return seg_seg(P, Q, ld(V), ld(V + 3 * (k - 1)));
  double d = kInf;
  for (int i = 0; i < k; ++i)
    for (int j = i + 1; j < k; ++j)
      for (int l = j + 1; l < k; ++l) d = std::min(d, seg_tri(P, Q, ld(V + 3 * i), ld(V + 3 * j), ld(V + 3 * l)));
  return d;
}

double segment_hull_distance(const double* p, const double* q, const double* V, int k) {
  const V3 P = ld(p), Q = ld(q);
  if (k == 1) return point_segment(ld(V), P, Q);
  if (k == 2) return seg_seg(P, Q, ld(V), ld(V + 3));
  // Minkowski difference M = conv(V) - conv({P, Q}); its support in direction d
  auto support = [&](const V3& d) {
    int bi = 0;
    double bv = -kInf;
    for (int i = 0; i < k; ++i) {
      const double s = d.x * V[3 * i] + d.y * V[3 * i + 1] + d.z * V[3 * i + 2];
      if (s > bv) {
        bv = s;
        bi = i;
      }
    }
    return ld(V + 3 * bi) - (dot(P, d) <= dot(Q, d) ? P : Q);
  };
  V3 W[4];
  int m = 1;
  W[0] = ld(V) - P;
  V3 x = W[0];
  double lb = 0.0;
  for (int it = 0; it < 200; ++it) {
    const double xx = dot(x, x);
    if (!(xx > 1e-300)) return 0.0;
    const double nx = std::sqrt(xx);
    const V3 w = support(-1.0 * x);
    const double xw = dot(x, w);  // every point y of M has x.y >= x.w: distance >= x.w / |x|
    lb = std::max(lb, xw / nx);
    if (xx - xw <= 1e-12 * xx) break;  // converged: |x| - lb <= 1e-12 |x|
    bool dup = false;
    for (int i = 0; i < m; ++i)
      if (W[i].x == w.x && W[i].y == w.y && W[i].z == w.z) dup = true;
    if (dup) break;
    W[m++] = w;
    V3 y;
    m = closest_on_simplex(W, m, y);
    if (m == 4) return 0.0;  // the origin inside a tetrahedron of M: they intersect
    if (!(dot(y, y) < xx)) break;  // no progress (rounding)
    x = y;
  }
  return std::max(lb, 0.0);
}

// ---------------------------------------------------------------- adversaries (sim/motion/bounded.py)
// Both mirror the numpy expressions operation by operation (same order, no FMA: -ffp-contract=off),
// so the adversaries' choices are the numpy ones; the numpy code stays the reference (tests).
void points_capsules_distance(int N, const double* P, int m, const double* sa, const double* sb, const double* radii,
                              double* out) {
  std::vector<double> ab(3 * m), L2(m);
  for (int c = 0; c < m; ++c) {
    for (int i = 0; i < 3; ++i) ab[3 * c + i] = sb[3 * c + i] - sa[3 * c + i];
    // np.einsum's order for a length-3 contraction: (x0 + x2) + x1 (its two-accumulator unrolling)
    const double l2 = (ab[3 * c] * ab[3 * c] + ab[3 * c + 2] * ab[3 * c + 2]) + ab[3 * c + 1] * ab[3 * c + 1];
    L2[c] = std::max(l2, 1e-12);
  }
  for (int k = 0; k < N; ++k) {
    const double* p = P + 3 * k;
    double best = kInf;
    for (int c = 0; c < m; ++c) {
      const double ap0 = p[0] - sa[3 * c], ap1 = p[1] - sa[3 * c + 1], ap2 = p[2] - sa[3 * c + 2];
      const double t = ((ap0 * ab[3 * c] + ap2 * ab[3 * c + 2]) + ap1 * ab[3 * c + 1]) / L2[c];
      const double s = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
      const double e0 = ap0 - s * ab[3 * c], e1 = ap1 - s * ab[3 * c + 1], e2 = ap2 - s * ab[3 * c + 2];
      const double d = std::sqrt(e0 * e0 + e1 * e1 + e2 * e2) - radii[c];
      if (d < best || std::isnan(d)) best = std::isnan(best) ? best : d;
    }
    out[k] = best;
  }
}

namespace {
constexpr double kPi = 3.141592653589793;
constexpr double kD = kPi / 180.0;
inline double sgn(double v) { return v > 0 ? 1.0 : (v < 0 ? -1.0 : v); }
inline double stop_distance(double u, double b, double dt) {
  const double n = std::floor(u / (b * dt));
  const double r = u - n * b * dt;
  const double t = n * dt;
  return u * t - 0.5 * b * t * t + 0.5 * dt * r;
}
inline void cos_range(double a, double b, double& lo, double& hi) {
  const double ca = std::cos(a), cb = std::cos(b);
  lo = std::min(ca, cb);
  hi = std::max(ca, cb);
  const bool has_max = std::floor(b / (2 * kPi)) * 2 * kPi >= a;
  const bool has_min = std::floor((b - kPi) / (2 * kPi)) * 2 * kPi + kPi >= a;
  if (has_min) lo = -1.0;
  if (has_max) hi = 1.0;
}
}  // namespace

// BoundedHumanDynamics._accept for C states: ok (C, 4) = walking, rho, right arm, left arm.
// lim: vel_lo, vel_hi, pos_lo, pos_hi, brake_acc (12 each), then vel_raw_lo[X], vel_raw_hi[X],
// vel_raw_lo[Y], vel_raw_hi[Y], dt, margin.
void adversary_accept(int C, const double* P, const double* V, const double* lim, uint8_t* ok) {
  const double *vlo = lim, *vhi = lim + 12, *plo = lim + 24, *phi = lim + 36, *bacc = lim + 48;
  const double vxlo = lim[60], vxhi = lim[61], vylo = lim[62], vyhi = lim[63], dt = lim[64], m = lim[65];
  for (int c = 0; c < C; ++c) {
    const double* p = P + 12 * c;
    const double* v = V + 12 * c;
    bool vin[12];
    for (int i = 0; i < 12; ++i) vin[i] = (v[i] >= vlo[i]) && (v[i] <= vhi[i]);
    double lo[12], hi[12];
    for (int i = 0; i < 2; ++i) lo[i] = hi[i] = p[i];
    for (int i = 2; i < 12; ++i) {
      const double stop = p[i] + sgn(v[i]) * stop_distance(std::fabs(v[i]), bacc[i], dt);
      lo[i] = std::min(p[i], stop);
      hi[i] = std::max(p[i], stop);
    }
    bool inbox[12];
    for (int i = 0; i < 12; ++i) inbox[i] = (lo[i] >= plo[i]) && (hi[i] <= phi[i]);
    bool o[4];
    o[0] = vin[2];
    o[1] = vin[3] && inbox[3];
    for (int g = 0; g < 2; ++g) {
      const int i1 = 4 + 4 * g, i2 = i1 + 1, i3 = i1 + 2, i4 = i1 + 3;
      bool good = vin[i1] && vin[i2] && vin[i3] && vin[i4];
      good = good && inbox[i1] && inbox[i2] && inbox[i3] && inbox[i4];
      good = good && (lo[i1] >= -9.0 * kD + m) && (hi[i1] <= 160.0 * kD - m);
      good = good && (lo[i4] >= 20.0 * kD + m) && (hi[i4] <= 180.0 * kD - m);
      double l2, h2;
      human::alpha2_range(hi[i1], l2, h2);
      good = good && (lo[i2] >= l2 + m) && (hi[i2] <= h2 - m);
      const double A1[4] = {lo[i1], lo[i1], hi[i1], hi[i1]}, A2[4] = {lo[i2], hi[i2], lo[i2], hi[i2]};
      double l3 = -kInf, h3 = kInf;
      for (int k = 0; k < 4; ++k) {
        const double a1 = A1[k], a2 = A2[k];
        double lo3, hi3;
        human::alpha3_range(a1, a2, lo3, hi3);
        l3 = std::max(l3, lo3);
        h3 = std::min(h3, hi3);
      }
      good = good && (lo[i3] >= l3 + m) && (hi[i3] <= h3 - m);
      o[2 + g] = good;
    }
    // _walk_ok
    const double s = std::sqrt(v[0] * v[0] + v[1] * v[1]);
    const double om = v[2];
    const double dth = sgn(om) * stop_distance(std::fabs(om), bacc[2], dt);
    const double psi0 = std::atan2(v[1], v[0]) - p[2];
    const double a = std::min(psi0, psi0 - dth), b = std::max(psi0, psi0 - dth);
    double cmin, cmax, smin, smax;
    cos_range(a, b, cmin, cmax);
    cos_range(a - 0.5 * kPi, b - 0.5 * kPi, smin, smax);
    const double e = 1e-12;
    bool w = (s * cmin >= vxlo - e) && (s * cmax <= vxhi + e) && (s * smin >= vylo - e) && (s * smax <= vyhi + e);
    w = w || (s == 0.0);
    o[0] = o[0] && w;
    for (int g = 0; g < 4; ++g) ok[4 * c + g] = o[g] ? 1 : 0;
  }
}

TruthResult true_separation(int L, const double* ra, const double* rb, const double* rr, int P, const double* V,
                            const int64_t* counts, const double* radii) {
  TruthResult out{kInf, -1, -1};
  int64_t start = 0;
  for (int j = 0; j < P; ++j) {
    const int k = static_cast<int>(counts[j]);
    const double* Vj = V + 3 * start;
    start += k;
    for (int l = 0; l < L; ++l) {
      const double d = segment_flat_part_distance(ra + 3 * l, rb + 3 * l, Vj, k) - rr[l] - radii[j];
      if (d < out.separation) out = {d, l, j};
    }
  }
  return out;
}

double row_check(int L, int n, const double* ra, const double* rb, const double* Ja, const double* Jb,
                 const double* w, int M, const int64_t* moving, const double* link_radii, double braking_time,
                 double margin, int P, const double* V, const int64_t* counts,
                 const double* radii, const int64_t* groups) {
  if (P == 0) return -kInf;
  int G = 0;
  for (int j = 0; j < P; ++j) G = std::max(G, static_cast<int>(groups[j]) + 1);
  std::vector<int64_t> starts(P);
  int64_t s = 0;
  for (int j = 0; j < P; ++j) {
    starts[j] = s;
    s += counts[j];
  }
  std::vector<double> gmin(G), abJa(n);
  const double Ts = braking_time;
  double worst = -kInf;
  for (int mi = 0; mi < M; ++mi) {
    const int l = static_cast<int>(moving[mi]);
    const V3 a = ld(ra + 3 * l), b = ld(rb + 3 * l), ab = b - a;
    const double* JA = Ja + static_cast<int64_t>(l) * 3 * n;  // rows x, y, z of J_a (3 x n)
    const double* JB = Jb + static_cast<int64_t>(l) * 3 * n;
    V3 va{0, 0, 0}, vb{0, 0, 0};  // end-point velocities J_a w, J_b w
    for (int c = 0; c < n; ++c) {
      va.x += JA[c] * w[c];
      va.y += JA[n + c] * w[c];
      va.z += JA[2 * n + c] * w[c];
      vb.x += JB[c] * w[c];
      vb.y += JB[n + c] * w[c];
      vb.z += JB[2 * n + c] * w[c];
      abJa[c] = ab.x * JA[c] + ab.y * JA[n + c] + ab.z * JA[2 * n + c];
    }
    const double ab_va = dot(ab, va);
    std::fill(gmin.begin(), gmin.end(), kInf);
    for (int j = 0; j < P; ++j) {
      const int k = static_cast<int>(counts[j]);
      const double* Vj = V + 3 * starts[j];
      // eq. (12): T_s (v - a)^T v_a <= f;  eqs. (15)-(16): T_s [(v - a)^T v_b - (b - a)^T v_a] <= f
      double top = -kInf;
      for (int i = 0; i < k; ++i) {
        const V3 D = ld(Vj + 3 * i) - a;
        top = std::max({top, Ts * dot(D, va), Ts * (dot(D, vb) - ab_va)});
      }
      double exc = -kInf;
      if (top > 0.0) {  // f >= 0 holds every row otherwise
        const double d = segment_hull_distance(ra + 3 * l, rb + 3 * l, Vj, k) - link_radii[l] - radii[j];
        const double g = std::max(d - margin, 0.0);
        const double f = g * g;
        for (int i = 0; i < k; ++i) {
          const V3 D = ld(Vj + 3 * i) - a;
          double na = 0.0, nb = 0.0;
          for (int c = 0; c < n; ++c) {
            const double ja = D.x * JA[c] + D.y * JA[n + c] + D.z * JA[2 * n + c];
            const double jb = D.x * JB[c] + D.y * JB[n + c] + D.z * JB[2 * n + c] - abJa[c];
            na += ja * ja;
            nb += jb * jb;
          }
          na = std::max(Ts * std::sqrt(na), 1e-12);
          nb = std::max(Ts * std::sqrt(nb), 1e-12);
          const double la = Ts * dot(D, va), lbv = Ts * (dot(D, vb) - ab_va);
          exc = std::max({exc, (la - f) / na, (lbv - f) / nb});
        }
      }
      const int g = static_cast<int>(groups[j]);
      if (g < 0)
        worst = std::max(worst, exc);
      else
        gmin[g] = std::min(gmin[g], exc);
    }
    for (int g = 0; g < G; ++g)
      if (gmin[g] < kInf) worst = std::max(worst, gmin[g]);
  }
  return worst;
}

}  // namespace sim
}  // namespace safe_traj

// ============================================================================= bindings
#ifndef SIM_CHECK_NO_BINDINGS
namespace nb = nanobind;
namespace {
using In = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using InI = nb::ndarray<const int64_t, nb::c_contig, nb::device::cpu>;

size_t numel(const In& a) {
  size_t s = 1;
  for (size_t i = 0; i < a.ndim(); ++i) s *= a.shape(i);
  return s;
}
void need(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(std::string("sim check: ") + what);
}
int64_t total(const InI& counts) {
  int64_t s = 0;
  for (size_t j = 0; j < counts.shape(0); ++j) {
    need(counts.data()[j] >= 1, "every volume needs >= 1 vertex");
    s += counts.data()[j];
  }
  return s;
}
}  // namespace

void bind_sim(nb::module_& m) {
  using namespace safe_traj::sim;
  m.def("sim_true_separation",
        [](In ra, In rb, In rr, In V, InI counts, In radii) {
          const size_t L = numel(rr), P = counts.shape(0);
          need(numel(ra) == 3 * L && numel(rb) == 3 * L, "ra, rb must be (L, 3) with L = len(rr)");
          need(numel(radii) == P && static_cast<size_t>(3 * total(counts)) == numel(V), "vertices/counts/radii disagree");
          const TruthResult r = true_separation(static_cast<int>(L), ra.data(), rb.data(), rr.data(), static_cast<int>(P),
                                                V.data(), counts.data(), radii.data());
          return nb::make_tuple(r.separation, r.link, r.part);
        },
        nb::arg("ra"), nb::arg("rb"), nb::arg("rr"), nb::arg("vertices"), nb::arg("counts"), nb::arg("radii"),
        "Exact ground-truth separation (m) of link capsules and body parts: (separation, link, part).");
  m.def("sim_row_check",
        [](In ra, In rb, In Ja, In Jb, In w, InI moving, In link_radii, double Ts, double margin, In V,
           InI counts, In radii, InI groups) {
          const size_t L = numel(link_radii), n = numel(w), P = counts.shape(0);
          need(numel(ra) == 3 * L && numel(rb) == 3 * L, "ra, rb must be (L, 3)");
          need(numel(Ja) == 3 * L * n && numel(Jb) == 3 * L * n, "Ja, Jb must be (L, 3, n)");
          need(numel(radii) == P && groups.shape(0) == P && static_cast<size_t>(3 * total(counts)) == numel(V),
               "vertices/counts/radii/groups disagree");
          for (size_t i = 0; i < moving.shape(0); ++i)
            need(moving.data()[i] >= 0 && static_cast<size_t>(moving.data()[i]) < L, "moving link index out of range");
          return row_check(static_cast<int>(L), static_cast<int>(n), ra.data(), rb.data(), Ja.data(), Jb.data(), w.data(),
                           static_cast<int>(moving.shape(0)), moving.data(), link_radii.data(), Ts, margin,
                           static_cast<int>(P), V.data(), counts.data(), radii.data(), groups.data());
        },
        nb::arg("ra"), nb::arg("rb"), nb::arg("Ja"), nb::arg("Jb"), nb::arg("w"), nb::arg("moving"),
        nb::arg("link_radii"), nb::arg("braking_time"), nb::arg("margin"), nb::arg("vertices"), nb::arg("counts"),
        nb::arg("radii"), nb::arg("groups"),
        "Independent re-check of the rows of eqs. (12)-(16): the largest normalised excess (m).");
  m.def("sim_points_capsules_distance",
        [](In P, In sa, In sb, In radii, nb::ndarray<double, nb::c_contig, nb::device::cpu> out) {
          const size_t N = numel(P) / 3, M = numel(radii);
          need(numel(P) % 3 == 0 && numel(sa) == 3 * M && numel(sb) == 3 * M && M >= 1, "P (..., 3), segments (m, 3)");
          size_t no = 1;
          for (size_t i = 0; i < out.ndim(); ++i) no *= out.shape(i);
          need(no == N, "out must have one entry per point");
          points_capsules_distance(static_cast<int>(N), P.data(), static_cast<int>(M), sa.data(), sb.data(), radii.data(),
                                   out.data());
        },
        nb::arg("P"), nb::arg("seg_a"), nb::arg("seg_b"), nb::arg("radii"), nb::arg("out"),
        "bounded.points_to_capsules: per point, the least capsule-surface distance (m), into out.");
  m.def("sim_adversary_accept",
        [](In P, In V, In lim, nb::ndarray<uint8_t, nb::c_contig, nb::device::cpu> ok) {
          const size_t C = numel(P) / 12;
          need(numel(P) == 12 * C && numel(V) == 12 * C && numel(lim) == 66, "P, V (C, 12), lim (66,)");
          size_t no = 1;
          for (size_t i = 0; i < ok.ndim(); ++i) no *= ok.shape(i);
          need(no == 4 * C, "ok must be (C, 4)");
          adversary_accept(static_cast<int>(C), P.data(), V.data(), lim.data(), ok.data());
        },
        nb::arg("P"), nb::arg("V"), nb::arg("lim"), nb::arg("ok"),
        "BoundedHumanDynamics._accept: (C, 4) group verdicts into ok (uint8).");
  m.def("sim_segment_hull_distance",
        [](In p, In q, In V) {
          need(numel(p) == 3 && numel(q) == 3 && numel(V) % 3 == 0 && numel(V) >= 3, "p, q (3,), vertices (k, 3)");
          return segment_hull_distance(p.data(), q.data(), V.data(), static_cast<int>(numel(V) / 3));
        },
        nb::arg("p"), nb::arg("q"), nb::arg("vertices"), "Distance (m) of segment p-q to conv(vertices) (GJK).");
  m.def("sim_segment_part_distance",
        [](In p, In q, In V) {
          need(numel(p) == 3 && numel(q) == 3 && numel(V) % 3 == 0 && numel(V) >= 3 && numel(V) <= 12,
               "p, q (3,), vertices (k <= 4, 3)");
          return segment_flat_part_distance(p.data(), q.data(), V.data(), static_cast<int>(numel(V) / 3));
        },
        nb::arg("p"), nb::arg("q"), nb::arg("vertices"), "Exact distance (m) of segment p-q to a flat body part.");
}
#endif  // SIM_CHECK_NO_BINDINGS
