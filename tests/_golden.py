"""How the golden tests compare a run with its stored fixture.

Integers (tap positions, AC states, event and switch counts, step counts) are compared exactly.
Floats are compared at a relative tolerance of :data:`RTOL` (1e-8, with :data:`ATOL` for values
near zero): the last bits of a float sum depend on the numpy / BLAS build and on the processor,
so bit-identity is promised only within one environment (same seed twice, serial against Ray,
a retried step against a clean one), which other tests check. A float array is stored as its
sums per row and per column (:func:`float_summary`), so a difference is found and located
without storing the array.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

import numpy as np

RTOL = 1e-8
"""Relative tolerance of every golden float comparison (float64): the feeder's day losses (a
difference of large sums) were measured 1e-9 apart on another processor (AMD EPYC, AVX2) than the
one that wrote the fixtures."""
ATOL = 1e-12
"""Absolute tolerance beside :data:`RTOL`, for values that are zero or nearly so."""
RTOL_FLOAT32 = 5e-5
"""Relative tolerance for the stored float32 outputs (the DPC classifier's, recorded from float32
matrix products whose rounding through five layers reaches ~1.2e-5 relative on another processor
or in float64)."""
ATOL_FLOAT32 = 5e-6
"""Absolute tolerance beside :data:`RTOL_FLOAT32` (outputs are probabilities in (0, 1))."""


def sha256(a: np.ndarray) -> str:
    """sha256 of an array's bytes (C order): exact identity, for integer arrays."""
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def float_summary(a: np.ndarray) -> dict[str, Any]:
    """``{"shape", "row_sums", "col_sums"}`` of a float array (rows: axis 0; a 1-D array is its
    own rows; higher dimensions are flattened after axis 0)."""
    x = np.asarray(a, dtype=np.float64)
    x2 = x.reshape(x.shape[0], -1) if x.ndim > 1 else x[:, None]
    return {"shape": list(x.shape), "row_sums": x2.sum(axis=1).tolist(), "col_sums": x2.sum(axis=0).tolist()}


def assert_summary_close(got: dict, want: dict, what: str, rtol: float = RTOL) -> None:
    """`got` equals `want` (two :func:`float_summary` dicts) within `rtol`, naming the first
    differing row (minute) or column."""
    assert got["shape"] == want["shape"], f"{what}: shape {got['shape']} != {want['shape']}"
    for key in ("row_sums", "col_sums"):
        g, w = np.asarray(got[key]), np.asarray(want[key])
        close = np.isclose(g, w, rtol=rtol, atol=ATOL)
        if not close.all():
            i = int(np.flatnonzero(~close)[0])
            raise AssertionError(f"{what}: {key}[{i}] = {g[i]!r}, stored {w[i]!r} (rtol {rtol})")


def same_value(a: Any, b: Any, rtol: float = RTOL) -> bool:
    """One leaf of a metrics dict: ints, strings, bools and None exactly; floats within `rtol`
    (NaN equals NaN)."""
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return math.isclose(a, b, rel_tol=rtol, abs_tol=ATOL)
    return type(a) is type(b) and a == b


def flat(tree: Any, prefix: str = "") -> dict[str, Any]:
    """{dotted key: leaf} of nested dicts and lists (to name the first differing metric)."""
    if isinstance(tree, dict):
        out: dict[str, Any] = {}
        for k, v in tree.items():
            out.update(flat(v, f"{prefix}{k}."))
        return out
    if isinstance(tree, list):
        out = {}
        for i, v in enumerate(tree):
            out.update(flat(v, f"{prefix}{i}."))
        return out
    return {prefix.rstrip("."): tree}


def assert_metrics_close(got: dict, want: dict, rtol: float = RTOL) -> None:
    """Two metrics dicts have the same keys, equal integers and floats within `rtol`."""
    g, w = flat(got), flat(want)
    assert sorted(g) == sorted(w), f"keys differ: {sorted(set(g) ^ set(w))[:5]}"
    differ = [k for k in w if not same_value(g[k], w[k], rtol)]
    assert not differ, f"metrics differ: {[(k, g[k], w[k]) for k in differ[:5]]}"
