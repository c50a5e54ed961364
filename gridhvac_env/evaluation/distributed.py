"""Cells on a Ray cluster, and the JSON-lines event log of a run of cells.

:func:`run_jobs_on_ray` is the Ray side of :func:`gridhvac_env.evaluation.run_cells`: every
job (agent spec × cell) becomes one Ray task of one CPU running the same pure cell function as
a serial run, in its own worker process (so each has its own OpenDSS context), and its result
is put back at the job's position. At most as many jobs are in flight as the cluster has CPUs
when the run starts, so a ``cell_started`` event means a worker slot took the job. A job whose
task raised, or whose worker died, is submitted again up to ``runner.retries`` times; the run
goes on with the other jobs, and the jobs that failed every attempt are returned by name. A
job still running ``runner.cell_timeout_s`` after its submission is cancelled (the worker is
killed) and counts as a failed attempt. Joining a ``host:port`` cluster first checks over TCP
that something answers there (:func:`probe_endpoint`), so a wrong address fails at once.

Ray is an optional extra (``pip install 'gridhvac-env[ray]'``); this module imports it only
inside :func:`run_jobs_on_ray`. Worker processes of a local cluster start in the driver's
folder, and the driver's ``sys.path`` entries are added to theirs, so a ``module:Class`` agent
that imports in the driver imports in the workers; on a real cluster the agent's module must
be importable on every node. docs/scale.md.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import socket
import sys
import tempfile
import time
import traceback
import uuid
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any


class EventLog:
    """Appends one JSON object per line to `path` (flushed at once, for a dashboard to tail);
    does nothing when `path` is None. Every event has ``event``, ``time`` (UTC, ISO 8601) and
    ``run`` (an id shared by the events of one run); see docs/scale.md for the event kinds."""

    def __init__(self, path: str | os.PathLike | None) -> None:
        self.path = None if path is None else Path(path)
        self.run_id = uuid.uuid4().hex[:12]
        self.final_failures = 0
        """``cell_failed`` events with ``final`` written so far (counted without a path too)."""
        self._fh = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = self.path.open("a", encoding="utf-8")

    def write(self, event: str, **fields: Any) -> None:
        if event == "cell_failed" and fields.get("final"):
            self.final_failures += 1
        if self._fh is None:
            return
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")
        record = {"event": event, "time": now.replace("+00:00", "Z"), "run": self.run_id, **fields}
        self._fh.write(json.dumps(record, default=str) + "\n")
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


CONNECT_PROBE_S: float = 5.0
"""How long :func:`connect` waits for a TCP answer from a ``host:port`` address before ray.init."""


def cluster_endpoint(address: str) -> tuple[str, int] | None:
    """(host, port) of a ``host:port`` or ``ray://host:port`` address; None for ``"auto"``,
    ``"local"`` or anything without a numeric port (left to ray.init)."""
    rest = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def probe_endpoint(address: str, timeout_s: float = CONNECT_PROBE_S) -> None:
    """ValueError at once unless something accepts a TCP connection at `address`'s host and
    port (:func:`cluster_endpoint`): ray.init retries a closed port for many minutes."""
    endpoint = cluster_endpoint(address)
    if endpoint is None:
        return
    try:
        with socket.create_connection(endpoint, timeout=timeout_s):
            pass
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ValueError(f"could not connect to the Ray cluster at {address!r}: nothing answers at "
                         f"{endpoint[0]}:{endpoint[1]} ({why}); is the cluster running "
                         f"(ray start --head) and is that its address?") from None


@contextlib.contextmanager
def _stderr_captured() -> Iterator[None]:
    """File descriptor 2 goes to a temporary file inside (Ray's C++ core logs there, not to
    Python's sys.stderr); the captured text is written back to stderr if the block succeeds
    and dropped if it raises (the caller's one-line error says what failed)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        ok = False
        try:
            yield
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                tmp.seek(0)
                text = tmp.read()
                if text:
                    sys.stderr.write(text.decode(errors="replace"))


def connect(address: str, num_cpus: int | None = None) -> bool:
    """Connect this process to Ray: ``"local"`` starts a cluster on this machine with
    `num_cpus` CPUs (None: every core), any other `address` joins a running cluster (a
    ``host:port`` that does not answer is refused within :data:`CONNECT_PROBE_S`; Ray's own
    log lines of a failed connection are dropped). An existing connection is reused. True if
    this call connected (the caller shuts it down). ValueError naming the address otherwise."""
    import logging

    import ray

    if ray.is_initialized():
        return False
    quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
    if address == "local":
        ray.init(num_cpus=num_cpus, include_dashboard=False, **quiet)
        return True
    probe_endpoint(address)
    try:
        with _stderr_captured():
            ray.init(address=address, **quiet)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ValueError(f"could not connect to the Ray cluster at {address!r}: {first}") from exc
    return True


def _run_job(fn: Callable[..., Any], agent: str, cell: Any, options: tuple, sys_path: Sequence[str]) -> dict:
    """The Ray task: one job in a worker. Returns ``ok`` with the result, or the error as text
    (an agent's exception need not be picklable)."""
    for entry in sys_path:
        if entry not in sys.path:
            sys.path.append(entry)
    where = {"node": socket.gethostname(), "pid": os.getpid()}
    t0 = time.perf_counter()
    try:
        result = fn(agent, cell, **dict(options))
    except Exception as exc:  # noqa: BLE001 - reported by name by the driver
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(),
                "wall_s": round(time.perf_counter() - t0, 3), **where}
    return {"ok": True, "result": result, "wall_s": round(time.perf_counter() - t0, 3), **where}


def run_jobs_on_ray(fn: Callable[..., Any], jobs: Sequence[Any], runner: Any, log: EventLog, bar: Any,
                    on_result: Callable[[int, Any, Any], None] | None = None) -> tuple[list[Any], list[dict]]:
    """Run `jobs` (:class:`gridhvac_env.evaluation.Job`) as Ray tasks (module docstring); a task
    still running ``runner.cell_timeout_s`` after its submission is cancelled (its worker killed)
    and counts as a failed attempt.

    Returns (results in job order, None where a job failed; the failed jobs' identities with
    ``attempts``, ``error`` and ``traceback``, in job order)."""
    import ray

    from gridhvac_env.evaluation import cell_timeout_text

    started_here = connect(runner.ray, runner.ray_cpus)
    n = len(jobs)
    results: list[Any] = [None] * n
    attempts = [0] * n
    failures: dict[int, dict] = {}
    pending: dict[Any, int] = {}
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_run_job)
        capacity = max(1, int(ray.cluster_resources().get("CPU", 1)))
        sys_path = [os.getcwd()] + [p for p in sys.path if p and os.path.isdir(p)]
        limit_s = runner.cell_timeout_s
        deadline: dict[Any, float] = {}
        queue = deque(range(n))

        def finish(i: int, out: dict) -> None:
            """Record job `i`'s outcome `out`; a failure is queued again or becomes final."""
            job = jobs[i]
            where = {k: out[k] for k in ("node", "pid") if k in out}
            if out["ok"]:
                results[i] = out["result"]
                log.write("cell_finished", index=i, attempt=attempts[i], wall_s=out["wall_s"], **where,
                          **job.identity())
                if on_result is not None:
                    on_result(i, job, results[i])
                bar.set_postfix_str(f"{job.agent} {job.cell.env_id} {job.cell.label}", refresh=False)
                bar.update(1)
                return
            final = attempts[i] > runner.retries
            log.write("cell_failed", index=i, attempt=attempts[i], final=final, error=out["error"],
                      wall_s=out["wall_s"], **where, **job.identity(),
                      **({"traceback": out["traceback"]} if final else {}))
            if final:
                failures[i] = {**job.identity(), "attempts": attempts[i], "error": out["error"],
                               "traceback": out["traceback"]}
                bar.update(1)
            else:
                queue.appendleft(i)

        while queue or pending:
            while queue and len(pending) < capacity:
                i = queue.popleft()
                attempts[i] += 1
                log.write("cell_started", index=i, attempt=attempts[i], **jobs[i].identity())
                job = jobs[i]
                ref = task.remote(fn, job.agent, job.cell, job.options, sys_path)
                pending[ref] = i
                if limit_s is not None:
                    deadline[ref] = time.monotonic() + limit_s
            wait_s = None if limit_s is None else max(0.0, min(deadline[r] for r in pending) - time.monotonic())
            done, _ = ray.wait(list(pending), num_returns=1, timeout=wait_s)
            for ref in done:
                i = pending.pop(ref)
                deadline.pop(ref, None)
                try:
                    out = ray.get(ref)
                except ray.exceptions.RayError as exc:   # the worker died, the node was lost, ...
                    text = str(exc).strip().splitlines()
                    out = {"ok": False, "error": f"{type(exc).__name__}: {text[0] if text else ''}",
                           "traceback": str(exc), "wall_s": None}
                finish(i, out)
            if limit_s is not None and not done:
                now = time.monotonic()
                for ref in [r for r in pending if deadline[r] <= now]:
                    ray.cancel(ref, force=True)          # kills the worker; Ray starts another
                    i = pending.pop(ref)
                    deadline.pop(ref)
                    text = f"CellTimeoutError: {cell_timeout_text(limit_s)}"
                    finish(i, {"ok": False, "error": text, "traceback": text, "wall_s": round(limit_s, 3)})
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()
    return results, [failures[i] for i in sorted(failures)]
