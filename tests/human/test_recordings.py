"""Recording readers (Vicon Objects CSV, BVH via bvhio), glitch/missing detection, placement."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human.model import POINTS
from safe_traj.human.recordings import (
    VICON_SEGMENTS, GlitchParameters, RigidTransform, detect_glitches, find_recordings, read_bvh,
    read_recording, read_vicon_csv, segment_ids,
)
from tests.human.occupancy_helpers import nominal_points

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "hrc-mocap"
IDX = {p: i for i, p in enumerate(POINTS)}
SEG_ORDER = ["collar", "head", "left_elbow", "left_hand", "left_shoulder", "right_elbow", "right_hand",
             "right_shoulder", "hip"]  # the order of the real exports


def smooth_motion(n: int, rate: float, seed: int = 0) -> np.ndarray:
    """(n, 9, 3) m: a person swaying and waving (accelerations up to ~60 m/s^2)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    pts = np.repeat(nominal_points()[None], n, axis=0)
    pts += 0.05 * np.sin(2 * np.pi * 0.5 * t)[:, None, None]
    for i in (IDX["r_wrist"], IDX["l_wrist"], IDX["r_elbow"]):
        amp, f = rng.uniform(0.1, 0.3), rng.uniform(1.0, 2.0)
        pts[:, i, 0] += amp * np.sin(2 * np.pi * f * t + rng.uniform(0, 6))
    return pts


def write_vicon(path: Path, pts_m: np.ndarray, rate: float = 100.0, extra_value_rows=()) -> None:
    """Write the Vicon Objects format as the real exports have it (BOM, mm, empty cells)."""
    names = ",,".join("")  # noqa: F841 - readability
    line3 = ",," + "".join(f"Global Angle {s}:{s},,,,,," for s in SEG_ORDER)
    line4 = "Frame,Sub Frame" + ",RX,RY,RZ,TX,TY,TZ" * len(SEG_ORDER)
    line5 = ",," + ",".join(["rad", "rad", "rad", "mm", "mm", "mm"] * len(SEG_ORDER))
    rows = []
    for f, frame in enumerate(pts_m):
        cells = [str(f + 1), "0"]
        for s in SEG_ORDER:
            p = frame[IDX[VICON_SEGMENTS[s]]] * 1000.0
            rot = ["0.1", "-0.2", "0.3"]
            if np.isnan(p).any():
                cells += ["", "", "", "", "", ""]
            else:
                cells += rot + [f"{v:.6f}" for v in p]
        if f in extra_value_rows:
            cells.append("42")
        rows.append(",".join(cells))
    text = "\ufeffObjects\n" + f"{rate:g}\n" + line3 + "\n" + line4 + "\n" + line5 + "\n" + "\n".join(rows)
    text += "\n\nTrajectories\n100\nsomething,else\n"
    path.write_text(text, encoding="utf-8")


def write_bvh(path: Path, root_pos_cm: np.ndarray, yaw_deg: np.ndarray, rate: float = 120.0) -> None:
    """A rigid skeleton (joints named as in CMU files) translating and turning, y up, cm."""
    nom = nominal_points() * 100.0  # cm, z up
    to_y_up = lambda p: np.array([p[0], p[2], -p[1]])  # noqa: E731 - z-up -> y-up
    hip = nom[IDX["hip"]]
    joints = {"Neck": "neck", "Head": "head", "RightArm": "r_shoulder", "RightForeArm": "r_elbow",
              "RightHand": "r_wrist", "LeftArm": "l_shoulder", "LeftForeArm": "l_elbow", "LeftHand": "l_wrist"}
    lines = ["HIERARCHY", "ROOT Hips", "{", "  OFFSET 0 0 0",
             "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    for name, point in joints.items():
        o = to_y_up(nom[IDX[point]] - hip)
        lines += [f"  JOINT {name}", "  {", f"    OFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}",
                  "    CHANNELS 3 Zrotation Xrotation Yrotation", "    End Site", "    {", "      OFFSET 0 1 0",
                  "    }", "  }"]
    lines += ["}", "MOTION", f"Frames: {len(root_pos_cm)}", f"Frame Time: {1.0 / rate:.8f}"]
    for p, yaw in zip(root_pos_cm, yaw_deg):
        q = to_y_up(p)
        lines.append(" ".join(f"{v:.6f}" for v in [q[0], q[1], q[2], 0.0, 0.0, yaw] + [0.0] * (3 * len(joints))))
    path.write_text("\n".join(lines) + "\n")


def test_vicon_round_trip_missing_glitch_and_step(tmp_path):
    rate = 100.0
    truth = smooth_motion(400, rate)
    raw = truth.copy()
    raw[50:58, IDX["l_elbow"]] = np.nan  # occlusion
    raw[120, IDX["r_wrist"]] += [0.15, 0.0, 0.0]  # single-frame glitch (15 m/s jump)
    raw[200:203, IDX["head"]] += [0.0, 0.0, 0.25]  # three-frame glitch
    raw[300:, IDX["r_shoulder"]] += [0.0, 0.06, 0.0]  # re-fit step that stays
    f = tmp_path / "rec.csv"
    write_vicon(f, raw, rate, extra_value_rows=(3, 17))
    rec = read_vicon_csv(f)
    assert rec.n_frames == 400 and rec.frame_rate == 100.0
    np.testing.assert_allclose(rec.points[~np.isnan(raw).any(axis=2)], raw[~np.isnan(raw).any(axis=2)], atol=1e-8)
    rep = rec.report
    assert rep.missing[50:58, IDX["l_elbow"]].all() and rep.missing.sum() == 8
    assert rep.glitch[120, IDX["r_wrist"]] and rep.glitch[200:203, IDX["head"]].all()
    assert (120, "r_wrist") in [(f_, p) for f_, p, _ in rep.glitch_speeds]
    assert any(p == "r_shoulder" and 299 <= fr <= 301 for fr, p, _ in rep.discontinuities)
    # nothing else is flagged: the smooth motion itself is clean
    flagged = rep.glitch.copy()
    flagged[120, IDX["r_wrist"]] = flagged[200:203, IDX["head"]] = False
    flagged[299:302, IDX["r_shoulder"]] = False
    assert not flagged.any()
    assert not rec.valid[120, IDX["r_wrist"]] and not rec.valid[55, IDX["l_elbow"]]
    clean = rec.clean_points()
    assert np.isnan(clean[120, IDX["r_wrist"]]).all()
    ids = segment_ids(rep)
    assert ids[119, IDX["r_wrist"]] != ids[121, IDX["r_wrist"]]
    assert ids[10, IDX["hip"]] == ids[390, IDX["hip"]]
    assert "glitch" in rep.summary()


def test_fast_but_smooth_motion_is_not_a_glitch():
    rate = 100.0
    t = np.arange(200) / rate
    pts = np.repeat(nominal_points()[None], 200, axis=0)
    # 4 m/s peak hand speed, 200 m/s^2 peak acceleration: a hard punch, not a glitch
    w = 50.0
    pts[:, IDX["r_wrist"], 0] += 0.08 * np.sin(w * t)
    rep = detect_glitches(pts, rate)
    assert not rep.glitch.any() and not rep.discontinuities


def test_bvh_reader_maps_joints_units_and_axes(tmp_path):
    n, rate = 60, 120.0
    t = np.arange(n) / rate
    root = np.stack([100 * t, 20 * np.sin(3 * t), np.full(n, 93.0)], axis=1)  # cm, z up
    yaw = 30.0 * t
    root[40] += [0, 0, 30.0]  # a 30 cm single-frame glitch of the whole skeleton
    f = tmp_path / "clip.bvh"
    write_bvh(f, root, yaw, rate)
    rec = read_bvh(f)  # cm -> m, y-up -> z-up
    assert rec.n_frames == n and np.isclose(rec.frame_rate, rate)
    np.testing.assert_allclose(rec.points[0, IDX["hip"]], root[0] / 100.0, atol=1e-6)
    # frame 0 has no rotation: the skeleton is the nominal one translated
    off = nominal_points() - nominal_points()[IDX["hip"]]
    np.testing.assert_allclose(rec.points[0] - rec.points[0, IDX["hip"]], off, atol=1e-6)
    # segment lengths are preserved under the rigid motion
    L = np.linalg.norm(rec.points[:, IDX["r_elbow"]] - rec.points[:, IDX["r_wrist"]], axis=1)
    np.testing.assert_allclose(L, L[0], atol=1e-6)
    assert rec.report.glitch[40].all() and not rec.report.glitch[:40].any()
    assert "RightHand" in rec.source
    rec2 = read_recording(f)
    np.testing.assert_allclose(rec2.points, rec.points)


def test_bvh_missing_joint_is_reported(tmp_path):
    f = tmp_path / "clip.bvh"
    write_bvh(f, np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ConfigurationError, match="r_wrist"):
        read_bvh(f, joints={p: "Nope" if p == "r_wrist" else n for p, n in
                            {"head": "Head", "neck": "Neck", "hip": "Hips", "r_shoulder": "RightArm",
                             "r_elbow": "RightForeArm", "r_wrist": "x", "l_shoulder": "LeftArm",
                             "l_elbow": "LeftForeArm", "l_wrist": "LeftHand"}.items()})


def test_rigid_placement():
    rec_pts = smooth_motion(20, 100.0)
    from safe_traj.human.recordings import make_recording

    rec = make_recording(rec_pts, 100.0, "synthetic")
    T = RigidTransform.from_yaw(np.pi / 2, (1.0, 2.0, 0.0))
    placed = rec.transformed(T)
    p = rec.points[5, 0]
    np.testing.assert_allclose(placed.points[5, 0], [-p[1] + 1.0, p[0] + 2.0, p[2]])
    d0 = np.linalg.norm(rec.points[:, 3] - rec.points[:, 4], axis=1)
    d1 = np.linalg.norm(placed.points[:, 3] - placed.points[:, 4], axis=1)
    np.testing.assert_allclose(d0, d1)
    with pytest.raises(ConfigurationError):
        RigidTransform(np.diag([1.0, 1.0, -1.0]))


def test_bad_files(tmp_path):
    bad = tmp_path / "x.csv"
    bad.write_text("Trajectories\n100\n")
    with pytest.raises(ConfigurationError, match="Objects"):
        read_vicon_csv(bad)
    with pytest.raises(ConfigurationError):
        read_recording(tmp_path / "missing.csv")
    with pytest.raises(ConfigurationError):
        read_recording(tmp_path / "x.c3d")
    with pytest.raises(ConfigurationError):
        find_recordings([tmp_path / "nothing"])
    with pytest.raises(ConfigurationError):
        GlitchParameters(a_spike=-1.0)
    with pytest.raises(InputError):
        from safe_traj.human.recordings import Recording

        Recording(np.zeros(3), np.zeros((3, 9, 3)), np.ones((3, 8), bool), 100.0, "x", detect_glitches(np.zeros((3, 9, 3)), 100.0))


@pytest.mark.skipif(not DATA.exists(), reason="../shared/data/hrc-mocap not present")
def test_real_recordings_are_read_and_their_defects_reported():
    files = find_recordings([DATA])
    assert len(files) == 31
    frames = {}
    missing_hammering = 0
    for f in files:
        rec = read_recording(f)
        frames[f.parent.name] = frames.get(f.parent.name, 0) + rec.n_frames
        if f.parent.name == "CollaborativeHammering":
            missing_hammering += rec.report.n_missing_frames
        # after glitch rejection no consecutive valid samples imply more than 10 m/s
        x = rec.clean_points()
        v = np.linalg.norm(np.diff(x, axis=0), axis=2) * rec.frame_rate
        assert np.nanmax(v) <= GlitchParameters().max_speed
    assert 10_000 <= frames["CollaborativeLifting"] <= 11_500
    assert 13_000 <= frames["HumanRobotHandover"] <= 14_500
    assert 11_500 <= frames["CollaborativeHammering"] <= 12_500
    assert 600 <= missing_hammering <= 1_100  # "about 800 of 12,000 frames"


def test_centimetre_steps_inconsistent_with_the_neighbours_are_flagged():
    """Steps of 43-49 mm (second differences below the 5 cm of a_spike at 100 Hz) of one point
    whose neighbours stay put are caught by the neighbour test, and were not caught without it."""
    rate = 100.0
    truth = smooth_motion(400, rate, seed=3)
    # (single-frame spikes of this size are already caught by the chord test): re-fits that stay
    # 40 frames, 6 frames (longer than a glitch run) and to the end
    cases = [("r_elbow", 100, 40, 0.043), ("hip", 180, 6, 0.045), ("r_shoulder", 260, 40, 0.049),
             ("head", 330, 300, 0.048)]
    raw = truth.copy()
    for name, f0, n, size in cases:
        raw[f0:f0 + n, IDX[name]] += size * np.array([0.6, 0.8, 0.0])
    old = detect_glitches(raw, rate, GlitchParameters(a_relative=0.0))
    new = detect_glitches(raw, rate)
    for name, f0, n, _ in cases:
        i = IDX[name]
        near = slice(f0 - 1, f0 + 2)
        assert not old.invalid[near, i].any(), name  # the second-difference threshold lets them through
        assert new.steps[near, i].any(), name
        if n < 300:  # an excursion that comes back: its return step is caught too
            assert new.steps[f0 + n - 1:f0 + n + 2, i].any(), name
    # nothing else is flagged
    expect = np.zeros_like(new.glitch)
    for name, f0, n, _ in cases:
        expect[f0 - 1:f0 + 2, IDX[name]] = True
        expect[f0 + n - 1:f0 + n + 2, IDX[name]] = True
    assert not (new.invalid & ~expect).any()
    assert not new.glitch.any()  # reported apart from the spikes and fast jumps
    ids = segment_ids(new)
    assert ids[328, IDX["head"]] != ids[335, IDX["head"]]  # tracking restarts after the head step at 330


def test_fast_rigid_arm_motion_is_not_a_step():
    """A whole arm swinging as a rigid chain (shoulder fixed, ω up to 14 rad/s, α up to 280 rad/s²,
    wrist at 7.7 m/s and 180 m/s² absolute) moves every point with its neighbours: not flagged."""
    rate = 100.0
    n = 300
    t = np.arange(n) / rate
    pts = np.repeat(nominal_points()[None], n, axis=0)
    S = pts[0, IDX["r_shoulder"]]
    L_u, L_f = 0.3, 0.27
    phi = 0.7 * np.sin(20.0 * t)  # ω = 14 rad/s, α = 280 rad/s²
    bend = 0.3 + 0.2 * np.sin(12.0 * t)
    e = S + L_u * np.stack([np.sin(phi), np.zeros(n), -np.cos(phi)], axis=1)
    w = e + L_f * np.stack([np.sin(phi + bend), np.zeros(n), -np.cos(phi + bend)], axis=1)
    pts[:, IDX["r_elbow"]] = e
    pts[:, IDX["r_wrist"]] = w
    acc = np.linalg.norm(np.diff(w, 2, axis=0), axis=1) * rate**2
    assert acc.max() > 150.0  # genuinely fast
    rep = detect_glitches(pts, rate)
    assert not rep.invalid.any() and not rep.discontinuities


@pytest.mark.skipif(not DATA.exists(), reason="../shared/data/hrc-mocap not present")
def test_real_wrist_motion_is_not_flagged_by_the_neighbour_test():
    """On real recordings the neighbour test adds no wrist sample (the fastest real motion) and
    leaves no second difference above its threshold."""
    for f in find_recordings([DATA / "CollaborativeHammering"])[:4]:
        old = read_recording(f, GlitchParameters(a_relative=0.0)).report
        rec = read_recording(f)
        for p in ("r_wrist", "l_wrist"):
            assert rec.report.invalid[:, IDX[p]].sum() == old.invalid[:, IDX[p]].sum()
        x = rec.clean_points()
        sd = np.linalg.norm(x[2:] - 2 * x[1:-1] + x[:-2], axis=2)
        assert np.nanmax(sd) * rec.frame_rate**2 <= GlitchParameters().a_spike


def _clip(tmp_path, scale_cm_to_file: float = 1.0, n: int = 30):
    t = np.arange(n) / 120.0
    root = np.stack([100 * t, 20 * np.sin(3 * t), np.full(n, 93.0)], axis=1)
    f = tmp_path / "clip.bvh"
    write_bvh(f, root, 30.0 * t, 120.0)
    if scale_cm_to_file != 1.0:  # rewrite every number of OFFSETs and positions in another unit
        out = []
        for ln in f.read_text().splitlines():
            parts = ln.split()
            if parts and parts[0] == "OFFSET":
                ln = ln[:ln.index("OFFSET")] + "OFFSET " + " ".join(f"{float(v) * scale_cm_to_file:.6f}" for v in parts[1:])
            elif parts and all(c in "0123456789.-e " for c in ln) and len(parts) > 6:
                vals = [float(v) for v in parts]
                vals[:3] = [v * scale_cm_to_file for v in vals[:3]]
                ln = " ".join(f"{v:.6f}" for v in vals)
            out.append(ln)
        f.write_text("\n".join(out) + "\n")
    return f


@pytest.mark.parametrize("unit,factor", [("m", 0.01), ("cm", 1.0), ("mm", 10.0), ("inch", 1 / 2.54)])
def test_bvh_unit_is_read_from_the_skeleton(tmp_path, unit, factor):
    ref = read_bvh(_clip(tmp_path))
    rec = read_bvh(_clip(tmp_path, factor))
    assert f"unit {unit}" in rec.source
    np.testing.assert_allclose(rec.points, ref.points, atol=1e-5)


def test_bvh_scale_option_and_millimetre_people_refused(tmp_path, capsys):
    from safe_traj.cli import main

    f = _clip(tmp_path, 0.01)  # a file in metres
    with pytest.raises(ConfigurationError, match="not a person"):
        read_bvh(f, unit_scale=0.01)  # read as centimetres: a 2.7 mm forearm
    rec = read_recording(f, bvh_scale=1.0)
    assert "given" in rec.source
    out = tmp_path / "out"
    assert main(["conformance", str(f), "--models", "vel", "--out", str(out), "--quiet", "--no-plot",
                 "--bvh-scale", "0.01"]) == 2
    err = capsys.readouterr().err
    assert "not a person" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("cut", ["mid-line", "lines", "header", "garbage"])
def test_truncated_or_corrupt_bvh_is_a_one_line_error(tmp_path, capsys, cut):
    from safe_traj.cli import main

    f = _clip(tmp_path)
    text = f.read_text()
    if cut == "mid-line":
        text = text[: len(text) - 40]
    elif cut == "lines":
        text = "\n".join(text.splitlines()[:-7]) + "\n"
    elif cut == "header":
        text = text[: text.index("MOTION") - 30]
    else:
        text = text.replace("MOTION", "MOTION\n\x00\x01garbage")
    f.write_text(text)
    with pytest.raises(ConfigurationError, match="BVH"):
        read_bvh(f)
    for cmd in (["conformance", str(f), "--models", "vel", "--out", str(tmp_path / "o"), "--quiet", "--no-plot"],
                ["fit", str(f), "--out", str(tmp_path / "p.toml")]):
        assert main(cmd) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "BVH" in err[0], err
