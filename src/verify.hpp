// Stop verification in C++ (Pereira & Althoff's failsafe check applied to every tick): a port of
// safe_traj/robot/controller/verification.py StopVerifier.verify, which stays the oracle.
//
// One motion (optionally one tick of a command u from (q, qdot), then a stop plan Q, V, U to rest)
// is cut into chunks; over chunk [t_c, t_c+1] each moving link lies inside
// conv(a_c, b_c, a_c+1, b_c+1) + B(r_l + eps_l), eps_l = tau^2/8 R_l (sum|qdd| + (sum|qd|)^2) over
// the joints moving link l (the chord-deviation bound derived in verification.py); that volume is
// checked against the occupancy slices overlapping the chunk: bounding spheres first, coal GJK on
// the pairs the spheres cannot separate. Same operations in the same order as the reference, so
// the verdicts are identical and the separations equal to rounding.
#pragma once

#include <cstdint>

namespace safe_traj {

struct VerifyResult {
  int verified = 0;
  double min_separation = 0.0;
  double duration = 0.0;
  int chunks = 0;
  int queries = 0;
  // why not verified: 0 verified (or a contact, see chunk/link/volume), 1 joint limit (joint),
  // 2 beyond the occupancy horizon, 3 a contact: chunk, link (index into the moving links),
  // volume (packed index), separation in min_separation, chunk times t0, t1
  int code = 0;
  int joint = -1, chunk = -1, link = -1, volume = -1;
  double t0 = 0.0, t1 = 0.0;
};

}  // namespace safe_traj
