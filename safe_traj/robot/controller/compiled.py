"""The QP controller tick of Ragaglia et al. eq. (66) (+ the brake of eq. 67) in one C++ call.

:class:`CompiledController` has the interface of the numpy controller (``step(q, qdot, volumes,
reference) -> StepResult``, same statuses, reasons and diagnostics) and runs the whole tick in
``safe_traj._core`` (C++17: Pinocchio forward kinematics and Jacobians, the joint box with the
braking look-ahead, coal distances with cached volume shapes, the safety rows with both levels
of exact pre-processing and alternatives groups, the TCP rows, the cost, ProxQP dense per
row-capacity tier with warm start and cold retries, verification, the brake). Nothing in the
tick calls back into Python; buffers grow to their high-water mark and are then reused.

The numpy implementation stays the oracle: ``backend="reference"`` runs it (the tests run
both on the same inputs and require identical kept rows, statuses and brake reasons and
commands within 1e-9). The compiled core is a port operation by operation, so it inherits
the reference's conservativeness arguments unchanged (see safety.py and controller.py).

Differences from the reference, each on the safe side:

- a NaN/inf written into a volume's vertex array after construction brakes
  (``brake_invalid_input`` with the volume named) instead of being dropped silently;
- infeasibility of a failed QP is certified by DAQP (an exact dual active-set solver, vendored
  C) inside the core instead of a SciPy LP; the reason text is the reference's. Why DAQP and
  not a hand-written phase-1 LP for n = 6: the ticks that fail are exactly the degenerate ones
  (many rows through one point when f = 0), where a new simplex needs its own anti-cycling and
  tolerance work; DAQP is a maintained, MIT-licensed, plain-C solver whose dual active set gives
  an infeasibility certificate directly. The core asks it the cost-free question (least-norm
  point, H = I, f = 0: feasibility does not depend on the cost, and that problem is the best
  conditioned) and the tick's own QP as a second opinion if DAQP reports cycling;
  DAQP's workspace is set up once per row-capacity tier and updated in place, so a failed tick
  allocates nothing (ProxQP's budget-capped failures are solved by the same DAQP, as in the
  reference, which calls the ``daqp`` package);
- a volume of more than 32 vertices is a coal convex set whose support coal finds by hill
  climbing along vertex neighbours; the core gives every vertex all vertices as neighbours (the
  exact support of conv(points), no hull needed; the reference builds the hull with qhull).
  Above 255 vertices (coal's neighbour count is a byte) the tick is run by the reference
  implementation (counted in :attr:`fallback_ticks`).

Volumes cross the boundary as arrays (:class:`VolumeArrays`: stacked vertices, per-volume
vertex counts, radii, alternatives-group ids), never as one Python object per volume.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from safe_traj.errors import ConfigurationError, ModelError
from safe_traj.geometry.occupancy import PackedVolumes, TimedOccupancy
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.constraints.safety import SafetyConstraintBuilder, SafetyRows
from safe_traj.robot.controller import controller as _ref
# The reference tick, imported from ONE place (re-point this line if the class is renamed):
from safe_traj.robot.controller.controller import QPController as ReferenceTick
from safe_traj.robot.controller.brake import brake_command
from safe_traj.robot.controller.reference import TaskReference
from safe_traj.robot.controller.stop import check_braking_time
from safe_traj.robot.model import RobotModel

ControllerParameters = _ref.ControllerParameters
StepResult = _ref.StepResult
TickDiagnostics = _ref.TickDiagnostics

BACKENDS = ("compiled", "reference")
#: QP solvers of the compiled backend: ProxQP dense (the design's choice, default) or DAQP
SOLVERS = ("proxqp", "daqp")

_STATUS = {
    0: _ref.SOLVED,
    1: _ref.BRAKE_INVALID_INPUT,
    2: _ref.BRAKE_INFEASIBLE,
    3: _ref.BRAKE_SOLVER_FAILURE,
    4: _ref.BRAKE_VERIFICATION,
    5: _ref.BRAKE_NONFINITE,
    6: _ref.BRAKE_EXCEPTION,
}

# indices of the core's diagnostics vector (src/tick.hpp, enum Diag)
(D_ROWS_BEFORE, D_ROWS_AFTER, D_PAIRS_TOTAL, D_PAIRS_SKIPPED, D_DISTANCE_QUERIES, D_MIN_DISTANCE,
 D_MIN_DISTANCE_LINK, D_MIN_DISTANCE_VOLUME, D_MAX_VIOLATION, D_QP_ITERATIONS, D_RETRIED, D_ACTIVE_ROWS,
 D_QP_STATUS, D_T_KINEMATICS, D_T_DISTANCES, D_T_CONSTRAINTS, D_T_ASSEMBLY, D_T_SOLVE, D_T_TOTAL, D_STAGES_SET,
 D_INVALID_WHAT, D_INVALID_INDEX, D_TIER, D_CERT_ITERATIONS, D_CERT_EXITFLAG, D_FALLBACK) = range(26)
_STAGES = (("kinematics", D_T_KINEMATICS, 1), ("distances", D_T_DISTANCES, 2), ("constraints", D_T_CONSTRAINTS, 4),
           ("assembly", D_T_ASSEMBLY, 8), ("solve", D_T_SOLVE, 16))
_INVALID_TOO_MANY_VERTICES = 10


def load_core():
    """The compiled module, or raise :class:`ConfigurationError` saying how to build it."""
    try:
        from safe_traj import _core
    except ImportError:
        try:  # the RPATH did not resolve (module outside site-packages): the wheels load their libraries
            import coal  # noqa: F401
            import pinocchio  # noqa: F401
            from safe_traj import _core
        except ImportError as exc:
            raise ConfigurationError(
                f"the compiled tick safe_traj._core is not available ({exc}); build it with `pip install -e .` "
                "(needs a C++17 compiler) or use backend='reference'") from exc
    return _core


@dataclass(frozen=True)
class VolumeArrays:
    """Obstacle volumes as arrays: what crosses into the compiled tick.

    ``vertices`` (K, 3) m, stacked volume by volume; ``counts`` (V,) vertices per volume;
    ``radii`` (V,) m; ``groups`` (V,) alternatives-group id (``-1`` = mandatory; ids numbered
    in order of first appearance, as the reference iterates its groups); ``labels`` for reasons.
    """

    vertices: np.ndarray
    counts: np.ndarray
    radii: np.ndarray
    groups: np.ndarray
    labels: tuple[str, ...] = ()

    @classmethod
    def from_volumes(cls, volumes: Sequence[SweptVolume]) -> "VolumeArrays":
        """Stack :class:`SweptVolume` objects (raises TypeError on anything else)."""
        if len(volumes) == 0:
            return _EMPTY
        for j, v in enumerate(volumes):
            if not isinstance(v, SweptVolume):
                raise TypeError(f"obstacle {j} is a {type(v).__name__}, not a SweptVolume")
        pk = PackedVolumes.from_volumes(volumes)
        return cls(pk.vertices, pk.counts, pk.radii, pk.groups)


_EMPTY = VolumeArrays(np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int64))


def make_core_tick(model: RobotModel, p: ControllerParameters, solver: str = "proxqp", tcp_frame: str | None = None):
    """The compiled tick (``safe_traj._core.Tick``) for ``model`` and ``p``, and the safety-row
    builder whose link lengths it uses; raises :class:`ConfigurationError` / :class:`ModelError`.

    ``tcp_frame`` (default the model's) must exist in the URDF; the stop verifier, which needs no
    TCP, passes ``"universe"`` (a TCP frame added in memory, as for the UR5 and the Panda, is not
    in the file)."""
    core = load_core()
    if model.urdf_path is None:
        raise ConfigurationError(f"{model.name}: the compiled backend needs a model loaded from a URDF file")
    cp = core.Params()
    cp.dt = p.dt
    cp.braking_time = p.safety.braking_time
    cp.safety_margin = p.safety.safety_margin
    cp.coal_for_all = p.safety.distance_backend == "coal"
    cp.tcp_velocity_max = p.cartesian.velocity_max
    cp.tcp_acceleration_max = p.cartesian.acceleration_max
    cp.weight_velocity = p.weight_velocity
    cp.weight_position = p.weight_position
    cp.weight_orientation = p.weight_orientation
    cp.position_gain = p.position_gain
    cp.orientation_gain = p.orientation_gain
    cp.regularisation = p.regularisation
    cp.position_lookahead = p.position_lookahead
    cp.preprocess = p.preprocess
    cp.qp_eps_abs = p.qp_eps_abs
    cp.qp_max_iter = p.qp_max_iter
    cp.qp_max_iter_in = p.qp_max_iter_in
    cp.qp_work_budget = p.qp_work_budget
    cp.weight_joint_velocity = p.weight_joint_velocity
    cp.verify_tolerance = p.verify_tolerance
    cp.max_safety_rows = p.max_safety_rows
    cp.solver = SOLVERS.index(solver)
    builder = SafetyConstraintBuilder(model, p.safety)
    lim = model.limits
    try:
        tick = core.Tick(
            str(model.urdf_path), tcp_frame or model.tcp_frame, [int(j) for j in model._point_parent],
            np.ascontiguousarray(model._point_local, dtype=float), np.ascontiguousarray(model._support_f, dtype=float),
            np.asarray(model.capsule_radii, dtype=float), np.asarray(builder._lengths, dtype=float),
            [int(i) for i in model.moving_capsules], np.asarray(lim.position_min, float),
            np.asarray(lim.position_max, float), np.asarray(lim.velocity_max, float), np.asarray(lim.accel_max, float), cp)
    except (ValueError, RuntimeError) as exc:  # pinocchio's URDF parser / the core's own checks
        raise ModelError(f"{model.name}: the compiled tick cannot load {str(model.urdf_path)!r}: {exc}") from exc
    return tick, builder


class CompiledController:
    """The controller tick of eq. (66)/(67); ``backend="compiled"`` (default) or ``"reference"``.

    ``solver="daqp"`` (compiled backend only) solves the tick's QP with DAQP instead of ProxQP
    (same rows, same verification and brake; DAQP's workspace is set up once per row-capacity tier).

    Same constructor and :meth:`step` as the numpy controller. ``model`` must come from a URDF
    (``RobotModel.from_urdf``/``from_files``): the core loads the same file with Pinocchio's C++
    parser and checks at construction that its kinematics equal the Python model's.
    """

    def __init__(self, model: RobotModel, params: ControllerParameters | None = None, backend: str = "compiled",
                 solver: str = "proxqp") -> None:
        if backend not in BACKENDS:
            raise ConfigurationError(f"controller backend must be one of {BACKENDS}, got {backend!r}")
        if solver not in SOLVERS or (backend == "reference" and solver != "proxqp"):
            raise ConfigurationError(f"controller solver must be one of {SOLVERS} (the reference backend: 'proxqp'), "
                                     f"got {solver!r}")
        self.solver = solver
        self.model = model
        self.params = params or ControllerParameters()
        check_braking_time(model.limits, self.params.safety.braking_time, "ControllerParameters.safety.braking_time")
        self.backend = backend
        #: ticks the compiled backend handed to the reference (volumes with > 255 vertices)
        self.fallback_ticks = 0
        #: the compiled backend does not keep copies of its QPs (``record_qp`` is the reference's tool)
        self.record_qp = False
        self.last_qp: tuple[np.ndarray, ...] | None = None
        self._packed_src: tuple[SweptVolume, ...] | None = None
        self._packed: VolumeArrays | None = None
        self._reference: ReferenceTick | None = None
        if backend == "reference":
            self._reference = ReferenceTick(model, self.params)
            self._core = None
            return
        self._core, self.builder = make_core_tick(model, self.params, solver)
        (self._u, self._q_next, self._qdot_next, self._diag, self._last_q, self._last_v,
         self._lo, self._hi) = self._core.views()
        self._py_last: tuple[np.ndarray, np.ndarray] | None = None
        self._check_same_model()

    # ------------------------------------------------------------------ public API
    @property
    def dt(self) -> float:
        """Control period Δt (s)."""
        return self.params.dt

    def reset(self) -> None:
        """Forget the warm start and the last commanded state."""
        if self._reference is not None:
            self._reference.reset()
        if self._core is not None:
            self._core.reset()
            self._py_last = None

    @property
    def last_rows(self) -> SafetyRows | None:
        """The last tick's kept safety rows (built on request from the core's buffers)."""
        if self._core is None:
            return self._reference.last_rows if self._reference is not None else None
        C, f, link, vol = self._core.last_rows()
        d = self._diag
        md = float(d[D_MIN_DISTANCE])
        return SafetyRows(np.asarray(C), np.asarray(f), np.asarray(link, dtype=np.int64), np.asarray(vol, dtype=np.int64),
                          rows_before=int(d[D_ROWS_BEFORE]), pairs_total=int(d[D_PAIRS_TOTAL]),
                          pairs_skipped=int(d[D_PAIRS_SKIPPED]), distance_queries=int(d[D_DISTANCE_QUERIES]),
                          min_distance=md, min_distance_link=int(d[D_MIN_DISTANCE_LINK]),
                          min_distance_volume=int(d[D_MIN_DISTANCE_VOLUME]), distance_ms=float(d[D_T_DISTANCES]))

    def step(self, q: np.ndarray, qdot: np.ndarray,
             volumes: TimedOccupancy | Sequence[SweptVolume] | VolumeArrays, reference: TaskReference) -> StepResult:
        """One control tick. Never raises; on any problem it brakes and says why.

        A :class:`TimedOccupancy` contributes its union ``volumes`` (the safety rows use the
        occupancy over the whole horizon); its arrays are packed once per occupancy, not per tick
        (the union tuple is immutable and SweptVolume vertices are read-only):
        :meth:`TimedOccupancy.packed`, shared by every consumer of that occupancy."""
        if isinstance(volumes, TimedOccupancy):
            union = volumes.volumes
            if union is not self._packed_src:  # the occupancy's own arrays (packed once per prediction)
                self._packed_src, self._packed = union, None
                try:
                    pk = volumes.packed()
                except (AttributeError, TypeError, ValueError):  # not volumes: the reasons below say why
                    pass
                else:
                    self._packed = VolumeArrays(pk.vertices, pk.counts, pk.radii, pk.groups) if union else _EMPTY
            volumes = union
        if self._core is None:
            return self._reference.step(q, qdot, volumes, reference)  # type: ignore[union-attr,arg-type]
        t0 = time.perf_counter()
        diag = TickDiagnostics()
        try:
            if isinstance(volumes, VolumeArrays):
                arrays = volumes
            elif volumes is self._packed_src and self._packed is not None:
                arrays = self._packed
            else:
                arrays = VolumeArrays.from_volumes(volumes)
                if volumes is self._packed_src:
                    self._packed = arrays
            if not isinstance(reference, TaskReference):
                raise TypeError("reference is not a TaskReference")
            try:
                code = self._core.step(q, qdot, reference.position, reference.velocity, reference.rotation,
                                       reference.angular_velocity, arrays.vertices, arrays.counts, arrays.radii,
                                       arrays.groups)
            except TypeError:  # not float64 arrays (lists, other dtypes): convert as the reference does
                f = np.asarray
                code = self._core.step(f(q, dtype=float), f(qdot, dtype=float), f(reference.position, dtype=float),
                                       f(reference.velocity, dtype=float), f(reference.rotation, dtype=float),
                                       f(reference.angular_velocity, dtype=float), arrays.vertices, arrays.counts,
                                       arrays.radii, arrays.groups)
        except (TypeError, ValueError):  # not arrays of the right kind: the reference's reasons
            result = self._invalid(q, qdot, volumes, reference, diag, None)
        else:
            if code == 1:
                if int(self._diag[D_INVALID_WHAT]) == _INVALID_TOO_MANY_VERTICES:
                    return self._fallback(q, qdot, volumes, reference)
                result = self._invalid(q, qdot, volumes, reference, diag, arrays)
            else:
                result = self._result(code, diag)
        diag.total_ms = (time.perf_counter() - t0) * 1e3
        return result

    # ------------------------------------------------------------------ internals
    def _result(self, code: int, diag: TickDiagnostics) -> StepResult:
        d = self._diag
        diag.status = _STATUS[code]
        diag.brake = code != 0
        diag.reason = self._core.reason if code != 0 else ""
        diag.retried = bool(d[D_RETRIED])
        diag.solver_fallback = bool(d[D_FALLBACK])
        diag.qp_status = self._core.qp_status
        diag.qp_iterations = int(d[D_QP_ITERATIONS])
        diag.rows_before = int(d[D_ROWS_BEFORE])
        diag.rows_after = int(d[D_ROWS_AFTER])
        diag.active_safety_rows = int(d[D_ACTIVE_ROWS])
        diag.pairs_total = int(d[D_PAIRS_TOTAL])
        diag.pairs_skipped = int(d[D_PAIRS_SKIPPED])
        diag.distance_queries = int(d[D_DISTANCE_QUERIES])
        diag.min_distance = float(d[D_MIN_DISTANCE])
        diag.max_violation = float(d[D_MAX_VIOLATION])
        mask = int(d[D_STAGES_SET])
        diag.stages_ms = {name: float(d[i]) for name, i, bit in _STAGES if mask & bit}
        self._py_last = None
        return StepResult(self._u.copy(), self._q_next.copy(), self._qdot_next.copy(), diag)

    def _fallback(self, q, qdot, volumes, reference) -> StepResult:
        if self._reference is None:
            self._reference = ReferenceTick(self.model, self.params)
        self.fallback_ticks += 1
        res = self._reference.step(q, qdot, volumes, reference)
        self._py_last = (res.q_next.copy(), res.qdot_next.copy())
        return res

    def _invalid(self, q, qdot, volumes, reference, diag: TickDiagnostics, arrays: VolumeArrays | None) -> StepResult:
        """The reference's validation order and texts, then the reference's brake (eq. 67)."""
        problem = self.model.check_state(q, qdot)
        if problem is None:
            problem = (reference.problem(None) if isinstance(reference, TaskReference)
                       else "reference is not a TaskReference")
        if problem is None and not isinstance(volumes, VolumeArrays):
            problem = _ref._volumes_problem(volumes)
        if problem is None and arrays is not None:
            problem = _arrays_problem(arrays, volumes, int(self._diag[D_INVALID_WHAT]), int(self._diag[D_INVALID_INDEX]))
        if problem is None:
            problem = "invalid input"
        diag.status, diag.brake, diag.reason = _ref.BRAKE_INVALID_INPUT, True, problem
        diag.min_distance = float("nan")
        n = self.model.nq
        qa = _ref._as_vector(q, n)
        va = _ref._as_vector(qdot, n)
        if qa is None or va is None:
            last = self._last_state()
            if last is not None:
                qa, va = last
                diag.reason += "; braking from the last commanded state"
            else:
                diag.status = _ref.BRAKE_NO_STATE
                diag.reason += "; no valid state known: hold, command flagged invalid (trip the drive stop)"
                z = np.zeros(n)
                hold = qa.copy() if qa is not None else np.zeros(n)
                return StepResult(z, hold, z.copy(), diag, command_valid=False)
        dt = self.params.dt
        u = brake_command(va, self.model.limits.accel_max, dt)
        qdot_next = va + dt * u
        q_next = qa + dt * va + 0.5 * dt * dt * u
        self._py_last = (q_next.copy(), qdot_next.copy())
        return StepResult(u, q_next, qdot_next, diag)

    def _last_state(self) -> tuple[np.ndarray, np.ndarray] | None:
        if self._py_last is not None:
            return self._py_last
        if self._core.has_last:
            return self._last_q.copy(), self._last_v.copy()
        return None

    def _check_same_model(self) -> None:
        """The C++ model (parsed from the URDF) must reproduce the Python model's kinematics."""
        m = self.model
        rng = np.random.default_rng(1)
        lo = np.maximum(m.limits.position_min, -np.pi)
        hi = np.minimum(m.limits.position_max, np.pi)
        d = m.create_data()
        ref = TaskReference.hold(np.zeros(3), np.eye(3))
        for _ in range(3):
            q = rng.uniform(lo, hi)
            v = rng.normal(size=m.nq) * 0.1
            self._core.step(q, v, ref.position, ref.velocity, np.ascontiguousarray(ref.rotation), ref.angular_velocity,
                            _EMPTY.vertices, _EMPTY.counts, _EMPTY.radii, _EMPTY.groups)
            m.forward(d, q, v)
            P, J, tp, tr, TJ, tv, td = self._core.kinematics()
            err = max(np.abs(P - d.points).max(), np.abs(np.asarray(J).reshape(d.point_jacobians.shape) - d.point_jacobians).max(),
                      np.abs(tp - d.tcp_position).max(), np.abs(TJ - d.tcp_jacobian).max(), np.abs(td - d.tcp_drift).max())
            if not err <= 1e-9:
                raise ModelError(f"{m.name}: the compiled kinematics differ from the Python model by {err:.3g} "
                                 f"(was the model changed after loading {str(m.urdf_path)!r}?)")
        self._core.reset()


def _arrays_problem(a: VolumeArrays, volumes, what: int, index: int) -> str:
    """Reason for a volume array the core rejected (codes of src/tick.cpp, Tick::step)."""
    label = ""
    if not isinstance(volumes, VolumeArrays):
        try:
            label = f" ({volumes[index].label})"
        except (IndexError, TypeError, AttributeError):
            label = ""
    if what == 6:
        return f"obstacle {index}{label} has an empty vertex set"
    if what == 7:
        return f"obstacle {index}{label}: radius must be finite and >= 0 m, got {float(a.radii[index])!r}"
    if what == 8:
        return f"obstacle arrays disagree: {int(np.sum(a.counts))} vertices counted, {a.vertices.shape[0]} given"
    if what == 9:
        return (f"obstacle {index}{label} has a non-finite vertex (its vertex array was changed after "
                "construction); braking instead of ignoring it")
    return f"invalid obstacle arrays (code {what}, volume {index})"
