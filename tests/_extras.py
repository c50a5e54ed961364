"""Skips for tests that need an optional extra (see tests/conftest.py for the automatic ones)."""

from __future__ import annotations

import importlib.util

import pytest

from gridhvac_env.extras import EXTRA_OF_MODULE


def missing_extra_reason(module: str) -> str | None:
    """The skip reason if `module` (an optional extra's top-level module) is not installed."""
    top = module.split(".")[0]
    if top in EXTRA_OF_MODULE and importlib.util.find_spec(top) is None:
        return f"needs the '{EXTRA_OF_MODULE[top]}' extra ({top} is not installed)"
    return None


def skip_if_an_extra_is_missing(stderr: str) -> None:
    """Skip the calling test if a subprocess's `stderr` ends in a missing extra's import."""
    for top in EXTRA_OF_MODULE:
        reason = missing_extra_reason(top)
        if reason and (f"No module named '{top}'" in stderr or f"needs {top}: install" in stderr):
            pytest.skip(reason)


requires_learn = pytest.mark.skipif(
    importlib.util.find_spec("torch") is None or importlib.util.find_spec("stable_baselines3") is None,
    reason="needs the 'learn' extra (torch and stable_baselines3)")
"""Mark of a test that needs torch and SB3 where the missing module cannot be seen otherwise."""

requires_docs = pytest.mark.skipif(
    importlib.util.find_spec("sphinx") is None or importlib.util.find_spec("myst_parser") is None,
    reason="needs the 'docs' extra (sphinx and myst_parser)")
"""Mark of a test that builds the docs site (Sphinx with MyST-Parser)."""
