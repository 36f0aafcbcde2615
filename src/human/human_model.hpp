// The 12-DOF human of Ragaglia et al. section 3: forward kinematics, point Jacobians and point
// kinematics (velocities, accelerations with the exact drift J̇ṗ), compiled.
//
// The same conventions and operations as safe_traj/human/model.py (HumanModel.frames,
// _jacobians, point_kinematics), which stays the reference oracle:
//   R_T = Rz(theta) Ry(rho); hip = (x, y, h); neck = hip + l_t z_T; head = neck + l_h z_T;
//   shoulder = neck + s w y_T (s = -1 right, +1 left);
//   R_U = R_T Rx(s a1) Ry(-a2) Rz(-s a3); elbow = shoulder - l_u R_U e_z;
//   wrist = elbow + l_f R_U (sin a4, 0, cos a4).
//   Jacobian column j of point i: a_j (prismatic x, y) or a_j x (r_i - o_j) (revolute), zero
//   where DOF j does not move point i.
// Exact up to floating-point rounding (no approximation to be conservative about).
#pragma once

#include <cmath>

namespace safe_traj {
namespace human {

constexpr int kDof = 12;
enum : int { kX = 0, kY, kTheta, kRho, kR1, kR2, kR3, kR4, kL1, kL2, kL3, kL4 };
enum : int { kHead = 0, kNeck, kHip, kRSh, kREl, kRWr, kLSh, kLEl, kLWr };

// depends[i][j]: DOF j moves point i (model.py _DEPENDS)
inline bool depends(int i, int j) {
  if (j == kX || j == kY) return true;
  if (j == kTheta || j == kRho) return i != kHip;
  if (j >= kR1 && j <= kR3) return i == kREl || i == kRWr;
  if (j == kR4) return i == kRWr;
  if (j >= kL1 && j <= kL3) return i == kLEl || i == kLWr;
  if (j == kL4) return i == kLWr;
  return false;
}
constexpr int kAxisOriginPoint[kDof] = {kHip, kHip, kHip, kHip, kRSh, kRSh, kRSh, kREl, kLSh, kLSh, kLSh, kLEl};
constexpr int kChainParent[kDof] = {-1, -1, -1, kTheta, kRho, kR1, kR2, kR3, kRho, kL1, kL2, kL3};

// 3x3 row-major product C = A B (sum order k = 0, 1, 2 as numpy's matmul inner loop)
inline void mat3(const double* A, const double* B, double* C) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}
inline void rot_x(double a, double* R) {
  const double c = std::cos(a), s = std::sin(a);
  const double M[9] = {1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c};
  for (int k = 0; k < 9; ++k) R[k] = M[k];
}
inline void rot_y(double a, double* R) {
  const double c = std::cos(a), s = std::sin(a);
  const double M[9] = {c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c};
  for (int k = 0; k < 9; ++k) R[k] = M[k];
}
inline void rot_z(double a, double* R) {
  const double c = std::cos(a), s = std::sin(a);
  const double M[9] = {c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0};
  for (int k = 0; k < 9; ++k) R[k] = M[k];
}
inline void cross3(const double* a, const double* b, double* o) {
  o[0] = a[1] * b[2] - a[2] * b[1];
  o[1] = a[2] * b[0] - a[0] * b[2];
  o[2] = a[0] * b[1] - a[1] * b[0];
}

// One configuration q (12,) with dimensions d (6,) = (h, l_t, l_h, w, l_u, l_f):
// points (9, 3), axes (12, 3), origins (12, 3), RT (3, 3) row-major.
inline void human_frames(const double* d, const double* q, double* pts, double* axes, double* orig, double* RT) {
  const double h = d[0], lt = d[1], lh = d[2], w = d[3], lu = d[4], lf = d[5];
  double RB[9], RY[9];
  rot_z(q[kTheta], RB);
  rot_y(q[kRho], RY);
  mat3(RB, RY, RT);
  const double xT[3] = {RT[0], RT[3], RT[6]}, yT[3] = {RT[1], RT[4], RT[7]}, zT[3] = {RT[2], RT[5], RT[8]};
  const double hip[3] = {q[kX], q[kY], h};
  double neck[3], head[3];
  for (int c = 0; c < 3; ++c) {
    neck[c] = hip[c] + lt * zT[c];
    head[c] = neck[c] + lh * zT[c];
  }
  for (int c = 0; c < 3; ++c) {
    pts[3 * kHead + c] = head[c];
    pts[3 * kNeck + c] = neck[c];
    pts[3 * kHip + c] = hip[c];
  }
  for (int k = 0; k < 3 * kDof; ++k) axes[k] = 0.0;
  axes[3 * kX + 0] = 1.0;
  axes[3 * kY + 1] = 1.0;
  axes[3 * kTheta + 2] = 1.0;
  for (int c = 0; c < 3; ++c) {
    axes[3 * kRho + c] = yT[c];
    for (int j = 0; j <= kRho; ++j) orig[3 * j + c] = hip[c];
  }
  for (int side = 0; side < 2; ++side) {
    const double s = side == 0 ? -1.0 : 1.0;
    const int i1 = side == 0 ? kR1 : kL1, i2 = i1 + 1, i3 = i1 + 2, i4 = i1 + 3;
    const int ish = side == 0 ? kRSh : kLSh, iel = ish + 1, iwr = ish + 2;
    double sh[3];
    for (int c = 0; c < 3; ++c) sh[c] = neck[c] + s * w * yT[c];
    double Ra[9], R1m[9], R2m[9], RU[9];
    rot_x(s * q[i1], Ra);
    mat3(RT, Ra, R1m);
    rot_y(-q[i2], Ra);
    mat3(R1m, Ra, R2m);
    rot_z(-s * q[i3], Ra);
    mat3(R2m, Ra, RU);
    double elbow[3], wrist[3];
    const double sa = std::sin(q[i4]), ca = std::cos(q[i4]);
    for (int c = 0; c < 3; ++c) elbow[c] = sh[c] - lu * RU[3 * c + 2];
    for (int c = 0; c < 3; ++c) {
      const double f = RU[3 * c] * sa + RU[3 * c + 1] * 0.0 + RU[3 * c + 2] * ca;
      wrist[c] = elbow[c] + lf * f;
    }
    for (int c = 0; c < 3; ++c) {
      pts[3 * ish + c] = sh[c];
      pts[3 * iel + c] = elbow[c];
      pts[3 * iwr + c] = wrist[c];
      axes[3 * i1 + c] = s * xT[c];
      axes[3 * i2 + c] = -R1m[3 * c + 1];
      axes[3 * i3 + c] = -s * R2m[3 * c + 2];
      axes[3 * i4 + c] = RU[3 * c + 1];
      orig[3 * i1 + c] = orig[3 * i2 + c] = orig[3 * i3 + c] = sh[c];
      orig[3 * i4 + c] = elbow[c];
    }
  }
}

// Point Jacobians (9, 3, 12) row-major from one configuration's frames.
inline void human_jacobians(const double* pts, const double* axes, const double* orig, double* J) {
  for (int i = 0; i < 9; ++i) {
    for (int j = 0; j < kDof; ++j) {
      double col[3];
      if (!depends(i, j)) {
        col[0] = col[1] = col[2] = 0.0;
      } else if (j == kX || j == kY) {
        for (int c = 0; c < 3; ++c) col[c] = axes[3 * j + c];
      } else {
        const double rel[3] = {pts[3 * i] - orig[3 * j], pts[3 * i + 1] - orig[3 * j + 1],
                               pts[3 * i + 2] - orig[3 * j + 2]};
        cross3(axes + 3 * j, rel, col);
      }
      for (int c = 0; c < 3; ++c) J[(i * 3 + c) * kDof + j] = col[c];
    }
  }
}

// Positions, velocities J ṗ and accelerations J p̈ + J̇ ṗ (each (9, 3)) of one configuration.
inline void human_point_kinematics(const double* d, const double* q, const double* qd, const double* qdd, double* pos,
                                   double* vel, double* acc) {
  double axes[3 * kDof], orig[3 * kDof], RT[9], J[9 * 3 * kDof];
  human_frames(d, q, pos, axes, orig, RT);
  human_jacobians(pos, axes, orig, J);
  for (int r = 0; r < 27; ++r) {
    double v = 0.0, a = 0.0;
    for (int j = 0; j < kDof; ++j) {
      v += J[r * kDof + j] * qd[j];
      a += J[r * kDof + j] * qdd[j];
    }
    vel[r] = v;
    acc[r] = a;
  }
  // angular velocity of the body carrying each axis, and the axes' rates
  double wb[3 * kDof], adot[3 * kDof];
  for (int j = 0; j < kDof; ++j) {
    const int par = kChainParent[j];
    for (int c = 0; c < 3; ++c) wb[3 * j + c] = par >= 0 ? wb[3 * par + c] + axes[3 * par + c] * qd[par] : 0.0;
    cross3(wb + 3 * j, axes + 3 * j, adot + 3 * j);
  }
  for (int i = 0; i < 9; ++i) {
    double drift[3] = {0.0, 0.0, 0.0};
    for (int j = 0; j < kDof; ++j) {
      if (j == kX || j == kY || !depends(i, j)) continue;
      const int po = kAxisOriginPoint[j];
      const double rel[3] = {pos[3 * i] - orig[3 * j], pos[3 * i + 1] - orig[3 * j + 1],
                             pos[3 * i + 2] - orig[3 * j + 2]};
      const double dv[3] = {vel[3 * i] - vel[3 * po], vel[3 * i + 1] - vel[3 * po + 1],
                            vel[3 * i + 2] - vel[3 * po + 2]};
      double c1[3], c2[3];
      cross3(adot + 3 * j, rel, c1);
      cross3(axes + 3 * j, dv, c2);
      for (int c = 0; c < 3; ++c) drift[c] += (c1[c] + c2[c]) * qd[j];
    }
    for (int c = 0; c < 3; ++c) acc[3 * i + c] += drift[c];
  }
}

}  // namespace human
}  // namespace safe_traj

namespace safe_traj {
namespace human {

// Closed-form inverse kinematics (model.py inverse_kinematics, the reference): points (9, 3) ->
// q (12,) and dimensions (6,). Returns 0, or 1 (non-finite), 2 (heading undefined), 3 (hip and
// neck coincide), 4 (zero-length arm segment); the Python layer raises the reference's error.
inline int human_ik(const double* P, double alpha1_chart_lo, double* q, double* dims) {
  for (int k = 0; k < 27; ++k)
    if (!std::isfinite(P[k])) return 1;
  auto norm3 = [](const double* v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); };
  const double* hip = P + 3 * kHip;
  const double* neck = P + 3 * kNeck;
  const double* head = P + 3 * kHead;
  const double* rs = P + 3 * kRSh;
  const double* ls = P + 3 * kLSh;
  double yb[3] = {ls[0] - rs[0], ls[1] - rs[1], 0.0};
  const double nyb = norm3(yb);
  if (nyb < 1e-9) return 2;
  yb[0] /= nyb;
  yb[1] /= nyb;
  const double theta = std::atan2(-yb[0], yb[1]);
  const double xb[3] = {yb[1], -yb[0], 0.0};
  const double spine[3] = {neck[0] - hip[0], neck[1] - hip[1], neck[2] - hip[2]};
  const double lt = norm3(spine);
  if (lt < 1e-9) return 3;
  const double rho = std::atan2(spine[0] * xb[0] + spine[1] * xb[1] + spine[2] * xb[2], spine[2]);
  double RZ[9], RY[9], RT[9];
  rot_z(theta, RZ);
  rot_y(rho, RY);
  mat3(RZ, RY, RT);
  const double hn[3] = {head[0] - neck[0], head[1] - neck[1], head[2] - neck[2]};
  const double lh = norm3(hn);
  const double rn[3] = {rs[0] - neck[0], rs[1] - neck[1], rs[2] - neck[2]};
  const double ln[3] = {ls[0] - neck[0], ls[1] - neck[1], ls[2] - neck[2]};
  const double w = 0.5 * (norm3(rn) + norm3(ln));
  for (int j = 0; j < kDof; ++j) q[j] = 0.0;
  q[kX] = hip[0];
  q[kY] = hip[1];
  q[kTheta] = theta;
  q[kRho] = rho;
  double lus[2], lfs[2];
  for (int side = 0; side < 2; ++side) {
    const double s = side == 0 ? -1.0 : 1.0;
    const int i1 = side == 0 ? kR1 : kL1;
    const int ish = side == 0 ? kRSh : kLSh, iel = ish + 1, iwr = ish + 2;
    double ua[3], fa[3];
    for (int c = 0; c < 3; ++c) {
      ua[c] = P[3 * iel + c] - P[3 * ish + c];
      fa[c] = P[3 * iwr + c] - P[3 * iel + c];
    }
    const double lu = norm3(ua), lf = norm3(fa);
    if (lu < 1e-9 || lf < 1e-9) return 4;
    lus[side] = lu;
    lfs[side] = lf;
    double u[3];
    for (int c = 0; c < 3; ++c) u[c] = RT[c] * (ua[0] / lu) + RT[3 + c] * (ua[1] / lu) + RT[6 + c] * (ua[2] / lu);
    const double phi = std::atan2(s * u[1], -u[2]);
    double m = std::fmod(phi - alpha1_chart_lo, M_PI);  // numpy's float remainder (sign of the divisor)
    if (m != 0.0 && m < 0.0) m += M_PI;
    const double a1 = m + alpha1_chart_lo;
    const double c2 = s * u[1] * std::sin(a1) - u[2] * std::cos(a1);
    const double a2 = std::atan2(u[0], c2);
    double RXm[9], RYm[9], T1[9], R2m[9];
    rot_x(s * a1, RXm);
    rot_y(-a2, RYm);
    mat3(RT, RXm, T1);
    mat3(T1, RYm, R2m);
    double f[3];
    for (int c = 0; c < 3; ++c) f[c] = R2m[c] * (fa[0] / lf) + R2m[3 + c] * (fa[1] / lf) + R2m[6 + c] * (fa[2] / lf);
    const double a4 = std::acos(f[2] < -1.0 ? -1.0 : (f[2] > 1.0 ? 1.0 : f[2]));
    const double a3 = std::hypot(f[0], f[1]) > 1e-12 ? -s * std::atan2(f[1], f[0]) : 0.0;
    q[i1] = a1;
    q[i1 + 1] = a2;
    q[i1 + 2] = a3;
    q[i1 + 3] = a4;
  }
  dims[0] = hip[2];
  dims[1] = lt;
  dims[2] = lh;
  dims[3] = w;
  dims[4] = 0.5 * (lus[0] + lus[1]);
  dims[5] = 0.5 * (lfs[0] + lfs[1]);
  return 0;
}


// numpy's float remainder x % m for m > 0 (np.remainder: the sign of the divisor, +0 for exact
// multiples), as gating.py writes the angle wrap (d + pi) % (2 pi) - pi.
inline double py_mod_positive(double x, double m) {
  double r = std::fmod(x, m);
  if (r != 0.0) {
    if (r < 0.0) r += m;
  } else {
    r = 0.0;  // copysign(0, m)
  }
  return r;
}

// HumanDimensions' validation: every length finite, > 0 and <= 3 m.
inline bool human_dims_valid(const double* dims) {
  for (int k = 0; k < 6; ++k)
    if (!std::isfinite(dims[k]) || dims[k] <= 0.0 || dims[k] > 3.0) return false;
  return true;
}

constexpr int kIkOut = kDof + 6;  // IK outputs: 12 joint values, then the 6 lengths (as_vector order)

// Forward-difference Jacobian J (18, 27) of the closed-form IK (human_ik) at the points P (9, 3),
// row-major, column 3 j + a = d IK / d P[j][a]: column = (IK(P + eps e_ja) - IK(P)) / eps with the
// differences of DOFs 2..11 (angles) wrapped to [-pi, pi). The same operations, in the same order,
// as gating.py ik_noise_covariance's reference loop over the compiled IK (bit-identical J).
// Returns 0, or the IK status (1..4) of the base or a perturbed skeleton, 5 (lengths that are not
// a valid HumanDimensions), 6 (non-finite derivative); the Python layer then re-runs the
// reference, which raises the package's error.
inline int human_ik_noise_jacobian(const double* P, double alpha1_chart_lo, double eps, double* J) {
  double q0[kDof], d0[6];
  int st = human_ik(P, alpha1_chart_lo, q0, d0);
  if (st != 0) return st;
  if (!human_dims_valid(d0)) return 5;
  double out0[kIkOut];
  for (int k = 0; k < kDof; ++k) out0[k] = q0[k];
  for (int k = 0; k < 6; ++k) out0[kDof + k] = d0[k];
  double pp[27];
  for (int k = 0; k < 27; ++k) pp[k] = P[k];
  const double two_pi = 2.0 * M_PI;
  for (int c = 0; c < 27; ++c) {
    pp[c] = P[c] + eps;
    double q1[kDof], d1[6];
    st = human_ik(pp, alpha1_chart_lo, q1, d1);
    pp[c] = P[c];
    if (st != 0) return st;
    if (!human_dims_valid(d1)) return 5;
    for (int k = 0; k < kIkOut; ++k) {
      double diff = (k < kDof ? q1[k] : d1[k - kDof]) - out0[k];
      if (k >= 2 && k < kDof) diff = py_mod_positive(diff + M_PI, two_pi) - M_PI;
      const double v = diff / eps;
      if (!std::isfinite(v)) return 6;
      J[k * 27 + c] = v;
    }
  }
  return 0;
}

// The IK noise covariance sigma^2 J J^T (18, 18) of gating.py ik_noise_covariance (independent
// noise of standard deviation sigma on every coordinate, first order) with J as above; optionally
// J itself (J_out may be null). Status as human_ik_noise_jacobian.
inline int human_ik_noise_covariance(const double* P, double alpha1_chart_lo, double eps, double sigma, double* C,
                                     double* J_out) {
  double Jl[kIkOut * 27];
  double* J = J_out ? J_out : Jl;
  const int st = human_ik_noise_jacobian(P, alpha1_chart_lo, eps, J);
  if (st != 0) return st;
  const double s2 = sigma * sigma;
  for (int r = 0; r < kIkOut; ++r)
    for (int c = r; c < kIkOut; ++c) {
      double acc = 0.0;
      for (int k = 0; k < 27; ++k) acc += J[r * 27 + k] * J[c * 27 + k];
      C[r * kIkOut + c] = C[c * kIkOut + r] = s2 * acc;
    }
  return 0;
}

}  // namespace human
}  // namespace safe_traj
