"""Presets: the bounds of every occupancy predictor from one file (the format ``safe-traj fit`` writes).

A preset is ``"pereira2017"``, ``"iso13855"`` (the Cartesian models' published bounds) or a TOML
with any of ``[cartesian]`` (per-point v_max / a_max, m/s, m/s²), ``[ragaglia.<dof>]`` (Table 1
quantities of one DOF of the human model: ``vel_min``/``vel_max``/``acc_min``/``acc_max``, rad/s or
m/s and their rates; positions and the coupled shoulder limit eq. (34)-(35) stay Table 1's) and
``[joint_space]`` (the joint-space model's α_i rates, ``shoulder_acc_max``,
``frame_angular_acc_max``). It lives with the predictors, below the simulation and the analysis,
so the closed loop, campaigns, conformance and the library all load one format.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safe_traj.errors import ConfigurationError
from safe_traj.human.model import DOF_NAMES, L1, L2, L3, L4, R1, R2, R3, R4
from safe_traj.human.occupancy.cartesian import CartesianParameters

__all__ = ["ARM_DOFS", "Preset", "load_preset", "load_joint_bounds"]

#: arm DOFs pooled per alpha_i: (right, left)
ARM_DOFS = {"alpha1": (R1, L1), "alpha2": (R2, L2), "alpha3": (R3, L3), "alpha4": (R4, L4)}


def _read_toml(path: str | Path) -> dict[str, Any]:
    import tomllib

    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigurationError(f"preset file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"preset file {str(path)!r}: invalid TOML ({exc})") from None


def load_joint_bounds(path: str | Path) -> dict[str, dict[str, float]]:
    """The ``[joint_space.alpha_i]`` tables of a fitted preset (rad/s, rad/s²):
    ``{alpha_i: {vel_min, ...}}`` (an older preset's ``[joint]`` tables are read too)."""
    data = _read_toml(path)
    js = data.get("joint_space", data.get("joint", {}))
    joint = {k: v for k, v in js.items() if isinstance(v, dict)}
    for name, b in joint.items():
        if name not in ARM_DOFS:
            raise ConfigurationError(f"preset {str(path)!r}: unknown joint table {name!r}")
        if not (b.get("vel_min", 0) <= 0 <= b.get("vel_max", 0) and b.get("acc_min", 0) <= 0 <= b.get("acc_max", 0)):
            raise ConfigurationError(f"preset {str(path)!r}: joint_space.{name} bounds must bracket 0")
    return joint


_RATE_KEYS = ("vel_min", "vel_max", "acc_min", "acc_max")


def _with_rates(base: Any, table: Any, where: str) -> Any:
    """``base`` (a :class:`DofBounds`) with the velocity/acceleration bounds of ``table``."""
    from dataclasses import replace as _replace

    if not isinstance(table, dict):
        raise ConfigurationError(f"{where} must be a table with {', '.join(_RATE_KEYS)}")
    unknown = [k for k in table if k not in _RATE_KEYS]
    if unknown:
        raise ConfigurationError(f"{where}: unknown keys {unknown} (allowed: {list(_RATE_KEYS)})")
    try:
        return _replace(base, **{k: float(v) for k, v in table.items()})
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class Preset:
    """The parameters of every predictor from one preset: ``cartesian``
    (:class:`CartesianParameters`, acc/vel/pos), ``ragaglia`` (:class:`RagagliaParams`, None:
    Table 1), ``joint_space`` (:class:`JointSpaceParams`, None: its defaults), ``name``."""

    cartesian: CartesianParameters
    ragaglia: Any = None
    joint_space: Any = None
    name: str = "pereira2017"


def load_preset(name: str | Path) -> Preset:
    """``"pereira2017"``, ``"iso13855"`` or a preset TOML written by ``safe-traj fit``: every
    table present is applied (``[cartesian]``, ``[ragaglia.<dof>]``, ``[joint_space]``); an
    unknown table or key raises :class:`ConfigurationError` naming it."""
    if str(name) in ("pereira2017", "iso13855"):
        return Preset(CartesianParameters.preset(str(name)), name=str(name))
    path = Path(name)
    if not (path.suffix == ".toml" or path.exists()):
        raise ConfigurationError(f"unknown preset {str(name)!r} (pereira2017, iso13855 or a .toml file)")
    data = _read_toml(path)
    unknown = [k for k in data if k not in ("cartesian", "ragaglia", "joint_space", "joint", "fit")]
    if unknown:
        raise ConfigurationError(f"preset {path.name}: unknown tables {unknown} (cartesian, ragaglia, joint_space, fit)")
    cart = (CartesianParameters.from_mapping(data["cartesian"], where=f"{path.name}:cartesian")._replace(source=str(path))
            if "cartesian" in data else CartesianParameters.pereira2017())
    rag = js = None
    if "ragaglia" in data:
        from safe_traj.human.limits import HumanLimits
        from safe_traj.human.occupancy.ragaglia import RagagliaParams

        tab = data["ragaglia"]
        bad = [k for k in tab if k not in DOF_NAMES]
        if bad:
            raise ConfigurationError(f"preset {path.name}: unknown ragaglia DOFs {bad} (DOFs: {list(DOF_NAMES)})")
        lim = HumanLimits.ragaglia2018()
        lim = lim.replace(**{k: _with_rates(getattr(lim, k), v, f"{path.name}:ragaglia.{k}") for k, v in tab.items()})
        rag = RagagliaParams(limits=lim)
    jtab = data.get("joint_space", data.get("joint"))
    if jtab is not None:
        from safe_traj.human.occupancy.joint_space import JointSpaceParams

        d = JointSpaceParams.default()
        kw: dict[str, Any] = {}
        for k, v in jtab.items():
            if k in ARM_DOFS:
                kw[k] = _with_rates(getattr(d, k), v, f"{path.name}:joint_space.{k}")
            elif k in ("shoulder_acc_max", "frame_angular_acc_max"):
                kw[k] = v
            else:
                raise ConfigurationError(f"preset {path.name}: joint_space: unknown key {k!r} "
                                         f"(alpha1..alpha4, shoulder_acc_max, frame_angular_acc_max)")
        from dataclasses import replace as _replace

        js = _replace(d, **kw)
    return Preset(cart, rag, js, str(path))
