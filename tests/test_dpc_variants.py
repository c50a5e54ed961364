"""DPC variants: shipped weights load and act in both env forms, the run-time
variants do what they say, the variant policies read the columns they should, the stores
refuse mismatched files, and `train dpc --variant` runs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from _weights_checks import run_gymnasium_episode, run_pettingzoo_episode

from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS, STEPS_PER_DAY

from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.dpc.agent import DPCAgent, _sigmoid
from gridhvac_env.agents.dpc.store import (VARIANT_CARD, base_sha256, load_archetype, load_variant_archetype,
                                           policy_path, save_variant_policy, variant_weights_dir)
from gridhvac_env.agents.dpc.variant_agents import DPCPhaseAgent, DPCStochasticAgent
from gridhvac_env.agents.dpc.variants import VARIANTS, get_variant

H = HORIZON_STEPS
VARIANT_AGENTS = ["dpc-phase", "dpc-prop", "dpc-stochastic", "dpc-grid"]


def _env_id(scenario="nosync", layout="paper"):
    from gridhvac_env.scenarios import ENV_VARIANTS

    return next(v.env_id for v in ENV_VARIANTS if v.scenario == scenario and v.layout == layout)


def _homes(archetypes, load="S890"):
    return [HomeInfo(agent=f"h{i:03d}", load=load, bus="890", archetype=int(a), weight=1.0)
            for i, a in enumerate(archetypes)]


def _observations(n, seed=0, minute=600, pv_signal=None):
    rng = np.random.default_rng(seed)
    obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
    sp = rng.uniform(22, 27, n)
    ob.build_observations(
        obs, t_in_c=sp + rng.normal(0, 1.5, n), comfort_low_c=np.repeat((sp - 1)[:, None], H, 1),
        comfort_high_c=np.repeat((sp + 1)[:, None], H, 1), t_out_c=rng.uniform(15, 35, (n, H)),
        pv_fraction=rng.uniform(0, 1, (n, H)),
        pv_signal=(rng.uniform(0, 1, (n, H)) > 0.5).astype(float) if pv_signal is None else pv_signal,
        minute=minute, ac_on=rng.integers(0, 2, n), locked=np.zeros(n), v_bus_pu=np.ones(n))
    return obs


# -- shipped weights in both env forms ------------------------------------------------------
@pytest.mark.parametrize("name", VARIANT_AGENTS)
def test_variant_weights_load_and_act_in_the_gymnasium_form(name):
    run_gymnasium_episode(name, _env_id(), 8)


@pytest.mark.parametrize("name", VARIANT_AGENTS)
def test_variant_weights_load_and_act_in_the_pettingzoo_form(name):
    run_pettingzoo_episode(name, 5)


def test_every_variant_folder_records_its_run_and_policy():
    default_hashes = {a: base_sha256(load_archetype(a)) for a in range(18)}
    for name, v in VARIANTS.items():
        if name == "default" or v.closed_loop_start:   # closed-loop variants: their own card (test_dpc_feeder/slotted)
            continue
        folder = variant_weights_dir(name)
        meta = json.loads((folder / VARIANT_CARD).read_text())
        assert meta["variant"] == name and meta["agent"] == v.agent
        assert meta["run"]["command"] == f"gridhvac train dpc --variant {name}" and meta["run"]["seed"] == 0
        assert meta["run"]["wall_s_total"] >= 0 and meta["run"]["package_version"]
        assert {int(k): h for k, h in meta["base_weights"]["sha256_node_classifier"].items()} == default_hashes
        assert meta["base_weights"]["folder"] == "agents/dpc/weights"      # no machine path
        policies = sorted(folder.glob("policy_*.npz"))
        if v.trains_policy:
            assert len(policies) == 18 and "trained by this command" in meta["policy"]
            card = json.loads(policies[4].with_suffix(".json").read_text())
            assert card["base_sha256"] == default_hashes[4] and card["run"] == meta["run"]
        else:
            assert not policies and meta["policy"].startswith("the default policy")
        assert (folder / "README.md").is_file()


# -- what the variant policies read ---------------------------------------------------------
@pytest.mark.parametrize("name", ["prop", "grid"])
def test_variant_policies_read_the_pv_fraction_not_the_signal(name):
    homes = _homes(list(range(18)) * 3)
    agent = DPCAgent(homes, variant=name)
    obs = _observations(len(homes), seed=3)
    base = agent.mode(obs)
    flipped = obs.copy()
    flipped[:, ob.PV_SIGNAL] = 1.0 - flipped[:, ob.PV_SIGNAL]
    np.testing.assert_array_equal(agent.mode(flipped), base)
    moved = obs.copy()
    moved[:, ob.PV_FRACTION] = 1.0 - moved[:, ob.PV_FRACTION]
    assert not np.array_equal(agent.mode(moved), base)
    toggled = obs.copy()
    toggled[:, ob.AC_ON] = 1.0 - toggled[:, ob.AC_ON]
    assert np.array_equal(agent.mode(toggled), base) == (not get_variant(name).ac_state_input)


def test_variant_policy_matches_the_torch_model_on_the_same_inputs():
    """The folded numpy agent of `grid` equals policy -> classifier on the model's encoding."""
    from gridhvac_env.agents.dpc.models import StackedMLP, policy_features

    homes = _homes([7] * 12)
    agent = DPCAgent(homes, variant="grid")
    w = agent.weights[0]
    obs = _observations(12, seed=5)
    span = torch.tensor([[[w.t_high_c - w.t_low_c]]], dtype=torch.float32)

    def norm(y):
        return torch.as_tensor((ob.denormalize_temperature(y) - w.t_low_c) / (w.t_high_c - w.t_low_c),
                               dtype=torch.float32)[None]
    feats = policy_features(norm(obs[:, [ob.T_IN]]), norm(obs[:, ob.COMFORT_LOW]), norm(obs[:, ob.COMFORT_HIGH]),
                            torch.as_tensor(obs[:, ob.PV_FRACTION])[None], norm(obs[:, ob.T_OUT]), span)
    feats = torch.cat([feats, torch.as_tensor(obs[:, [ob.AC_ON]])[None]], dim=-1)
    with torch.no_grad():
        ref = StackedMLP.from_arrays([w.classifier], "relu", "sigmoid")(
            StackedMLP.from_arrays([w.policy], "relu", "sigmoid")(feats))[0, :, 0].numpy()
    np.testing.assert_allclose(agent.mode(obs), ref, atol=2e-5)


# -- phase -----------------------------------------------------------------------------------
def test_phase_offsets_are_seeded_per_home_and_in_range():
    homes = _homes([0, 3, 5, 7] * 10)
    a = DPCPhaseAgent(homes)
    a.reset(seed=4)
    first = a.offsets_min.copy()
    assert first.min() >= 0 and first.max() <= 15 and np.unique(first).size > 5
    a.reset(seed=4)
    np.testing.assert_array_equal(a.offsets_min, first)
    a.reset(seed=5)
    assert not np.array_equal(a.offsets_min, first)
    sub = DPCPhaseAgent(homes[10:20])
    sub.reset(seed=4)
    np.testing.assert_array_equal(sub.offsets_min, first[10:20])   # independent of the other homes


def test_phase_feeds_each_home_its_own_delayed_signal():
    n = 6
    agent = DPCPhaseAgent(_homes([2] * n))
    agent.reset(seed=1)
    agent.offsets_min[:] = [0, 1, 3, 7, 15, 15]
    agent._take = (agent.max_offset_min - agent.offsets_min)[:, None] + np.arange(H)[None, :]
    truth = (np.sin(np.arange(-40, 200) / 3.0) > 0).astype(np.float32)     # signal of minutes -40 ...
    for t in range(0, 60):
        window = np.tile(truth[40 + t: 40 + t + H], (n, 1))
        shifted = agent.delayed_signal(_observations(n, minute=600 + t, pv_signal=window))
        for h, d in enumerate(agent.offsets_min):
            if t >= d:          # enough past observed: exactly the signal of minutes t - d ...
                np.testing.assert_array_equal(shifted[h], truth[40 + t - d: 40 + t - d + H])
            else:               # before that, the first observed value is held back in time
                want = np.concatenate([np.full(d - t, truth[40]), truth[40: 40 + t - d + H]])
                np.testing.assert_array_equal(shifted[h], want)
    shifted = agent.delayed_signal(_observations(n, minute=900, pv_signal=np.tile(truth[:H], (n, 1))))
    np.testing.assert_array_equal(shifted[4], np.concatenate([np.full(15, truth[0]), truth[:H - 15]]))  # clock jump


def test_phase_with_zero_offsets_is_the_default_dpc():
    homes = _homes(list(range(18)) * 2)
    phase, default = DPCPhaseAgent(homes, max_offset_min=0), DPCAgent(homes)
    for t in range(3):
        obs = _observations(len(homes), seed=t, minute=600 + t)
        np.testing.assert_array_equal(phase.act_array(obs), default.act_array(obs))


# -- stochastic ------------------------------------------------------------------------------
def test_stochastic_rounding_is_bernoulli_of_the_classifier_output_and_reproducible():
    homes = _homes(list(range(18)) * 12)
    obs = _observations(len(homes), seed=8)
    p = DPCAgent(homes).mode(obs)

    def run(seed):
        agent = DPCStochasticAgent(homes)
        agent.reset(seed=seed)
        out = []
        for minute in range(0, STEPS_PER_DAY, 7):
            o = obs.copy()
            o[:, ob.TIME_OF_DAY] = minute / STEPS_PER_DAY
            out.append(agent.act_array(o))
        return np.array(out)                                             # (minutes, n)

    runs = run(2)
    sure = (p < 1e-5) | (p > 1 - 1e-5)
    np.testing.assert_array_equal(runs[:, sure], np.broadcast_to(p[sure] > 0.5, runs[:, sure].shape))
    mid = (p > 0.2) & (p < 0.8)
    assert mid.sum() >= 10
    assert np.abs(runs[:, mid].mean(axis=0) - p[mid]).max() < 0.2      # 206 draws per home
    np.testing.assert_array_equal(run(2), runs)
    assert not np.array_equal(run(3)[:, mid], runs[:, mid])


def test_stochastic_uses_its_own_uniform_per_home():
    homes = _homes([1, 4, 9] * 8)
    agent = DPCStochasticAgent(homes)
    agent.reset(seed=0)
    obs = _observations(len(homes), seed=1)
    z = agent._pre_activation(obs)[:, 0].copy()
    p = _sigmoid(z)
    u = agent._uniform_sorted[:, 600]
    want = np.empty(len(homes), dtype=np.int64)
    want[agent._perm] = u < p
    np.testing.assert_array_equal(agent.act_array(obs), want)


# -- stores ----------------------------------------------------------------------------------
def test_variant_policy_of_other_base_weights_or_variant_is_refused(tmp_path):
    base = load_archetype(3)
    card = {"archetype": 3}
    save_variant_policy(tmp_path / "prop", "prop", base, card)              # a policy of the right shape
    w = load_variant_archetype("prop", 121, 3, tmp_path / "prop")
    np.testing.assert_array_equal(w.node["w0"], base.node["w0"])
    with pytest.raises(ValueError, match="variant 'prop', not 'grid'"):
        load_variant_archetype("grid", 121, 3, tmp_path / "prop")
    other = type(base)(archetype=3, node={**base.node, "b2": base.node["b2"] + 1}, classifier=base.classifier,
                       policy=base.policy, t_low_c=base.t_low_c, t_high_c=base.t_high_c, use_ghi=False)
    save_variant_policy(tmp_path / "moved", "prop", other, card)
    with pytest.raises(ValueError, match="other NODE/classifier.*train dpc --variant prop"):
        load_variant_archetype("prop", 121, 3, tmp_path / "moved")
    with pytest.raises(ValueError, match="wrong shape"):
        load_variant_archetype("prop", 122, 3, tmp_path / "prop")
    with pytest.raises(ValueError, match="no DPC 'prop' policy for archetype 4"):
        load_variant_archetype("prop", 121, 4, tmp_path / "prop")
    policy_path(tmp_path / "prop", 3).write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable DPC policy"):
        load_variant_archetype("prop", 121, 3, tmp_path / "prop")
    with pytest.raises(ValueError, match="unknown DPC variant 'nope'"):
        get_variant("nope")


# -- training pieces -------------------------------------------------------------------------
def test_closed_loop_with_the_ac_state_counts_the_first_switch():
    from gridhvac_env.agents.dpc.models import make_classifier, make_node_mlp, make_policy
    from gridhvac_env.agents.dpc.objective import HorizonBatch, closed_loop

    m, b = 1, 3
    g = torch.Generator().manual_seed(0)
    batch = HorizonBatch(x0=torch.rand(m, b, generator=g), low=torch.full((m, b, 2 * H), 0.3),
                         high=torch.full((m, b, 2 * H), 0.6), pv_signal=torch.rand(m, b, 2 * H, generator=g),
                         t_out=torch.full((m, b, 2 * H), 0.7), exo=torch.full((m, b, 2 * H, 1), 0.7),
                         u_prev=torch.tensor([[[0.0], [1.0], [0.0]]]), pv_prev=torch.full((m, b, 1), 0.2))
    policy, clf, node = make_policy(1, n_inputs=122), make_classifier(1), make_node_mlp(1)
    low, span = torch.zeros(1, 1, 1), torch.full((1, 1, 1), 30.0)
    ro = closed_loop(policy, clf, node, batch, low, span, ac_state=True)
    u = torch.cat([batch.u_prev, ro.u], -1)
    pv = torch.cat([batch.pv_prev, batch.pv_signal[:, :, :H]], -1)
    d = (pv[..., 1:] - pv[..., :-1]) - (u[..., 1:] - u[..., :-1])
    torch.testing.assert_close(ro.tracking, (d * d).sum(-1))
    with pytest.raises(ValueError, match="u_prev"):
        batch.u_prev = None
        closed_loop(policy, clf, node, batch, low, span, ac_state=True)


def test_aggregate_steps_by_hand():
    from gridhvac_env.agents.dpc.grid import aggregate_steps

    # 2 archetypes x 2 loads x 1 home per archetype; 3 minutes (t-1, t, t+1)
    u = torch.tensor([[[0, 1, 1], [1, 1, 0]], [[0, 1, 0], [0, 0, 0]]], dtype=torch.float32)
    weight = torch.tensor([[1.0, 2.0], [1.5, 1.0]])
    ac_kw = torch.full((2, 2, 3), 3.0)
    pv_kw = torch.tensor([[10.0, 13.0, 13.0], [5.0, 5.0, 2.0]])
    p_ref = torch.tensor([2.0, 1.0])
    e = aggregate_steps(u, weight, ac_kw, pv_kw, p_ref, per_archetype=1)
    # load 0: power 0, 3 + 4.5 = 7.5, 3; steps 7.5, -4.5; PV steps 3, 0
    # load 1: power 6, 6, 0; steps 0, -6; PV steps 0, -3
    torch.testing.assert_close(e, torch.tensor([[(7.5 - 3) / 2, -4.5 / 2], [0.0, -3.0]]))


def test_dataset_round_trip_keeps_the_pv_fraction_and_reads_older_files(tmp_path):
    from dataclasses import replace

    from gridhvac_env.agents.dpc.data import generate_dataset
    from gridhvac_env.agents.dpc.dataset import DPCDataset

    ds = generate_dataset([4], seed=0, days=("07-03", "07-04", "07-05"), progress=False)
    assert ds.pv_fraction.shape == ds.t_in_c.shape and 0 <= ds.pv_fraction.min() and ds.pv_fraction.max() <= 1
    assert ds.pv_fraction.max() > 0.5 and np.all(ds.pv_signal == ds.pv_signal)
    back = DPCDataset.load(ds.save(tmp_path / "d.npz"))
    np.testing.assert_array_equal(back.pv_fraction, ds.pv_fraction)
    old = DPCDataset.load(replace(ds, pv_fraction=None).save(tmp_path / "old.npz"))
    assert old.pv_fraction is None
    with pytest.raises(ValueError, match="regenerate it with `gridhvac dpc data`"):
        old.require_pv_fraction()


# -- the command -----------------------------------------------------------------------------
def _train(argv, capsys):
    from gridhvac_env.cli import main

    rc = main(["train", "dpc", *argv, "--no-progress"])
    out = capsys.readouterr()
    return rc, out


def test_train_runtime_variant_records_the_default_policy(tmp_path, capsys):
    rc, out = _train(["--variant", "stochastic", "--out", str(tmp_path / "s")], capsys)
    assert rc == 0, out.err
    meta = json.loads((tmp_path / "s" / VARIANT_CARD).read_text())
    assert meta["policy"].startswith("the default policy") and not list((tmp_path / "s").glob("policy_*"))
    assert meta["base_weights"]["folder"] == "agents/dpc/weights"
    assert meta["run"]["command"] == f"gridhvac train dpc --variant stochastic --out {tmp_path / 's'}"


def test_train_variant_rejects_options_that_do_not_apply(tmp_path, capsys):
    for argv, what in ((["--variant", "phase", "--policy-epochs", "2"], "--policy-epochs"),
                       (["--variant", "prop", "--ghi"], "--ghi"),
                       (["--variant", "prop", "--aggregate-weight", "1"], "--aggregate-weight"),
                       (["--aggregate-weight", "1"], "--aggregate-weight"),
                       (["--variant", "wide"], "unknown DPC variant")):
        rc, out = _train([*argv, "--out", str(tmp_path / "x")], capsys)
        assert rc == 2 and what in out.err and out.err.startswith("gridhvac: error:")
    assert not (tmp_path / "x").exists()


def test_tiny_grid_training_run_writes_a_loadable_policy(tmp_path, capsys):
    out = tmp_path / "grid"
    rc, res = _train(["--variant", "grid", "--archetypes", "5", "--policy-epochs", "1", "--out", str(out)], capsys)
    assert rc == 0, res.err
    summary = json.loads(res.out)
    assert summary["trained"] and summary["policy_epochs_run"] == 1
    assert set(summary["grid_test_loads"]) >= {"total", "aggregate", "peak", "max_step"}
    card = json.loads((out / "policy_05.json").read_text())
    assert card["policy_inputs"][-1].startswith("ac_on") and card["run"]["archetypes_in_run"] == [5]
    agent = DPCAgent(_homes([5] * 4), weights_dir=out, variant="grid")
    assert set(np.unique(agent.act_array(_observations(4)))) <= {0, 1}


@pytest.mark.slow
def test_tiny_prop_training_run_writes_a_loadable_policy(tmp_path, capsys):
    out = tmp_path / "prop"
    rc, res = _train(["--variant", "prop", "--archetypes", "2", "--policy-epochs", "1", "--out", str(out)], capsys)
    assert rc == 0, res.err
    assert json.loads((out / VARIANT_CARD).read_text())["run"]["archetypes_in_run"] == [2]
    agent = DPCAgent(_homes([2] * 4), weights_dir=out, variant="prop")
    assert set(np.unique(agent.act_array(_observations(4)))) <= {0, 1}
