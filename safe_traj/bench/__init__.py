"""Benchmarks run by ``safe-traj bench TARGET --json FILE`` (commands, not tests).

Targets (registered in :data:`safe_traj.cli.BENCH_TARGETS`): ``tick`` (the controller tick),
``occupancy`` (each predictor per frame), ``fusion`` (the Kalman fusion update) and ``cycle``
(the whole closed-loop cycle of the default scenario, estimate + occupancy + controller, with
truth and fusion sensing). Times are thread CPU (``time.thread_time``) beside wall time.
"""
