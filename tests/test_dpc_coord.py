"""``dpc-coord``: the per-load learned controller. Its numpy and torch forms agree, it starts as
dpc-feeder, a home's decision reads only its own load's homes, the training loss reaches every
parameter, and the shipped weights act in both env forms and are listed as a learned
coordinated agent."""

from __future__ import annotations

import json

import numpy as np
import pytest

from _weights_checks import check_shipped_card, run_gymnasium_episode, run_pettingzoo_episode

from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS

from gridhvac_env.agents.base import COORDINATED, HomeInfo
from gridhvac_env.agents.dpc.coord_policy import (EMBED_W, N_EMBED, DPCCoordAgent, coord_probability,
                                                   shipped_coord_dir, systematic_w)
from gridhvac_env.agents.dpc.feeder_policy import CARD_FILE, N_INPUTS, POLICY_FILE, load_feeder_policy, mlp_numpy

torch = pytest.importorskip("torch")

H = HORIZON_STEPS


def _policy(seed=0, perturb=0.0):
    from gridhvac_env.agents.dpc.coord_train import CoordPolicy

    policy = CoordPolicy(load_feeder_policy()[0], seed)
    if perturb:
        gen = torch.Generator().manual_seed(seed)
        with torch.no_grad():
            for p in policy.parameters():
                p.add_(perturb * torch.randn(p.shape, generator=gen, dtype=p.dtype))
    return policy


def _homes(loads=("S860", "S890"), per_load=6):
    return [HomeInfo(agent=f"{load.lower()}_{i:02d}", load=load, bus=load[1:], archetype=i % 18, weight=1.0 + 0.5 * i)
            for load in loads for i in range(per_load)]


def _observations(n, minute=700, seed=0):
    rng = np.random.default_rng(seed)
    obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
    ob.build_observations(obs, t_in_c=rng.uniform(22.0, 26.0, n), comfort_low_c=np.full(H, 23.0),
                          comfort_high_c=np.full(H, 25.0), t_out_c=np.full(H, 32.0), pv_fraction=np.full(H, 0.6),
                          pv_signal=np.zeros(H), minute=minute, ac_on=rng.integers(0, 2, n), locked=np.zeros(n),
                          v_bus_pu=np.ones(n))
    return obs


def _agent(tmp_path, policy):
    np.savez(tmp_path / POLICY_FILE, **policy.arrays())
    return DPCCoordAgent(_homes(), weights_dir=tmp_path)


def test_numpy_and_torch_forms_of_the_policy_agree():
    policy = _policy(perturb=0.05)
    rng = np.random.default_rng(1)
    x = rng.normal(size=(30, N_INPUTS))
    group = rng.integers(0, 4, 30)
    weight = rng.uniform(0.5, 3.0, 30)
    p_np = coord_probability(policy.arrays(), x.astype(np.float32), group, weight, 4)
    with torch.no_grad():
        p_t = torch.sigmoid(policy.logit(torch.as_tensor(x), torch.as_tensor(group), torch.as_tensor(weight), 4))
    np.testing.assert_allclose(p_np, p_t.numpy(), atol=2e-5)


def test_the_untrained_policy_is_the_dpc_feeder_policy_it_starts_from():
    arrays, _ = load_feeder_policy()
    coord = _policy().arrays()
    assert coord[EMBED_W].shape == (N_INPUTS, N_EMBED) and coord["w0"].shape[0] == N_INPUTS + N_EMBED
    x = np.random.default_rng(2).normal(size=(20, N_INPUTS)).astype(np.float32)
    group = np.repeat([0, 1], 10)
    np.testing.assert_allclose(coord_probability(coord, x, group, np.ones(20), 2), mlp_numpy(arrays, x), atol=1e-6)


def test_a_homes_decision_reads_only_its_own_load_and_is_equivariant_within_it(tmp_path):
    agent = _agent(tmp_path, _policy(perturb=0.2))
    assert agent.track == COORDINATED
    obs = _observations(12)
    p = agent.probability(obs)
    other = obs.copy()
    other[6:, ob.T_IN] = 0.55                          # every home of the second load hotter
    q = agent.probability(other)
    np.testing.assert_array_equal(p[:6], q[:6])        # the first load does not see it
    assert not np.allclose(p[6:], q[6:])
    pooled_only = obs.copy()
    pooled_only[7:, ob.T_IN] = 0.55                    # home 6 unchanged, its load-mates changed
    assert agent.probability(pooled_only)[6] != p[6]   # ... and its decision reads them
    perm = np.r_[np.arange(6), 6 + np.random.default_rng(3).permutation(6)]
    agent.offsets_min[:] = 0                           # the same clock inputs for every home
    base = agent.probability(obs)
    swapped = DPCCoordAgent([agent.homes[i] for i in perm], weights_dir=tmp_path)
    swapped.offsets_min[:] = 0
    np.testing.assert_allclose(swapped.probability(obs[perm]), base[perm], atol=1e-6)


def test_the_loaders_refuse_a_policy_of_the_other_agent(tmp_path):
    from gridhvac_env.agents.dpc.coord_policy import load_coord_policy

    np.savez(tmp_path / POLICY_FILE, **load_feeder_policy()[0])
    with pytest.raises(ValueError, match="not a dpc-coord policy"):
        load_coord_policy(tmp_path)
    arrays = _policy().arrays()
    np.savez(tmp_path / POLICY_FILE, **arrays)
    assert load_coord_policy(tmp_path)[0].keys() == arrays.keys()
    with pytest.raises(ValueError, match=f"reads {N_INPUTS + N_EMBED} inputs, this agent builds {N_INPUTS}"):
        load_feeder_policy(tmp_path)
    np.savez(tmp_path / POLICY_FILE, **{**arrays, "w0": arrays["w0"][:N_INPUTS]})
    with pytest.raises(ValueError, match=f"first layer reads {N_INPUTS} inputs, expected {N_INPUTS + N_EMBED}"):
        load_coord_policy(tmp_path)


def test_systematic_sampling_switches_each_strata_count_of_homes_with_each_homes_probability():
    rng = np.random.default_rng(0)
    n = 30
    group, on, p = rng.integers(0, 3, n), rng.random(n) < 0.5, rng.random(n)
    q = np.where(on, 1.0 - p, p)
    q[:3] = 0.0                         # locked homes: no share of the strata (the env ignores their request)
    flips = np.stack([(systematic_w(q, on, group, rng.random((3, 2))) < p) != on for _ in range(4000)])
    assert np.abs(flips.mean(axis=0) - q)[3:].max() < 0.03               # each home: its own probability
    for g in range(3):
        for state in (False, True):
            rows = (group == g) & (on == state) & (q > 0)
            count = flips[:, rows].sum(axis=1)                            # the stratum: sum of q, rounded
            assert count.min() >= np.floor(q[rows].sum() - 1e-9) and count.max() <= np.ceil(q[rows].sum() + 1e-9)


def test_a_seed_repeats_the_agents_actions(tmp_path):
    for sampling in ("independent", "systematic"):
        (tmp_path / CARD_FILE).write_text(json.dumps({"policy": {"sampling": sampling}}))
        agent = _agent(tmp_path, _policy(perturb=0.05))
        assert agent.sampling == sampling
        runs = []
        for _ in range(2):
            agent.reset(seed=4)
            runs.append(np.stack([agent.act_array(_observations(12, m)) for m in range(700, 720)]))
        np.testing.assert_array_equal(runs[0], runs[1])
        assert set(np.unique(runs[0])) <= {0, 1}
    (tmp_path / CARD_FILE).write_text(json.dumps({"policy": {"sampling": "bogus"}}))
    with pytest.raises(ValueError, match="sampling 'bogus'"):
        _agent(tmp_path, _policy())


def test_the_training_loss_reaches_every_parameter_through_the_torch_feeder():
    from gridhvac_env.agents.dpc.coord_train import coord_window_loss
    from gridhvac_env.agents.dpc.feeder_train import FeederTrainConfig, make_core

    cfg = FeederTrainConfig(feeders_per_batch=1, burn_in_min=3, window_min=6)
    core = make_core("nosync", "paper", [1000], dtype=torch.float64)
    policy = _policy(perturb=0.05)
    wl = coord_window_loss(policy, core, cfg, np.random.default_rng(5), ["07-02"], 900,
                           torch.Generator().manual_seed(7))
    assert torch.isfinite(wl.total) and float(wl.vfi) > 0
    wl.total.backward()
    grads = {name: p.grad for name, p in policy.named_parameters()}
    assert all(g is not None and torch.isfinite(g).all() for g in grads.values())
    assert grads["embed.weight"].abs().sum() > 0                        # the pooled path carries gradient
    assert grads["layers.0.weight"][:, N_INPUTS:].abs().sum() > 0


# -- shipped weights ------------------------------------------------------------------------------
def test_shipped_card_records_the_train_command_and_validation():
    card = check_shipped_card(shipped_coord_dir(), "gridhvac train dpc-coord")
    assert card["track"] == COORDINATED


def test_dpc_coord_acts_in_both_env_forms():
    from gridhvac_env.scenarios import env_id

    run_gymnasium_episode("dpc-coord", env_id("sync", "individual"), 5)
    run_pettingzoo_episode("dpc-coord", 3)


def test_agents_lists_dpc_coord_as_a_learned_coordinated_agent(capsys):
    from gridhvac_env.agents.registry import agent_kind
    from gridhvac_env.cli import main
    from gridhvac_env.leaderboard.tracks import track_of

    assert agent_kind("dpc-coord") == "learned" and track_of("dpc-coord") == track_of("coordinator") == COORDINATED
    assert main(["agents", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    rows = listed if isinstance(listed, list) else listed.get("agents", listed)
    row = next(r for r in rows if (r.get("name") if isinstance(r, dict) else r) == "dpc-coord")
    assert row["kind"] == "learned" and row["track"] == COORDINATED


def test_the_autonomy_probe_sees_that_dpc_coord_decides_per_load():
    from gridhvac_env.leaderboard.probe import draw_probe, run_probe

    result = run_probe("dpc-coord", draw_probe(0))
    assert not result.ok and result.differences > 0       # a home's action changes with its load-mates


@pytest.mark.parametrize("argv, match", [
    (["--iterations", "-1"], "--iterations must be positive"),
    (["--feeders", "0"], "--feeders must be positive"),
    (["--imitate-steps", "-2"], "--imitate-steps must be positive"),
    (["--sampling", "nosuch"], "invalid choice"),
    (["--init-from", "/nonexistent/never"], "not found: train it with"),
])
def test_train_dpc_coord_rejects_bad_options_in_one_line(argv, match, cli_error):
    cli_error(["train", "dpc-coord", "--no-progress", "--out", "/nonexistent/out", *argv], match)


@pytest.mark.slow
def test_a_tiny_training_run_writes_weights_an_agent_loads(tmp_path, capsys):
    from gridhvac_env.cli import main

    out = tmp_path / "w"
    assert main(["train", "dpc-coord", "--iterations", "2", "--feeders", "1", "--val-every", "1",
                 "--imitate-steps", "5", "--imitate-rounds", "1", "--no-progress", "--out", str(out)]) == 0
    card = json.loads((out / CARD_FILE).read_text())
    assert card["training"]["iterations"] == 2 and len(card["validation"]["curve"]) == 3
    assert card["run"]["command"] == (f"gridhvac train dpc-coord --out {out} --iterations 2 --feeders 1 "
                                      "--val-every 1 --imitate-steps 5 --imitate-rounds 1")
    assert card["init"]["imitation"]["rounds"][0]["rows"] > 0 and card["policy"]["sampling"] == "systematic"
    assert (out / "README.md").is_file() and (out / "learning_curve.png").stat().st_size > 5_000
    DPCCoordAgent(_homes(), weights_dir=out).act_array(_observations(12))
