"""The RLlib example (examples/rllib_ppo_individual.py): multi-agent PPO with one shared policy
over ParallelPettingZooEnv on the individual layout trains an iteration (slow; needs the
[rllib] extra)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "rllib_ppo_individual.py"


@pytest.mark.slow
def test_rllib_example_trains_one_shared_policy_over_every_home(tmp_path):
    pytest.importorskip("ray.rllib", reason="the [rllib] extra is not installed (pip install 'gridhvac-env[rllib]')")
    proc = subprocess.run([sys.executable, str(EXAMPLE), "--quick", "--save", str(tmp_path / "ckpt")],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "one policy shared by 477 homes (individual layout" in proc.stdout
    m = re.search(r"iter 1: 3 env steps = (\d+) home-steps, mean return per home (-?[\d.]+)", proc.stdout)
    assert m and int(m.group(1)) == 3 * 477 and float(m.group(2)) < 0
    assert (tmp_path / "ckpt").is_dir() and any((tmp_path / "ckpt").rglob("*"))
