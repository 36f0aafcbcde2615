"""The closed loop: scenario, ground-truth motion, simulated sensors, the 4 ms loop, metrics.

Layers inside (each imports only those before it):

- :mod:`.path` (the task path), :mod:`.scenario` (the validated TOML configuration),
  :mod:`.records` (:class:`~.records.TickRecord`, one row of ``ticks.csv``);
- :mod:`.motion` (ground-truth motion sources, one file each, behind ``MotionSource``);
- :mod:`.sensors` (simulated depth sensors), :mod:`.agents` (the people in the cell);
- :mod:`.metrics` (ground-truth safety, independent row checks, summaries), :mod:`.task`
  (pick/place bookkeeping);
- the stages :mod:`.sensing`, :mod:`.occupancy`, :mod:`.controllers` and the files :mod:`.output`;
- :mod:`.loop`: :func:`~safe_traj.sim.loop.run_simulation`, one object per stage per tick.
"""
