// The simulator's independent checks in C++ (safe_traj/sim/truth.py wraps them).
//
// Ground truth: exact distances between the robot's link capsules (segments + radii) and the true
// body parts (1 vertex: a ball, 2: a capsule, 3-4 coplanar: the flat hull of the thorax), the same
// Ericson (Real-Time Collision Detection, ch. 5) formulas as safe_traj/geometry/exact.py, which
// stays the reference (tests hold the two equal).
//
// Row re-check: Ragaglia et al. eqs. (12)-(16) written directly per link and vertex, with the
// link-volume distance from this file's own GJK (segment vs conv(vertices), brute-force support),
// NOT from the control tick's row builder or its coal shapes (safe_traj/sim/metrics.RowChecker,
// numpy + coal, is the reference).
#pragma once

#include <cstdint>

namespace safe_traj {
namespace sim {

double segment_segment_distance(const double* p1, const double* q1, const double* p2, const double* q2);
double point_triangle_distance(const double* p, const double* a, const double* b, const double* c);
double segment_triangle_distance(const double* p, const double* q, const double* a, const double* b, const double* c);
// k = 1 (point), 2 (segment) or 3-4 coplanar vertices (every triangle of 3 of them); radius not included
double segment_flat_part_distance(const double* p, const double* q, const double* V, int k);
// distance between segment p-q and conv(V) (k >= 1 vertices, any shape), 0 when they intersect.
// GJK on the Minkowski difference; returns GJK's lower bound at convergence (never above the true
// distance by more than rounding: the row check errs toward smaller f, i.e. toward flagging).
double segment_hull_distance(const double* p, const double* q, const double* V, int k);

struct TruthResult {
  double separation;  // m, min over link capsules and parts of (distance - radii); <= 0 contact
  int link;           // argmin link capsule (-1 if none)
  int part;           // argmin part (-1 if none)
};

// ra, rb: (L, 3) capsule axes, rr: (L,) radii; V: stacked part vertices, counts (P,), radii (P,)
TruthResult true_separation(int L, const double* ra, const double* rb, const double* rr, int P, const double* V,
                            const int64_t* counts, const double* radii);

// Largest normalised row excess (m) over moving links and volumes, groups resolved by their best
// member (see sim/metrics.RowChecker.max_violation). Ja, Jb: (L, 3, n) row-major; w: (n,).
// groups: (P,) ids 0..G-1 in order of first appearance, -1 mandatory. -inf without volumes.
// Strict: the exact distance enters f = max(d - margin, 0)^2 (the controller's coal distances are
// lowered by COAL_DISTANCE_SLACK_M, so its rows hold against exact distances).
double row_check(int L, int n, const double* ra, const double* rb, const double* Ja, const double* Jb,
                 const double* w, int M, const int64_t* moving, const double* link_radii, double braking_time,
                 double margin, int P, const double* V, const int64_t* counts,
                 const double* radii, const int64_t* groups);

// sim/motion/bounded.py kernels (same operations as the numpy reference, which stays the oracle)
void points_capsules_distance(int N, const double* P, int m, const double* seg_a, const double* seg_b,
                              const double* radii, double* out);
void adversary_accept(int C, const double* P, const double* V, const double* lim, uint8_t* ok);

}  // namespace sim
}  // namespace safe_traj
