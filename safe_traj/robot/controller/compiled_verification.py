"""Stop verification in the compiled core: :class:`CompiledStopVerifier`.

The same check as :class:`~.verification.StopVerifier` (Pereira & Althoff's failsafe
verification applied to every tick; the derivation of the per-link bound
``ε_l = τ²/8 · R_l · (Σ|q̈_i| + (Σ|q̇_i|)²)`` and why the check is conservative are in
:mod:`.verification`), run by ``safe_traj._core`` (src/verify.cpp) in one call: chunking, the
joint-limit check, the per-chunk occupancy slices, the bounding-sphere prefilter and coal GJK,
with the reference's operations in the reference's order (the first contact found, the verdict,
the separation and the reason are the reference's). The Python verifier stays the oracle
(tests compare both on thousands of random motions) and is selectable:
``VerifiedStop(inner, verifier_backend="reference")``.

The occupancy crosses as arrays, packed once per prediction: the distinct volumes of all slices
in order of first appearance (stacked vertices, counts, radii) and each slice's members (CSR); a
tick's several checks share them, and an aged occupancy (:meth:`TimedOccupancy.aged`, the same
slice objects minus the elapsed ones) reuses them with its own edges and a suffix of the CSR. Volumes of more than 32 vertices
are handled as in the compiled tick (:mod:`.compiled`: complete neighbour graph, exact support);
an occupancy with a volume of more than 255 vertices is checked by the reference (counted in
:attr:`CompiledStopVerifier.fallback_checks`).
"""

from __future__ import annotations

import math

import numpy as np

from safe_traj.errors import ModelError
from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.robot.controller.compiled import make_core_tick
from safe_traj.robot.controller.controller import ControllerParameters
from safe_traj.robot.controller.stop import StopPlan
from safe_traj.robot.controller.verification import (JOINT_LIMIT_TOLERANCE, StopVerifier, Verification,
                                                     VerificationParameters)
from safe_traj.robot.model import RobotModel

#: largest vertex count of a volume the core's brute-force convex support handles
_MAX_CORE_VERTICES = 255

# codes of safe_traj::VerifyResult (src/verify.hpp)
_OK, _JOINT_LIMIT, _HORIZON, _CONTACT = 0, 1, 2, 3


class _Packed:
    __slots__ = ("vols", "edges", "ptr", "idx", "verts", "counts", "radii", "core_ok", "shared")

    def __init__(self, occ: TimedOccupancy) -> None:
        uniq: dict[int, int] = {}
        vols = []
        ptr = [0]
        idx: list[int] = []
        for s in occ.slices:
            for v in s:
                j = uniq.get(id(v))
                if j is None:
                    j = uniq[id(v)] = len(vols)
                    vols.append(v)
                idx.append(j)
            ptr.append(len(idx))
        self.vols = vols
        self.edges = np.ascontiguousarray(occ.edges, dtype=float)
        self.ptr = np.asarray(ptr, dtype=np.int64)
        self.idx = np.asarray(idx, dtype=np.int64)
        self.counts = np.array([v.vertices.shape[0] for v in vols], dtype=np.int64)
        self.radii = np.array([v.radius for v in vols], dtype=float)
        self.verts = np.concatenate([v.vertices for v in vols]) if vols else np.zeros((0, 3))
        self.verts = np.ascontiguousarray(self.verts, dtype=float)
        self.core_ok = bool(np.all(self.counts <= _MAX_CORE_VERTICES))
        #: a volume object in several slices (then a suffix's first-appearance order may differ)
        self.shared = len(idx) != len(vols)


class CompiledStopVerifier(StopVerifier):
    """:class:`StopVerifier` whose :meth:`verify` runs in the compiled core (module docstring).

    Raises :class:`~safe_traj.errors.ConfigurationError` if the core is not built and
    :class:`~safe_traj.errors.ModelError` if the model does not come from a URDF file.
    """

    def __init__(self, model: RobotModel, dt: float, params: VerificationParameters | None = None) -> None:
        super().__init__(model, dt, params)
        # no TCP needed: the root frame, so a TCP frame added in memory (UR5, Panda) does not matter
        self._tick, _ = make_core_tick(model, ControllerParameters(dt=self.dt), tcp_frame="universe")
        self._tick.set_verifier(np.ascontiguousarray(self._reach, dtype=float),
                                np.ascontiguousarray(self._support, dtype=float),
                                int(self.params.chunk_ticks), float(self.params.margin), JOINT_LIMIT_TOLERANCE)
        self._check_same_model()
        self._packed_occ: TimedOccupancy | None = None
        self._packed: _Packed | None = None
        self._packed_slices: tuple | None = None  # the slices the arrays were packed from
        self._view: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._no_u = np.zeros(0)
        #: checks handed to the reference (an occupancy volume with more than 255 vertices)
        self.fallback_checks = 0

    def _aged_view(self, occ: TimedOccupancy):
        """(edges, slice_ptr, slice_idx) of ``occ`` over the arrays already packed, when ``occ``
        is the packed occupancy aged (:meth:`TimedOccupancy.aged`: a suffix of the same slice
        objects with shifted edges); None otherwise (pack anew)."""
        base = self._packed_slices
        if base is None or self._packed is None or self._packed.shared:
            return None  # shared volumes: the reference numbers them by first appearance in the suffix
        s, S = occ.slices, len(occ.slices)
        off = len(base) - S
        if off < 0 or any(s[i] is not base[off + i] for i in range(S)):
            return None
        pk = self._packed
        lo = int(pk.ptr[off])
        return (np.ascontiguousarray(occ.edges, dtype=float), pk.ptr[off:] - lo, pk.idx[lo:])

    def _check_same_model(self) -> None:
        """The core's link end points (parsed from the URDF) must be the Python model's."""
        m = self.model
        rng = np.random.default_rng(2)
        lo = np.maximum(m.limits.position_min, -np.pi)
        hi = np.minimum(m.limits.position_max, np.pi)
        d = m.create_data()
        for _ in range(3):
            q = rng.uniform(lo, hi)
            A, B = self._tick.link_endpoints(q)
            ra, rb = m.capsule_endpoints(d, q)
            err = max(np.abs(np.asarray(A) - ra[self._links]).max(), np.abs(np.asarray(B) - rb[self._links]).max())
            if not err <= 1e-9:
                raise ModelError(f"{m.name}: the compiled verifier's kinematics differ from the Python model by {err:.3g} "
                                 f"(was the model changed after loading {str(m.urdf_path)!r}?)")

    def verify(self, q: np.ndarray, qdot: np.ndarray, u: np.ndarray | None, plan: StopPlan,
               occupancy: TimedOccupancy) -> Verification:
        """Is ``[one Δt of u from (q, qdot)] + plan`` clear of ``occupancy``? (:meth:`StopVerifier.verify`)"""
        if occupancy is not self._packed_occ:
            self._packed_occ = occupancy
            self._view = self._aged_view(occupancy)
            if self._view is None:
                self._packed, self._packed_slices = _Packed(occupancy), occupancy.slices
                self._view = (self._packed.edges, self._packed.ptr, self._packed.idx)
        pk = self._packed
        edges, ptr, idx = self._view
        if not pk.core_ok:
            self.fallback_checks += 1
            return super().verify(q, qdot, u, plan, occupancy)
        f = np.ascontiguousarray
        r = self._tick.verify_stop(f(q, dtype=float), f(qdot, dtype=float),
                                   self._no_u if u is None else f(u, dtype=float),
                                   f(plan.Q, dtype=float), f(plan.V, dtype=float), f(plan.U, dtype=float),
                                   edges, ptr, idx, pk.verts, pk.counts, pk.radii)
        verified, min_sep, duration, chunks, queries, code, joint, chunk, link, volume, t0, t1 = r
        if verified:
            return Verification(True, float(min_sep), float(duration), int(chunks), int(queries))
        if code == _JOINT_LIMIT:
            reason = f"{plan.kind} stop crosses the limit of joint {self.model.limits.names[int(joint)]}"
        elif code == _HORIZON:
            reason = f"stop lasts {duration:.3f} s > occupancy horizon {occupancy.horizon:.3f} s"
        else:
            name = self.model.capsule_names[int(self._links[int(link)])]
            reason = (f"link {name} during [{t0:.3f}, {t1:.3f}] s reaches {pk.vols[int(volume)].label} "
                      f"(separation {min_sep:.4f} m)")
        return Verification(False, float(min_sep) if code == _CONTACT else -math.inf, float(duration), int(chunks),
                            int(queries), reason)
