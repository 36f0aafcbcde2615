"""The closed loop: scenario, ground-truth motion, simulated sensors, agents, the 4 ms loop, metrics.

Layers inside (each imports only those before it): :mod:`.path` (the task path) and
:mod:`.scenario` (the validated TOML configuration) -> :mod:`.motion` (ground-truth motion
sources) -> :mod:`.sensors` (simulated depth sensors) -> :mod:`.metrics` (ground-truth safety,
independent row checks) -> :mod:`.loop` (:func:`~safe_traj.sim.loop.run_simulation`).
"""
