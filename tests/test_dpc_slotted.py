"""The ``feeder-slotted`` DPC variant (agent ``dpc-slotted``): its start imitates the ``slotted``
rule on the env's own data, its shipped weights come from the train command, and the agent acts
in both env forms and in the batched env and passes the autonomy probe."""

from __future__ import annotations

import numpy as np
import pytest
from _weights_checks import check_shipped_card, run_gymnasium_episode, run_pettingzoo_episode

from gridhvac_env.agents.dpc.feeder_policy import DPCFeederAgent, DPCSlottedAgent, shipped_feeder_dir

torch = pytest.importorskip("torch")


def test_expert_start_labels_are_slotted_and_the_fit_follows_them(monkeypatch):
    """Round 0 steps the env on slotted's requests; after the fit the policy agrees with them on
    most rows (a stay-on / stay-off policy could not agree on the switch rows)."""
    from gridhvac_env.agents.dpc import expert_init
    from gridhvac_env.agents.dpc.feeder_train import FeederTrainConfig, Policy, make_core

    torch.set_num_threads(1)
    monkeypatch.setattr(expert_init, "WINDOW_MIN", 60)
    monkeypatch.setattr(expert_init, "STEPS_PER_ROUND", 400)
    cfg = FeederTrainConfig(feeders_per_batch=2, init_expert="slotted", init_rounds=2)
    cores = [make_core("nosync", "paper", [1000, 1001])]
    policy = Policy(0)
    record = expert_init.expert_init(policy, cores, cfg, np.random.default_rng(0))
    assert record["expert"] == "slotted" and [r["round"] for r in record["rounds"]] == [0, 1]
    last = record["rounds"][-1]
    assert last["rows"] == 60 * 2 * cores[0].n_homes
    assert last["agreement"] > 0.97, last
    assert last["switch_rows"] > 0 and last["switch_agreement"] > 0.3, last


def test_expert_start_and_layouts_reject_bad_values(capsys):
    from gridhvac_env.agents.dpc.feeder_train import FeederTrainConfig, check_config, layouts_of
    from gridhvac_env.cli import main

    with pytest.raises(ValueError, match="init_expert"):
        check_config(FeederTrainConfig(init_expert="coordinator"))
    assert layouts_of(FeederTrainConfig(layout="paper+individual")) == ["paper", "individual"]
    for bad in ("paper+paper", "paper+flat", ""):
        with pytest.raises(ValueError, match="layout"):
            check_config(FeederTrainConfig(layout=bad))
    rc = main(["train", "dpc", "--variant", "feeder-slotted", "--train-layout", "flat", "--no-progress",
               "--out", "/nonexistent/never"])
    err = capsys.readouterr().err
    assert rc == 2 and "layout" in err and err.startswith("gridhvac: error:") and "Traceback" not in err


def test_shipped_card_records_the_train_command_and_validation_beside_slotted():
    card = check_shipped_card(shipped_feeder_dir("feeder_slotted"), "gridhvac train dpc --variant feeder-slotted")
    assert card["variant"] == "feeder-slotted" and card["agent"] == "dpc-slotted"
    assert card["config"]["init_expert"] == "slotted" and card["init"]["expert_imitation"]["expert"] == "slotted"
    for ref in ("best", "deadband", "slotted"):
        assert all(np.isfinite(card["validation"][ref][k]) for k in ("vfi_pu", "taps", "hot_deg_h", "energy_kwh"))


def test_dpc_slotted_loads_its_own_weights(monkeypatch):
    from gridhvac_env.agents.base import HomeInfo

    monkeypatch.delenv("GRIDHVAC_DPC_SLOTTED_WEIGHTS", raising=False)
    monkeypatch.delenv("GRIDHVAC_DPC_FEEDER_WEIGHTS", raising=False)
    homes = [HomeInfo(agent=f"h{i}", load="S890", bus="890", archetype=3, weight=1.0) for i in range(3)]
    a, b = DPCSlottedAgent(homes), DPCFeederAgent(homes)
    assert a.card["agent"] == "dpc-slotted" and b.card["agent"] == "dpc-feeder"
    assert not np.array_equal(a.arrays["w0"], b.arrays["w0"])


def test_dpc_slotted_acts_in_both_env_forms_and_the_batched_env():
    import gymnasium as gym

    import gridhvac_env  # noqa: F401
    from gridhvac_env.agents.registry import agent_kind
    from gridhvac_env.scenarios import batched_env_id, env_id

    assert agent_kind("dpc-slotted") == "learned"
    run_gymnasium_episode("dpc-slotted", env_id("nosync", "individual"), 4)
    run_pettingzoo_episode("dpc-slotted", 3)
    venv = gym.make_vec(batched_env_id("sync"), num_envs=2, days=["07-15", "07-20"], start_minute=700,
                        episode_minutes=3)
    agent = DPCSlottedAgent(venv.agent_metadata())
    obs, _ = venv.reset(seed=0)
    for _ in range(3):
        a = np.stack([agent.act_array(o) for o in obs])
        assert a.shape == obs.shape[:-1] and set(np.unique(a)) <= {0, 1}
        obs, rewards, _, truncated, _ = venv.step(a)
    assert truncated.all() and np.isfinite(rewards).all()
    venv.close()


def test_dpc_slotted_passes_the_autonomy_probe():
    from gridhvac_env.leaderboard.tracks import autonomy_probe

    assert autonomy_probe("dpc-slotted") == []
