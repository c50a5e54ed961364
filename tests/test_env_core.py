"""Behaviour of the co-simulation step: physics, observation, reward, metrics, errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gridhvac_env
from gridhvac_env import metrics as gm
from gridhvac_env import observation as ob
from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.envs.episode import columns
from gridhvac_env.envs.gym import GridHVACEnv
from gridhvac_env.grid.feeder import FeederError
from gridhvac_env.homes import HomeThermalModel
from gridhvac_env.rewards import RewardInputs, linear_comfort_reward
from gridhvac_env.scenarios import ENV_IDS, env_id

START, SHORT = 700, 8


@pytest.fixture(scope="module")
def env() -> GridHVACEnv:
    return GridHVACEnv(start_minute=START, episode_minutes=SHORT)


def _random_actions(n: int, steps: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 2, size=(steps, n))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_metrics_equal_recomputation_from_timeseries(env_id):
    env = gym.make(env_id, start_minute=START, episode_minutes=SHORT).unwrapped
    env.reset(seed=4)
    for a in _random_actions(env.n_agents, SHORT):
        _, _, _, truncated, info = env.step(a)
    assert truncated
    ts = env.timeseries(homes="all")
    f, t = env.core.feeder, env.core.tables
    homes = list(columns(ts, "t_in_c").columns)
    assert homes == list(env.possible_agents)
    recomputed = gm.episode_metrics(
        voltages_pu=columns(ts, "v_pu").to_numpy(), node_bus_index=f.node_bus_index,
        bus_names=f.bus_names, customer_node_mask=f.customer_node_mask,
        tap_positions=columns(ts, "tap").to_numpy(), regulator_names=f.regulator_names,
        residential_kw=columns(ts, "res_kw").to_numpy(), pv_kw=columns(ts, "pv_kw").to_numpy(),
        pv_load_index=t.pv_load_index, load_names=t.load_names,
        initial_taps=np.array(list(ts.attrs["initial_taps"].values())),
        t_air_c=columns(ts, "t_in_c").to_numpy(),
        comfort_low_c=np.array([ts.attrs["comfort_low_c"][h] for h in homes]),
        comfort_high_c=np.array([ts.attrs["comfort_high_c"][h] for h in homes]),
        home_weight=np.array([ts.attrs["home_weight"][h] for h in homes]),
        hvac_kw=columns(ts, "hvac_kw").to_numpy(),
        ac_on=columns(ts, "ac_on").to_numpy().astype(bool),
        initial_ac_on=np.array([ts.attrs["initial_ac_on"][h] for h in homes], dtype=bool),
        home_load_index=np.array([list(t.load_names).index(ts.attrs["home_load"][h]) for h in homes]),
    )
    extra = {}
    if env.core.feeder.inverter_control != "none":   # the inverter-control ids add their keys
        extra = gm.inverter_metrics(columns(ts, "inverter_kvar").to_numpy(), columns(ts, "pv_kw").to_numpy(),
                                    columns(ts, "pv_out_kw").to_numpy(), ts["losses_kw"].to_numpy())
    # the env's metrics are the recomputation plus the episode's data options
    assert info["metrics"] == {**recomputed, **extra, "data_options": env.data_options()} == env.metrics()
    assert ts.attrs["data_options"] == env.data_options()
    assert set(recomputed) == {
        "net_energy_kwh", "net_energy_kwh_by_bus", "pv_exported_kwh", "self_consumption",
        "vfi_mean", "vfi_by_bus", "vfi_tap_minutes_share", "violations", "tap_changes_total",
        "tap_changes_by_regulator", "comfort_hot_deg_h", "comfort_cold_deg_h",
        "comfort_violation_deg_h", "hvac_energy_kwh", "synchrony", "steps"}
    # an independent look at the same frame: net energy = Σ max(net, 0) Δt
    net = columns(ts, "net_kw").clip(lower=0).to_numpy().sum() / 60.0
    assert recomputed["net_energy_kwh"] == pytest.approx(net, rel=1e-12)
    assert recomputed["steps"] == SHORT


def test_step_reproduces_the_home_thermal_model_and_lockout_bit_for_bit(env):
    env.reset(seed=0)
    core = env.core
    n_over = 0
    for a in _random_actions(env.n_agents, SHORT, seed=1):
        o = env.oracle()
        applied, overridden, minutes = o.lockout.apply(a.astype(bool), o.ac_on, o.minutes_in_state)
        m = o.minute
        want_air, want_mass, want_kw = HomeThermalModel(o.population.params).step(
            o.t_air_c, o.t_mass_c, applied, o.t_out_c[m], o.ghi_w_m2[m], o.internal_w[m])
        env.step(a)
        k = core.steps_done - 1
        assert np.array_equal(core.t_air_c, want_air)
        assert np.array_equal(core.t_mass_c, want_mass)
        assert np.array_equal(core.record.hvac_kw[k], want_kw)
        assert np.array_equal(core.ac_on, applied)
        assert np.array_equal(core.overridden, overridden) and np.array_equal(core.minutes_in_state, minutes)
        n_over += int(overridden.sum())
    assert n_over > 0  # random toggling does hit the lockout


def test_observation_is_build_observations_of_the_true_state(env):
    env.reset(seed=2)
    for a in _random_actions(env.n_agents, 3, seed=2):
        obs, *_ = env.step(a)
    o = env.oracle()
    m, h = o.minute, ob.HORIZON_STEPS
    want = np.zeros_like(obs)
    ob.build_observations(
        want, t_in_c=o.t_air_c, comfort_low_c=np.repeat(o.comfort_low_c[:, None], h, 1),
        comfort_high_c=np.repeat(o.comfort_high_c[:, None], h, 1), t_out_c=o.t_out_c[m:m + h],
        pv_fraction=o.pv_fraction[m:m + h].T, pv_signal=o.pv_signal[m:m + h].T, minute=m,
        ac_on=o.ac_on, locked=o.locked, v_bus_pu=env.core.feeder.load_voltages_pu()[env.core.load_index])
    assert np.array_equal(obs, want)
    assert obs[:, ob.PV_FRACTION].max() > 0.1  # noon: the sun is up


def test_reward_is_minus_the_dpc_objective_of_the_minute(env):
    env.reset(seed=3)
    core = env.core
    prev_on = core.ac_on.astype(float)
    for a in _random_actions(env.n_agents, 4, seed=3):
        m = core.minute
        _, reward, _, _, info = env.step(a)
        pvf = core.data.pv_fraction_home_major
        inputs = RewardInputs(
            ac_on=core.ac_on.astype(float), ac_on_prev=prev_on, pv_fraction=pvf[:, m],
            pv_fraction_prev=pvf[:, m - 1], pv_signal=np.zeros(env.n_agents),
            pv_signal_prev=np.zeros(env.n_agents), comfort_violation_c=info["comfort_violation_c"],
            v_bus_pu=np.ones(env.n_agents))
        want = linear_comfort_reward(inputs)
        assert np.allclose(core.rewards, want, rtol=0, atol=1e-12)
        assert reward == pytest.approx(want.mean(), abs=1e-12)
        prev_on = core.ac_on.astype(float)


def test_lockout_overrides_fast_toggling_and_says_so(env):
    env.reset(seed=5)
    n = env.n_agents
    env.step(np.ones(n, dtype=np.int64))   # every home on (from off: allowed)
    _, _, _, _, info = env.step(np.zeros(n, dtype=np.int64))  # off again after 1 minute
    assert info["overridden"].all() and info["n_overridden"] == n
    assert env.core.ac_on.all()           # the lockout kept them on
    obs, *_ = env.step(np.ones(n, dtype=np.int64))
    assert (obs[:, ob.LOCKED] == 1).all() and (obs[:, ob.AC_ON] == 1).all()


def test_grid_reward_penalizes_voltage_deviation_more_than_dpc():
    a = GridHVACEnv(start_minute=START, episode_minutes=3, reward="linear_comfort")
    b = GridHVACEnv(start_minute=START, episode_minutes=3, reward="grid")
    a.reset(seed=0)
    b.reset(seed=0)
    ones = np.ones(a.n_agents, dtype=np.int64)
    _, ra, *_ = a.step(ones)
    _, rb, *_ = b.step(ones)
    dev = np.abs(b.core.v_home_pu - 1.0) / 0.05
    assert rb == pytest.approx(ra - dev.mean(), abs=1e-12) and rb < ra


def test_custom_reward_callable_is_used():
    env = GridHVACEnv(start_minute=START, episode_minutes=3, reward=lambda ri: -ri.ac_on * 2.0)
    env.reset(seed=0)
    _, r, *_ = env.step(np.ones(env.n_agents, dtype=np.int64))
    assert r == -2.0


def test_feeder_error_names_the_step_and_leaves_homes_untouched(env, monkeypatch):
    env.reset(seed=6)
    zeros = np.zeros(env.n_agents, dtype=np.int64)
    env.step(zeros)
    before = env.oracle()

    def failing_step(residential_kw, pv_kw, **kwargs):
        raise FeederError("power flow did not converge", step=env.core.feeder.step_count)

    monkeypatch.setattr(env.core.feeder, "step", failing_step)
    with pytest.raises(FeederError, match="did not converge.*episode step 1") as err:
        env.step(zeros)
    assert err.value.step == START + 1
    after = env.oracle()
    assert env.core.steps_done == 1
    assert np.array_equal(before.t_air_c, after.t_air_c) and after.minute == before.minute
    monkeypatch.undo()
    env.step(zeros)                      # the episode goes on
    assert env.core.steps_done == 2


def test_agent_metadata_matches_possible_agents_and_table_iv():
    penv = gridhvac_env.parallel_env(episode_minutes=2)
    genv = GridHVACEnv(episode_minutes=2)
    meta = penv.agent_metadata()
    assert [h.agent for h in meta] == penv.possible_agents == genv.possible_agents
    assert meta == genv.agent_metadata()
    assert all(isinstance(h, HomeInfo) for h in meta)
    s890 = [h for h in meta if h.load == "S890"]
    assert len(s890) == 15 and {h.weight for h in s890} == {4.0} and s890[0].bus == "890"
    assert len(meta) == 66                      # Σ n_models of Table IV
    ind = gridhvac_env.parallel_env(layout="individual", episode_minutes=2).agent_metadata()
    assert sum(h.weight for h in ind) == sum(h.weight for h in meta)  # the same represented homes


def test_gym_make_passes_kwargs_through():
    env = gym.make(env_id("sync"), layout="individual", day="08-04", home_seed=3,
                   reward="grid", episode_minutes=5).unwrapped
    assert (env.scenario_name, env.layout, env.core.home_seed) == ("sync", "individual", 3)
    assert env.core.episode_minutes == 5
    _, info = env.reset(seed=0)
    assert info["day"] == "08-04"
    _, info = env.reset(seed=0, options={"day": "07-20"})
    assert info["day"] == "07-20"


def test_day_list_draws_from_the_reset_seed():
    env = GridHVACEnv(day="training", episode_minutes=2)
    days = [env.reset(seed=s)[1]["day"] for s in range(6)]
    assert days == [env.reset(seed=s)[1]["day"] for s in range(6)]
    assert len(set(days)) > 1


def test_oracle_view_is_read_only_and_covers_the_horizon_tail(env):
    env.reset(seed=0)
    o = env.oracle()
    assert o.t_out_c.shape == (1440 + 30,) and o.pv_kw.shape == (1470, 18)
    assert o.internal_w.shape == (1470, env.n_agents) and o.minute == START
    with pytest.raises(ValueError):
        o.t_air_c[0] = 99.0
    with pytest.raises(ValueError):
        o.pv_kw[0, 0] = 1.0


def test_rgb_render_frame():
    from gymnasium.utils.env_checker import check_env

    env = GridHVACEnv(episode_minutes=3, render_mode="rgb_array")
    check_env(env)  # includes the render checks
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 480, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3


def test_timeseries_has_the_documented_columns(env):
    env.reset(seed=0)
    for a in _random_actions(env.n_agents, 3):
        env.step(a)
    ts = env.timeseries()
    assert list(ts.index) == [START, START + 1, START + 2]
    assert columns(ts, "v_pu").shape[1] == len(env.core.feeder.node_names)
    assert columns(ts, "res_kw").shape[1] == 14 and columns(ts, "pv_kw").shape[1] == 18
    assert columns(ts, "tap").shape[1] == 6 and columns(ts, "t_in_c").shape[1] == 14
    assert np.allclose(columns(ts, "net_kw"), columns(ts, "res_kw") - columns(ts, "pvload_kw"))
    assert (ts["hvac_kw_total"] >= 0).all() and "s890_00" in columns(ts, "t_in_c")


def test_fast_lockout_flag_equals_the_thermostat_rule(env):
    env.reset(seed=8)
    core = env.core
    seen = set()
    for a in _random_actions(env.n_agents, SHORT, seed=8):
        env.step(a)
        want = core.lockout.locked(core.ac_on, core.minutes_in_state)
        assert np.array_equal(core.locked(), want)
        seen |= set(want.tolist())
    assert seen == {True, False}


def test_custom_reward_of_the_wrong_shape_is_refused_at_reset():
    env = GridHVACEnv(episode_minutes=3, reward=lambda ri: np.zeros(3))
    with pytest.raises(ValueError, match=r"reward function returned shape \(3,\)"):
        env.reset(seed=0)
