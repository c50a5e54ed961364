"""The ecosystem's own API suites and the bad-input contract, over every registered id."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gridhvac_env
from gridhvac_env.envs._base import EpisodeOverError
from gridhvac_env.envs.parallel import GridHVACParallelEnv
from gridhvac_env.scenarios import DEFAULT_ENV_ID, ENV_IDS, ENV_VARIANTS

SHORT = 6  # minutes per test episode (episodes are shortened by `episode_minutes`)
START = 720  # noon: PV is up, so observations and rewards are not trivial

# SB3 recommends a 1-D observation; ours is (n_agents, 155) by design (see docs/env.md).
EXPECTED_SB3_WARNINGS = ("unconventional shape",)


def _is_ours(w: warnings.WarningMessage) -> bool:
    """Warnings about the environment (gymnasium, SB3, pettingzoo), not third-party deprecations."""
    return not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning, FutureWarning))


@pytest.fixture(scope="module", params=ENV_IDS)
def env_id(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def gym_env(env_id):
    env = gym.make(env_id, start_minute=START, episode_minutes=SHORT)
    yield env
    env.close()


@pytest.fixture(scope="module")
def par_env(env_id):
    v = next(v for v in ENV_VARIANTS if v.env_id == env_id)
    return gridhvac_env.parallel_env(scenario=v.scenario, layout=v.layout, start_minute=START,
                                     episode_minutes=SHORT)


def test_gymnasium_check_env_passes_without_warnings(gym_env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(gym_env.unwrapped)
    ours = [str(w.message) for w in caught if _is_ours(w)]
    assert ours == []


def test_sb3_check_env_passes_with_only_the_documented_warning(gym_env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(gym_env.unwrapped)
    ours = [str(w.message) for w in caught if _is_ours(w)]
    unexpected = [m for m in ours if not any(e in m for e in EXPECTED_SB3_WARNINGS)]
    assert unexpected == []


def test_pettingzoo_parallel_api_test(par_env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(par_env, num_cycles=SHORT + 2)
    assert [str(w.message) for w in caught if _is_ours(w)] == []


def test_pettingzoo_parallel_seed_test(env_id):
    v = next(v for v in ENV_VARIANTS if v.env_id == env_id)
    parallel_seed_test(lambda: gridhvac_env.parallel_env(scenario=v.scenario, layout=v.layout,
                                                         start_minute=START, episode_minutes=3))


def _rollout(env, seed: int, actions: np.ndarray):
    obs, _ = env.reset(seed=seed)
    out_obs, out_rew, info = [obs], [], {}
    for a in actions:
        obs, r, _, _, info = env.step(a)
        out_obs.append(obs)
        out_rew.append(r)
    return np.stack(out_obs), np.array(out_rew), info["metrics"]


def test_same_seed_same_numbers_bit_for_bit_and_other_seed_differs(env_id, gym_env):
    other = gym.make(env_id, start_minute=START, episode_minutes=SHORT)
    n = gym_env.unwrapped.n_agents
    actions = np.random.default_rng(3).integers(0, 2, size=(SHORT, n))
    obs1, rew1, met1 = _rollout(gym_env, 7, actions)
    obs2, rew2, met2 = _rollout(other, 7, actions)
    assert np.array_equal(obs1, obs2)
    assert np.array_equal(rew1, rew2)
    assert met1 == met2
    obs3, rew3, _ = _rollout(other, 8, actions)
    assert not np.array_equal(obs1, obs3)
    assert not np.array_equal(rew1, rew3)


@pytest.mark.parametrize(
    "bad, needle",
    [
        ("shape", "shape"),
        ("string", "0 or 1"),
        ("value", r"0 \(off\) or 1 \(on\)"),
        ("nan", "NaN"),
        ("none", "shape"),
        ("negative", r"0 \(off\) or 1 \(on\)"),
    ],
)
def test_gym_bad_action_raises_value_error_naming_it_and_env_stays_usable(gym_env, bad, needle):
    env = gym_env.unwrapped
    n = env.n_agents
    obs0, _ = env.reset(seed=1)
    actions = {
        "shape": np.zeros(n + 1, dtype=np.int64),
        "string": np.array(["on"] * n),
        "value": np.full(n, 2),
        "nan": np.where(np.arange(n) == 3, np.nan, 0.0),
        "none": None,
        "negative": -np.ones(n, dtype=np.int64),
    }[bad]
    with pytest.raises(ValueError, match=needle):
        env.step(actions)
    assert env.core.steps_done == 0  # nothing was simulated
    obs, _, _, _, _ = env.step(np.zeros(n, dtype=np.int64))
    assert env.observation_space.contains(obs)


def test_gym_float_zero_one_actions_are_accepted(gym_env):
    env = gym_env.unwrapped
    env.reset(seed=1)
    obs, _, _, _, _ = env.step(np.ones(env.n_agents, dtype=np.float32))
    assert env.observation_space.contains(obs)


def test_gym_step_after_episode_end_raises_then_reset_works(gym_env):
    env = gym_env.unwrapped
    env.reset(seed=2)
    zeros = np.zeros(env.n_agents, dtype=np.int64)
    truncated = False
    while not truncated:
        _, _, _, truncated, info = env.step(zeros)
    assert "metrics" in info
    with pytest.raises(ValueError, match="episode ended"):
        env.step(zeros)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(zeros)
    env.reset(seed=2)
    env.step(zeros)


@pytest.mark.parametrize("case", ["missing", "unknown", "nan", "value", "array"])
def test_parallel_bad_actions_raise_value_error_naming_agents(par_env, case):
    par_env.reset(seed=0)
    agents = list(par_env.agents)
    actions = {a: 0 for a in agents}
    if case == "missing":
        del actions[agents[5]]
        needle = agents[5]
    elif case == "unknown":
        actions["s999_00"] = 1
        needle = "s999_00"
    elif case == "nan":
        actions[agents[2]] = float("nan")
        needle = "NaN"
    elif case == "value":
        actions[agents[4]] = 3
        needle = agents[4]
    else:
        actions[agents[1]] = np.array([0, 1])
        needle = "scalar"
    with pytest.raises(ValueError, match=needle):
        par_env.step(actions)
    obs, rewards, _, _, _ = par_env.step({a: 0 for a in agents})
    assert set(obs) == set(agents) and set(rewards) == set(agents)


def test_parallel_step_after_end_raises(par_env):
    par_env.reset(seed=0)
    for _ in range(SHORT):
        actions = {a: 1 for a in par_env.agents}
        _, _, _, truncations, infos = par_env.step(actions)
    assert all(truncations.values()) and par_env.agents == []
    assert all("metrics" in i for i in infos.values())
    with pytest.raises(ValueError, match="episode ended"):
        par_env.step({})
    par_env.reset(seed=0)
    assert par_env.agents == par_env.possible_agents


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"scenario": "foo"}, "unknown scenario 'foo'; valid scenarios: nosync, sync, spread"),
        ({"layout": "bar"}, "unknown layout 'bar'; valid layouts: paper, individual"),
        ({"home_seed": "x"}, "home_seed"),
        ({"day": "13-45"}, "unknown day"),
        ({"reward": "nope"}, "unknown reward 'nope'"),
        ({"episode_minutes": 1}, "episode_minutes"),
        ({"start_minute": 1440}, "start_minute"),
        ({"start_minute": 1439}, "fewer than 2 minutes"),
        ({"render_mode": "bogus"}, "render_mode"),
        ({"forecast": "psychic"}, "unknown forecast 'psychic'; valid: perfect, noisy"),
        ({"forecast": {"sigma": 1.0}}, "unknown noisy-forecast parameters"),
        ({"foo": 1}, r"unknown keyword argument\(s\) \['foo'\].*valid: scenario, layout, day"),
        ({"dya": "07-15"}, r"\['dya'\].*valid: .*day.*pv_resolution"),
        ({"pv_resolution": "5min"}, "unknown pv_resolution '5min'; valid: 1min, 5min-hold, 5min-linear"),
        ({"load_sizing": "peak"}, "unknown load_sizing 'peak'; valid: instances, table_iv"),
        ({"pv_timing": "late"}, "unknown pv_timing 'late'; valid: paper, spread"),
        ({"pv_spread_max_min": 3}, "pv_spread_max_min applies only with pv_timing='spread'"),
        ({"pv_timing": "spread", "pv_spread_max_min": 61}, r"pv_spread_max_min must be in \[0, 60\]"),
        ({"pv_timing": "spread", "pv_spread_max_min": 2.5}, "pv_spread_max_min must be an int"),
        ({"regulator_delay_s": {"RG12": 30}}, r"unknown regulator bank\(s\) \['RG12'\].*valid: RG10, RG11"),
        ({"regulator_delay_s": {"RG10": -1}}, r"regulator_delay_s\['RG10'\] must be finite seconds >= 0"),
        ({"regulator_delay_s": {"RG10": float("nan")}}, "must be finite seconds"),
        ({"regulator_delay_s": 30}, "regulator_delay_s must be a dict"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*render_mode:UserWarning")
def test_bad_configuration_raises_value_error_naming_it(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        gym.make(DEFAULT_ENV_ID, **kwargs)
    with pytest.raises(ValueError, match=needle):
        gridhvac_env.parallel_env(**kwargs)
    with pytest.raises(ValueError, match=needle):
        GridHVACParallelEnv(**kwargs)


def test_episode_over_error_is_both_value_error_and_reset_needed():
    assert issubclass(EpisodeOverError, ValueError)
    assert issubclass(EpisodeOverError, gym.error.ResetNeeded)


def _noon_observations(forecast, seed: int, steps: int = 3) -> list[np.ndarray]:
    env = gym.make(DEFAULT_ENV_ID, start_minute=START, episode_minutes=SHORT,
                   forecast=forecast)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(np.zeros(env.unwrapped.n_agents, dtype=np.int64))
        out.append(obs)
    env.close()
    return out


def test_forecast_perfect_is_the_default_and_unchanged():
    from gridhvac_env import observation as ob

    default = _noon_observations("perfect", seed=4)
    env = gym.make(DEFAULT_ENV_ID, start_minute=START, episode_minutes=SHORT)
    obs, _ = env.reset(seed=4)
    assert np.array_equal(obs, default[0])                     # kwarg default is "perfect"
    core = env.unwrapped.core
    li, m = core.load_index, core.minute
    want = core.data.obs_exogenous[m][li]                       # the true future windows
    assert np.array_equal(obs[:, ob.T_OUT], want[:, :ob.T_OUT.stop - ob.T_OUT.start])
    env.close()


def test_forecast_noisy_is_seeded_differs_from_perfect_and_exact_at_lead_0():
    from gridhvac_env import observation as ob

    perfect = _noon_observations("perfect", seed=4)
    noisy = _noon_observations("noisy", seed=4)
    again = _noon_observations("noisy", seed=4)
    other = _noon_observations("noisy", seed=5)
    for p, a, b, c in zip(perfect, noisy, again, other):
        assert np.array_equal(a, b)                                # deterministic given the seed
        assert not np.array_equal(a, c)                            # the seed matters
        for field in (ob.T_OUT, ob.PV_FRACTION):
            assert np.array_equal(a[:, field.start], p[:, field.start])   # lead 0 exact
            assert not np.array_equal(a[:, field], p[:, field])           # later leads noisy
        assert a.min() >= 0.0 and a.max() <= 1.0
        rest = np.r_[0:ob.T_OUT.start, ob.TIME_OF_DAY:ob.OBS_DIM]          # home state, time
        assert np.array_equal(a[:, rest], p[:, rest])
    # the noise grows with lead time (PV at noon and outdoor temperature)
    d = np.abs(noisy[0] - perfect[0])
    assert d[:, ob.T_OUT][:, 1:5].mean() < d[:, ob.T_OUT][:, -5:].mean()
    assert d[:, ob.PV_FRACTION][:, 1:5].mean() < d[:, ob.PV_FRACTION][:, -5:].mean()


def test_forecast_noisy_leaves_the_simulation_and_rewards_unchanged():
    def run(forecast):
        env = gym.make(DEFAULT_ENV_ID, start_minute=START, episode_minutes=SHORT,
                       forecast=forecast)
        env.reset(seed=2)
        rewards = [env.step(np.ones(env.unwrapped.n_agents, dtype=np.int64))[1] for _ in range(SHORT)]
        m = env.unwrapped.metrics()
        env.close()
        return rewards, m
    (r_p, m_p), (r_n, m_n) = run("perfect"), run({"sigma_t_out_c": 2.0, "rho": 0.5})
    assert r_p == r_n and m_p == m_n
