"""The shipped DPC weights: all 18 archetypes, Table II shapes, cards that meet the target."""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env.homes import N_ARCHETYPES

from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.dpc.agent import DPCAgent
from gridhvac_env.agents.dpc.evaluate import NODE_MAE_PCT_TARGET
from gridhvac_env.agents.dpc.store import (card_path, expected_shapes, load_archetype, load_card,
                                           shipped_weights_dir, weights_path)

ARCHETYPES = range(N_ARCHETYPES)


def test_every_archetype_ships_weights_of_the_table_ii_shapes():
    total = 0
    for a in ARCHETYPES:
        w = load_archetype(a)  # raises on a missing array or a wrong shape
        assert w.archetype == a
        want = expected_shapes(w.use_ghi)
        for block in ("node", "classifier", "policy"):
            for k, v in getattr(w, block).items():
                assert v.shape == want[f"{block}_{k}"] and np.all(np.isfinite(v))
        assert w.t_high_c > w.t_low_c
        total += weights_path(shipped_weights_dir(), a).stat().st_size
    # 18 x ~37k float32 parameters (Table II sizes) = 2.8 MB; float16 would halve it
    assert total < 3_500_000


def test_cards_record_the_run_and_meet_the_paper_target():
    maes = []
    for a in ARCHETYPES:
        card = load_card(a)
        assert card["archetype"] == a
        run = card["run"]
        assert run["command"].startswith("gridhvac train dpc")
        assert isinstance(run["seed"], int) and run["wall_s_total"] > 0 and run["package_version"]
        assert run["wall_s_total"] < 30 * 60  # the budget for all 18 archetypes
        for stage in ("node", "classifier", "policy"):
            assert 1 <= card["epochs"][stage]["best_epoch"] <= card["epochs"][stage]["epochs_run"]
        test = card["test"]
        assert 0 < test["node_mae_c"] < 2.0 and test["node_windows"] > 1000
        assert test["classifier_rounding_accuracy"] > 0.97
        maes.append(test["node_mae_pct"])
        assert card["target"]["meets_target"] == (test["node_mae_pct"] <= NODE_MAE_PCT_TARGET)
    assert float(np.mean(maes)) <= NODE_MAE_PCT_TARGET


def test_shipped_agent_decides_for_all_archetypes_at_once():
    from gridhvac_env import observation as ob

    homes = [HomeInfo(agent=f"h{i}", load="S890", bus="890", archetype=i % N_ARCHETYPES, weight=1.0)
             for i in range(2 * N_ARCHETYPES)]
    agent = DPCAgent(homes)
    n, h = len(homes), ob.H
    obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)

    def obs_at(t_in_c):
        return ob.build_observations(obs.copy(), t_in_c=np.full(n, t_in_c), comfort_low_c=np.full((n, h), 23.0),
                                     comfort_high_c=np.full((n, h), 25.0), t_out_c=np.full((n, h), 30.0),
                                     pv_fraction=np.zeros((n, h)), pv_signal=np.zeros((n, h)), minute=900,
                                     ac_on=np.zeros(n), locked=np.zeros(n), v_bus_pu=np.ones(n))

    hot, cold = agent.act_array(obs_at(29.0)), agent.act_array(obs_at(18.0))
    assert hot.shape == (n,) and set(np.unique(hot)) <= {0, 1}
    assert hot.mean() > 0.9     # 4 °C above the band on a 30 °C afternoon: cool
    assert cold.mean() < 0.1    # 5 °C below the band: stay off


@pytest.mark.slow
def test_recorded_test_error_is_reproduced_from_the_shipped_weights():
    """Regenerates the training data (seed in the cards) and re-scores two archetypes."""
    from gridhvac_env.agents.dpc.report import build_report

    result = build_report(archetypes=[0, 17], out_dir="out/dpc_test_report", progress=False)
    for a in (0, 17):
        assert result["node_mae_pct_by_archetype"][str(a)] == pytest.approx(load_card(a)["test"]["node_mae_pct"], abs=1e-3)
    assert card_path(shipped_weights_dir(), 0).is_file()


def test_gym_make_and_the_shipped_dpc_run_without_training():
    import gymnasium as gym

    import gridhvac_env  # noqa: F401  (registers the ids)

    env = gym.make("GridHVAC-NoSync-v1", start_minute=13 * 60, episode_minutes=5)
    obs, _ = env.reset(seed=0)
    agent = DPCAgent(env.unwrapped.agent_metadata())
    truncated = False
    while not truncated:
        action = agent.act_array(obs)
        assert action.shape == (env.unwrapped.n_agents,) and set(np.unique(action)) <= {0, 1}
        obs, reward, _, truncated, info = env.step(action)
        assert np.isfinite(reward)
    assert "metrics" in info
    env.close()
