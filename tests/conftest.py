"""Shared test helpers, and the skips of a venv without an optional extra.

A test module that cannot be imported because an optional extra's module is missing (torch
or Stable-Baselines3 of ``learn``, ray, ...) is skipped whole with the extra's name as the
reason, and so is a test that fails on such a missing module at run time: ``pip install
gridhvac-env pytest`` then runs the core's tests and skips the rest. The default test install
(``.[test]``) has ``learn`` and ``parquet``, so nothing is skipped for them there.
"""

from __future__ import annotations

import re

import pytest

from _extras import missing_extra_reason
from gridhvac_env.extras import EXTRA_OF_MODULE


def _missing_extra(exc: BaseException | None) -> str | None:
    """The skip reason if `exc` is an import of an optional extra's module that is not installed."""
    while exc is not None:
        if isinstance(exc, ModuleNotFoundError) and exc.name:
            reason = missing_extra_reason(exc.name)
            if reason:
                return reason
        exc = exc.__cause__ or exc.__context__
    return None


class _ExtraAwareModule(pytest.Module):
    """A test module that is skipped, not an error, when an extra it imports is missing."""

    def _getobj(self):
        try:
            return super()._getobj()
        except self.CollectError as exc:
            for top in EXTRA_OF_MODULE:
                reason = missing_extra_reason(top)
                if reason and re.search(rf"\b{top}\b", str(exc)):
                    raise pytest.skip.Exception(reason, allow_module_level=True) from None
            raise


def pytest_pycollect_makemodule(module_path, parent):
    return _ExtraAwareModule.from_parent(parent, path=module_path)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    try:
        return (yield)
    except Exception as exc:
        reason = _missing_extra(exc)
        if reason is None:
            raise
        pytest.skip(reason)


@pytest.fixture
def cli_error(capsys):
    """``cli_error(argv, match)``: run ``gridhvac argv`` in process and assert a user error:
    exit 2 and one line ``gridhvac: error: ...`` on stderr that matches `match` (a regex)."""
    from gridhvac_env.cli import main

    def check(argv: list[str], match: str) -> str:
        capsys.readouterr()
        code = main(argv)
        err = capsys.readouterr().err.strip()
        assert code == 2, (code, err)
        assert err.startswith("gridhvac: error: ") and len(err.splitlines()) == 1, err
        assert re.search(match, err), err
        return err

    return check
