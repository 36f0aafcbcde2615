// The fusion tick of safe_traj/human/fusion (Ragaglia et al. section 4.1-4.2), compiled.
//
// One track's whole control-rate step in one call, the same operations in the same order as the
// numpy reference (safe_traj/human/fusion/kalman.py predict / update with the "limits" error
// bound, saturation.py saturate, bounds.py make_estimate / sound_error_bounds / smooth_bounds),
// which stays the oracle (tests/human/test_fusion_compiled.py: equal within 1e-12):
//   - a-priori step, eqs. (48-49), plus the error bound's propagation: noise-only covariances
//     Pn (per channel) and Nf (all channels jointly) through F without process noise, the
//     motion-error zonotope (centre Zc, generators ZG) through F restricted to (p, p');
//   - a-posteriori step, eqs. (52-58), with the stale row h(a) = [1, -a, a²/2, -a³/6], wrapped
//     angle innovations, eq. (58); the error bound through A = I - k hᵀ: Joseph form for Pn and
//     Nf (A Nf Aᵀ + K R Kᵀ, R the frame's IK noise covariance), the zonotope mapped by A, the
//     unmodelled input since the last flush enclosed by two generators a [T²/2, T], a [T²/4, 0]
//     (|p''| <= a, the bound of kalman.input_bound) and the stale row's residual |.| <= a age²/2
//     times -k (one more generator), older generators merged into an interval hull (a superset);
//   - the saturation of eqs. (59-65) with the coupled shoulder (eq. 34) and its known shift of
//     the estimate moved into the zonotope's centre (exact);
//   - the output: forward kinematics at the estimate and at p + h p' (J̇ by forward difference),
//     the point bounds k sqrt(c) (sqrt(J Nf_pp Jᵀ) + lengths) + max|Z_p| + e_model + mismatch and
//     k sqrt(c tr([J A] Nf [J A]ᵀ)) + max|Z_v| + e_v, the zonotopes' largest norms bounded from
//     above by their support function over directions covering the sphere (divided by cos α) or
//     the triangle sum; then smoothed so that they never drop faster than a set rate.
// Every approximation is the reference's and errs the same way (larger bounds). No allocation,
// no exception: status codes (the Python layer raises the reference's errors).
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <utility>
#include <vector>

#include "human/human_model.hpp"

namespace safe_traj {
namespace human {

constexpr int kFCh = 18;        // filter channels: 12 joint values + 6 lengths
constexpr int kFN = 2 * kFCh;   // rows of Nf: position errors (18), velocity errors (18)
constexpr int kZPrior = 2;      // zonotope columns [0, 2): track-start prior
constexpr int kZBox = 4;        // [2, 4): interval hull of merged generators; [4, m): recent ones
constexpr int kNPts = 9;

// scalar slots of a track's state (TrackData._sc)
enum : int { kScT = 0, kScNz, kScTFlush, kScBoundT, kScOldestValid, kScN };

inline double nan_max(double a, double b) { return (a != a || a >= b) ? a : ((b != b) ? b : b); }  // NaN-propagating
inline double nan_min(double a, double b) { return (a != a || a <= b) ? a : ((b != b) ? b : b); }
inline double py_max(double a, double b) { return b > a ? b : a; }  // Python max(a, b)
inline double py_min(double a, double b) { return b < a ? b : a; }  // Python min(a, b)
// P h and h^T P h for a channel's 4x4 covariance block (row-major) and observation row h
inline double quad4(const double* P, const double* h, double* Ph) {
  for (int a = 0; a < 4; ++a) {
    double acc = 0.0;
    for (int b = 0; b < 4; ++b) acc += P[4 * a + b] * h[b];
    Ph[a] = acc;
  }
  double hPh = 0.0;
  for (int a = 0; a < 4; ++a) hPh += Ph[a] * h[a];
  return hPh;
}

// Immutable constants of one FusionModel (+ its SaturationBounds), "limits" process model.
struct FusionConsts {
  int n_sensors = 2;
  int m = 512;  // zonotope generator capacity
  double dt = 0.004;
  double FT[16], FFT[256], G[kFCh * 16];  // nominal-dt transition, kron transpose, process noise
  double q_design[kDof];                  // design white-acceleration intensity per DOF
  double sd_dim2 = 0.0;                   // process_sigma_dimension^2
  double coast_after = 0.1, coast_tau = 0.2, max_age = 0.25;
  bool once = true;
  double sigma_z2[kFCh], angular_f[kFCh], vel_bound[kFCh], acc_bound[kFCh];
  double theta_rate_bound = 0.0, k_sigma = 3.0, inflation = 1.0;
  double length_dep[kNPts * 6];
  double model_error[kNPts];
  double vel_model_error = 0.0, shrink_p = 0.0, shrink_v = 0.0, shrink_time = 1.0;
  // saturation (saturation.py _boxes, _margin_boxes at dt, SaturationBounds)
  double plo[kDof], phi[kDof], vlo[kDof], vhi[kDof], alo[kDof], ahi[kDof];
  double len_min[6], len_max[6], walk_vel[4], walk_acc[4];
  double mlo[kFCh * 3], mhi[kFCh * 3];
  bool theta_periodic = true, coupled = true;
  // covering directions of bounds.zonotope_norm_bound, structure of arrays
  std::vector<double> ux, uy, uz;
  double dirs_factor = 1.0;
  double jdot_step = 1e-4;
};

// Pointers into one TrackData's arrays (kalman.py).
struct TrackView {
  double* S;        // (18, 4)
  double* P;        // (18, 16)
  double* Pn;       // (18, 16)
  double* Nf;       // (36, 36)
  double* Zc;       // (18, 2)
  double* ZG;       // (18, 2, m)
  const double* z;  // (ns, 18)
  const uint8_t* z_valid;
  const double* z_t;
  int64_t* z_reuse;
  const double* z_R;  // (ns, 18, 18)
  double* clv;        // channel_last_valid (18)
  double* input_scale;
  double* bound_p;
  double* bound_v;
  double* sc;  // scalars (kScN)
};

// Outputs of one estimate (bounds.make_estimate) and the history entry of the tracker.
struct EstimateOut {
  double p[kDof], v[kDof], a[kDof];
  double pos[27], vel[27], acc[27];
  double dy[kNPts], dv[kNPts];
  double hist_bp[kDof], hist_sd[kDof];
  double p_cov[kDof * kDof];  // diag(P_pp) of the joint channels (HumanEstimate.p_cov)
};

class FusionKernel {
 public:
#if defined(__x86_64__) || defined(__i386__)
  explicit FusionKernel(const FusionConsts& c) : c_(c), avx2_(__builtin_cpu_supports("avx2")) {}
#else  // the 4-wide loop is an x86 build detail; elsewhere the portable loop (same arithmetic)
  explicit FusionKernel(const FusionConsts& c) : c_(c), avx2_(false) {}
#endif
  const FusionConsts& consts() const { return c_; }

  // kalman.predict. Returns 0, or 1 when t < data.t (the caller raises).
  int predict(TrackView& d, double t) const {
    const double dt = t - d.sc[kScT];
    if (dt < 0.0) return 1;
    if (dt == 0.0) return 0;
    double FTo[16], FFTo[256];
    double Go[kFCh * 16];
    const double *FT = c_.FT, *FFT = c_.FFT, *G = c_.G;
    if (!(std::fabs(dt - c_.dt) <= 1e-9)) {
      off_nominal(dt, FTo, FFTo, Go);
      FT = FTo;
      FFT = FFTo;
      G = Go;
    }
    double* S = d.S;
    for (int ch = 0; ch < kFCh; ++ch) {
      double row[4];
      for (int j = 0; j < 4; ++j) {
        double acc = 0.0;
        for (int k = 0; k < 4; ++k) acc += S[4 * ch + k] * FT[4 * k + j];
        row[j] = acc;
      }
      for (int j = 0; j < 4; ++j) S[4 * ch + j] = row[j];
    }
    const double told = d.sc[kScT];
    if (told - d.sc[kScOldestValid] > c_.coast_after) {
      const double decay = std::exp(-dt / c_.coast_tau);
      for (int ch = 0; ch < kFCh; ++ch) {
        if (!((told - d.clv[ch]) > c_.coast_after)) continue;
        const double before = S[4 * ch + 1];
        for (int j = 1; j < 4; ++j) S[4 * ch + j] *= decay;
        d.Zc[2 * ch + 1] -= S[4 * ch + 1] - before;  // shift_estimate(rows, col 1): velocity column
      }
    }
    for (int ch = 0; ch < kFCh; ++ch) {
      mat16(d.P + 16 * ch, FFT);
      for (int j = 0; j < 16; ++j) d.P[16 * ch + j] += G[16 * ch + j];
      mat16(d.Pn + 16 * ch, FFT);
    }
    // Nf <- F Nf F^T, F = [[I, dt I], [0, I]]: rows then columns
    double* N = d.Nf;
    for (int i = 0; i < kFCh; ++i)
      for (int j = 0; j < kFN; ++j) N[kFN * i + j] += dt * N[kFN * (kFCh + i) + j];
    for (int i = 0; i < kFN; ++i)
      for (int j = 0; j < kFCh; ++j) N[kFN * i + j] += dt * N[kFN * i + kFCh + j];
    const int nz = nzof(d);
    for (int ch = 0; ch < kFCh; ++ch) {
      d.Zc[2 * ch] += dt * d.Zc[2 * ch + 1];
      double* g0 = d.ZG + (2 * ch) * c_.m;
      const double* g1 = g0 + c_.m;
      for (int g = 0; g < nz; ++g) g0[g] += dt * g1[g];
    }
    d.sc[kScT] = t;
    return 0;
  }

  // kalman.update ("limits"): returns the number of (sensor, channel) measurements used.
  long update(TrackView& d, double t) const {
    const double two_pi = 2.0 * M_PI, inv_two_pi = 1.0 / two_pi;
    long used = 0;
    double* S = d.S;
    for (int i = 0; i < c_.n_sensors; ++i) {
      const double age = t - d.z_t[i];
      if (!(0.0 <= age && age <= c_.max_age)) continue;
      const int64_t reuse = d.z_reuse[i];
      if (c_.once && reuse > 0) continue;
      d.z_reuse[i] = reuse + 1;
      const uint8_t* valid = d.z_valid + kFCh * i;
      long nv = 0;
      for (int ch = 0; ch < kFCh; ++ch) nv += valid[ch] != 0;
      if (nv == 0) continue;
      const double h[4] = {1.0, -age, 0.5 * age * age, -age * age * age / 6.0};
      if (used == 0) flush_input(d, t);
      double y[kFCh];
      double ymax = 0.0;
      for (int ch = 0; ch < kFCh; ++ch) {
        double sh = 0.0;
        for (int k = 0; k < 4; ++k) sh += S[4 * ch + k] * h[k];
        y[ch] = d.z[kFCh * i + ch] - sh;
        const double a = std::fabs(y[ch]);
        ymax = (a > ymax || a != a) ? a : ymax;
      }
      if (ymax > M_PI)
        for (int ch = 0; ch < kFCh; ++ch) y[ch] -= two_pi * std::nearbyint(y[ch] * inv_two_pi) * c_.angular_f[ch];
      const double rf = 1.0 + static_cast<double>(reuse);
      double K[kFCh][4];
      for (int ch = 0; ch < kFCh; ++ch) {
        double* Pc = d.P + 16 * ch;
        double PH[4];
        double s_inn = quad4(Pc, h, PH);
        s_inn += c_.sigma_z2[ch] * rf;
        const double w = (valid[ch] ? 1.0 : 0.0) / s_inn;
        for (int a = 0; a < 4; ++a) K[ch][a] = PH[a] * w;
        for (int a = 0; a < 4; ++a) S[4 * ch + a] += K[ch][a] * y[ch];
        for (int a = 0; a < 4; ++a)
          for (int b = 0; b < 4; ++b) Pc[4 * a + b] -= K[ch][a] * PH[b];
      }
      bound_update(d, K, h, rf, age);
      noise_update(d, K, h, d.z_R + kFCh * kFCh * i, rf);
      for (int ch = 0; ch < kFCh; ++ch)
        if (valid[ch]) d.clv[ch] = t;
      used += nv;
    }
    if (used) {
      double mn = d.clv[0];
      for (int ch = 1; ch < kFCh; ++ch) mn = nan_min(mn, d.clv[ch]);
      d.sc[kScOldestValid] = mn;
    }
    return used;
  }

  // tracker._saturate (saturation.saturate + the shift of the zonotope's centre): values changed.
  long saturate(TrackView& d) const {
    double before[kFCh * 3];
    for (int ch = 0; ch < kFCh; ++ch)
      for (int j = 0; j < 3; ++j) before[3 * ch + j] = d.S[4 * ch + j];
    const long n = saturate_state(d.S);
    if (n) {
      for (int ch = 0; ch < kFCh; ++ch) {
        double dp = d.S[4 * ch] - before[3 * ch];
        const double dv = d.S[4 * ch + 1] - before[3 * ch + 1];
        if (ch == kTheta && std::fabs(dp) > M_PI) dp = 0.0;
        d.Zc[2 * ch] -= dp;
        d.Zc[2 * ch + 1] -= dv;
      }
    }
    return n;
  }

  // kalman.deterministic_bounds at data.t: (18,) position and velocity bounds.
  void deterministic_bounds(const TrackView& d, double* bp, double* bv) const {
    const int nz = nzof(d);
    const double T = py_max(d.sc[kScT] - d.sc[kScTFlush], 0.0);
    for (int ch = 0; ch < kFCh; ++ch) {
      const double* g0 = d.ZG + (2 * ch) * c_.m;
      const double* g1 = g0 + c_.m;
      // four partial sums per row (numpy's own sum is pairwise: either order is within rounding)
      double a0[4] = {0.0, 0.0, 0.0, 0.0}, a1[4] = {0.0, 0.0, 0.0, 0.0};
      int g = 0;
      for (; g + 4 <= nz; g += 4)
        for (int l = 0; l < 4; ++l) {
          a0[l] += std::fabs(g0[g + l]);
          a1[l] += std::fabs(g1[g + l]);
        }
      for (int l = 0; g < nz; ++g, ++l) {
        a0[l] += std::fabs(g0[g]);
        a1[l] += std::fabs(g1[g]);
      }
      const double s0 = (a0[0] + a0[1]) + (a0[2] + a0[3]), s1 = (a1[0] + a1[1]) + (a1[2] + a1[3]);
      const double a = d.input_scale[ch];
      bp[ch] = (std::fabs(d.Zc[2 * ch]) + s0) + a * T * T / 2.0;
      bv[ch] = (std::fabs(d.Zc[2 * ch + 1]) + s1) + a * T;
    }
  }

  // bounds.make_estimate ("limits", fresh Jacobians): dims dv6 (h, l_t, l_h, w, l_u, l_f);
  // mismatch (9,) or null. Returns 0, or 1 when an output is not finite.
  int estimate(TrackView& d, double t, const double* dims, const double* mismatch, EstimateOut& o) const {
    for (int j = 0; j < kDof; ++j) {
      o.p[j] = d.S[4 * j];
      o.v[j] = d.S[4 * j + 1];
      o.a[j] = d.S[4 * j + 2];
    }
    double q1[kDof];
    for (int j = 0; j < kDof; ++j) q1[j] = o.p[j] + c_.jdot_step * o.v[j];
    double axes[36], orig[36], RT[9], pts1[27], axes1[36], orig1[36];
    double J[27 * kDof], J1[27 * kDof], A[27 * kDof];
    human_frames(dims, o.p, o.pos, axes, orig, RT);
    human_frames(dims, q1, pts1, axes1, orig1, RT);
    human_jacobians(o.pos, axes, orig, J);
    human_jacobians(pts1, axes1, orig1, J1);
    for (int k = 0; k < 27 * kDof; ++k) A[k] = (J1[k] - J[k]) / c_.jdot_step;
    for (int r = 0; r < 27; ++r) {
      double sv = 0.0, sa = 0.0, sb = 0.0;
      for (int j = 0; j < kDof; ++j) {
        sv += J[r * kDof + j] * o.v[j];
        sa += J[r * kDof + j] * o.a[j];
        sb += A[r * kDof + j] * o.v[j];
      }
      o.vel[r] = sv;
      o.acc[r] = sa + sb;
    }
    // bounds.sound_error_bounds
    const double* Nf = d.Nf;
    double lsd[6];
    for (int l = 0; l < 6; ++l) lsd[l] = std::sqrt(nan_max(Nf[kFN * (kDof + l) + kDof + l], 0.0));
    double bp[kFCh], bv[kFCh];
    deterministic_bounds(d, bp, bv);
    double bp_len = 0.0;
    for (int l = 0; l < 6; ++l) bp_len += bp[kDof + l];
    const double ks = c_.k_sigma * std::sqrt(c_.inflation);
    double G[24 * 3];
    for (int i = 0; i < kNPts; ++i) {
      const double* Ji = J + 3 * kDof * i;
      const double* Ai = A + 3 * kDof * i;
      double len_sd = 0.0;
      for (int l = 0; l < 6; ++l)
        if (c_.length_dep[6 * i + l] != 0.0) len_sd += lsd[l];
      // J Npp J^T, J Nvv J^T, J Nvp A^T, A Npp A^T (traces over the 3 coordinates)
      double vp = 0.0, vjj = 0.0, vja = 0.0, vaa = 0.0;
      for (int cc = 0; cc < 3; ++cc) {
        const double* Jr = Ji + kDof * cc;
        const double* Ar = Ai + kDof * cc;
        for (int a = 0; a < kDof; ++a) {
          double npp_j = 0.0, nvv_j = 0.0, nvp_a = 0.0, npp_a = 0.0;
          const double* rp = Nf + kFN * a;           // Npp row a
          const double* rv = Nf + kFN * (kFCh + a);  // Nvv / Nvp row a
          for (int b = 0; b < kDof; ++b) {
            npp_j += rp[b] * Jr[b];
            nvv_j += rv[kFCh + b] * Jr[b];
            nvp_a += rv[b] * Ar[b];
            npp_a += rp[b] * Ar[b];
          }
          vp += Jr[a] * npp_j;
          vjj += Jr[a] * nvv_j;
          vja += Jr[a] * nvp_a;
          vaa += Ar[a] * npp_a;
        }
      }
      const double sd_p = std::sqrt(nan_max(vp, 0.0)) + len_sd;
      int n = 0;
      for (int j = 0; j < kDof; ++j) {
        const double g[3] = {Ji[j] * bp[j], Ji[kDof + j] * bp[j], Ji[2 * kDof + j] * bp[j]};
        if (g[0] == 0.0 && g[1] == 0.0 && g[2] == 0.0) continue;
        for (int cc = 0; cc < 3; ++cc) G[3 * n + cc] = g[cc];
        ++n;
      }
      o.dy[i] = ks * sd_p + zonotope_norm_bound(G, n);
      o.dy[i] += bp_len + c_.model_error[i];
      n = 0;
      for (int j = 0; j < kDof; ++j) {
        const double g[3] = {Ji[j] * bv[j], Ji[kDof + j] * bv[j], Ji[2 * kDof + j] * bv[j]};
        if (g[0] == 0.0 && g[1] == 0.0 && g[2] == 0.0) continue;
        for (int cc = 0; cc < 3; ++cc) G[3 * n + cc] = g[cc];
        ++n;
      }
      for (int j = 0; j < kDof; ++j) {
        const double g[3] = {Ai[j] * bp[j], Ai[kDof + j] * bp[j], Ai[2 * kDof + j] * bp[j]};
        if (g[0] == 0.0 && g[1] == 0.0 && g[2] == 0.0) continue;
        for (int cc = 0; cc < 3; ++cc) G[3 * n + cc] = g[cc];
        ++n;
      }
      const double var_v = (vjj + 2.0 * vja) + vaa;
      o.dv[i] = c_.k_sigma * std::sqrt(c_.inflation * nan_max(var_v, 0.0)) + zonotope_norm_bound(G, n);
      o.dv[i] += c_.vel_model_error;
      if (mismatch) o.dy[i] = o.dy[i] + mismatch[i];
    }
    // bounds.smooth_bounds
    const double gap = t - d.sc[kScBoundT];
    if (0.0 < gap && gap <= 0.1) {
      const double f = gap / c_.shrink_time;
      for (int i = 0; i < kNPts; ++i) {
        o.dy[i] = nan_max(o.dy[i], d.bound_p[i] * (1.0 - f) - c_.shrink_p * gap);
        o.dv[i] = nan_max(o.dv[i], d.bound_v[i] * (1.0 - f) - c_.shrink_v * gap);
      }
    }
    for (int i = 0; i < kNPts; ++i) {
      d.bound_p[i] = o.dy[i];
      d.bound_v[i] = o.dv[i];
    }
    d.sc[kScBoundT] = t;
    // history entry (tracker.step): deterministic position bound, sqrt(c) x noise std
    const double sc = std::sqrt(c_.inflation);
    for (int j = 0; j < kDof; ++j) {
      o.hist_bp[j] = bp[j];
      o.hist_sd[j] = sc * std::sqrt(nan_max(Nf[kFN * j + j], 0.0));
    }
    for (int k = 0; k < kDof * kDof; ++k) o.p_cov[k] = 0.0;
    for (int j = 0; j < kDof; ++j) o.p_cov[kDof * j + j] = d.P[16 * j];
    bool finite = true;
    const double* all[] = {o.p, o.v, o.a};
    for (const double* x : all)
      for (int j = 0; j < kDof; ++j) finite &= std::isfinite(x[j]);
    for (int j = 0; j < kDof; ++j) finite &= std::isfinite(o.p_cov[kDof * j + j]);  // the rest is 0
    for (int k = 0; k < 27; ++k) finite &= std::isfinite(o.pos[k]) && std::isfinite(o.vel[k]) && std::isfinite(o.acc[k]);
    for (int i = 0; i < kNPts; ++i) finite &= std::isfinite(o.dy[i]) && std::isfinite(o.dv[i]) && o.dy[i] >= 0.0 && o.dv[i] >= 0.0;
    return finite ? 0 : 1;
  }

  // bounds.zonotope_norm_bound of one point's generators G (n, 3).
  double zonotope_norm_bound(const double* G, int n) const {
    const int nd = static_cast<int>(c_.ux.size());
    double tri = 0.0;
    for (int g = 0; g < n; ++g) {
      const double* x = G + 3 * g;
      tri += std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    }
    if (n == 0) return 0.0;
    const double hmax = avx2_ ? support_max_avx2(G, n, c_.ux.data(), c_.uy.data(), c_.uz.data(), nd)
                              : support_max(G, n, c_.ux.data(), c_.uy.data(), c_.uz.data(), nd);
    return nan_min(hmax * c_.dirs_factor, tri);
  }

  // max over the directions u_k of sum_g |G_g . u_k| (the same arithmetic in both builds: no FMA)
#define SAFE_TRAJ_SUPPORT_MAX_BODY                                                                   \
  double hmax = -INFINITY;                                                                        \
  constexpr int kB = 64;                                                                          \
  for (int k0 = 0; k0 < nd; k0 += kB) {                                                           \
    const int kn = nd - k0 < kB ? nd - k0 : kB;                                                   \
    double h[kB];                                                                                 \
    for (int k = 0; k < kn; ++k) h[k] = 0.0;                                                      \
    for (int g = 0; g < n; ++g) {                                                                 \
      const double a = G[3 * g], b = G[3 * g + 1], c = G[3 * g + 2];                              \
      for (int k = 0; k < kn; ++k) h[k] += std::fabs(a * ux[k0 + k] + b * uy[k0 + k] + c * uz[k0 + k]); \
    }                                                                                             \
    for (int k = 0; k < kn; ++k) hmax = (hmax != hmax || hmax >= h[k]) ? hmax : h[k];             \
  }                                                                                               \
  return hmax;
  static double support_max(const double* G, int n, const double* ux, const double* uy, const double* uz, int nd) {
    SAFE_TRAJ_SUPPORT_MAX_BODY
  }
#if defined(__x86_64__) || defined(__i386__)
  __attribute__((target("avx2"))) static double support_max_avx2(const double* G, int n, const double* ux,
                                                                 const double* uy, const double* uz, int nd) {
    SAFE_TRAJ_SUPPORT_MAX_BODY
  }
#else
  static double support_max_avx2(const double* G, int n, const double* ux, const double* uy, const double* uz,
                                 int nd) {
    SAFE_TRAJ_SUPPORT_MAX_BODY
  }
#endif
#undef SAFE_TRAJ_SUPPORT_MAX_BODY

  // saturation.saturate on S (18, 4): number of values changed.
  long saturate_state(double* S) const {
    const int level = fast_level(S);
    if (level == 2) return 0;
    if (level == 1) {
      double before[kDof];
      for (int j = 0; j < kDof; ++j) before[j] = S[4 * j + 2];
      walk_clip(S[4 * kX + 2], S[4 * kY + 2], S[4 * kTheta], c_.walk_acc);
      for (int j = 0; j < kDof; ++j) S[4 * j + 2] = nan_min(nan_max(S[4 * j + 2], c_.alo[j]), c_.ahi[j]);
      long n = 0;
      for (int j = 0; j < kDof; ++j) n += S[4 * j + 2] != before[j];
      return n;
    }
    return saturate_full(S);
  }

  // tracker._ingest's prediction at a frame's capture time and its outlier gates
  // (gating.point_mahalanobis, temporal_mahalanobis, gate_points): the Taylor row at dtc = t_c -
  // data.t, the predicted joint values p_c (saturated positions, eq. 62) and variances h P hᵀ, the
  // predicted points FK(p_c) and Jacobians; per point the chi-square test of the residual
  // (measured - bias) - predicted against J diag(v) Jᵀ + iso I, and, where gap[j] is finite, of
  // the displacement since the previous accepted measurement (module gating). Writes pred (9, 3),
  // J2 (9, 12) = sum over x, y, z of J², inside (9) (1 inside both gates). Returns 0, or 1 when
  // a 3x3 system is singular (the numpy reference raises there).
  int gate(const double* S, const double* P, double dtc, const double* dims, const double* meas, const double* bias,
           const double* iso, const double* prev, const double* gap, double noise_var, double acc_max, double thr,
           double* pred, double* J2, double* inside) const {
    const double row[4] = {1.0, dtc, 0.5 * dtc * dtc, std::pow(dtc, 3) / 6.0};
    double pc[kDof], var[kDof], varv[kDof], vc[kDof];
    for (int c = 0; c < kDof; ++c) {
      double a = 0.0;
      for (int k = 0; k < 4; ++k) a += S[4 * c + k] * row[k];
      pc[c] = a;
      double v = 0.0;
      for (int i = 0; i < 4; ++i) {
        double w = 0.0;
        for (int j = 0; j < 4; ++j) w += P[16 * c + 4 * i + j] * row[j];
        v += row[i] * w;
      }
      var[c] = v;
      varv[c] = P[16 * c + 5];
      vc[c] = (0.0 * S[4 * c] + 1.0 * S[4 * c + 1]) + row[1] * S[4 * c + 2] + row[2] * S[4 * c + 3];
    }
    double lo[kDof], hi[kDof];
    saturate_positions(pc, lo, hi);
    double axes[36], orig[36], RT[9], J[27 * kDof];
    human_frames(dims, pc, pred, axes, orig, RT);
    human_jacobians(pred, axes, orig, J);
    bool any_gap = false;
    for (int i = 0; i < kNPts; ++i) any_gap |= std::isfinite(gap[i]);
    for (int i = 0; i < kNPts; ++i) {
      const double* Ji = J + 3 * kDof * i;
      for (int j = 0; j < kDof; ++j)
        J2[kDof * i + j] = Ji[j] * Ji[j] + Ji[kDof + j] * Ji[kDof + j] + Ji[2 * kDof + j] * Ji[2 * kDof + j];
      double sig[9], r[3];
      for (int a = 0; a < 3; ++a) {
        r[a] = (meas[3 * i + a] - bias[3 * i + a]) - pred[3 * i + a];
        for (int b = 0; b < 3; ++b) {
          double acc = 0.0;
          for (int j = 0; j < kDof; ++j) acc += Ji[kDof * a + j] * var[j] * Ji[kDof * b + j];
          sig[3 * a + b] = acc;
        }
      }
      for (int a = 0; a < 3; ++a) sig[4 * a] += iso[i];
      double d2;
      if (!mahalanobis3(sig, r, d2)) return 1;
      bool ok = std::isfinite(d2) && d2 <= thr;
      if (any_gap) {
        const bool has = std::isfinite(gap[i]);
        const double g = has ? gap[i] : 0.0;
        double C[9], v[3];
        for (int a = 0; a < 3; ++a) {
          double pv = 0.0;
          for (int j = 0; j < kDof; ++j) pv += Ji[kDof * a + j] * vc[j];
          v[a] = has ? (meas[3 * i + a] - prev[3 * i + a]) - pv * g : 0.0;
          for (int b = 0; b < 3; ++b) {
            double acc = 0.0;
            for (int j = 0; j < kDof; ++j) acc += Ji[kDof * a + j] * varv[j] * Ji[kDof * b + j];
            C[3 * a + b] = acc * (g * g);
          }
        }
        const double q = 0.5 * acc_max * g * g;
        for (int a = 0; a < 3; ++a) C[4 * a] += 2.0 * noise_var + q * q;
        double d2t;
        if (!mahalanobis3(C, v, d2t)) return 1;
        ok = ok && std::isfinite(d2t) && d2t <= thr;
      }
      inside[i] = ok ? 1.0 : 0.0;
    }
    return 0;
  }

 private:
  // r^T A^{-1} r for a 3x3 A (row-major) by Gaussian elimination with partial pivoting (LAPACK
  // dgesv's LU); false when A is singular.
  static bool mahalanobis3(const double* A0, const double* r, double& out) {
    double A[9], x[3];
    for (int k = 0; k < 9; ++k) A[k] = A0[k];
    for (int k = 0; k < 3; ++k) x[k] = r[k];
    for (int k = 0; k < 3; ++k) {
      int piv = k;
      for (int i = k + 1; i < 3; ++i)
        if (std::fabs(A[3 * i + k]) > std::fabs(A[3 * piv + k])) piv = i;
      if (A[3 * piv + k] == 0.0) return false;
      if (piv != k) {
        for (int j = 0; j < 3; ++j) std::swap(A[3 * k + j], A[3 * piv + j]);
        std::swap(x[k], x[piv]);
      }
      for (int i = k + 1; i < 3; ++i) {
        const double f = A[3 * i + k] / A[3 * k + k];
        for (int j = k; j < 3; ++j) A[3 * i + j] -= f * A[3 * k + j];
        x[i] -= f * x[k];
      }
    }
    double sol[3];
    for (int i = 2; i >= 0; --i) {
      double acc = x[i];
      for (int j = i + 1; j < 3; ++j) acc -= A[3 * i + j] * sol[j];
      sol[i] = acc / A[3 * i + i];
    }
    out = r[0] * sol[0] + r[1] * sol[1] + r[2] * sol[2];
    return true;
  }

  int nzof(const TrackView& d) const { return static_cast<int>(d.sc[kScNz]); }

  static void mat16(double* Pc, const double* FFT) {
    double row[16];
    for (int j = 0; j < 16; ++j) {
      double acc = 0.0;
      for (int k = 0; k < 16; ++k) acc += Pc[k] * FFT[16 * k + j];
      row[j] = acc;
    }
    for (int j = 0; j < 16; ++j) Pc[j] = row[j];
  }

  // kalman.taylor_transition(dt), kron(F, F)^T and FusionModel.process_noise_blocks(dt) ("limits").
  void off_nominal(double dt, double* FT, double* FFT, double* G) const {
    const double F[16] = {1.0, dt, dt * dt / 2.0, dt * dt * dt / 6.0, 0.0, 1.0, dt, dt * dt / 2.0,
                          0.0, 0.0, 1.0, dt, 0.0, 0.0, 0.0, 1.0};
    // dt**3 in Python is pow(dt, 3); keep it
    double F2[16];
    std::memcpy(F2, F, sizeof F2);
    F2[3] = std::pow(dt, 3) / 6.0;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) FT[4 * i + j] = F2[4 * j + i];
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j)
        for (int k = 0; k < 4; ++k)
          for (int l = 0; l < 4; ++l) FFT[16 * (4 * j + l) + (4 * i + k)] = F2[4 * i + j] * F2[4 * k + l];
    const double a = std::fabs(dt);
    for (int k = 0; k < kFCh * 16; ++k) G[k] = 0.0;
    for (int ch = 0; ch < kDof; ++ch) {
      const double q = c_.q_design[ch];
      G[16 * ch + 0] = q * std::pow(a, 3) / 3.0;
      G[16 * ch + 1] = G[16 * ch + 4] = q * a * a / 2.0;
      G[16 * ch + 5] = q * a;
    }
    for (int ch = kDof; ch < kFCh; ++ch) G[16 * ch] = c_.sd_dim2 * a;
  }

  // kalman.input_bound
  void input_bound(const TrackView& d, double* a) const {
    for (int ch = 0; ch < kFCh; ++ch) a[ch] = c_.acc_bound[ch];
    double bp[kFCh], bv[kFCh];
    deterministic_bounds(d, bp, bv);
    const double k = c_.k_sigma;
    double sdv[3];
    for (int j = 0; j < 3; ++j) sdv[j] = std::sqrt(nan_max(d.Nf[kFN * (kFCh + j) + kFCh + j], 0.0));
    const double th_rate = py_min(std::fabs(d.S[4 * kTheta + 1]) + bv[kTheta] + k * sdv[kTheta], c_.theta_rate_bound);
    const double speed = py_min(std::hypot(d.S[4 * kX + 1], d.S[4 * kY + 1]) + std::hypot(bv[0] + k * sdv[0], bv[1] + k * sdv[1]),
                                c_.vel_bound[0]);
    a[0] += th_rate * speed;
    a[1] += th_rate * speed;
  }

  // kalman._add_generators for n columns cols (18, 2, n) given as a function of (ch, row, g).
  template <class F>
  void add_generators(TrackView& d, int n, F col) const {
    const int m = c_.m;
    int nz = nzof(d);
    if (nz + n > m) {
      const int half = (m - kZBox) / 2 > n ? (m - kZBox) / 2 : n;
      for (int ch = 0; ch < kFCh; ++ch) {
        for (int r = 0; r < 2; ++r) {
          double* g = d.ZG + (2 * ch + r) * m;
          double box = 0.0;
          for (int k = kZPrior; k < kZBox + half; ++k) box += std::fabs(g[k]);
          g[kZPrior] = g[kZPrior + 1] = 0.0;
          g[kZPrior + r] = box;
          int w = kZBox;
          for (int k = kZBox + half; k < nz; ++k) g[w++] = g[k];
          for (int k = w; k < m; ++k) g[k] = 0.0;
        }
      }
      nz = kZBox + (nz - (kZBox + half) > 0 ? nz - (kZBox + half) : 0);
    }
    for (int ch = 0; ch < kFCh; ++ch)
      for (int r = 0; r < 2; ++r) {
        double* g = d.ZG + (2 * ch + r) * m;
        for (int k = 0; k < n; ++k) g[nz + k] = col(ch, r, k);
      }
    d.sc[kScNz] = nz + n;
  }

  // kalman.flush_input
  void flush_input(TrackView& d, double t) const {
    const double T = t - d.sc[kScTFlush];
    if (T <= 0.0) return;
    double a[kFCh];
    input_bound(d, a);
    for (int ch = 0; ch < kFCh; ++ch) d.input_scale[ch] = a[ch];
    add_generators(d, 2, [&](int ch, int r, int k) {
      if (k == 0) return r == 0 ? a[ch] * T * T / 2.0 : a[ch] * T;
      return r == 0 ? a[ch] * T * T / 4.0 : 0.0;
    });
    d.sc[kScTFlush] = t;
  }

  // kalman._bound_update
  void bound_update(TrackView& d, const double (*K)[4], const double* h, double rf, double age) const {
    const int nz = nzof(d), m = c_.m;
    for (int ch = 0; ch < kFCh; ++ch) {
      double* g0 = d.ZG + (2 * ch) * m;
      double* g1 = g0 + m;
      const double k0 = K[ch][0], k1 = K[ch][1];
      for (int g = 0; g < nz; ++g) {
        const double hg = h[0] * g0[g] + h[1] * g1[g];
        g0[g] -= k0 * hg;
        g1[g] -= k1 * hg;
      }
      const double zh = d.Zc[2 * ch] * h[0] + d.Zc[2 * ch + 1] * h[1];
      d.Zc[2 * ch] -= k0 * zh;
      d.Zc[2 * ch + 1] -= k1 * zh;
      double* Pn = d.Pn + 16 * ch;
      double Ph[4];
      const double hPh = quad4(Pn, h, Ph);
      const double r = c_.sigma_z2[ch] * rf;
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) Pn[4 * a + b] -= K[ch][a] * Ph[b] + Ph[a] * K[ch][b];
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) Pn[4 * a + b] += (hPh + r) * (K[ch][a] * K[ch][b]);
    }
    if (age > 0.0) {
      add_generators(d, 1, [&](int ch, int r, int) { return -(K[ch][r] * (d.input_scale[ch] * age * age / 2.0)); });
    }
  }

  // kalman._noise_update: Nf <- A Nf A^T + K R K^T, symmetrised.
  void noise_update(TrackView& d, const double (*K)[4], const double* h, const double* R, double rf) const {
    double* N = d.Nf;
    double a11[kFCh], a12[kFCh], a21[kFCh], a22[kFCh];
    for (int c = 0; c < kFCh; ++c) {
      a11[c] = 1.0 - K[c][0] * h[0];
      a12[c] = -K[c][0] * h[1];
      a21[c] = -K[c][1] * h[0];
      a22[c] = 1.0 - K[c][1] * h[1];
    }
    double* M = scratch_;
    for (int i = 0; i < kFCh; ++i)
      for (int j = 0; j < kFN; ++j) {
        const double p = N[kFN * i + j], v = N[kFN * (kFCh + i) + j];
        M[kFN * i + j] = a11[i] * p + a12[i] * v;
        M[kFN * (kFCh + i) + j] = a21[i] * p + a22[i] * v;
      }
    for (int r = 0; r < kFN; ++r)
      for (int j = 0; j < kFCh; ++j) {
        const double p = M[kFN * r + j], v = M[kFN * r + kFCh + j];
        N[kFN * r + j] = p * a11[j] + v * a12[j];
        N[kFN * r + kFCh + j] = p * a21[j] + v * a22[j];
      }
    for (int i = 0; i < kFCh; ++i)
      for (int j = 0; j < kFCh; ++j) {
        const double Rij = R[kFCh * i + j] * rf;
        N[kFN * i + j] += (K[i][0] * K[j][0]) * Rij;
        N[kFN * i + kFCh + j] += (K[i][0] * K[j][1]) * Rij;
        N[kFN * (kFCh + i) + j] += (K[i][1] * K[j][0]) * Rij;
        N[kFN * (kFCh + i) + kFCh + j] += (K[i][1] * K[j][1]) * Rij;
      }
    for (int i = 0; i < kFN; ++i)
      for (int j = i; j < kFN; ++j) {
        const double s = 0.5 * (N[kFN * i + j] + N[kFN * j + i]);
        N[kFN * i + j] = s;
        N[kFN * j + i] = s;
      }
  }

  // saturation._walk_clip in place
  static void walk_clip(double& vx, double& vy, double theta, const double* lim) {
    const double c = std::cos(theta), s = std::sin(theta);
    double v = c * vx + s * vy;
    double vp = -s * vx + c * vy;
    if (lim[0] <= v && v <= lim[1] && lim[2] <= vp && vp <= lim[3]) return;
    v = py_min(py_max(v, lim[0]), lim[1]);
    vp = py_min(py_max(vp, lim[2]), lim[3]);
    vx = c * v - s * vp;
    vy = s * v + c * vp;
  }

  static constexpr double kEps = 1e-9;
  static double deg() { return M_PI / 180.0; }
  static double a2_lo0() { return -43.0 * deg(); }
  static double a2_hi0() { return 153.0 * deg(); }
  static double a3_lo0() { return -90.0 * deg(); }
  static double a3_hi0() { return 60.0 * deg(); }
  static double a3_lo_k() { return 2.0 / (810.0 * deg()); }
  static double a3_hi_k() { return 5.0 / (810.0 * deg()); }

  // saturation._fast_level
  int fast_level(const double* S) const {
    for (int ch = 0; ch < kFCh; ++ch)
      for (int j = 0; j < 2; ++j) {
        const double x = S[4 * ch + j];
        if (!(x >= c_.mlo[3 * ch + j] && x <= c_.mhi[3 * ch + j])) return 0;
      }
    const double th = S[4 * kTheta];
    if (c_.theta_periodic && !(-M_PI <= th && th < M_PI)) return 0;
    const double c = std::cos(th), s = std::sin(th);
    {
      const double* lim = c_.walk_vel;
      const double x = S[4 * kX + 1], y = S[4 * kY + 1];
      const double f = c * x + s * y, lat = -s * x + c * y;
      if (!(lim[0] <= f && f <= lim[1] && lim[2] <= lat && lat <= lim[3])) return 0;
    }
    if (c_.coupled) {
      for (int k : {kR1, kL1}) {
        const double a1 = S[4 * k], a2 = S[4 * (k + 1)], a3 = S[4 * (k + 2)];
        const double lo2 = py_max(c_.plo[k + 1], a2_lo0() + a1 / 3.0 + kEps);
        const double hi2 = py_min(c_.phi[k + 1], a2_hi0() - a1 / 6.0 - kEps);
        if (!(lo2 - py_min(c_.vlo[k + 1], 0.0) * c_.dt <= a2 && a2 <= hi2 - py_max(c_.vhi[k + 1], 0.0) * c_.dt)) return 0;
        const double lo3 = py_max(c_.plo[k + 2], a3_lo0() + 7.0 * a1 / 9.0 - a2 / 9.0 + a3_lo_k() * a1 * a2 + kEps);
        const double hi3 = py_min(c_.phi[k + 2], a3_hi0() + 4.0 * a1 / 9.0 - 5.0 * a2 / 9.0 + a3_hi_k() * a1 * a2 - kEps);
        if (!(lo3 - py_min(c_.vlo[k + 2], 0.0) * c_.dt <= a3 && a3 <= hi3 - py_max(c_.vhi[k + 2], 0.0) * c_.dt)) return 0;
      }
    }
    for (int ch = 0; ch < kFCh; ++ch) {
      const double x = S[4 * ch + 2];
      if (!(x >= c_.mlo[3 * ch + 2] && x <= c_.mhi[3 * ch + 2])) return 1;
    }
    {
      const double* lim = c_.walk_acc;
      const double x = S[4 * kX + 2], y = S[4 * kY + 2];
      const double f = c * x + s * y, lat = -s * x + c * y;
      if (!(lim[0] <= f && f <= lim[1] && lim[2] <= lat && lat <= lim[3])) return 1;
    }
    return 2;
  }

  // saturation.saturate_positions in place on p (12,): eq. (62) with the coupled shoulder (eq. 34)
  // and the periodic heading; the bounds used into lo, hi.
  void saturate_positions(double* p, double* lo, double* hi) const {
    if (c_.theta_periodic) {
      const double th = p[kTheta];
      if (!(-M_PI <= th && th < M_PI)) p[kTheta] = py_mod_positive(th + M_PI, 2.0 * M_PI) - M_PI;
    }
    for (int j = 0; j < kDof; ++j) p[j] = nan_min(nan_max(p[j], c_.plo[j]), c_.phi[j]);
    for (int j = 0; j < kDof; ++j) {
      lo[j] = c_.plo[j];
      hi[j] = c_.phi[j];
    }
    if (c_.coupled) {
      for (int s : {kR1, kL1}) {
        const double a1 = p[s];
        const double lo2 = py_max(c_.plo[s + 1], a2_lo0() + a1 / 3.0 + kEps);
        const double hi2 = py_max(py_min(c_.phi[s + 1], a2_hi0() - a1 / 6.0 - kEps), lo2);
        const double a2 = py_min(py_max(p[s + 1], lo2), hi2);
        p[s + 1] = a2;
        const double lo3 = py_max(c_.plo[s + 2], a3_lo0() + 7.0 * a1 / 9.0 - a2 / 9.0 + a3_lo_k() * a1 * a2 + kEps);
        const double hi3 =
            py_max(py_min(c_.phi[s + 2], a3_hi0() + 4.0 * a1 / 9.0 - 5.0 * a2 / 9.0 + a3_hi_k() * a1 * a2 - kEps), lo3);
        p[s + 2] = py_min(py_max(p[s + 2], lo3), hi3);
        lo[s + 1] = lo2;
        hi[s + 1] = hi2;
        lo[s + 2] = lo3;
        hi[s + 2] = hi3;
      }
    }
  }

  // saturation._saturate_full
  long saturate_full(double* S) const {
    double before[kFCh * 3];
    for (int ch = 0; ch < kFCh; ++ch)
      for (int j = 0; j < 3; ++j) before[3 * ch + j] = S[4 * ch + j];
    const double inv_dt = 1.0 / c_.dt;
    double p[kDof], v[kDof], a[kDof];
    for (int j = 0; j < kDof; ++j) {
      p[j] = S[4 * j];
      v[j] = S[4 * j + 1];
      a[j] = S[4 * j + 2];
    }
    // 1. positions (saturate_positions)
    double lo[kDof], hi[kDof];
    saturate_positions(p, lo, hi);
    for (int l = 0; l < 6; ++l) S[4 * (kDof + l)] = nan_min(nan_max(S[4 * (kDof + l)], c_.len_min[l]), c_.len_max[l]);
    const double th = p[kTheta];
    // 2. velocities (eqs. 63-65)
    walk_clip(v[kX], v[kY], th, c_.walk_vel);
    double vl[kDof], vh[kDof];
    for (int j = 0; j < kDof; ++j) {
      vl[j] = nan_max(c_.vlo[j], (lo[j] - p[j]) * inv_dt);
      vh[j] = nan_min(c_.vhi[j], (hi[j] - p[j]) * inv_dt);
      vh[j] = nan_max(vh[j], vl[j]);
      v[j] = nan_min(nan_max(v[j], vl[j]), vh[j]);
    }
    // 3. accelerations
    walk_clip(a[kX], a[kY], th, c_.walk_acc);
    for (int j = 0; j < kDof; ++j) {
      const double al = nan_max(c_.alo[j], (vl[j] - v[j]) * inv_dt);
      double ah = nan_min(c_.ahi[j], (vh[j] - v[j]) * inv_dt);
      ah = nan_max(ah, al);
      a[j] = nan_min(nan_max(a[j], al), ah);
    }
    for (int j = 0; j < kDof; ++j) {
      S[4 * j] = p[j];
      S[4 * j + 1] = v[j];
      S[4 * j + 2] = a[j];
    }
    long n = 0;
    for (int ch = 0; ch < kFCh; ++ch)
      for (int j = 0; j < 3; ++j) n += S[4 * ch + j] != before[3 * ch + j];
    return n;
  }

  FusionConsts c_;
  bool avx2_ = false;  // the support-function loop in 4-wide vectors (same results: no FMA)
  mutable double scratch_[kFN * kFN];
};

}  // namespace human
}  // namespace safe_traj
