// The joint-space Kalman filter of Ragaglia et al. section 4.1 (predict, update), compiled.
//
// The same block structure and operations as safe_traj/human/fusion/kalman.py (predict,
// update), which stays the reference oracle: 18 channels (12 joint values + 6 segment lengths)
// of 4 derivatives, state S (18, 4), covariance P (18, 4, 4) per channel; every sensor frame is
// a sequence of scalar updates per channel with the stale-measurement row
// h(a) = [1, -a, a²/2, -a³/6], the saw-tooth R_k = σ_z² (1 + reuse) of section 4.1.1, wrapped
// angle innovations and eq. (58) (gain of invalid channels zeroed). In place, no allocation.
#pragma once

#include <cmath>
#include <cstdint>

namespace safe_traj {
namespace human {

constexpr int kCh = 18;
constexpr int kDer = 4;

// A-priori step, eqs. (48-49): S <- S FT, coasting decay of the derivative means, vec(P) <- vec(P) FFT + G.
// FT (4, 4), FFT (16, 16), G (18, 16) row-major; decay applied to channels with
// t_old - channel_last_valid > coast_after when check_coast (the caller's cheap scalar test).
inline void kalman_predict(double* S, double* P, const double* FT, const double* FFT, const double* G, bool check_coast,
                           double t_old, const double* channel_last_valid, double coast_after, double decay) {
  for (int c = 0; c < kCh; ++c) {
    double row[kDer];
    for (int j = 0; j < kDer; ++j) {
      double acc = 0.0;
      for (int k = 0; k < kDer; ++k) acc += S[kDer * c + k] * FT[kDer * k + j];
      row[j] = acc;
    }
    for (int j = 0; j < kDer; ++j) S[kDer * c + j] = row[j];
  }
  if (check_coast) {
    for (int c = 0; c < kCh; ++c)
      if (t_old - channel_last_valid[c] > coast_after)
        for (int j = 1; j < kDer; ++j) S[kDer * c + j] *= decay;
  }
  for (int c = 0; c < kCh; ++c) {
    double* Pc = P + 16 * c;
    double row[16];
    for (int j = 0; j < 16; ++j) {
      double acc = 0.0;
      for (int k = 0; k < 16; ++k) acc += Pc[k] * FFT[16 * k + j];
      row[j] = acc;
    }
    for (int j = 0; j < 16; ++j) Pc[j] = row[j] + G[16 * c + j];
  }
}

// A-posteriori step with every held, fresh-enough frame, eqs. (52-58). Returns the number of
// (sensor, channel) measurements that entered; updates S, P, z_reuse, channel_last_valid.
inline long kalman_update(double* S, double* P, long n_sensors, const double* z, const uint8_t* z_valid,
                          const double* z_t, int64_t* z_reuse, double* channel_last_valid, const double* sigma_z2,
                          const double* angular_f, double t, bool once, double max_age) {
  const double two_pi = 2.0 * M_PI;
  const double inv_two_pi = 1.0 / two_pi;
  long used = 0;
  for (long i = 0; i < n_sensors; ++i) {
    const double age = t - z_t[i];
    if (!(0.0 <= age && age <= max_age)) continue;
    const int64_t reuse = z_reuse[i];
    if (once && reuse > 0) continue;
    z_reuse[i] = reuse + 1;
    const uint8_t* valid = z_valid + kCh * i;
    long nv = 0;
    for (int c = 0; c < kCh; ++c) nv += valid[c] != 0;
    if (nv == 0) continue;
    const double h[kDer] = {1.0, -age, 0.5 * age * age, -age * age * age / 6.0};
    double y[kCh];
    double ymax = 0.0;
    for (int c = 0; c < kCh; ++c) {
      double sh = 0.0;
      for (int k = 0; k < kDer; ++k) sh += S[kDer * c + k] * h[k];
      y[c] = z[kCh * i + c] - sh;
      const double a = std::fabs(y[c]);
      ymax = (a > ymax || a != a) ? a : ymax;
    }
    if (ymax > M_PI)
      for (int c = 0; c < kCh; ++c) y[c] -= two_pi * std::nearbyint(y[c] * inv_two_pi) * angular_f[c];
    for (int c = 0; c < kCh; ++c) {
      double* Pc = P + 16 * c;
      double PH[kDer];
      for (int a = 0; a < kDer; ++a) {
        double acc = 0.0;
        for (int b = 0; b < kDer; ++b) acc += Pc[kDer * a + b] * h[b];
        PH[a] = acc;
      }
      double s_inn = 0.0;
      for (int a = 0; a < kDer; ++a) s_inn += PH[a] * h[a];
      s_inn += sigma_z2[c] * (1.0 + static_cast<double>(reuse));
      const double w = (valid[c] ? 1.0 : 0.0) / s_inn;
      double k[kDer];
      for (int a = 0; a < kDer; ++a) k[a] = PH[a] * w;
      for (int a = 0; a < kDer; ++a) S[kDer * c + a] += k[a] * y[c];
      for (int a = 0; a < kDer; ++a)
        for (int b = 0; b < kDer; ++b) Pc[kDer * a + b] -= k[a] * PH[b];
      if (valid[c]) channel_last_valid[c] = t;
    }
    used += nv;
  }
  return used;
}

}  // namespace human
}  // namespace safe_traj
