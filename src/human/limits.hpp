// Ragaglia et al. eq. (34b)-(34c): the coupled shoulder limits of the human model (rad), the C++
// twin of safe_traj/human/limits.py alpha2_range / alpha3_range (same operations, same bits).
#pragma once

#include <cmath>

namespace safe_traj {
namespace human {

// eq. (34b): admissible alpha2 given alpha1
inline void alpha2_range(double a1, double& lo, double& hi) {
  constexpr double kDeg = M_PI / 180.0;
  lo = -43.0 * kDeg + a1 / 3.0;
  hi = 153.0 * kDeg - a1 / 6.0;
}

// eq. (34c): admissible alpha3 given alpha1, alpha2
inline void alpha3_range(double a1, double a2, double& lo, double& hi) {
  constexpr double kDeg = M_PI / 180.0, kK = 180.0 / M_PI;
  lo = -90.0 * kDeg + 7.0 * a1 / 9.0 - a2 / 9.0 + (2.0 * kK / 810.0) * a1 * a2;
  hi = 60.0 * kDeg + 4.0 * a1 / 9.0 - 5.0 * a2 / 9.0 + (5.0 * kK / 810.0) * a1 * a2;
}

}  // namespace human
}  // namespace safe_traj
