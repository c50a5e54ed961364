"""Shared test helpers."""

from __future__ import annotations

import re

import pytest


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
