"""``gridhvac helics run``: a broker and the two federates as processes, watched to the end.

:func:`run_federation` starts ``helics_broker`` from the ``helics`` wheel on 127.0.0.1 (a free
TCP port), then the feeder and homes federates (:mod:`~gridhvac_env.cosim.federates`) as
``python -m`` child processes. It watches them every :data:`POLL_S` s:

- a process that exits with an error, or is killed, ends the run at once: the others are
  killed and :class:`FederateFailed` names it (its exit status or signal and the last line it
  wrote on stderr);
- a federate that sends no heartbeat (one per exchange) for ``stall_timeout_s`` s (or none
  within ``startup_timeout_s`` s of its start) is "not answering": the same, naming it.

So a dead federate ends the run within ``POLL_S`` plus the time to kill the others (well
under a second), a stuck one within ``stall_timeout_s``; the caller writes nothing on either.
While it runs, ``WORK_DIR/.logs/exchanges`` holds the homes federate's exchange count (rewritten
about once a second) and ``.logs/NAME.stderr`` each process's stderr.
The children die with this process (Linux: ``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from gridhvac_env.cosim.messages import FEDERATES

POLL_S = 0.05
"""How often the processes are checked (s)."""
DEFAULT_STALL_TIMEOUT_S = 60.0
"""A federate silent this long (s) between two exchanges is declared not answering."""
DEFAULT_STARTUP_TIMEOUT_S = 300.0
"""A federate whose first exchange takes longer (s, from its start) is declared not answering."""
EXIT_GRACE_S = 30.0
"""How long the broker and the feeder may take to leave after the homes federate finished (s)."""


class FederateFailed(RuntimeError):
    """A federate (or the broker) died or stopped answering; the message names it."""


def broker_executable() -> Path:
    """The ``helics_broker`` binary of the installed ``helics`` wheel."""
    from gridhvac_env.extras import require

    require("helics", "gridhvac helics run")
    from helics._build import PYHELICS_INSTALL   # the wheel's install prefix (bin/, lib/)

    exe = Path(PYHELICS_INSTALL) / "bin" / "helics_broker"
    if not exe.is_file():
        raise FileNotFoundError(f"the helics wheel has no broker at {exe}")
    return exe


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    try:
        ctypes.CDLL("libc.so.6").prctl(1, signal.SIGKILL)    # PR_SET_PDEATHSIG
    except OSError:
        pass


class _Child:
    """One child process, its stderr file and its heartbeat."""

    def __init__(self, name: str, argv: list[str], log_dir: Path, heartbeat: bool) -> None:
        self.name = name
        self.stderr_path = log_dir / f"{name}.stderr"
        self._stderr = self.stderr_path.open("wb")
        self.last_beat = time.monotonic()
        self.beats = 0
        preexec = _die_with_parent if sys.platform.startswith("linux") else None
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE if heartbeat else subprocess.DEVNULL,
                                     stderr=self._stderr, stdin=subprocess.DEVNULL, preexec_fn=preexec)
        if heartbeat:
            threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            if line.startswith(b"tick "):
                self.beats += 1
                self.last_beat = time.monotonic()

    def failure(self) -> str:
        """How it ended, with the last line of its stderr."""
        rc = self.proc.returncode
        how = f"was killed by signal {-rc}" if rc < 0 else f"exited with status {rc}"
        last = ""
        try:
            lines = [x for x in self.stderr_path.read_text(errors="replace").splitlines() if x.strip()]
            last = f": {lines[-1].strip()}" if lines else ""
        except OSError:
            pass
        return f"{how}{last}"

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self._stderr.close()


def run_federation(config: Mapping[str, Any], work_dir: Path, *,
                   stall_timeout_s: float = DEFAULT_STALL_TIMEOUT_S,
                   startup_timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S,
                   homes_argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the episode of `config` (``env_id``, ``make_kwargs``, ``agent``, ``seed``) as a
    federation; the homes federate writes its outputs into `work_dir`. Returns
    ``{"wall_s", "broker_port", "exchanges"}``; :class:`FederateFailed` on a fault.

    `homes_argv`: another program in the homes federate's place (an external building
    simulator, docs/helics.md), started as ``homes_argv + [config JSON]``; it must print
    ``tick <j>`` per exchange and end the run with ``stop``."""
    exe = broker_executable()
    port = free_port()
    t0 = time.perf_counter()
    logs = work_dir / ".logs"
    logs.mkdir()
    base = {**config, "broker_port": port, "out": str(work_dir)}
    children: list[_Child] = []
    try:
        children.append(_Child("broker", [str(exe), "--coretype=tcp", "-f", str(len(FEDERATES)),
                                          "--local_interface=127.0.0.1", f"--port={port}",
                                          "--loglevel=error"], logs, heartbeat=False))
        for name in FEDERATES:
            argv = [sys.executable, "-m", "gridhvac_env.cosim.federates", name]
            if name == "homes" and homes_argv is not None:
                argv = list(homes_argv)
            children.append(_Child(name, [*argv, json.dumps(base)], logs, heartbeat=True))
        _watch(children, stall_timeout_s, startup_timeout_s)
    finally:
        for c in children:
            c.kill()
    shutil.rmtree(logs)
    homes = next(c for c in children if c.name == "homes")
    return {"wall_s": time.perf_counter() - t0, "broker_port": port, "exchanges": homes.beats}


def _watch(children: list[_Child], stall_timeout_s: float, startup_timeout_s: float) -> None:
    """Until every child exited 0 (FederateFailed on the first fault, see module docstring)."""
    done_at: float | None = None
    homes = next(c for c in children if c.name == "homes")
    progress, shown, shown_at = homes.stderr_path.parent / "exchanges", -1, 0.0
    while True:
        now = time.monotonic()
        if homes.beats != shown and now - shown_at >= 1.0:
            shown, shown_at = homes.beats, now
            progress.write_text(f"{shown}\n")
        for c in children:
            rc = c.proc.poll()
            if rc is not None and rc != 0:
                what = "the HELICS broker" if c.name == "broker" else f"helics federate '{c.name}'"
                raise FederateFailed(f"{what} {c.failure()} (after {c.beats} exchanges); the run "
                                     "was stopped and nothing was written")
            limit = stall_timeout_s if c.beats else startup_timeout_s
            if rc is None and c.name != "broker" and now - c.last_beat > limit:
                what = "no exchange for" if c.beats else "no first exchange within"
                raise FederateFailed(f"helics federate '{c.name}' stopped answering: {what} {limit:g} s "
                                     f"(after {c.beats} exchanges); the run was stopped and nothing "
                                     "was written")
        codes = {c.name: c.proc.returncode for c in children}
        if codes["homes"] == 0:
            if all(v == 0 for v in codes.values()):
                return
            done_at = now if done_at is None else done_at
            if now - done_at > EXIT_GRACE_S:
                late = [n for n, v in codes.items() if v is None]
                raise FederateFailed(f"{', '.join(late)} did not leave within {EXIT_GRACE_S:g} s of the "
                                     "homes federate's end; nothing was written")
        time.sleep(POLL_S)


def child_pids_of(name: str, parent: int | None = None) -> list[int]:
    """Pids of this run's federate `name` (Linux /proc; for tests and diagnostics)."""
    parent = os.getpid() if parent is None else parent
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == parent and b"gridhvac_env.cosim.federates" in cmd and name.encode() in cmd:
            out.append(int(d.name))
    return out


def compare_metrics(a: Any, b: Any, rtol: float = 1e-9, path: str = "") -> tuple[bool, float, list[str]]:
    """(equal, max |a - b| over the floats, the differing keys) of two metrics trees: integers,
    strings, booleans and None exactly, floats within `rtol` relative (NaN equals NaN)."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        if set(a) != set(b):
            return False, 0.0, [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        out = [compare_metrics(a[k], b[k], rtol, f"{path}/{k}") for k in sorted(a)]
    elif isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return False, 0.0, [f"{path}: lengths {len(a)} != {len(b)}"]
        out = [compare_metrics(x, y, rtol, f"{path}[{i}]") for i, (x, y) in enumerate(zip(a, b))]
    elif isinstance(a, float) or isinstance(b, float):
        if not (isinstance(a, float) and isinstance(b, float)):     # an int is not a float
            return False, 0.0, [path]
        fa, fb = float(a), float(b)
        if fa != fa and fb != fb:
            return True, 0.0, []
        diff = abs(fa - fb)
        ok = diff <= rtol * max(abs(fa), abs(fb)) or fa == fb
        return ok, diff if diff == diff else float("inf"), [] if ok else [path]
    else:
        ok = type(a) is type(b) and a == b
        return ok, 0.0, [] if ok else [path]
    return (all(o[0] for o in out), max((o[1] for o in out), default=0.0), [p for o in out for p in o[2]])
