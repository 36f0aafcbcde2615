"""Predict a person's occupancy from a recording and draw it (matplotlib, headless).

Reads a Vicon "Objects" CSV or a BVH recording (default: the first hrc-mocap recording if the
data set is next to the repository; otherwise a synthetic arm-waving person), filters it offline
(Kalman, :func:`safe_traj.human.estimation_offline.filter_recording`), and predicts, from the
estimate at one frame, everything the person can occupy over the next ``--horizon`` s with the
Cartesian models of Pereira & Althoff (acceleration-, velocity- and position-bounded; each gives
every body part a volume, and any one of them encloses the part: the figure draws the tightest
per part, as the controller would use per link). The figure shows the volumes in top view with the recorded points
over the horizon, which they must contain.

    python examples/predict_occupancy.py [--recording FILE] [--frame K] [--horizon S] [--out PNG]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from safe_traj import CartesianPredictor, HumanEstimate, SweptVolume  # noqa: E402
from safe_traj.human.estimation_offline import filter_recording  # noqa: E402
from safe_traj.human.recordings import read_recording  # noqa: E402
from safe_traj.sim.motion import arm_waving  # noqa: E402

DEFAULT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hrc-mocap" / "CollaborativeHammering" / "0.csv"


def estimate_and_truth(recording: Path | None, frame: int, horizon: float):
    """The estimate at ``frame`` and the true points (T, 9, 3) over the next ``horizon`` s."""
    if recording is not None and recording.is_file():
        rec = read_recording(recording)
        track = filter_recording(rec)
        k = min(frame, len(track.times) - 1)
        future = (rec.times >= rec.times[k]) & (rec.times <= rec.times[k] + horizon)
        truth = rec.points[future][rec.valid[future].all(axis=1)]
        return track.estimate(k), truth, f"{recording.parent.name}/{recording.name}, frame {k}"
    motion = arm_waving()  # synthetic person with exact joint state
    t0 = 0.5
    p, v, a = motion.state(t0)
    est = HumanEstimate.from_joint_state(motion.model, p, v, a, t=t0, position_error_bound=0.02,
                                         velocity_error_bound=0.05)
    truth = np.array([motion.points(t) for t in np.linspace(t0, t0 + horizon, 30)])
    return est, truth, "synthetic arm waving"


def main(recording: Path | None = DEFAULT, frame: int = 200, horizon: float = 0.4,
         out: Path = Path("occupancy.png")) -> dict[str, float]:
    est, truth, label = estimate_and_truth(recording, frame, horizon)
    predictor = CartesianPredictor(models=("acc", "vel", "pos"), name="cartesian")
    tightest: dict[str, SweptVolume] = {}
    for v in predictor.predict(est, 0.0, horizon):  # alternatives of one part share a group
        if v.group not in tightest or v.radius < tightest[v.group].radius:
            tightest[v.group] = v
    volumes = list(tightest.values())
    pts = truth.reshape(-1, 3)
    inside = np.zeros(len(pts), bool)
    for v in volumes:
        inside |= v.contains(pts, tol=1e-6)
    fig, ax = plt.subplots(figsize=(6, 6))
    circle = np.stack([np.cos(np.linspace(0, 2 * np.pi, 48, endpoint=False)),
                       np.sin(np.linspace(0, 2 * np.pi, 48, endpoint=False))], axis=1)
    for v in volumes:
        # top view of conv(vertices) ⊕ ball(r) = conv of the discs around the projected vertices
        xy = (v.vertices[:, None, :2] + v.radius * circle[None]).reshape(-1, 2)
        ring = xy[ConvexHull(xy).vertices]
        ax.fill(*np.vstack([ring, ring[:1]]).T, alpha=0.08)
        ax.plot(*np.vstack([ring, ring[:1]]).T, lw=0.6)
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=2, color="k", label="recorded points over the horizon")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{label}\n{len(volumes)} volumes over {horizon} s, top view", fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    frac = float(inside.mean()) if len(pts) else 1.0
    print(f"{label}: {len(volumes)} volumes, {frac:.1%} of {len(pts)} recorded points inside, figure {out}")
    return {"volumes": len(volumes), "inside_fraction": frac}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recording", type=Path, default=DEFAULT)
    ap.add_argument("--frame", type=int, default=200)
    ap.add_argument("--horizon", type=float, default=0.4)
    ap.add_argument("--out", type=Path, default=Path("occupancy.png"))
    a = ap.parse_args()
    main(a.recording, a.frame, a.horizon, a.out)
