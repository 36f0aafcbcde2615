// CE / BE terms of Pereira & Althoff (2017) section III-B.1 for arrays of ball pairs, compiled.
//
// The same operations as safe_traj/human/occupancy/balls.py::ce_be_terms (the reference):
//   i = indmax(r1, r2) (ties: the first), x = p_i - p_j, alpha = max(r_i - r_j, |x|),
//   beta = min(r_i - r_j, |x|), p_k = p_j + x / |x| * beta  (0 when |x| = 0)
// with numpy's NaN propagation in min / max (a NaN input gives NaN outputs, as the reference).
#pragma once

#include <cmath>

namespace safe_traj {
namespace human {

// np.maximum / np.minimum semantics, NaN propagating
inline double np_max(double a, double b) { return (a >= b || a != a) ? a : b; }
inline double np_min(double a, double b) { return (a <= b || a != a) ? a : b; }

// n pairs: p1, p2 (n, 3), r1, r2 (n,) -> p_i, p_k (n, 3), r_i, r_j, alpha (n,)
inline void ce_be_terms(long n, const double* p1, const double* r1, const double* p2, const double* r2, double* p_i,
                        double* p_k, double* r_i, double* r_j, double* alpha) {
  for (long m = 0; m < n; ++m) {
    const bool second = r2[m] > r1[m];
    const double* a = second ? p2 + 3 * m : p1 + 3 * m;
    const double* b = second ? p1 + 3 * m : p2 + 3 * m;
    const double ri = np_max(r1[m], r2[m]);
    const double rj = np_min(r1[m], r2[m]);
    const double x0 = a[0] - b[0], x1 = a[1] - b[1], x2 = a[2] - b[2];
    const double nx = std::sqrt(x0 * x0 + x1 * x1 + x2 * x2);
    const double dr = ri - rj;
    const double al = np_max(dr, nx);
    const double be = np_min(dr, nx);
    const double scale = nx > 0.0 ? be / nx : 0.0;
    for (int c = 0; c < 3; ++c) p_i[3 * m + c] = a[c];
    p_k[3 * m + 0] = b[0] + x0 * scale;
    p_k[3 * m + 1] = b[1] + x1 * scale;
    p_k[3 * m + 2] = b[2] + x2 * scale;
    r_i[m] = ri;
    r_j[m] = rj;
    alpha[m] = al;
  }
}

}  // namespace human
}  // namespace safe_traj
