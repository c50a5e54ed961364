"""The modules moved into the subpackages keep their old import paths for one release: the old
name is the new module object itself, with a DeprecationWarning naming the new path; the
package's own imports give no warning."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from gridhvac_env import MOVED_MODULES


@pytest.mark.parametrize("old", sorted(MOVED_MODULES))
def test_old_path_is_the_new_module_with_a_warning(old, monkeypatch):
    new = importlib.import_module(MOVED_MODULES[old])
    monkeypatch.delitem(sys.modules, old, raising=False)
    with pytest.warns(DeprecationWarning, match=f"{old} moved to {MOVED_MODULES[old]}"):
        module = importlib.import_module(old)
    assert module is new and sys.modules[old] is new
    assert module.__spec__.name == MOVED_MODULES[old]      # the new module's own spec, kept


def test_monkeypatch_on_the_old_path_is_seen_on_the_new():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import gridhvac_env.feeder as old
    from gridhvac_env.grid import feeder as new

    assert old.Feeder is new.Feeder and old.FeederError is new.FeederError


def test_importing_the_package_and_its_facades_warns_nothing():
    code = ("import gridhvac_env, gridhvac_env.envs.gym, gridhvac_env.envs.parallel, gridhvac_env.envs.vector, "
            "gridhvac_env.sim.compose, gridhvac_env.evaluation, gridhvac_env.cli, gridhvac_env.agents.registry, "
            "gridhvac_env.leaderboard, gridhvac_env.baselines")
    out = subprocess.run([sys.executable, "-W", "error::DeprecationWarning", "-c", code],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
