"""Pereira & Althoff (2017) Cartesian-space reachable occupancy: Γ_ACC, Γ_VEL, Γ_POS.

Each body point ``y`` (the nine skeleton points of :data:`POINTS`) gets a reachable ball
over the ABSOLUTE time interval ``[t_a, t_b]`` after the estimate (``0 <= t_a <= t_b``, s):

- acceleration model, eq. (1)::

      R_y(t) = B(y(0); δy) ⊕ B(ẏ(0)·t; δẏ·t) ⊕ B(0; a_max/2·t²)
      R_y([t_a, t_b]) ⊆ BE(R_y(t_a), R_y(t_b))

  (the centre moves linearly in t and the radius is convex in t, so every R_y(t) lies
  in the convex hull of the two end balls, Althoff & Dolan Prop. V.2, and BE encloses
  that hull). Conservative if ``||ÿ|| <= a_max`` on [0, t_b] and the estimate's position
  / velocity errors are at most δy / δẏ.
- velocity model, eq. (4): ``R_y([t_a, t_b]) = B(y(0); δy + v_max·t_b)``; conservative if
  ``||ẏ|| <= v_max``.
- position model (III-B.4): the arm cannot reach further from the shoulder than its
  length; the shoulder moves by the velocity model.

Body parts (names shared with the human model's ``body_capsules``): each is a capsule
``CE(R_prox, R_dist) ⊕ B(0; thickness)``, with

====================  ==========  ==========  ====================
part                  proximal    distal      thickness
====================  ==========  ==========  ====================
``head``              neck        head        ``head_radius``
``thorax``            hip, neck,  shoulders   ``thorax_radius`` (*)
``r_upper_arm``       r_shoulder  r_elbow     ``arm_radius`` (0.1 m)
``r_forearm``         r_elbow     r_wrist     ``arm_radius``
``r_hand``            r_wrist     r_wrist     ``hand_radius`` (0.205 m)
(left side alike)
====================  ==========  ==========  ====================

(*) The thorax is ``conv(c_hip, c_neck, c_rS, c_lS) ⊕ B(max_q r_q + thorax_radius)`` over the
four points' reachable balls ``B(c_q; r_q)``: a convex combination of points within ``r_q`` of
the ``c_q`` lies within ``max r_q`` of the same combination of the ``c_q``, so it contains every
``conv(x_hip, x_neck, x_rS, x_lS) ⊕ B(thorax_radius)`` with ``x_q`` in its ball, i.e. the human
model's ground-truth thorax (``HumanModel.body_capsules``). A hip-neck capsule would not contain
the shoulders' 0.15 m surroundings, and the volumes of one group must enclose the same body
part whichever predictor made them.

Nesting. The point-level reachable sets nest exactly: for ``[t_a, t_b] ⊆ [t_a', t_b']`` or
larger bounds, ``BE(R(t_a), R(t_b)) ⊆ BE(R(t_a'), R(t_b'))`` (all centres lie on the line
``y(0) + ẏ(0) t``, so both balls have their diameters on that line and it reduces to interval
inclusion, using that the radius is convex in t), and the eq. (4) and position-model balls have
fixed centres and growing radii. The capsule enclosure CE (and the thorax hull) is *not*
monotone in set inclusion -- a capsule has one radius, and when the smaller ball grows faster
than the larger one the capsule axis moves -- so a longer horizon can drop a sliver
(tens of µm in the tests) of the shorter horizon's capsule that lies outside both reachable
balls' convex hull. What nests is what matters for safety: every part volume of the longer
horizon contains the convex hull of the shorter horizon's reachable balls, inflated by the
part thickness (tests/human/test_cartesian.py).

Deviation from eq. (2) as printed, on the side of safety: the paper writes
``R_U = CE(R_S, R_E ⊕ B(0; 0.1))``, inflating only the distal ball. Then a point 0.1 m
beyond the far side of R_S is outside the capsule when R_S is the smaller ball (CE moves
the segment end ``r_i - r_j`` inwards from p_S), so the arm's own thickness at the shoulder
is not enclosed. We use ``CE(R_S ⊕ B(0.1), R_E ⊕ B(0.1)) = CE(R_S, R_E) ⊕ B(0.1)``
(inflating both balls by the same amount leaves ``p_i, p_k`` unchanged), which encloses the
true capsule ``segment(x_S, x_E) ⊕ B(0.1)`` whenever ``x_S ∈ R_S`` and ``x_E ∈ R_E``.
Head and torso are two capsules (neck-head, hip-neck) predicted with the points' own
bounds; the ``pereira2017`` preset gives them the shoulder's bounds as the paper does
(section V-B, "using the maximum acceleration of the shoulder a_S,max").

Position model, made conservative for measured lengths: with true points within δ of the
measured ones the true segment lengths are at most ``|x_S - x_E| + δ_S + δ_E`` etc., so

    r_upper_arm: B(x_S; v_S·t_b + δ_S + (|x_S - x_E| + δ_S + δ_E) + arm_radius)
    r_forearm:   B(x_S; v_S·t_b + δ_S + L_U + L_F + arm_radius)
    r_hand:      B(x_S; v_S·t_b + δ_S + L_U + L_F + hand_radius)      (Γ_POS of the paper)

with ``L_U = |x_S - x_E| + δ_S + δ_E``, ``L_F = |x_E - x_W| + δ_E + δ_W`` (the paper adds δy
once). Head and thorax have no length constraint; the position model uses the velocity
model for them (they translate with the body).

The δy, δẏ used per point are ``max(parameter floor, estimate bound)``.

Two call paths: :meth:`CartesianPredictor.predict` (one estimate -> ``list[SweptVolume]``,
all balls of all requested models in one vectorised pass) and
:meth:`CartesianPredictor.predict_arrays` (a batch of frames -> arrays ``(N, parts, 2, 3)``
capsule endpoints and ``(N, parts)`` radii per model, no Python objects), plus
:meth:`CartesianPredictor.predict_packed` (one estimate -> :class:`CartesianArrays`, the flat
vertices / offsets / radii / part indices the controller takes without a Python object per volume).

Two backends (``CartesianPredictor(backend=...)``): ``"compiled"``, the C++ kernel of
``safe_traj._core`` (``src/human/cartesian_occupancy.hpp``, the same operations in the same
order; the default when the extension is built), and ``"reference"``, this module's numpy code,
kept as the oracle the compiled one is tested against (tests/human/test_compiled_cartesian.py:
identical volume lists, coordinates and radii within 1e-12 m). Speed, ``safe-traj bench
occupancy --json F`` (both backends side by side; 1,386 Kalman-filtered Vicon frames, thread CPU
medians at a 1-min load of ~12 on 2 cores): compiled 0.99 µs per frame as packed arrays
(p99 2.4 µs), 9.5 µs returning 22 ``SweptVolume`` objects (the Python objects are the cost),
2.9 M frames/s batched; reference 74 µs / 116 µs / 0.30 M frames/s.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.geometry.volume import MERGE_TOLERANCE_M, SweptVolume

from safe_traj.human.model import POINTS
from safe_traj.human.occupancy.base import check_interval, resolve_backend

_P = {name: i for i, name in enumerate(POINTS)}

#: body parts, in output order (shared with the human model's body capsules)
PARTS: tuple[str, ...] = (
    "head", "thorax", "r_upper_arm", "r_forearm", "r_hand", "l_upper_arm", "l_forearm", "l_hand",
)
N_PARTS = len(PARTS)
#: part -> (proximal point name, distal point name) in :data:`POINTS` (a hand is a ball: both the
#: wrist).  The 6 body capsules' point indices are :data:`safe_traj.human.model.BODY_PART_POINT_INDICES`.
CARTESIAN_PART_POINT_NAMES: dict[str, tuple[str, str]] = {
    "head": ("neck", "head"),
    "thorax": ("hip", "neck"),
    "r_upper_arm": ("r_shoulder", "r_elbow"),
    "r_forearm": ("r_elbow", "r_wrist"),
    "r_hand": ("r_wrist", "r_wrist"),
    "l_upper_arm": ("l_shoulder", "l_elbow"),
    "l_forearm": ("l_elbow", "l_wrist"),
    "l_hand": ("l_wrist", "l_wrist"),
}
_PROX = np.array([_P[CARTESIAN_PART_POINT_NAMES[p][0]] for p in PARTS])
_DIST = np.array([_P[CARTESIAN_PART_POINT_NAMES[p][1]] for p in PARTS])
_IS_BALL = [CARTESIAN_PART_POINT_NAMES[p][0] == CARTESIAN_PART_POINT_NAMES[p][1] for p in PARTS]
#: the thorax is conv(hip, neck, shoulders) ⊕ B(thorax_radius), as the human model's body
THORAX_POINTS: tuple[str, ...] = ("hip", "neck", "r_shoulder", "l_shoulder")
_IU0, _IU1 = np.triu_indices(len(THORAX_POINTS), k=1)
_TH_PTS = np.array([_P[q] for q in THORAX_POINTS])

#: Cartesian models computed by this module
MODELS: tuple[str, ...] = ("acc", "vel", "pos")

#: ISO 13855:2010 approach speed of the upper body used by Pereira & Althoff, m/s
ISO13855_APPROACH_SPEED = 1.6


try:  # the compiled extension is optional at import time (a source tree without a build)
    from safe_traj._core import CartesianCore as _CartesianCore
except ImportError:  # pragma: no cover - depends on the build
    _CartesianCore = None

#: whether the compiled backend is importable (``safe_traj._core`` built)
COMPILED_AVAILABLE: bool = _CartesianCore is not None


def default_backend() -> str:
    """``"compiled"`` when ``safe_traj._core`` is built, else ``"reference"``."""
    return resolve_backend(None, COMPILED_AVAILABLE, "Cartesian occupancy")


def _resolve_backend(backend: str | None) -> str:
    return resolve_backend(backend, COMPILED_AVAILABLE, "Cartesian occupancy")


class CartesianArrays(NamedTuple):
    """One frame's volumes as flat arrays, the hand-off to the controller (no object per volume).

    Volume ``i`` is ``conv(vertices[offsets[i]:offsets[i+1]]) ⊕ B(radii[i])`` (m), exactly the
    ``SweptVolume`` :meth:`CartesianPredictor.predict` returns at position ``i`` (same vertices
    after merging, same radius); ``counts[i] = offsets[i+1] - offsets[i]``. ``parts[i]`` indexes
    :data:`PARTS`: with ``human_id`` it is the alternatives group ``h{human_id}/{PARTS[parts[i]]}``;
    ``group_ids[i]`` numbers those groups in order of first appearance (the convention of the
    compiled tick's ``VolumeArrays(vertices, counts, radii, groups)``, which these fields fill for
    one human); ``models[i]`` is the volume's model label.
    """

    vertices: np.ndarray  # (K, 3) float64, m
    offsets: np.ndarray  # (V + 1,) int64
    counts: np.ndarray  # (V,) int64
    radii: np.ndarray  # (V,) float64, m
    parts: np.ndarray  # (V,) int64 index into PARTS
    group_ids: np.ndarray  # (V,) int64, first-appearance numbering of the parts
    models: tuple[str, ...]  # (V,) model labels
    human_id: int

    @property
    def groups(self) -> list[str]:
        """``(V,)`` alternatives group names ``h{human_id}/{part}``."""
        return [f"h{int(self.human_id)}/{PARTS[int(k)]}" for k in self.parts]


def _check_positive(owner: str, name: str, value: float, allow_zero: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{owner}.{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        raise ConfigurationError(f"{owner}.{name} must be finite and {'>=' if allow_zero else '>'} 0, got {value!r}")
    return v


@dataclass(frozen=True)
class PointLimits:
    """Speed and acceleration bound of one body point (Pereira & Althoff section IV).

    ``v_max``: maximum speed ``||ẏ||``, m/s. ``a_max``: maximum acceleration ``||ÿ||``, m/s².
    """

    v_max: float
    a_max: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "v_max", _check_positive("PointLimits", "v_max", self.v_max))
        object.__setattr__(self, "a_max", _check_positive("PointLimits", "a_max", self.a_max))


@dataclass(frozen=True)
class CartesianParameters:
    """Parameters of the Cartesian models, one :class:`PointLimits` per skeleton point.

    Geometry (m): ``arm_radius`` (upper arm and forearm capsules, 0.1 in the paper),
    ``hand_radius`` (ball on the wrist, 0.205 = 95th-percentile hand length), ``head_radius``
    and ``thorax_radius`` (the paper gives none; Ragaglia et al. Table 2 values 0.12 and 0.15
    by default, the human model's body capsules). Measurement error floors: ``position_error_bound``
    δy (m) and ``velocity_error_bound`` δẏ (m/s), Pereira section IV: 0.002 m, 0.02 m/s; the
    predictors use ``max(floor, estimate's bound)``.
    """

    head: PointLimits
    neck: PointLimits
    hip: PointLimits
    r_shoulder: PointLimits
    r_elbow: PointLimits
    r_wrist: PointLimits
    l_shoulder: PointLimits
    l_elbow: PointLimits
    l_wrist: PointLimits
    arm_radius: float = 0.1
    hand_radius: float = 0.205
    head_radius: float = 0.12
    thorax_radius: float = 0.15
    position_error_bound: float = 0.002
    velocity_error_bound: float = 0.02
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        for name in POINTS:
            lim = getattr(self, name)
            if not isinstance(lim, PointLimits):
                raise ConfigurationError(f"CartesianParameters.{name} must be PointLimits, got {lim!r}")
        for name in ("arm_radius", "hand_radius", "head_radius", "thorax_radius",
                     "position_error_bound", "velocity_error_bound"):
            object.__setattr__(self, name, _check_positive("CartesianParameters", name, getattr(self, name)))

    # ---------------------------------------------------------------- views
    def v_max_array(self) -> np.ndarray:
        """``(9,)`` speed bounds in :data:`POINTS` order, m/s."""
        return np.array([getattr(self, p).v_max for p in POINTS])

    def a_max_array(self) -> np.ndarray:
        """``(9,)`` acceleration bounds in :data:`POINTS` order, m/s²."""
        return np.array([getattr(self, p).a_max for p in POINTS])

    def point_limits(self) -> dict[str, PointLimits]:
        return {p: getattr(self, p) for p in POINTS}

    def scaled(self, v_factor: float = 1.0, a_factor: float = 1.0) -> "CartesianParameters":
        """The same parameters with every v_max / a_max multiplied (for nesting tests / margins)."""
        kw: dict[str, Any] = {p: PointLimits(getattr(self, p).v_max * v_factor, getattr(self, p).a_max * a_factor)
                              for p in POINTS}
        return self._replace(**kw)

    def _replace(self, **kw: Any) -> "CartesianParameters":
        cur = {f.name: getattr(self, f.name) for f in fields(self)}
        cur.update(kw)
        return CartesianParameters(**cur)

    # ---------------------------------------------------------------- presets
    @classmethod
    def uniform(cls, v_max: float, a_max: float, **kw: Any) -> "CartesianParameters":
        """Every point with the same bounds."""
        lim = PointLimits(v_max, a_max)
        return cls(**{p: lim for p in POINTS}, **kw)

    @classmethod
    def pereira2017(cls) -> "CartesianParameters":
        """The paper's geometry and uncertainties with literature speed/acceleration bounds.

        Pereira & Althoff (2017) give 0.1 m arm capsules, the 0.205 m hand ball, δy = 0.002 m,
        δẏ = 0.02 m/s (section IV), but not the fitted v_max / a_max values. Those are taken
        from the SaRA tool's default human model (Schepp, Thumm, Liu, Althoff 2022, "SaRA: a
        tool for safe human-robot coexistence and collaboration through reachability
        analysis", ICRA; configuration ``cmu_mocap.yaml`` of TUMcps/human-robot-gym, which
        cites DIN 33402-2:2020-12 and DIN EN ISO 13855:2010): v_max = 2.0 m/s for every point
        (the ISO 13855 hand/arm approach speed K = 2000 mm/s), a_max = 50 m/s² for shoulders,
        elbows and wrists. Head, neck and hip use the shoulder's bounds, as the paper does for
        head and torso (section V-B).
        """
        arm = PointLimits(v_max=2.0, a_max=50.0)
        return cls(
            head=arm, neck=arm, hip=arm,
            r_shoulder=arm, r_elbow=arm, r_wrist=arm,
            l_shoulder=arm, l_elbow=arm, l_wrist=arm,
            source="pereira2017 (geometry/uncertainty: Pereira & Althoff 2017; v/a bounds: SaRA defaults)",
        )

    @classmethod
    def iso13855(cls, approach_speed: float = ISO13855_APPROACH_SPEED) -> "CartesianParameters":
        """Velocity-model parameters with the ISO 13855 upper-body approach speed 1.6 m/s for
        every point (Pereira & Althoff section IV's ISO baseline); a_max is unused by it."""
        base = cls.pereira2017()
        lim = PointLimits(v_max=approach_speed, a_max=base.r_wrist.a_max)
        return base._replace(**{p: lim for p in POINTS}, source=f"iso13855 ({approach_speed} m/s)")

    @classmethod
    def preset(cls, name: str) -> "CartesianParameters":
        """``"pereira2017"``, ``"iso13855"`` or a path to a fitted TOML preset."""
        if name == "pereira2017":
            return cls.pereira2017()
        if name == "iso13855":
            return cls.iso13855()
        p = Path(name)
        if p.suffix == ".toml" or p.exists():
            return cls.from_toml(p)
        raise ConfigurationError(f"unknown Cartesian preset {name!r} (pereira2017, iso13855 or a .toml file)")

    # ---------------------------------------------------------------- TOML
    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], where: str = "cartesian") -> "CartesianParameters":
        """Build from the ``[cartesian]`` table of a preset TOML (see :meth:`to_toml`).

        Points missing from ``[cartesian.points]`` fall back to :meth:`pereira2017`; unknown
        keys raise :class:`ConfigurationError` naming the key.
        """
        base = cls.pereira2017()
        geom_keys = {"arm_radius", "hand_radius", "head_radius", "thorax_radius",
                     "position_error_bound", "velocity_error_bound"}
        allowed = geom_keys | {"points", "source", "margin", "quantile", "note"}
        for k in data:
            if k not in allowed:
                raise ConfigurationError(f"{where}: unknown key {k!r} (allowed: {sorted(allowed)})")
        kw: dict[str, Any] = {k: data[k] for k in geom_keys if k in data}
        pts = data.get("points", {})
        if not isinstance(pts, Mapping):
            raise ConfigurationError(f"{where}.points must be a table")
        for pname, vals in pts.items():
            if pname not in _P:
                raise ConfigurationError(f"{where}.points: unknown point {pname!r} (points: {list(POINTS)})")
            if not isinstance(vals, Mapping):
                raise ConfigurationError(f"{where}.points.{pname} must be a table with v_max, a_max")
            for k in vals:
                if k not in ("v_max", "a_max"):
                    raise ConfigurationError(f"{where}.points.{pname}: unknown key {k!r} (v_max, a_max)")
            d = getattr(base, pname)
            try:
                kw[pname] = PointLimits(vals.get("v_max", d.v_max), vals.get("a_max", d.a_max))
            except ConfigurationError as exc:
                raise ConfigurationError(f"{where}.points.{pname}: {exc}") from None
        kw["source"] = str(data.get("source", "toml"))
        return base._replace(**kw)

    @classmethod
    def from_toml(cls, path: str | Path) -> "CartesianParameters":
        """Load the ``[cartesian]`` table of a preset TOML written by ``safe-traj fit``."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigurationError(f"preset file {str(path)!r} does not exist") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigurationError(f"preset file {str(path)!r}: invalid TOML ({exc})") from None
        if "cartesian" not in data:
            raise ConfigurationError(f"preset file {str(path)!r} has no [cartesian] table")
        params = cls.from_mapping(data["cartesian"], where=f"{path.name}:cartesian")
        return params._replace(source=f"{path}")

    def to_toml(self) -> str:
        """The ``[cartesian]`` table as TOML text (round-trips through :meth:`from_mapping`)."""
        lines = ["[cartesian]", f"source = {_toml_str(self.source)}"]
        for k in ("arm_radius", "hand_radius", "head_radius", "thorax_radius",
                  "position_error_bound", "velocity_error_bound"):
            lines.append(f"{k} = {getattr(self, k)!r}")
        for p in POINTS:
            lim = getattr(self, p)
            lines += ["", f"[cartesian.points.{p}]", f"v_max = {lim.v_max!r}", f"a_max = {lim.a_max!r}"]
        return "\n".join(lines) + "\n"


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


# ---------------------------------------------------------------------------- core


def _error_bounds(value: Any, floor: float, n: int) -> np.ndarray:
    """Per-point error bound ``(n, 9)``: max(floor, given scalar / (9,) / (n, 9))."""
    if isinstance(value, (int, float)) or value is None:  # the common case, kept cheap
        v = 0.0 if value is None else float(value)
        if not (v >= 0.0 and math.isfinite(v)):
            raise InputError(f"error bounds must be finite and >= 0, got {value!r}")
        return np.full((n, len(POINTS)), max(v, floor))
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise InputError(f"error bounds must be finite and >= 0, got {value!r}")
    try:
        return np.broadcast_to(np.maximum(arr, floor), (n, len(POINTS))).copy()
    except ValueError:
        raise InputError(f"error bounds must be scalar, (9,) or (N, 9), got shape {arr.shape}") from None


class CartesianPredictor:
    """Γ_ACC, Γ_VEL and Γ_POS of Pereira & Althoff (2017) for both arms plus head and thorax.

    ``models`` selects which of ``("acc", "vel", "pos")`` to compute (all in one vectorised
    pass); ``labels`` renames them in the output (``SweptVolume.model``), e.g. ``{"vel": "iso"}``.
    Every returned volume carries ``part``, ``model`` and ``group=f"h{human_id}/{part}"``.
    When both ``vel`` and ``pos`` are computed, :meth:`predict` omits the position model's head
    and thorax: they are the velocity model's volumes (same set, same group).
    """

    def __init__(
        self,
        params: CartesianParameters | None = None,
        models: Sequence[str] = MODELS,
        name: str = "cartesian",
        labels: Mapping[str, str] | None = None,
        backend: str | None = None,
    ) -> None:
        self.backend = _resolve_backend(backend)
        self.params = params if params is not None else CartesianParameters.pereira2017()
        models = tuple(models)
        for m in models:
            if m not in MODELS:
                raise ConfigurationError(f"unknown Cartesian model {m!r} (acc, vel, pos)")
        if not models or len(set(models)) != len(models):
            raise ConfigurationError(f"CartesianPredictor needs distinct models, got {models!r}")
        self.models = models
        self.name = name
        self.labels = {m: (labels or {}).get(m, m) for m in models}
        p = self.params
        n_pts = len(POINTS)
        self._v = p.v_max_array()
        self._a_half = 0.5 * p.a_max_array()
        # point-ball sets: "acc" (eq. 1 + BE) and "vel" (eq. 4, also used by pos)
        self._sets = tuple(s for s in ("acc", "vel") if s == "acc" and "acc" in models
                           or s == "vel" and ("vel" in models or "pos" in models))
        set_of = {"acc": "acc", "vel": "vel", "pos": "vel"}
        # one CE slot per (model, part), gathering from the concatenated point balls
        prox, dist = [], []
        for m in models:
            off = n_pts * self._sets.index(set_of[m])
            prox += [off + int(i) for i in _PROX]
            dist += [off + int(i) for i in _DIST]
        self._gp = np.array(prox)
        self._gd = np.array(dist)
        thick = np.array([{"head": p.head_radius, "thorax": p.thorax_radius}.get(
            part, p.hand_radius if part.endswith("hand") else p.arm_radius) for part in PARTS])
        self._thick = np.tile(thick, len(models))
        # position model: arm-part slots and their reach = lengths @ _len_map + offsets
        self._pos_slots = np.array([], dtype=int)
        if "pos" in models:
            k = models.index("pos")
            arm = [f"{s}_{q}" for s in ("r", "l") for q in ("upper_arm", "forearm", "hand")]
            self._pos_slots = np.array([k * N_PARTS + PARTS.index(a) for a in arm])
            self._pos_sh = np.array([_P[f"{a[0]}_shoulder"] for a in arm])  # shoulder of each slot
            # CE slots whose gathered ends are (S, E) and (E, W): r upper, r fore, l upper, l fore
            self._pos_len_slots = np.array([k * N_PARTS + PARTS.index(q) for q in
                                            ("r_upper_arm", "r_forearm", "l_upper_arm", "l_forearm")])
            # the shoulder is the proximal end of the upper-arm slot of each side
            self._pos_sh_slots = np.array([k * N_PARTS + PARTS.index(f"{a[0]}_upper_arm") for a in arm])
            lm = np.zeros((4, 6))
            lm[0, 0:3] = 1.0  # upper arm length enters all right-arm reaches
            lm[1, 1:3] = 1.0  # forearm length: forearm and hand
            lm[2, 3:6] = 1.0
            lm[3, 4:6] = 1.0
            self._len_map = lm
            # measured-length errors: L_U + δ_S + δ_E, L_F + δ_E + δ_W; plus δ_S of the shoulder ball
            em = np.zeros((n_pts, 6))
            for j, side in enumerate(("r", "l")):
                S, E, W = _P[f"{side}_shoulder"], _P[f"{side}_elbow"], _P[f"{side}_wrist"]
                for q in range(3):
                    em[S, 3 * j + q] += 2.0  # δ_S in L_U and in the shoulder ball
                    em[E, 3 * j + q] += 1.0
                em[E, 3 * j + 1:3 * j + 3] += 1.0  # δ_E in L_F
                em[W, 3 * j + 1:3 * j + 3] += 1.0
            self._err_map = em
            self._pos_thick = np.array([p.arm_radius, p.arm_radius, p.hand_radius] * 2)
            self._pos_vsh = self._v[self._pos_sh]
        # thorax: conv(hip, neck, shoulders) as in the human model's body (4 vertices)
        th = PARTS.index("thorax")
        self._th_slots = np.array([k * N_PARTS + th for k in range(len(models))])
        self._th_idx = np.array([[n_pts * self._sets.index(set_of[m]) + _P[q] for q in THORAX_POINTS]
                                 for m in models])
        # single-frame output bookkeeping: which slots to emit, their labels
        keep = []
        for k, m in enumerate(models):
            for j, part in enumerate(PARTS):
                if m == "pos" and "vel" in models and part in ("head", "thorax"):
                    continue  # identical to the velocity model's volume
                keep.append(k * N_PARTS + j)
        self._keep = np.array(keep)
        self._keep_list = keep
        self._labels_seq = [(self.labels[models[i // N_PARTS]], PARTS[i % N_PARTS]) for i in keep]
        self._group_cache: dict[int, list[str]] = {}
        self._keep_models = [m for m, _ in self._labels_seq]
        self._keep_parts = [pt for _, pt in self._labels_seq]
        self._keep_part_idx = np.array([i % N_PARTS for i in keep], dtype=np.int64)
        self._keep_part_idx.setflags(write=False)
        first: dict[int, int] = {}
        self._keep_group_ids = np.array([first.setdefault(int(k), len(first)) for k in self._keep_part_idx],
                                        dtype=np.int64)
        self._keep_group_ids.setflags(write=False)
        self._keep_model_labels = tuple(self._keep_models)
        self._packed_cache: dict[tuple[int, int], CartesianArrays] = {}
        self._core = self._make_core() if self.backend == "compiled" else None

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without the compiled kernel (rebuilt from the tables on unpickling), so
        predictors can be sent to worker processes."""
        state = self.__dict__.copy()
        for k in ("_core", "_buf_vertices", "_buf_offsets", "_buf_counts", "_buf_radii"):
            state.pop(k, None)
        state["_packed_cache"] = {}
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if self.backend == "compiled" and not COMPILED_AVAILABLE:  # pragma: no cover - unbuilt receiver
            self.backend = "reference"
        self._core = self._make_core() if self.backend == "compiled" else None

    def _make_core(self) -> Any:
        """The compiled kernel with this predictor's tables (the same arrays the numpy path uses)."""
        has_pos = bool(self._pos_slots.size)
        core = _CartesianCore(
            sets=[{"acc": 0, "vel": 1}[s] for s in self._sets],
            models=[MODELS.index(m) for m in self.models],
            v_max=self._v.tolist(), a_half=self._a_half.tolist(),
            gp=self._gp.tolist(), gd=self._gd.tolist(), thick=self._thick.tolist(),
            th_slots=self._th_slots.tolist(), th_idx=self._th_idx.ravel().tolist(),
            thorax_radius=self.params.thorax_radius,
            dy_floor=self.params.position_error_bound, dv_floor=self.params.velocity_error_bound,
            pos_slots=self._pos_slots.tolist() if has_pos else [],
            pos_sh_slots=self._pos_sh_slots.tolist() if has_pos else [],
            pos_len_slots=self._pos_len_slots.tolist() if has_pos else [],
            len_map=self._len_map.ravel().tolist() if has_pos else [],
            err_map=self._err_map.ravel().tolist() if has_pos else [],
            pos_thick=self._pos_thick.tolist() if has_pos else [],
            pos_vsh=self._pos_vsh.tolist() if has_pos else [],
            keep=self._keep_list, merge_tol=MERGE_TOLERANCE_M,
        )
        # the single-frame buffers, allocated once in the kernel; views made once here
        self._buf_vertices = core.vertices_buffer()
        self._buf_offsets = core.offsets_buffer()
        self._buf_counts = core.counts_buffer()
        self._buf_radii = core.radii_buffer()
        for b in (self._buf_vertices, self._buf_offsets, self._buf_counts, self._buf_radii):
            b.setflags(write=False)  # the kernel writes through its own pointer; consumers only read
        return core

    # ------------------------------------------------------------ kernel
    def _point_ball_arrays(self, y: np.ndarray, v: np.ndarray, ta: float, tb: float,
                           dy: np.ndarray, dv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Point reachable balls, coordinate-major: centres ``(3, n, K*9)``, radii ``(n, K*9)``."""
        n = y.shape[1]
        n_pts = len(POINTS)
        K = len(self._sets)
        C = np.empty((3, n, K * n_pts))
        R = np.empty((n, K * n_pts))
        h = tb - ta
        for s, name in enumerate(self._sets):
            sl = slice(s * n_pts, (s + 1) * n_pts)
            if name == "acc":
                # eq. (1) at t_a and t_b, then BE. Radii grow with t, so i = b, j = a:
                # p_i = c_b = c_a + x, p_k = c_a + x*beta/||x||, x = ẏ(0)(t_b - t_a).
                nx = np.sqrt((v * v).sum(axis=0))
                nx *= h
                dr = dv * h + self._a_half * (tb * tb - ta * ta)  # r_b - r_a >= 0
                ratio = np.minimum(dr, nx) / np.maximum(nx, 1e-300)
                # centre (p_i + p_k)/2 = y + ẏ (t_a + (t_b - t_a)(1 + beta/||x||)/2)
                cs = C[:, :, sl]
                np.multiply(v, ratio * (0.5 * h) + (0.5 * h + ta), out=cs)
                cs += y
                # radius (r_a + r_b + alpha)/2 = r_a + (dr + max(dr, ||x||))/2
                np.maximum(dr, nx, out=nx)
                nx += dr
                nx *= 0.5
                nx += dy
                nx += dv * ta + self._a_half * (ta * ta)
                R[:, sl] = nx
            else:  # eq. (4); the position model uses it for the shoulders, head and thorax
                C[:, :, sl] = y
                np.add(dy, self._v * tb, out=R[:, sl])
        return C, R

    def _kernel(self, y: np.ndarray, v: np.ndarray, ta: float, tb: float,
                dy: np.ndarray, dv: np.ndarray,
                out: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """All parts of all models for ``n`` frames, coordinate-major ("SoA") layout.

        ``y, v``: ``(3, n, 9)`` point positions / velocities (m, m/s); ``dy, dv``: ``(n, 9)``.
        Returns capsule ends ``a, b (3, n, M*8)`` (m), radii ``(n, M*8)`` (m) and the mask of
        slots whose capsule is a ball (``a == b``); ``out`` optionally receives ``a, b, radii``.
        The thorax slots' ``a, b`` are unused: their volume is ``conv(tv) ⊕ B(radius)`` with the
        returned thorax vertices ``tv (3, n, M, 4)``.
        Coordinate-major arrays keep the inner
        loops contiguous in the batched path and the number of numpy calls small in the
        single-frame path (which is dominated by per-call overhead).
        """
        C, R = self._point_ball_arrays(y, v, ta, tb, dy, dv)
        n = y.shape[1]
        # eq. (2): each part is CE(R_prox, R_dist) ⊕ B(thickness) (module docstring).
        # CE in P1-relative form: p_i = P1 + d*s, p_k = P1 + d*(s ? f : 1 - f), d = P2 - P1,
        # s = [r2 > r1] (indmax), f = beta/||d||: the same as balls.capsule_enclose.
        p1 = C[:, :, self._gp]
        d = C[:, :, self._gd]
        d -= p1
        r1 = R[:, self._gp]
        r2 = R[:, self._gd]
        nd = np.sqrt((d * d).sum(axis=0))
        s = r2 > r1
        if out is None:
            a = np.empty_like(d)
            b = np.empty_like(d)
            rad = np.empty_like(r1)
        else:
            a, b, rad = out
        np.maximum(r1, r2, out=rad)
        dr = rad - np.minimum(r1, r2, out=r1)
        f = np.minimum(dr, nd) / np.maximum(nd, 1e-300)
        coef = np.where(s, f, 1.0 - f)
        np.multiply(d, s, out=a)
        a += p1
        np.multiply(d, coef, out=b)
        b += p1
        rad += self._thick
        ball = dr >= nd  # the smaller ball lies inside the larger: CE is that ball (p_k = p_i)
        # thorax: conv{B(c_q; r_q)} ⊆ conv{c_q} ⊕ B(max r_q), q in hip, neck, shoulders
        tv = C[:, :, self._th_idx]  # (3, n, M, 4)
        rad[:, self._th_slots] = R[:, self._th_idx].max(axis=2) + self.params.thorax_radius
        ball[:, self._th_slots] = False
        if self._pos_slots.size:
            # |x_S - x_E|, |x_E - x_W| are the CE distances of the model's own capsule slots
            reach = nd[:, self._pos_len_slots] @ self._len_map
            reach += dy @ self._err_map
            reach += self._pos_thick + self._pos_vsh * tb
            sh = p1[:, :, self._pos_sh_slots]
            a[:, :, self._pos_slots] = sh
            b[:, :, self._pos_slots] = sh
            rad[:, self._pos_slots] = reach
            ball[:, self._pos_slots] = True
        return a, b, rad, ball, tv

    def _prepare(self, points: Any, velocities: Any, t_a: float, t_b: float,
                 position_error_bound: Any, velocity_error_bound: Any
                 ) -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray, np.ndarray]:
        ta, tb = check_interval(t_a, t_b)
        y = np.asarray(points, dtype=np.float64)
        v = np.asarray(velocities, dtype=np.float64)
        if y.ndim == 2:
            y, v = y[None], v[None] if v.ndim == 2 else v
        if y.ndim != 3 or y.shape[1:] != (len(POINTS), 3) or v.shape != y.shape:
            raise InputError(f"points/velocities must be (N, 9, 3), got {np.shape(points)} and {np.shape(velocities)}")
        if not math.isfinite(float(y.sum()) + float(v.sum())):  # one pass; NaN/inf propagate
            raise InputError("points/velocities must be finite (mask missing frames before predicting)")
        n = y.shape[0]
        dy = _error_bounds(position_error_bound, self.params.position_error_bound, n)
        dv = _error_bounds(velocity_error_bound, self.params.velocity_error_bound, n)
        return y.transpose(2, 0, 1), v.transpose(2, 0, 1), ta, tb, dy, dv

    @property
    def part_thickness(self) -> np.ndarray:
        """``(8,)`` body thickness (m) each part's volume adds around its skeleton, in
        :data:`PARTS` order (head/thorax/arm/hand radii of the parameters)."""
        return self._thick[:N_PARTS].copy()

    def point_balls(self, estimate: Any, t_a: float, t_b: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Reachable ball of every skeleton point, ``{set: (centres (9, 3) m, radii (9,) m)}``.

        Sets: ``"acc"`` (eq. 1 enclosed by BE over ``[t_a, t_b]``) and ``"vel"`` (eq. 4, also the
        position model's shoulder ball), whichever the selected models use.
        """
        y, v, ta, tb, dy, dv = self._prepare(estimate.points, estimate.point_velocities, t_a, t_b,
                                             estimate.position_error_bound, estimate.velocity_error_bound)
        n_pts = len(POINTS)
        out = {}
        C, R = self._point_ball_arrays(y, v, ta, tb, dy, dv)
        for s, name in enumerate(self._sets):
            out[name] = (C[:, 0, s * n_pts:(s + 1) * n_pts].T.copy(), R[0, s * n_pts:(s + 1) * n_pts].copy())
        return out

    # ------------------------------------------------------------ batched arrays
    def predict_arrays(
        self,
        points: np.ndarray,
        velocities: np.ndarray,
        t_a: float,
        t_b: float,
        position_error_bound: Any = 0.0,
        velocity_error_bound: Any = 0.0,
        chunk: int = 128,
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """All requested models for a batch of frames, as arrays (no Python objects).

        ``points``, ``velocities``: ``(N, 9, 3)`` (or ``(9, 3)``), m and m/s, all finite.
        Error bounds: scalar, ``(9,)`` or ``(N, 9)`` (floored by the parameters). Returns
        ``{label: (vertices (N, 8, 4, 3) m, radii (N, 8) m)}``; part ``k`` of frame ``n`` is
        ``conv(vertices[n, k]) ⊕ B(radii[n, k])`` (parts in :data:`PARTS` order). Capsules
        and balls repeat their last vertex (``[a, b, b, b]``, a ball when ``a == b``); the
        thorax uses all four (hip, neck and shoulder reachable-ball centres). The arrays are
        views of coordinate-major storage (copy if you need them contiguous). Frames are
        processed in chunks of ``chunk`` so temporaries stay in cache (reference backend).

        The compiled backend returns the same values (``tests/human/test_compiled_cartesian.py``)
        in C-contiguous arrays; input it cannot take goes through the reference validation,
        which raises the :class:`InputError`.
        """
        if self._core is not None:
            out = self._predict_arrays_compiled(points, velocities, t_a, t_b,
                                                position_error_bound, velocity_error_bound)
            if out is not None:
                return out
        return self._predict_arrays_reference(points, velocities, t_a, t_b,
                                              position_error_bound, velocity_error_bound, chunk)

    def _predict_arrays_compiled(self, points: Any, velocities: Any, t_a: float, t_b: float,
                                 dy: Any, dv: Any) -> dict[str, tuple[np.ndarray, np.ndarray]] | None:
        y = np.ascontiguousarray(points, dtype=np.float64)
        v = np.ascontiguousarray(velocities, dtype=np.float64)
        n = y.shape[0] if y.ndim == 3 else 1
        S = len(self.models) * N_PARTS
        store = np.empty((n, S, 4, 3))
        rad = np.empty((n, S))
        if not isinstance(dy, (int, float)) and dy is not None:
            dy = np.ascontiguousarray(dy, dtype=np.float64)
        if not isinstance(dv, (int, float)) and dv is not None:
            dv = np.ascontiguousarray(dv, dtype=np.float64)
        if self._core.batched(y, v, t_a, t_b, dy, dv, store, rad) != 0:
            return None  # the reference validation raises the InputError with its message
        M = len(self.models)
        seg = store.reshape(n, M, N_PARTS, 4, 3)
        rr = rad.reshape(n, M, N_PARTS)
        return {self.labels[m]: (seg[:, k], rr[:, k]) for k, m in enumerate(self.models)}

    def _predict_arrays_reference(self, points: Any, velocities: Any, t_a: float, t_b: float,
                                  position_error_bound: Any = 0.0, velocity_error_bound: Any = 0.0,
                                  chunk: int = 128) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """:meth:`predict_arrays` in numpy (the reference oracle)."""
        y, v, ta, tb, dy, dv = self._prepare(points, velocities, t_a, t_b,
                                             position_error_bound, velocity_error_bound)
        n = y.shape[1]
        M = len(self.models)
        # coordinate-major storage returned as an (N, parts, 4, 3) view: no transposing copy
        store = np.empty((4, 3, n, M * N_PARTS))
        rad = np.empty((n, M * N_PARTS))
        y = np.ascontiguousarray(y)
        v = np.ascontiguousarray(v)
        th = self._th_slots
        for s in range(0, n, chunk):
            e = min(n, s + chunk)
            *_, tv = self._kernel(y[:, s:e], v[:, s:e], ta, tb, dy[s:e], dv[s:e],
                                  out=(store[0, :, s:e], store[1, :, s:e], rad[s:e]))
            store[2, :, s:e] = store[1, :, s:e]
            store[3, :, s:e] = store[1, :, s:e]
            store[:, :, s:e, th] = tv.transpose(3, 0, 1, 2)
        seg = store.transpose(2, 3, 0, 1).reshape(n, M, N_PARTS, 4, 3)
        rad = rad.reshape(n, M, N_PARTS)
        return {self.labels[m]: (seg[:, k], rad[:, k]) for k, m in enumerate(self.models)}

    # ------------------------------------------------------------ single estimate
    def predict(self, estimate: Any, t_a: float, t_b: float) -> list[SweptVolume]:
        """Occupancy of one human over ``[t_a, t_b]`` (absolute s after ``estimate.t``).

        ``estimate``: a :class:`~safe_traj.human.state.HumanEstimate` (uses ``points``,
        ``point_velocities``, ``position_error_bound``, ``velocity_error_bound``, ``human_id``).
        Returns one volume per model and part (see the class docstring for the one omission).
        The compiled backend builds the same volumes (equal vertices, equal radii) in C++: one
        read-only vertex array per call, each volume's ``vertices`` a view of it.
        """
        core = self._core
        if core is not None and _FAST:
            if core.single_estimate(estimate, t_a, t_b) >= 0:
                return core.volumes(SweptVolume, self._buf_vertices, self._keep_models, self._keep_parts, self._groups(estimate))
        return self._predict_reference(estimate, t_a, t_b)

    def predict_packed(self, estimate: Any, t_a: float, t_b: float, copy: bool = False) -> CartesianArrays:
        """:meth:`predict` as flat arrays (:class:`CartesianArrays`), no Python object per volume.

        Compiled backend: the arrays are views of buffers the kernel allocated once, overwritten
        by the next ``predict_packed`` call of this predictor (``copy=True`` for owned arrays).
        """
        core = self._core
        if core is not None:
            K = core.single_estimate(estimate, t_a, t_b)
            if K >= 0:
                out = self._packed_cache.get((K, estimate.human_id))
                if out is None:
                    out = self._packed_view(K, int(estimate.human_id))
                if copy:
                    out = out._replace(vertices=out.vertices.copy(), offsets=out.offsets.copy(),
                                       counts=out.counts.copy(), radii=out.radii.copy())
                return out
        hid = int(getattr(estimate, "human_id", 0))
        vols = self._predict_reference(estimate, t_a, t_b)
        counts = [v.n_vertices for v in vols]
        offs = np.zeros(len(vols) + 1, dtype=np.int64)
        np.cumsum(counts, out=offs[1:])
        return CartesianArrays(np.concatenate([v.vertices for v in vols]), offs, np.diff(offs),
                               np.array([v.radius for v in vols]), self._keep_part_idx, self._keep_group_ids,
                               self._keep_model_labels, hid)

    def _packed_view(self, K: int, hid: int) -> CartesianArrays:
        """The CartesianArrays viewing the kernel's buffers for ``K`` vertices (cached per K, id)."""
        out = CartesianArrays(self._buf_vertices[:K], self._buf_offsets, self._buf_counts, self._buf_radii,
                              self._keep_part_idx, self._keep_group_ids, self._keep_model_labels, hid)
        if len(self._packed_cache) < 256:
            self._packed_cache[(K, hid)] = out
        return out

    def _groups(self, estimate: Any) -> list[str]:
        hid = int(getattr(estimate, "human_id", 0))
        groups = self._group_cache.get(hid)
        if groups is None:
            groups = self._group_cache[hid] = [f"h{hid}/{part}" for _, part in self._labels_seq]
        return groups

    def _predict_reference(self, estimate: Any, t_a: float, t_b: float) -> list[SweptVolume]:
        """:meth:`predict` in numpy (the reference oracle)."""
        y, v, ta, tb, dy, dv = self._prepare(estimate.points, estimate.point_velocities, t_a, t_b,
                                             estimate.position_error_bound, estimate.velocity_error_bound)
        a, b, r, ball, tv = self._kernel(y, v, ta, tb, dy, dv)
        seg = np.stack((a[:, 0].T, b[:, 0].T), axis=1)  # (M*8, 2, 3)
        seg.setflags(write=False)
        thorax = tv[:, 0].transpose(1, 2, 0).copy()  # (M, 4, 3)
        thorax.setflags(write=False)
        dd = thorax[:, _IU0] - thorax[:, _IU1]
        merge = ((dd * dd).sum(axis=2).min(axis=1) <= MERGE_TOLERANCE_M**2).tolist()
        radii = r[0].tolist()
        balls = ball[0].tolist()
        groups = self._groups(estimate)
        return build_volumes(seg, radii, balls, self._keep_list, self._labels_seq, groups,
                             dict(zip(self._th_slots.tolist(), zip(thorax, merge))))


# ---------------------------------------------------------------------------- fast volumes

_FAST = not hasattr(SweptVolume, "__slots__")
_new = object.__new__


def build_volumes(
    seg: np.ndarray,
    radii: list[float],
    ball: list[bool],
    slots: list[int],
    labels: list[tuple[str, str]],
    groups: list[str],
    special: dict[int, tuple[np.ndarray, bool]],
) -> list[SweptVolume]:
    """SweptVolumes from validated arrays without re-running ``SweptVolume.__post_init__``.

    ``seg``: read-only ``(S, 2, 3)`` finite segment ends (m) per slot, ``radii`` >= 0 (m),
    ``ball[s]`` True when both ends coincide (one vertex, as the constructor's merging would
    produce); ``slots`` which slots to emit with ``labels``/``groups``; ``special`` slot ->
    (read-only ``(k, 3)`` vertex array replacing the segment (the thorax), whether two of
    its vertices coincide). The inputs come
    from this module's own arithmetic on validated finite inputs, so the constructor's
    checks would pass; skipping them makes the single-frame path cheap (tests compare with
    the validating constructor). Special vertex sets go through the constructor when two of
    their vertices coincide (it merges them), and everything does if SweptVolume ever
    uses ``__slots__``.
    """
    out: list[SweptVolume] = []
    append = out.append
    rows = list(seg)
    for i, s in enumerate(slots):
        model, part = labels[i]
        sp = special.get(s)
        if sp is None:
            verts = rows[s][:1] if ball[s] else rows[s]
        else:
            verts = sp[0]
        if not _FAST or (sp is not None and sp[1]):  # let the constructor merge / validate
            append(SweptVolume(verts, radii[s], part=part, model=model, group=groups[i]))
            continue
        vol = _new(SweptVolume)
        vol.__dict__.update(vertices=verts, radius=radii[s], part=part, model=model,
                            group=groups[i], _checked=True)
        append(vol)
    return out


# ---------------------------------------------------------------------------- named predictors


class AccelerationModel(CartesianPredictor):
    """Γ_ACC (Pereira & Althoff eqs. 1-3), predictor name ``"acc"``."""

    def __init__(self, params: CartesianParameters | None = None) -> None:
        super().__init__(params, models=("acc",), name="acc")


class VelocityModel(CartesianPredictor):
    """Γ_VEL (Pereira & Althoff eq. 4 with eqs. 2-3), predictor name ``"vel"``."""

    def __init__(self, params: CartesianParameters | None = None) -> None:
        super().__init__(params, models=("vel",), name="vel")


class PositionModel(CartesianPredictor):
    """Γ_POS (Pereira & Althoff section III-B.4, per arm part), predictor name ``"pos"``."""

    def __init__(self, params: CartesianParameters | None = None) -> None:
        super().__init__(params, models=("pos",), name="pos")
