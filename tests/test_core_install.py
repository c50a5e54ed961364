"""The core install runs without torch and Stable-Baselines3, and the CLI parses before it imports.

Each check runs in a subprocess whose ``sitecustomize`` makes ``import torch`` and ``import
stable_baselines3`` fail as they do in a venv without the ``learn`` extra (the modules are
installed in the test venv, so the block is what makes this a test of the core install).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

BLOCKER = textwrap.dedent("""
    import sys

    class _NoLearnExtra:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("torch", "stable_baselines3"):
                raise ModuleNotFoundError(f"No module named {name!r}", name=name.split(".")[0])
            return None

    sys.meta_path.insert(0, _NoLearnExtra())
""")

LEARN_MODULES: tuple[str, ...] = (
    "gridhvac_env.torchfeeder", "gridhvac_env.envs.batched",
    "gridhvac_env.agents.dpc.closedloop", "gridhvac_env.agents.dpc.data", "gridhvac_env.agents.dpc.dataset",
    "gridhvac_env.agents.dpc.evaluate", "gridhvac_env.agents.dpc.figures", "gridhvac_env.agents.dpc.fit",
    "gridhvac_env.agents.dpc.grid", "gridhvac_env.agents.dpc.models", "gridhvac_env.agents.dpc.objective",
    "gridhvac_env.agents.dpc.ochre_data", "gridhvac_env.agents.dpc.pipeline", "gridhvac_env.agents.dpc.report",
    "gridhvac_env.agents.dpc.feeder_train", "gridhvac_env.agents.dpc.coord_train", "gridhvac_env.agents.dpc.coord_imitate",
    "gridhvac_env.agents.dpc.expert_init",
    "gridhvac_env.agents.ppo_batched_train",
)
"""Modules (and their submodules) that may need the ``learn`` extra: training, the torch
feeder and the batched env. Every other module of the package must import without it."""

HEAVY_FOR_PARSING: tuple[str, ...] = ("torch", "dss", "pandas", "matplotlib", "stable_baselines3")


def _run(code: str, tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    (tmp_path / "sitecustomize.py").write_text(BLOCKER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, *args, "-c", code] if code else [sys.executable, *args],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)


def test_every_core_module_imports_without_the_learn_extra(tmp_path):
    code = textwrap.dedent(f"""
        import importlib, pkgutil
        learn = {LEARN_MODULES!r}
        failed = []
        for pkg in ("gridhvac_env", "gridhvac_env.agents", "gridhvac_env.feeders", "gridhvac_env.baselines",
                    "gridhvac_env.leaderboard"):
            for info in pkgutil.walk_packages(importlib.import_module(pkg).__path__, pkg + "."):
                name = info.name
                if name.endswith("__main__") or any(name == m or name.startswith(m + ".") for m in learn):
                    continue
                try:
                    importlib.import_module(name)
                except Exception as exc:
                    failed.append(f"{{name}}: {{exc!r}}")
        print("FAILED", failed)
    """)
    out = _run(code, tmp_path)
    assert out.returncode == 0, out.stderr
    assert "FAILED []" in out.stdout, out.stdout


def test_the_core_runs_the_envs_the_rule_agents_and_the_shipped_dpc_without_torch(tmp_path):
    code = textwrap.dedent("""
        import sys, warnings
        import gymnasium as gym
        import gridhvac_env
        from gridhvac_env.agents.registry import make_agent
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            env = gym.make("GridHVAC-NoSync-v0", start_minute=600, episode_minutes=5)
        assert any("out of date" in str(w.message) for w in caught)
        for name in ("deadband", "slotted", "coordinator", "dpc"):
            agent = make_agent(name, env.unwrapped)
            obs, _ = env.reset(seed=0)
            done = False
            while not done:
                obs, _, _, done, info = env.step(agent.act_array(obs))
            assert info["metrics"]["steps"] == 5
        assert "torch" not in sys.modules
        print("OK")
    """)
    out = _run(code, tmp_path)
    assert out.returncode == 0 and "OK" in out.stdout, out.stderr[-2000:]


@pytest.mark.parametrize("argv", [["train", "ppo", "--timesteps", "10"],
                                  ["feeder", "validate", "ieee34", "--backend", "torch"]])
def test_a_torch_command_without_the_extra_is_one_line_naming_it(tmp_path, argv):
    out = _run("", tmp_path, "-m", "gridhvac_env.cli", *argv)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1, out.stderr[-2000:]
    assert lines[0].startswith("gridhvac: error:") and "'learn' extra" in lines[0]


@pytest.mark.parametrize("argv", [["--help"], ["simulate", "--env", "nope"], ["bench", "batched", "--help"],
                                  ["compare", "--days", "x"]])
def test_the_cli_parses_before_it_imports_the_heavy_libraries(tmp_path, argv):
    out = _run("", tmp_path, "-X", "importtime", "-m", "gridhvac_env.cli", *argv)
    assert out.returncode in (0, 2), out.stderr[-2000:]
    imported = {line.rsplit("|", 1)[-1].strip() for line in out.stderr.splitlines() if line.startswith("import time:")}
    assert imported, "no -X importtime output"
    assert not imported & set(HEAVY_FOR_PARSING), sorted(imported & set(HEAVY_FOR_PARSING))
