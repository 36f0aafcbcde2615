"""Where a campaign's runs execute (a local process pool or Ray) and how an interrupted one resumes.

Every campaign run is a pure function of a JSON-serialisable task (a frozen dataclass), so the same
task list runs unchanged in-process, on a ``concurrent.futures`` pool or as Ray tasks
(:mod:`safe_traj.analysis.ray_backend`, imported only when ``backend="ray"``).

:func:`iter_results` yields ``(index, result, error)`` as each task finishes, in any order. A task
whose worker process died (the pool broke; on Ray after ``max_retries`` retries) yields
``result=None`` and a one-line ``error``: the campaign reports it as a failed run, never drops it.
An exception raised inside a task (a bug) still propagates, as in a plain call.

Resume: a campaign appends each finished record, tagged with :func:`task_key` (a digest of the whole
task: scenario text, overrides, seed), to ``OUT/episodes.partial.jsonl`` as it arrives;
:func:`read_log` reads it back, so a re-run with the same ``--out`` skips every task already finished
without an error. A changed scenario or seed changes the key, so a stale record is never reused.
"""

from __future__ import annotations

import hashlib
import json
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from safe_traj.errors import ConfigurationError

#: names of the execution backends (``--backend``)
BACKENDS = ("local", "ray")
#: name of the log of finished records (one JSON object per line) kept while a campaign runs
PARTIAL_LOG = "episodes.partial.jsonl"


def task_key(task: Any) -> str:
    """Digest of every field of a task dataclass: equal tasks give equal keys on any machine."""
    blob = json.dumps(asdict(task), sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:24]


def read_log(path: Path) -> dict[str, dict[str, Any]]:
    """Finished records by key from a partial log (``{"key": ..., "record": ...}`` per line).

    Records with an error are left out (they are re-run); a truncated last line (a campaign killed
    while writing) is ignored."""
    done: dict[str, dict[str, Any]] = {}
    if not path.is_file():
        return done
    for line in path.read_text().splitlines():
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            continue
        if not isinstance(entry, dict) or not isinstance(entry.get("record"), dict) or "key" not in entry:
            continue
        if entry["record"].get("error"):
            done.pop(entry["key"], None)
        else:
            done[entry["key"]] = entry["record"]
    return done


def check_backend(backend: str, address: str | None = None) -> None:
    """One-line error for an unknown backend, an address without Ray, or Ray not installed."""
    if backend not in BACKENDS:
        raise ConfigurationError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if address is not None and backend != "ray":
        raise ConfigurationError(f"--address {address!r} applies to --backend ray only")
    if backend == "ray":
        from safe_traj.analysis.ray_backend import require_ray

        require_ray()


def iter_results(fn: Callable[[Any], Any], tasks: Sequence[Any], workers: int, backend: str = "local",
                 address: str | None = None, max_retries: int = 3) -> Iterator[tuple[int, Any, str]]:
    """Run ``fn(task)`` for every task; yield ``(index, result, "")`` as each finishes, or
    ``(index, None, message)`` when its worker died (after ``max_retries`` retries on Ray).

    ``local``: in this process when ``workers <= 1``, else a process pool of ``workers``. ``ray``: a
    local Ray instance of ``workers`` CPUs, or the cluster at ``address`` (``"auto"``, ``"ray://host:10001"``)."""
    check_backend(backend, address)
    if not tasks:
        return
    if backend == "ray":
        from safe_traj.analysis.ray_backend import iter_ray

        yield from iter_ray(fn, tasks, workers, address, max_retries)
        return
    if workers <= 1:
        for i, t in enumerate(tasks):
            yield i, fn(t), ""
        return
    with ProcessPoolExecutor(max_workers=workers) as ex:
        futs = {ex.submit(fn, t): i for i, t in enumerate(tasks)}
        for f in as_completed(futs):
            try:
                res = f.result()
            except BrokenProcessPool as exc:  # a worker died: every unfinished run is reported, none lost
                yield futs[f], None, f"worker process died: {exc}"
                continue
            yield futs[f], res, ""
