"""Options of the ``feeder`` DPC training: the energy term, the grid loss's gradient source
(power flow, fixed linear sensitivity, none), deterministic actions, constrained selection,
and a run of two iterations on a tiny window."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")


def _tiny(**options):
    from gridhvac_env.agents.dpc.feeder_train import FeederTrainConfig, Policy, make_core

    cfg = replace(FeederTrainConfig(feeders_per_batch=2, burn_in_min=3, window_min=6), **options)
    core = make_core("nosync", "paper", [1000, 1001], dtype=torch.float64)
    return cfg, core, Policy(0)


def _loss_and_grad(policy, core, cfg, sensitivity=None, part="total"):
    from gridhvac_env.agents.dpc.feeder_train import window_loss

    wl = window_loss(policy, core, cfg, np.random.default_rng(5), ["07-02", "07-03"], 900,
                     noise=torch.Generator().manual_seed(7), sensitivity=sensitivity)
    grads = torch.autograd.grad(getattr(wl, part), list(policy.parameters()), allow_unused=True)
    flat = torch.cat([(torch.zeros_like(p) if g is None else g).flatten() for p, g in zip(policy.parameters(), grads)])
    return {k: float(getattr(wl, k).detach()) for k in ("total", "homes", "vfi", "band", "energy_kwh")}, flat


def test_grid_loss_off_drops_the_grid_terms_and_their_gradient():
    torch.set_num_threads(1)
    cfg, core, policy = _tiny()
    on, g_homes = _loss_and_grad(policy, core, cfg, part="homes")
    off, g_off = _loss_and_grad(policy, core, replace(cfg, grid_loss="off"))
    _, g_on = _loss_and_grad(policy, core, cfg)
    assert on["vfi"] > 0 and on["band"] >= 0 and off["vfi"] == 0.0 and off["band"] == 0.0
    assert off["total"] == pytest.approx(on["homes"], rel=1e-12)
    torch.testing.assert_close(g_off, g_homes, rtol=1e-9, atol=1e-12)        # no grid gradient left
    assert float((g_on - g_off).norm()) > 1e-3 * float(g_on.norm())           # the feeder's terms do add one


def test_energy_term_adds_its_weight_times_the_windows_net_energy():
    cfg, core, policy = _tiny(grid_loss="off")
    base, _ = _loss_and_grad(policy, core, cfg)
    heavy, _ = _loss_and_grad(policy, core, replace(cfg, w_energy=3.0))
    assert base["energy_kwh"] > 0
    assert heavy["total"] - base["total"] == pytest.approx(3.0 * base["energy_kwh"], rel=1e-9)


def test_linear_sensitivity_predicts_the_feeders_voltages_near_the_nominal_point():
    from gridhvac_env.agents.dpc.feeder_train import nominal_sensitivity, solve_window

    cfg, core, _ = _tiny()
    s_v, s_c = nominal_sensitivity(core, cfg, np.random.default_rng(1))
    feeder, m = core.feeder, core.minute - 1
    res0 = torch.as_tensor(core._net_kw_prev[0] + core._pv_load_kw(m)[0], dtype=feeder.dtype)
    d = torch.as_tensor(np.random.default_rng(2).uniform(-3.0, 3.0, res0.shape), dtype=feeder.dtype)
    res = torch.stack([res0, res0 + d])
    pv = torch.as_tensor(core._pv_kw(m)[0]).expand(2, -1)
    v, vc = solve_window(feeder, res, pv, torch.full((2,), m), feeder.tap_positions()[0].expand(2, -1),
                         feeder._v[0].detach().expand(2, -1))
    true_dv, pred_dv = (v[1] - v[0]).double(), s_v @ d.double()
    assert float(true_dv.abs().max()) > 1e-4                                   # the step moves the voltages
    assert float((pred_dv - true_dv).abs().max()) <= 0.01 * float(true_dv.abs().max())
    true_dc, pred_dc = (vc[1] - vc[0]).double(), s_c @ d.double()
    assert float((pred_dc - true_dc).abs().max()) <= 0.01 * float(true_dc.abs().max())


def test_linear_grid_loss_keeps_the_feeders_value_and_replaces_its_gradient():
    from gridhvac_env.agents.dpc.feeder_train import nominal_sensitivity

    cfg, core, policy = _tiny()
    feeder_wl, g_feeder = _loss_and_grad(policy, core, cfg, part="vfi")
    sens = nominal_sensitivity(core, cfg, np.random.default_rng(1))
    linear_wl, g_linear = _loss_and_grad(policy, core, replace(cfg, grid_loss="linear"), sens, part="vfi")
    assert linear_wl["vfi"] == pytest.approx(feeder_wl["vfi"], rel=1e-9)
    assert linear_wl["band"] == pytest.approx(feeder_wl["band"], rel=1e-9)
    cos = float(g_feeder @ g_linear / (g_feeder.norm() * g_linear.norm()))
    assert g_linear.norm() > 0 and not torch.equal(g_feeder, g_linear) and cos > 0.5, cos


def test_deterministic_actions_threshold_at_one_half_with_no_phase():
    from gridhvac_env.agents.dpc.feeder_train import _act_numpy, _offsets, _uniform

    cfg, core, policy = _tiny(actions="deterministic")
    rng = np.random.default_rng(0)
    assert not _offsets(core, rng, cfg).any() and np.all(_uniform(cfg, rng.random(7)) == 0.5)
    _, g = _loss_and_grad(policy, core, cfg)
    assert float(g.norm()) > 0
    from gridhvac_env.agents.dpc.feeder_policy import mlp_numpy

    arrays = policy.arrays()
    offsets = _offsets(core, rng, cfg)
    a = _act_numpy(arrays, core, offsets, _uniform(cfg, rng.random(core.batch_size * core.n_homes)))
    from gridhvac_env import observation as ob
    from gridhvac_env.agents.dpc.feeder_policy import clock_one_hot, policy_input

    x = policy_input(core.write_observation().reshape(-1, ob.OBS_DIM).astype(np.float64),
                     clock_one_hot(core.minute, offsets))
    np.testing.assert_array_equal(a.reshape(-1), mlp_numpy(arrays, x.astype(np.float32)) > 0.5)


def test_constrained_selection_ranks_snapshots_within_the_limits_first():
    from gridhvac_env.agents.dpc.feeder_train import FeederTrainConfig, selection_score

    ref = {"vfi_pu": 1.0, "taps": 100.0, "hot_deg_h": 0.0, "energy_kwh": 100.0}
    within = {"vfi_pu": 0.9, "taps": 95.0, "hot_deg_h": 0.1, "energy_kwh": 100.5}
    hot = {"vfi_pu": 0.5, "taps": 50.0, "hot_deg_h": 0.4, "energy_kwh": 100.0}
    costly = {"vfi_pu": 0.5, "taps": 50.0, "hot_deg_h": 0.0, "energy_kwh": 103.0}
    cfg = FeederTrainConfig(selection="constrained", comfort_slack_deg_h=0.25, energy_slack_pct=1.0)
    assert selection_score(within, ref, cfg) == pytest.approx(1.85)
    assert selection_score(within, ref, cfg) < min(selection_score(hot, ref, cfg), selection_score(costly, ref, cfg))
    shipped = FeederTrainConfig()                                    # the shipped score ignores energy
    assert selection_score(costly, ref, shipped) == pytest.approx(1.0)
    assert selection_score(hot, ref, shipped) == pytest.approx(1.0 + 10 * 0.15)


def test_two_iterations_train_write_and_load_a_deterministic_policy(tmp_path, monkeypatch):
    from gridhvac_env.agents.base import HomeInfo
    from gridhvac_env.agents.dpc.feeder_policy import DETERMINISTIC_KEY, WEIGHTS_ENV, DPCFeederAgent
    from gridhvac_env.agents.dpc.feeder_train import FeederTrainConfig, fit_feeder_policy, make_core

    cfg = FeederTrainConfig(scenarios=("nosync",), feeders_per_batch=2, burn_in_min=3, window_min=5,
                            init_steps=5, val_every=1, val_window_min=(700, 706), val_days=("07-13",),
                            val_home_seeds=(2000,), actions="deterministic", grid_loss="linear", w_energy=1.0,
                            accumulate=2, ema=0.5, lr_half_life=10.0, selection="constrained", adapt=2.0)
    fit = fit_feeder_policy(cfg, 0, cpu_budget_s=600.0, max_iterations=2, progress=False)
    n_homes = make_core("nosync", "paper", [0]).n_homes
    assert fit.iterations == 2 and len(fit.curve) == 3
    assert fit.home_steps == 2 * 2 * (3 + 5) * 2 * n_homes            # iterations × accumulate × minutes × feeders
    for point in fit.curve:
        assert np.isfinite([point[k] for k in ("vfi_pu", "taps", "hot_deg_h", "energy_kwh", "score")]).all()
    assert DETERMINISTIC_KEY in fit.arrays
    np.savez(tmp_path / "policy.npz", **fit.arrays)
    homes = [HomeInfo(agent=f"h{i}", load="S890", bus="890", archetype=3, weight=1.0) for i in range(4)]
    monkeypatch.setenv(WEIGHTS_ENV, str(tmp_path))
    agent = DPCFeederAgent(homes)
    assert DETERMINISTIC_KEY in agent.arrays and not agent.offsets_min.any()
    assert np.all(agent._uniform == 0.5)


def fit_n_homes(cfg) -> int:
    from gridhvac_env.agents.dpc.feeder_train import make_core

    return make_core(cfg.scenarios[0], cfg.layout, [0]).n_homes


def test_train_feeder_rejects_out_of_range_options(capsys):
    from gridhvac_env.cli import main

    for argv, what in ((["--ema", "1.5"], "--ema"), (["--accumulate", "0"], "--accumulate"),
                       (["--energy-weight", "-1"], "weights"), (["--adapt", "0.5"], "--adapt")):
        rc = main(["train", "dpc", "--variant", "feeder", *argv, "--no-progress", "--out", "/nonexistent/never"])
        err = capsys.readouterr().err
        assert rc == 2 and what in err and err.startswith("gridhvac: error:"), (argv, err)


def test_dpc_feeder_loads_the_weights_folder_named_by_the_environment(tmp_path, monkeypatch):
    from gridhvac_env.agents.base import HomeInfo
    from gridhvac_env.agents.dpc.feeder_policy import (POLICY_FILE, WEIGHTS_ENV, DPCFeederAgent,
                                                        load_feeder_policy)

    arrays, _ = load_feeder_policy()
    last = max(int(k[1:]) for k in arrays if k.startswith("b"))
    arrays[f"b{last}"] = arrays[f"b{last}"] + 50.0                      # always on
    np.savez(tmp_path / POLICY_FILE, **arrays)
    homes = [HomeInfo(agent=f"h{i}", load="S890", bus="890", archetype=3, weight=1.0) for i in range(3)]
    from gridhvac_env import observation as ob
    from gridhvac_env.constants import HORIZON_STEPS as H

    obs = np.zeros((3, ob.OBS_DIM), dtype=np.float32)
    ob.build_observations(obs, t_in_c=np.full(3, 24.0), comfort_low_c=np.full(H, 23.0),
                          comfort_high_c=np.full(H, 25.0), t_out_c=np.full(H, 30.0), pv_fraction=np.full(H, 0.5),
                          pv_signal=np.zeros(H), minute=700, ac_on=np.zeros(3), locked=np.zeros(3),
                          v_bus_pu=np.ones(3))
    monkeypatch.delenv(WEIGHTS_ENV, raising=False)
    shipped = DPCFeederAgent(homes)
    monkeypatch.setenv(WEIGHTS_ENV, str(tmp_path))
    named = DPCFeederAgent(homes)
    np.testing.assert_array_equal(named.arrays[f"b{last}"], arrays[f"b{last}"])
    assert np.all(named.probability(obs) > 0.999) and not np.array_equal(shipped.arrays[f"b{last}"],
                                                                          named.arrays[f"b{last}"])
    monkeypatch.setenv(WEIGHTS_ENV, str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError, match="missing"):
        DPCFeederAgent(homes)


def test_recorded_command_line_reproduces_the_feeder_options():
    import argparse

    from gridhvac_env.agents.dpc.feeder_train import config_from_args
    from gridhvac_env.agents.dpc.train import add_train_arguments, command_line

    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    argv = ["--variant", "feeder", "--grid-loss", "linear", "--actions", "deterministic", "--energy-weight", "5",
            "--ema", "0.8", "--selection", "constrained", "--init-from", "some/dir"]
    line = command_line(parser.parse_args(argv))
    assert command_line(parser.parse_args(line.split()[3:])) == line
    cfg = config_from_args(parser.parse_args(line.split()[3:]))
    assert (cfg.grid_loss, cfg.actions, cfg.w_energy, cfg.ema, cfg.selection) == ("linear", "deterministic", 5.0, 0.8,
                                                                                  "constrained")
    shipped = config_from_args(parser.parse_args(["--variant", "feeder"]))
    assert (shipped.grid_loss, shipped.actions, shipped.w_energy, shipped.selection) == ("feeder", "stochastic", 0.0,
                                                                                        "score")
