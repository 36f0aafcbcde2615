"""TimedOccupancy.packed(): the occupancy's arrays, packed once and shared by its aged copies; the
compiled controller's result is the same whether it gets the occupancy or the volume objects."""

from __future__ import annotations

import numpy as np
import pytest

from safe_traj.geometry.occupancy import PackedVolumes, TimedOccupancy
from safe_traj.geometry.volume import SweptVolume


def _vols():
    return [SweptVolume(np.array([0.6, 0.1, 0.5]), 0.1, group="h0/head"),
            SweptVolume(np.array([[0.7, -0.2, 0.3], [0.8, -0.2, 0.6]]), 0.12),
            SweptVolume(np.array([[0.9, 0.3, 0.2], [1.0, 0.3, 0.2], [0.95, 0.4, 0.5]]), 0.05, group="h0/thorax"),
            SweptVolume(np.array([0.65, 0.12, 0.5]), 0.11, group="h0/head")]


def test_packed_matches_the_volumes_and_is_shared_by_aged_copies():
    vols = _vols()
    occ = TimedOccupancy(vols, np.array([0.0, 0.1, 0.2, 0.4]), [vols[:2], vols, vols[1:]])
    pk = occ.packed()
    assert pk.counts.tolist() == [1, 2, 3, 1]
    assert pk.groups.tolist() == [0, -1, 1, 0]  # first-appearance order, -1 mandatory
    np.testing.assert_array_equal(pk.vertices, np.concatenate([v.vertices for v in vols]))
    np.testing.assert_array_equal(pk.radii, [v.radius for v in vols])
    assert not pk.vertices.flags.writeable
    aged = occ.aged(0.15)
    assert aged.packed() is pk and aged.volumes is occ.volumes
    np.testing.assert_allclose(aged.edges, [0.0, 0.05, 0.25])
    assert len(aged.slices) == 2 and aged.slices[0] is occ.slices[1]
    assert occ.aged(0.5) is None
    empty = PackedVolumes.from_volumes([])
    assert empty.vertices.shape == (0, 3) and empty.counts.size == 0


def test_compiled_controller_same_command_from_occupancy_and_volumes():
    from safe_traj.errors import ConfigurationError
    from safe_traj.robot.controller.compiled import CompiledController, load_core
    from safe_traj.robot.controller.reference import TaskReference
    from safe_traj.robot.model import RobotModel

    try:
        load_core()
    except ConfigurationError as exc:  # the extension not built: nothing to compare
        pytest.skip(str(exc))
    model = RobotModel.irb140()
    q = np.array([-0.6, 0.3, 0.0, 0.0, 1.2, 0.0])
    v = np.array([0.3, -0.2, 0.1, 0.0, 0.2, 0.1])
    d = model.create_data()
    model.forward(d, q, v)
    ref = TaskReference(d.tcp_position + np.array([0.05, 0.0, 0.0]), np.array([0.2, 0.0, 0.0]), d.tcp_rotation,
                        np.zeros(3))
    vols = _vols()
    a, b = CompiledController(model), CompiledController(model)
    occ = TimedOccupancy.single(vols, 1.0)
    for _ in range(3):
        ra = a.step(q, v, occ, ref)
        rb = b.step(q, v, list(vols), ref)
        assert ra.diagnostics.status == rb.diagnostics.status
        np.testing.assert_array_equal(ra.qdot_next, rb.qdot_next)
        q, v = ra.q_next, ra.qdot_next
