"""The ``feeder`` DPC variant (agent ``dpc-feeder``): its training loss reaches the policy through
the torch feeder (finite differences), its training simulator is the env, and its shipped weights
load and act in both env forms and in the batched env."""

from __future__ import annotations

import numpy as np
import pytest

from _weights_checks import check_shipped_card, run_gymnasium_episode, run_pettingzoo_episode

from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS

from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.dpc.feeder_policy import (DPCFeederAgent, N_INPUTS, clock_one_hot, policy_input,
                                                    shipped_feeder_dir)

torch = pytest.importorskip("torch")

H = HORIZON_STEPS


def _tiny(window_min=6):
    from gridhvac_env.agents.dpc.feeder_train import FeederTrainConfig, Policy, make_core

    cfg = FeederTrainConfig(feeders_per_batch=2, burn_in_min=3, window_min=window_min)
    core = make_core("nosync", "paper", [1000, 1001], dtype=torch.float64)
    return cfg, core, Policy(0)


def _loss(policy, core, cfg, soft=True):
    from gridhvac_env.agents.dpc.feeder_train import window_loss

    return window_loss(policy, core, cfg, np.random.default_rng(5), ["07-02", "07-03"], 900, soft=soft,
                       noise=torch.Generator().manual_seed(7))


# -- the gradient ---------------------------------------------------------------------------------
def test_feeder_loss_gradient_reaches_the_policy_parameters_as_finite_differences_say():
    torch.set_num_threads(1)
    cfg, core, policy = _tiny()
    params = list(policy.parameters())
    gen = torch.Generator().manual_seed(3)
    direction = [torch.randn(p.shape, generator=gen, dtype=p.dtype) for p in params]

    def directional(part: str) -> tuple[float, float]:
        policy.zero_grad()
        getattr(_loss(policy, core, cfg), part).backward()
        assert all(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in params)
        auto = sum(float((p.grad * d).sum()) for p, d in zip(params, direction))
        h = 1e-5
        values = []
        with torch.no_grad():
            for sign in (1.0, -2.0):
                for p, d in zip(params, direction):
                    p.add_(sign * h * d)
                values.append(float(getattr(_loss(policy, core, cfg), part)))
            for p, d in zip(params, direction):
                p.add_(h * d)
        return auto, (values[0] - values[1]) / (2 * h)

    for part, rel_tol in (("total", 0.02), ("vfi", 0.01), ("band", 0.02)):
        auto, fd = directional(part)
        assert fd != 0.0, part
        assert abs(auto - fd) <= rel_tol * abs(fd), (part, auto, fd)


def test_training_shadow_homes_are_the_env_homes():
    cfg, core, policy = _tiny(window_min=8)
    with torch.no_grad():
        wl = _loss(policy, core, cfg, soft=False)
    np.testing.assert_allclose(wl.t_air_end_c.numpy(), core.home_state[0], atol=1e-9)
    assert wl.home_minutes == 8 * 2 * core.n_homes


# -- the policy input and the agent --------------------------------------------------------------
def _homes(n, archetype=3):
    return [HomeInfo(agent=f"h{i:03d}", load="S890", bus="890", archetype=archetype, weight=1.0) for i in range(n)]


def _same_observations(n, minute=700, t_in_c=24.0):
    obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
    ob.build_observations(obs, t_in_c=np.full(n, t_in_c), comfort_low_c=np.full(H, 23.0),
                          comfort_high_c=np.full(H, 25.0), t_out_c=np.full(H, 30.0), pv_fraction=np.full(H, 0.5),
                          pv_signal=np.zeros(H), minute=minute, ac_on=np.zeros(n), locked=np.zeros(n),
                          v_bus_pu=np.ones(n))
    return obs


def test_policy_input_is_the_same_in_numpy_and_torch():
    obs = _same_observations(5).astype(np.float64)
    obs[:, ob.T_IN] = np.linspace(0.45, 0.52, 5)
    clock = clock_one_hot(701, np.arange(5))
    x_np = policy_input(obs, clock)
    x_t = policy_input(torch.as_tensor(obs), torch.as_tensor(clock, dtype=torch.float64), lambda xs: torch.cat(xs, 1))
    assert x_np.shape == (5, N_INPUTS)
    np.testing.assert_allclose(x_t.numpy(), x_np, rtol=0, atol=1e-12)
    assert np.all(clock.sum(axis=1) == 2) and np.all(clock[:, 701 % 6] == 1)


def test_identical_homes_act_differently_and_a_seed_repeats_its_actions():
    homes = _homes(40)
    agent = DPCFeederAgent(homes)
    temps = np.linspace(22.5, 26.0, 36)                  # the off-state home from below to above its band
    p = np.array([agent.probability(_same_observations(40, 700, t)).mean() for t in temps])
    t_mid = float(temps[np.argmin(np.abs(p - 0.5))])
    assert 0.05 < p[np.argmin(np.abs(p - 0.5))] < 0.95, p      # somewhere the policy is not sure
    runs = []
    for _ in range(2):
        agent.reset(seed=11)
        runs.append(np.stack([agent.act_array(_same_observations(40, m, t_mid)) for m in range(700, 730)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert len({tuple(col) for col in runs[0].T}) > 1, "identical homes took identical actions every minute"


# -- shipped weights -----------------------------------------------------------------------------
def test_shipped_card_records_the_train_command_and_validation():
    card = check_shipped_card(shipped_feeder_dir(), "gridhvac train dpc --variant feeder")
    assert card["run"]["cpu_s"] > 0


def test_dpc_feeder_acts_in_the_gymnasium_form():
    from gridhvac_env.scenarios import env_id

    run_gymnasium_episode("dpc-feeder", env_id("nosync", "paper"), 6)


def test_dpc_feeder_acts_in_the_pettingzoo_form():
    run_pettingzoo_episode("dpc-feeder", 4)


def test_dpc_feeder_acts_in_the_batched_env():
    import gymnasium as gym

    import gridhvac_env  # noqa: F401
    from gridhvac_env.scenarios import batched_env_id

    env = gym.make_vec(batched_env_id("nosync"), num_envs=3, days=["07-15", "07-20", "07-15"],
                       start_minute=700, episode_minutes=4)
    agent = DPCFeederAgent(env.agent_metadata())
    obs, _ = env.reset(seed=0)
    for _ in range(4):
        flat = obs.reshape(-1, obs.shape[-1])
        a = np.stack([agent.act_array(o) for o in obs])                     # one sub-env at a time
        assert a.shape == obs.shape[:-1] and set(np.unique(a)) <= {0, 1} and flat.shape[1] == ob.OBS_DIM
        obs, rewards, _, truncated, _ = env.step(a)
    assert truncated.all() and np.isfinite(rewards).all()
    env.close()


def test_dpc_feeder_passes_the_autonomy_probe():
    from gridhvac_env.leaderboard.tracks import autonomy_probe

    assert autonomy_probe("dpc-feeder") == []


def test_train_feeder_rejects_options_of_other_variants(capsys):
    from gridhvac_env.cli import main

    for argv, what in ((["--variant", "feeder", "--archetypes", "3"], "--archetypes"),
                       (["--variant", "feeder", "--policy-epochs", "2"], "--policy-epochs"),
                       (["--variant", "grid", "--vfi-weight", "1"], "--vfi-weight"),
                       (["--cpu-budget-s", "5"], "--cpu-budget-s")):
        rc = main(["train", "dpc", *argv, "--no-progress", "--out", "/nonexistent/never"])
        err = capsys.readouterr().err
        assert rc == 2 and what in err and err.startswith("gridhvac: error:"), (argv, err)
