"""Campaign runs as Ray tasks (``safe-traj campaign CONFIG --backend ray [--address ADDRESS]``).

Ray is an optional extra (``pip install "safe-traj[ray]"``); it is imported only here, only when the
Ray backend is asked for. Without ``address`` a local Ray instance of ``num_cpus`` CPUs is started
(and shut down at the end); with one the driver joins that cluster (``"auto"`` on a cluster node, or
``"ray://HEAD:10001"`` through Ray Client). Every node must be able to import ``safe_traj`` (the same
version installed on every node, e.g. in the cluster's image). Each task needs one CPU; its result
(a metrics record, plus a run's files as bytes when the campaign keeps them) comes back to the
driver, so workers need no shared disk. A task whose worker dies is retried ``max_retries`` times,
then reported as a failed run.
"""

from __future__ import annotations

from typing import Any, Callable, Iterator, Sequence

from safe_traj.errors import ConfigurationError

INSTALL_HINT = "--backend ray needs Ray: pip install \"safe-traj[ray]\" (or pip install \"ray>=2.9\")"


def require_ray() -> Any:
    """The ``ray`` module, or a one-line :class:`ConfigurationError` telling how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ConfigurationError(INSTALL_HINT) from exc
    return ray


def iter_ray(fn: Callable[[Any], Any], tasks: Sequence[Any], num_cpus: int, address: str | None = None,
             max_retries: int = 3) -> Iterator[tuple[int, Any, str]]:
    """Submit ``fn(task)`` for every task as a Ray task; yield ``(index, result, "")`` as each
    finishes, or ``(index, None, message)`` when it failed for a system reason (worker or node died,
    object lost) after ``max_retries`` retries. An exception raised by ``fn`` itself propagates."""
    ray = require_ray()
    started = False
    if not ray.is_initialized():
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = f"the Ray cluster at {address!r}" if address else "a local Ray instance"
            raise ConfigurationError(f"cannot start or join {where}: {exc}") from exc
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(fn)
        refs = {remote.remote(t): i for i, t in enumerate(tasks)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=min(len(pending), 16), timeout=1.0)
            for ref in ready:
                try:
                    res = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:  # the task's own exception (a bug): propagate
                    raise exc.as_instanceof_cause() from None
                except ray.exceptions.RayError as exc:  # worker/node died after the retries: a failed run
                    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                    yield refs[ref], None, f"ray task failed after {max_retries} retries: {type(exc).__name__}: {msg}"
                    continue
                yield refs[ref], res, ""
    finally:
        if started:
            ray.shutdown()
