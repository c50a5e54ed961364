"""Skips for tests that need an optional extra (see tests/conftest.py for the automatic ones)."""

from __future__ import annotations

import importlib.util

import pytest

from gridhvac_env.extras import EXTRA_OF_MODULE


def skip_if_an_extra_is_missing(stderr: str) -> None:
    """Skip the calling test if a subprocess's `stderr` ends in a missing extra's import."""
    for top, extra in EXTRA_OF_MODULE.items():
        if importlib.util.find_spec(top) is None and (f"No module named '{top}'" in stderr
                                                      or f"needs {top}: install" in stderr):
            pytest.skip(f"needs the '{extra}' extra ({top} is not installed)")


requires_learn = pytest.mark.skipif(
    importlib.util.find_spec("torch") is None or importlib.util.find_spec("stable_baselines3") is None,
    reason="needs the 'learn' extra (torch and stable_baselines3)")
"""Mark of a test that needs torch and SB3 where the missing module cannot be seen otherwise."""
