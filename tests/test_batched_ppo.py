"""The training demo (examples/batched_ppo.py) in its quick mode: both PPO runs train on the
same number of home-steps and report their wall times."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "batched_ppo.py"


def test_batched_ppo_demo_quick_mode_trains_both_and_times_them(capsys):
    spec = importlib.util.spec_from_file_location("batched_ppo", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.main(["--quick"])
    assert out["home_steps"] == out["env_steps"] * out["homes"] == 4 * 8 * 66
    for run in (out["opendss"], out["batched"]):
        assert run["learn_s"] > 0 and 0 < run["env_s"] <= run["learn_s"]
        assert math.isfinite(run["last_rollout_reward_per_home_minute"]) and run["last_rollout_reward_per_home_minute"] < 0
    assert out["speedup"] == round(out["opendss"]["learn_s"] / out["batched"]["learn_s"], 2)
    assert '"speedup"' in capsys.readouterr().out
