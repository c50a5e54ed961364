"""Output folders and files written atomically, one run at a time (simulate, compare, evaluate).

:class:`OutputClaim` is the one way a command writes its results to ``path``:

1. ``claim()`` takes a lock file beside the target, ``<parent>/.<name>.lock``, holding the pid
   (``O_CREAT | O_EXCL``). A lock whose process is alive is refused (ValueError: "another run
   ... holds it"); a lock left by a dead process (a killed run) is taken over. Then an existing
   target is refused unless ``overwrite``. Call it before any long work, so a bad ``--out``
   fails at once.
2. Everything is written into a temporary sibling, ``<parent>/.<name>.tmp-<pid>-<random>``
   (a folder, or a file for ``kind="file"``).
3. ``commit()`` renames it into place (``os.replace``): a reader sees the old result or the
   new one, never a mix. Replacing a folder takes two renames (old aside, new in); in between,
   for a moment, there is no folder at all, never a half-written one.
4. On an error the temporary sibling is removed; a killed run leaves it behind (hidden; the
   next claim of the same target removes those of dead processes) and never touches the target.

An existing *empty* folder counts as free (``mkdir out`` then ``--out out`` works).

A full disk or quota (``OSError`` ENOSPC / EDQUOT) anywhere in these steps, or in the body of
the ``with`` block, removes the temporary sibling and the lock and is raised as
:class:`OutputSpaceError`, a ``ValueError`` the CLI reports in one line (exit 2).

Use it as a context manager: ``with OutputClaim(out, overwrite=...) as tmp: write into tmp``.
"""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

KINDS: tuple[str, ...] = ("dir", "file")

NO_SPACE_ERRNOS: frozenset[int] = frozenset(
    e for e in (errno.ENOSPC, getattr(errno, "EDQUOT", None)) if e is not None)
"""errno values of a full disk or an exhausted quota."""


class OutputSpaceError(ValueError):
    """The disk (or quota) of an output filled up; nothing was written (see module docstring)."""


def is_no_space(exc: BaseException) -> bool:
    """Whether `exc` is an OSError of a full disk or an exhausted quota."""
    return isinstance(exc, OSError) and exc.errno in NO_SPACE_ERRNOS


def no_space_error(exc: OSError, target: Path) -> OutputSpaceError:
    """The one-line user error for `exc` (a full disk) while writing `target`."""
    where = f" ({exc.filename})" if exc.filename else ""
    return OutputSpaceError(f"no space left writing {target}{where}: {exc.strerror or exc}; "
                            "nothing was written: free some space or choose another --out")


def to_jsonable(obj: Any) -> Any:
    """Numpy scalars/arrays (recursively) as plain JSON types; NaN and inf become None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def json_text(obj: Any, indent: int | None = 2) -> str:
    """`obj` as JSON text (via :func:`to_jsonable`), with a final newline."""
    return json.dumps(to_jsonable(obj), indent=indent) + "\n"


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except OSError as exc:
        return exc.errno == errno.EPERM        # exists, owned by someone else
    return True


class OutputClaim:
    """Exclusive, atomic writing of one output folder or file (see the module docstring)."""

    def __init__(self, path: str | Path, *, overwrite: bool = False, kind: str = "dir") -> None:
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        self.path = Path(path)
        if not self.path.name or self.path.name in (".", ".."):
            raise ValueError(f"output path {str(path)!r} must name a {'folder' if kind == 'dir' else 'file'}")
        self.overwrite = bool(overwrite)
        self.kind = kind
        self.lock_path = self.path.parent / f".{self.path.name}.lock"
        self.tmp: Path | None = None
        self._locked = False

    # -- lock ------------------------------------------------------------------------------
    def _try_lock(self) -> bool:
        try:
            fd = os.open(self.lock_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        try:
            with os.fdopen(fd, "w") as f:
                f.write(f"{os.getpid()}\n")
        except BaseException:
            self.lock_path.unlink(missing_ok=True)          # no empty lock left behind
            raise
        return True

    def _holder(self) -> int | None:
        """Pid in the lock file (None if it vanished; 0 if unreadable)."""
        try:
            text = self.lock_path.read_text().strip()
        except FileNotFoundError:
            return None
        return int(text) if text.isdigit() else 0

    def claim(self) -> OutputClaim:
        """Take the lock and check the target (module docstring, step 1); ValueError if refused."""
        try:
            return self._claim()
        except OSError as exc:
            if is_no_space(exc):
                raise no_space_error(exc, self.path) from exc
            raise

    def _claim(self) -> OutputClaim:
        if self._locked:
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(5):
            if self._try_lock():
                break
            pid = self._holder()
            if pid is None:
                continue                                        # released meanwhile: retry
            if pid and _pid_alive(pid):
                raise ValueError(f"output {self.path} is being written by another run (pid {pid}, "
                                 f"lock {self.lock_path}); wait for it or choose another --out")
            stale = self.lock_path.with_name(f"{self.lock_path.name}.stale-{os.getpid()}")
            try:                                                # dead holder: take it over
                os.rename(self.lock_path, stale)
                stale.unlink()
            except FileNotFoundError:
                pass                                            # another run took it first
        else:
            raise ValueError(f"could not take the lock {self.lock_path} for output {self.path}")
        self._locked = True
        try:
            if self.path.exists() or self.path.is_symlink():
                want_dir = self.kind == "dir"
                if self.path.is_dir() != want_dir:
                    raise ValueError(f"output {self.path} exists and is not a "
                                     f"{'folder' if want_dir else 'file'}")
                empty_dir = want_dir and not any(self.path.iterdir())
                if not self.overwrite and not empty_dir:
                    raise ValueError(f"output {self.path} already exists; pass --overwrite to "
                                     "replace it, or choose another --out")
            self._remove_dead_temporaries()
        except BaseException:
            self.release()
            raise
        return self

    def release(self) -> None:
        """Drop the lock (if held)."""
        if self._locked:
            try:
                self.lock_path.unlink()
            except FileNotFoundError:
                pass
            self._locked = False

    # -- temporary sibling -------------------------------------------------------------------
    def _prefix(self, pid: int | str) -> str:
        return f".{self.path.name}.tmp-{pid}-"

    def _remove_dead_temporaries(self) -> None:
        head = f".{self.path.name}.tmp-"
        for p in self.path.parent.glob(head + "*"):
            pid = p.name[len(head):].split("-", 1)[0]
            if pid.isdigit() and not _pid_alive(int(pid)):
                _remove(p)
        for p in self.path.parent.glob(f".{self.path.name}.old-*"):
            pid = p.name.rsplit("-", 1)[-1]
            if pid.isdigit() and not _pid_alive(int(pid)):
                _remove(p)

    def begin(self) -> Path:
        """Claim (if not yet) and create the temporary sibling; returns its path."""
        try:
            return self._begin()
        except OSError as exc:
            if is_no_space(exc):
                self.abort()
                raise no_space_error(exc, self.path) from exc
            raise

    def _begin(self) -> Path:
        self.claim()
        if self.tmp is None:
            prefix = self._prefix(os.getpid())
            if self.kind == "dir":
                self.tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=self.path.parent))
            else:
                fd, name = tempfile.mkstemp(prefix=prefix, dir=self.path.parent)
                os.close(fd)
                self.tmp = Path(name)
            umask = os.umask(0)
            os.umask(umask)
            self.tmp.chmod((0o777 if self.kind == "dir" else 0o666) & ~umask)   # as mkdir/open would
        return self.tmp

    def commit(self) -> Path:
        """Rename the temporary sibling into place and release the lock; returns the target."""
        if self.tmp is None:
            raise RuntimeError("commit() before begin()")
        try:
            self._commit()
        except OSError as exc:
            self.abort()        # the target is still the old result (or none)
            if is_no_space(exc):
                raise no_space_error(exc, self.path) from exc
            raise
        return self.path

    def _commit(self) -> None:
        assert self.tmp is not None
        try:
            if self.kind == "file":
                _fsync_file(self.tmp)
                os.replace(self.tmp, self.path)
            else:
                for f in self.tmp.rglob("*"):
                    if f.is_file():
                        _fsync_file(f)
                old = None
                if self.path.exists():
                    old = self.path.parent / f".{self.path.name}.old-{os.getpid()}"
                    _remove(old)
                    os.rename(self.path, old)
                try:
                    os.rename(self.tmp, self.path)
                except BaseException:
                    if old is not None:
                        os.rename(old, self.path)            # the old result back in place
                    raise
                if old is not None:
                    _remove(old)
            self.tmp = None
        finally:
            self.release()

    def abort(self) -> None:
        """Remove the temporary sibling and release the lock (the target is untouched)."""
        if self.tmp is not None:
            _remove(self.tmp)
            self.tmp = None
        self.release()

    def __enter__(self) -> Path:
        try:
            return self.begin()
        except BaseException:
            self.abort()
            raise

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()
            if exc is not None and is_no_space(exc):
                raise no_space_error(exc, self.path) from exc


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        try:
            p.unlink()
        except FileNotFoundError:
            pass


def _fsync_file(p: Path) -> None:
    with open(p, "rb") as f:
        os.fsync(f.fileno())


def write_json(path: str | Path, obj: Any, *, overwrite: bool = False) -> Path:
    """Write `obj` as JSON to `path` atomically (an :class:`OutputClaim` of kind ``"file"``)."""
    with OutputClaim(path, overwrite=overwrite, kind="file") as tmp:
        tmp.write_text(json_text(obj))
    return Path(path)
