"""Benchmarks run by ``safe-traj bench TARGET --json FILE`` (commands, not tests).

Targets (registered in :data:`safe_traj.cli.BENCH_TARGETS`): ``tick`` (the controller tick),
``occupancy`` (each predictor per frame), ``fusion`` (the Kalman fusion update) and ``cycle``
(the whole closed-loop cycle of the default scenario, estimate + occupancy + controller, with
truth and fusion sensing) and ``run`` (the simulator's own speed: ``safe-traj run``'s loop and
its per-tick stage costs, truth checks and bookkeeping included). Times are thread CPU (``time.thread_time``) beside wall time.
"""


def select_backends(spec: str) -> tuple[list[str], list[str], str]:
    """``--backends a,b`` of ``bench occupancy`` / ``bench fusion``: the backends to time (the
    default one first if not asked for), the asked-for ones that are not built (reported in the
    JSON as ``unavailable_backends``) and the default backend (the top-level keys report it). An unknown name is a ConfigurationError naming it."""
    from safe_traj.errors import ConfigurationError
    from safe_traj.human.occupancy.base import BACKENDS
    from safe_traj.human.occupancy.cartesian import default_backend

    backends = [b.strip() for b in spec.split(",") if b.strip()]
    for b in backends:
        if b not in BACKENDS:
            raise ConfigurationError(f"--backends: unknown backend {b!r} (compiled, reference)")
    default = default_backend()
    missing = [] if default == "compiled" else [b for b in backends if b == "compiled"]
    backends = [b for b in backends if b not in missing]  # unbuilt extension: time what exists
    if default not in backends:
        backends.insert(0, default)
    return backends, missing, default
