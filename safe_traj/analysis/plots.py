"""Matplotlib figures of a run folder (PNG), after Ragaglia et al. Figs. 13, 14 and 17.

- ``path.png`` (Fig. 13): nominal vs actual TCP path (top and side views) with the occupancy
  volumes at the moment of largest deviation, the two corresponding points and their distance;
- ``speed_distance.png`` (Fig. 14): TCP speed and the minimum robot-to-occupancy and true
  robot-to-body distances over time, braking and stopped intervals shaded;
- ``swept_volumes.png`` (Fig. 17): at four instants, the Ragaglia volumes from joint positions and
  velocities (top row) vs from positions only (ref. [26], bottom row), recomputed from the
  recorded ground-truth joint state of the first worker over [0, T_s];
- :func:`plot_comparison`: several runs (e.g. the three controllers, same scenario and seed)
  side by side.

Volumes are drawn as their exact projection ``conv(proj V) ⊕ disc(r)`` (disc sampled at 32 points).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import ConvexHull, QhullError  # noqa: E402

MODEL_COLOURS = {"ragaglia": "tab:orange", "ragaglia_pos": "tab:purple", "acc": "tab:red", "vel": "tab:brown",
                 "pos": "tab:pink", "iso": "tab:gray", "js": "tab:olive", "cartesian": "tab:cyan", "body": "tab:green"}


def read_ticks(run_dir: str | Path) -> dict[str, np.ndarray]:
    """ticks.csv as a dict of arrays (floats; the ``status`` column as strings)."""
    with open(Path(run_dir) / "ticks.csv", newline="") as f:
        r = csv.reader(f)
        header = next(r)
        rows = list(r)
    out: dict[str, np.ndarray] = {}
    for j, h in enumerate(header):
        col = [row[j] for row in rows]
        if h == "status":
            out[h] = np.array(col, dtype=object)
        else:
            out[h] = np.array([float(x) if x not in ("", "nan", "None") else np.nan for x in col], dtype=float)
    return out


def read_volumes(run_dir: str | Path) -> dict[str, Any]:
    return json.loads((Path(run_dir) / "volumes.json").read_text())


def _projected_outline(vertices: np.ndarray, radius: float, axes: tuple[int, int]) -> np.ndarray:
    pts = np.asarray(vertices, float)[:, list(axes)]
    ang = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    disc = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    cloud = (pts[:, None, :] + disc[None, :, :]).reshape(-1, 2)
    try:
        h = ConvexHull(cloud)
        return cloud[h.vertices]
    except QhullError:
        return cloud


def _draw_volumes(ax: Any, vols: Sequence[dict[str, Any]], axes: tuple[int, int], alpha: float = 0.25) -> None:
    seen = set()
    for v in vols:
        poly = _projected_outline(np.asarray(v["vertices"]), float(v["radius"]), axes)
        model = v.get("model", "")
        c = MODEL_COLOURS.get(model, "tab:orange")
        lab = model if model not in seen else None
        seen.add(model)
        ax.fill(poly[:, 0], poly[:, 1], color=c, alpha=alpha, lw=0.5, label=lab)


def plot_path(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Fig. 13: nominal (blue, solid) vs actual (red, dashed) TCP path and the volumes at max deviation."""
    run_dir = Path(run_dir)
    cols = read_ticks(run_dir)
    vj = read_volumes(run_dir)
    wp = np.asarray(vj["path"]["waypoints"])
    md = vj.get("max_deviation") or {}
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.8))
    for ax, axes, names in ((axs[0], (0, 1), ("x [m]", "y [m]")), (axs[1], (1, 2), ("y [m]", "z [m]"))):
        if md.get("volumes"):
            _draw_volumes(ax, md["volumes"], axes)
        ax.plot(wp[:, axes[0]], wp[:, axes[1]], "b-", lw=1.5, label="nominal")
        tcp = np.stack([cols["tcp_x"], cols["tcp_y"], cols["tcp_z"]], axis=1)
        ax.plot(tcp[:, axes[0]], tcp[:, axes[1]], "r--", lw=1.2, label="actual")
        if md:
            x = np.asarray(md["tcp"])
            # nearest nominal point (on the waypoint polyline)
            best, bp = math.inf, x
            for a, b in zip(wp[:-1], wp[1:]):
                ab = b - a
                s = float(np.clip((x - a) @ ab / max(ab @ ab, 1e-12), 0, 1))
                p = a + s * ab
                if np.linalg.norm(p - x) < best:
                    best, bp = float(np.linalg.norm(p - x)), p
            ax.plot([bp[axes[0]]], [bp[axes[1]]], "bo")
            ax.plot([x[axes[0]]], [x[axes[1]]], "ro")
            ax.annotate(f"{best:.3f} m", (x[axes[0]], x[axes[1]]), textcoords="offset points", xytext=(6, 6))
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axs[0].set_title("top view")
    axs[1].set_title("side view (from +x)")
    axs[0].legend(loc="best", fontsize=8)
    m = _metrics(run_dir)
    fig.suptitle(f"TCP path: {m.get('controller')} / {m.get('predictor')} / {m.get('behaviour')} "
                 f"(max deviation {m.get('path_deviation_max_m') or 0:.3f} m)")
    fig.tight_layout()
    return _save(fig, out or run_dir / "path.png")


def plot_speed_distance(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Fig. 14: TCP speed and minimum distances over time."""
    run_dir = Path(run_dir)
    c = read_ticks(run_dir)
    t = c["t"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    a1.plot(t, c["tcp_speed"], "b-", lw=1.0, label="TCP speed")
    a1.set_ylabel("TCP speed [m/s]")
    _shade(a1, t, c["brake"] > 0, "red", "brake")
    _shade(a1, t, (c["stopped"] > 0) & (c["in_dwell"] == 0) & (c["done"] == 0), "gray", "stopped")
    a1.legend(loc="upper right", fontsize=8)
    a1.grid(alpha=0.3)
    vd = np.where(np.isfinite(c["min_volume_distance"]), c["min_volume_distance"], np.nan)
    td = np.where(np.isfinite(c["min_true_distance"]), c["min_true_distance"], np.nan)
    a2.plot(t, vd, "r--", lw=1.0, label="robot to predicted occupancy")
    a2.plot(t, td, "g-", lw=1.0, label="robot to true body")
    a2.axhline(0.5, color="k", lw=0.5, ls=":")
    a2.set_ylabel("min distance [m]")
    a2.set_xlabel("t [s]")
    a2.legend(loc="upper right", fontsize=8)
    a2.grid(alpha=0.3)
    m = _metrics(run_dir)
    near = m.get("stopped_within_0p5m_fraction")
    near_s = "n/a" if near is None else f"{100 * near:.1f} %"
    fig.suptitle(f"{m.get('controller')} / {m.get('predictor')}: stopped {100 * (m.get('stopped_fraction') or 0):.1f} %, "
                 f"within 0.5 m {near_s}")
    fig.tight_layout()
    return _save(fig, out or run_dir / "speed_distance.png")


def plot_swept_volumes(run_dir: str | Path, out: str | Path | None = None, n_instants: int = 4,
                       braking_time: float | None = None) -> Path | None:
    """Fig. 17: Ragaglia volumes with vs without velocities at ``n_instants`` instants (worker 0)."""
    run_dir = Path(run_dir)
    c = read_ticks(run_dir)
    if "h0_p0" not in c:
        return None
    P = np.stack([c[f"h0_p{j}"] for j in range(12)], axis=1)
    V = np.stack([c[f"h0_pd{j}"] for j in range(12)], axis=1)
    ok = np.all(np.isfinite(P), axis=1) & np.all(np.isfinite(V), axis=1)
    if not ok.any():
        return None
    from safe_traj.human.model import HumanModel
    from safe_traj.human.occupancy.ragaglia import ragaglia_predictor
    from safe_traj.human.state import HumanEstimate

    m = _metrics(run_dir)
    Ts = braking_time or float(m.get("braking_time_s") or 0.377)
    idx = np.flatnonzero(ok)
    # instants where the worker moves most (spread over the run)
    speed = np.linalg.norm(V[idx], axis=1)
    chunks = np.array_split(idx, n_instants)
    picks = [int(ch[np.argmax(np.linalg.norm(V[ch], axis=1))]) for ch in chunks if ch.size]
    hm = HumanModel()
    full, pos = ragaglia_predictor(False), ragaglia_predictor(True)
    fig, axs = plt.subplots(2, len(picks), figsize=(3.2 * len(picks), 6.4), squeeze=False)
    for j, k in enumerate(picks):
        e = HumanEstimate.from_joint_state(hm, P[k], V[k], t=float(c["t"][k]))
        for row, pr in enumerate((full, pos)):
            ax = axs[row, j]
            vols = [{"vertices": v.vertices, "radius": v.radius, "model": v.model} for v in pr.predict(e, 0.0, Ts)]
            _draw_volumes(ax, vols, (0, 1), alpha=0.35)
            body = hm.body_capsules(P[k])
            _draw_volumes(ax, [{"vertices": b.vertices, "radius": b.radius, "model": "body"} for b in body], (0, 1), alpha=0.6)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"t = {c['t'][k]:.2f} s" + ("" if row else ""), fontsize=9)
            ax.grid(alpha=0.3)
        axs[0, j].set_xlabel("")
    axs[0, 0].set_ylabel("positions + velocities\ny [m]")
    axs[1, 0].set_ylabel("positions only [26]\ny [m]")
    fig.suptitle(f"Swept volumes over T_s = {Ts:.3f} s (top view): Ragaglia et al. Fig. 17")
    fig.tight_layout()
    del speed
    return _save(fig, out or run_dir / "swept_volumes.png")


def plot_run(run_dir: str | Path) -> list[Path]:
    """All single-run figures into the run folder; returns the files written."""
    out = [plot_path(run_dir), plot_speed_distance(run_dir)]
    sv = plot_swept_volumes(run_dir)
    if sv is not None:
        out.append(sv)
    return out


def plot_comparison(run_dirs: Sequence[str | Path], out: str | Path) -> Path:
    """Controllers (or any runs) side by side: TCP speed over time and the headline metrics."""
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [2, 1]})
    labels, stop, near, dev = [], [], [], []
    for rd in run_dirs:
        m = _metrics(Path(rd))
        c = read_ticks(rd)
        lab = f"{m.get('controller')}"
        axs[0].plot(c["t"], c["tcp_speed"], lw=0.9, label=lab)
        labels.append(lab)
        stop.append(100 * (m.get("stopped_fraction") or 0))
        near.append(100 * (m.get("stopped_within_0p5m_fraction") or 0))
        dev.append(100 * (m.get("path_deviation_max_m") or 0))
    axs[0].set_xlabel("t [s]")
    axs[0].set_ylabel("TCP speed [m/s]")
    axs[0].legend(fontsize=8)
    axs[0].grid(alpha=0.3)
    x = np.arange(len(labels))
    w = 0.27
    axs[1].bar(x - w, stop, w, label="stopped [%]")
    axs[1].bar(x, near, w, label="stopped within 0.5 m [%]")
    axs[1].bar(x + w, dev, w, label="max deviation [cm]")
    axs[1].set_xticks(x, labels, rotation=15)
    axs[1].legend(fontsize=8)
    axs[1].grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return _save(fig, out)


def _shade(ax: Any, t: np.ndarray, mask: np.ndarray, colour: str, label: str) -> None:
    if not mask.any():
        return
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.004
    for i, (s, e) in enumerate(zip(starts, ends)):
        ax.axvspan(t[s], t[e - 1] + dt, color=colour, alpha=0.15, lw=0, label=label if i == 0 else None)


def _metrics(run_dir: Path) -> dict[str, Any]:
    try:
        return json.loads((Path(run_dir) / "metrics.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def _save(fig: Any, out: str | Path) -> Path:
    from safe_traj.atomic_file import atomic_path

    out = Path(out)
    try:
        with atomic_path(out, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)
    return out
