"""Faults survived by the env and core: failed resets leave nothing half-done, step before a
reset says ResetNeeded, bad reset options and bad actions are refused by value (issues 9, 15)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gridhvac_env
from gridhvac_env.envs.gym import GridHVACEnv
from gridhvac_env.grid.feeder import Feeder, FeederError
from gridhvac_env.scenarios import DEFAULT_ENV_ID
from gridhvac_env.sim.compose import compose

START, SHORT = 700, 6
KW = {"start_minute": START, "episode_minutes": SHORT}


def _day(env, seed: int, day: str | None = None) -> tuple:
    """Reset with `seed` (and `day`), run SHORT steps of a fixed pattern; everything observed."""
    options = None if day is None else {"day": day}
    obs, info = env.reset(seed=seed, options=options)
    n = env.unwrapped.n_agents
    pattern = np.random.default_rng(11).integers(0, 2, size=(SHORT, n))
    out = [obs]
    for a in pattern:
        obs, reward, _, _, info = env.step(a)
        out += [obs, np.float64(reward)]
    core = env.unwrapped.core
    rec = core.record
    return (np.concatenate([np.ravel(x) for x in out]), rec.node_v_pu.copy(), rec.tap_positions.copy(),
            rec.t_air_c.copy(), info["metrics"], info["day"])


def _same(a: tuple, b: tuple) -> bool:
    return (all(np.array_equal(x, y) for x, y in zip(a[:4], b[:4])) and a[4] == b[4]
            and a[5] == b[5])


def _fail_feeder_reset_once(monkeypatch) -> list[int]:
    calls: list[int] = []
    real = Feeder.reset

    def failing(self, *args, **kwargs):
        if not calls:
            calls.append(1)
            raise FeederError("max control iterations exceeded (injected)")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Feeder, "reset", failing)
    return calls


# --- step before a successful reset -------------------------------------------------------
def test_step_before_reset_raises_reset_needed_in_both_forms_and_the_core():
    env = GridHVACEnv(**KW)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(env.n_agents, dtype=np.int64))
    for what in ("metrics", "timeseries", "oracle"):
        with pytest.raises(gym.error.ResetNeeded, match=what):
            getattr(env, what)()
    penv = gridhvac_env.parallel_env(**KW)
    with pytest.raises(gym.error.ResetNeeded):
        penv.step({a: 0 for a in penv.possible_agents})
    core = compose(**KW)
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        core.step(np.zeros(core.n_homes, dtype=bool))


# --- failed resets -----------------------------------------------------------------------
def test_failed_reset_on_a_bad_day_changes_nothing_then_a_good_reset_equals_a_fresh_env():
    fresh = _day(GridHVACEnv(**KW), seed=3, day="08-04")
    env = GridHVACEnv(**KW)
    env.reset(seed=1)
    env.step(np.ones(env.n_agents, dtype=np.int64))
    core = env.core
    before = (core.day, core.minute, core.steps_done, core.t_air_c.copy(), core.obs.copy())
    with pytest.raises(ValueError, match="unknown day '13-45'"):
        env.reset(seed=3, options={"day": "13-45"})
    assert (core.day, core.minute, core.steps_done) == before[:3]      # the episode is intact
    assert np.array_equal(core.t_air_c, before[3]) and np.array_equal(core.obs, before[4])
    env.step(np.ones(env.n_agents, dtype=np.int64))                    # and goes on
    assert _same(_day(env, seed=3, day="08-04"), fresh)


def test_feeder_error_during_reset_installs_nothing_and_the_next_good_reset_is_clean(monkeypatch):
    fresh = _day(GridHVACEnv(**KW), seed=5, day="08-04")
    env = GridHVACEnv(**KW)
    env.reset(seed=2)                                                   # 07-15
    env.step(np.zeros(env.n_agents, dtype=np.int64))
    data_before = env.core.data
    calls = _fail_feeder_reset_once(monkeypatch)
    with pytest.raises(FeederError, match="injected"):
        env.reset(seed=5, options={"day": "08-04"})
    assert calls == [1]
    assert env.core.data is data_before and env.core.day == "07-15"   # 08-04 not installed
    with pytest.raises(gym.error.ResetNeeded):                          # the episode is over
        env.step(np.zeros(env.n_agents, dtype=np.int64))
    with pytest.raises(gym.error.ResetNeeded):
        env.metrics()
    assert _same(_day(env, seed=5, day="08-04"), fresh)


@pytest.mark.parametrize("fault", ["bad_day", "feeder_error"])
def test_failed_first_reset_through_gym_make_then_good_reset_equals_a_fresh_env(fault, monkeypatch):
    fresh = _day(gym.make(DEFAULT_ENV_ID, **KW), seed=4)
    env = gym.make(DEFAULT_ENV_ID, **KW)             # with the (reset-safe) passive env checker
    if fault == "bad_day":
        with pytest.raises(ValueError, match="unknown day"):
            env.reset(seed=4, options={"day": "7-15"})
    else:
        _fail_feeder_reset_once(monkeypatch)
        with pytest.raises(FeederError):
            env.reset(seed=4)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(env.unwrapped.n_agents, dtype=np.int64))
    assert _same(_day(env, seed=4), fresh)
    assert _same(_day(env, seed=4), fresh)                               # and again


def test_gymnasium_default_checker_is_why_the_ids_use_the_reset_safe_one():
    """Gymnasium 1.4's PassiveEnvChecker marks reset checked before calling the env: after a
    failed first reset, its first step fails for good. If this starts passing, Gymnasium
    fixed it and ResetSafeEnvChecker can go."""
    env = gym.wrappers.PassiveEnvChecker(GridHVACEnv(**KW))
    with pytest.raises(ValueError):
        env.reset(seed=0, options={"day": "13-45"})
    env.reset(seed=0)
    with pytest.raises(TypeError, match="cannot unpack"):
        env.step(np.zeros(env.unwrapped.n_agents, dtype=np.int64))


# --- reset options -----------------------------------------------------------------------
@pytest.mark.parametrize("options, needle", [
    ({"dya": "07-20"}, r"unknown reset option\(s\) \['dya'\]; valid keys: day"),
    ({"day": "07-20", "seed": 3}, r"\['seed'\]; valid keys: day"),
    ({"day": 715}, "unknown day 715"),
    ("07-20", "reset options must be a dict or None, got str"),
])
def test_bad_reset_options_raise_value_error_naming_the_valid_keys(options, needle):
    env = gym.make(DEFAULT_ENV_ID, **KW)
    penv = gridhvac_env.parallel_env(**KW)
    for e in (env, penv):
        with pytest.raises(ValueError, match=needle):
            e.reset(seed=0, options=options)
    # nothing was consumed: the next reset is the same as on a fresh env
    assert _same(_day(env, seed=9, day="07-20"), _day(gym.make(DEFAULT_ENV_ID, **KW), seed=9, day="07-20"))
    obs, _ = penv.reset(seed=0, options={"day": "07-20"})
    assert set(obs) == set(penv.possible_agents)


def test_pettingzoo_probe_option_is_ignored_only_by_the_pettingzoo_form():
    penv = gridhvac_env.parallel_env(**KW)
    penv.reset(seed=0, options={"options": 1})      # what pettingzoo.test.parallel_api_test sends
    with pytest.raises(ValueError, match="options"):
        gym.make(DEFAULT_ENV_ID, **KW).reset(seed=0, options={"options": 1})


# --- actions by value --------------------------------------------------------------------
_INT = ["i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8"]
_FLOAT = ["f2", "f4", "f8"]
_DTYPES = [np.dtype(order + code) for code in _INT + _FLOAT for order in "<>"]


@pytest.fixture(scope="module")
def gym_env():
    return gym.make(DEFAULT_ENV_ID, start_minute=START, episode_minutes=60)


@pytest.mark.parametrize("dtype", _DTYPES, ids=str)
def test_actions_are_checked_by_value_in_every_dtype_and_byte_order(gym_env, dtype):
    env = gym_env.unwrapped
    n = env.n_agents
    gym_env.reset(seed=0)
    pattern = np.arange(n) % 2
    assert np.array_equal(env._check_action(pattern.astype(dtype)), pattern.astype(bool))
    bad_values = [2, 5] + ([-1, -5] if dtype.kind in "if" else []) + ([0.5] if dtype.kind == "f" else [])
    for value in bad_values:
        action = np.where(np.arange(n) == 7, value, 0).astype(dtype)
        with pytest.raises(ValueError, match=r"0 \(off\) or 1 \(on\); invalid at positions \[7\]"):
            gym_env.step(action)
        assert env.core.steps_done == 0                              # nothing simulated
    if dtype.kind == "f":
        with pytest.raises(ValueError, match="NaN"):
            gym_env.step(np.where(np.arange(n) == 3, np.nan, 0).astype(dtype))
    obs, *_ = gym_env.step(pattern.astype(dtype))                    # steps normally afterwards
    assert env.core.steps_done == 1 and np.array_equal(env.core.ac_on, pattern.astype(bool))
    assert env.observation_space.contains(obs)


def test_issue_9_example_big_endian_minus_one_is_refused_and_the_env_goes_on():
    env = gym.make(DEFAULT_ENV_ID, **KW)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="0 \\(off\\) or 1 \\(on\\)"):
        env.step(np.array([-1] * 66, dtype=">i2"))
    obs, reward, *_ = env.step(np.zeros(66, dtype=">i2"))
    assert env.unwrapped.core.steps_done == 1 and np.isfinite(reward)
    assert not env.unwrapped.core.ac_on.any()


@pytest.mark.parametrize("dtype", [">i2", ">i8", "<i4", ">f8"])
def test_parallel_actions_are_checked_by_value_too(dtype):
    penv = gridhvac_env.parallel_env(**KW)
    penv.reset(seed=0)
    agents = penv.possible_agents
    bad = {a: np.array(0, dtype=dtype) for a in agents}
    bad[agents[4]] = np.array(2 if dtype[1] == "u" else -1, dtype=dtype)
    with pytest.raises(ValueError, match=agents[4]):
        penv.step(bad)
    ok = {a: np.array(i % 2, dtype=dtype) for i, a in enumerate(agents)}
    penv.step(ok)
    assert penv.core.steps_done == 1
    assert penv.core.ac_on.tolist() == [bool(i % 2) for i in range(len(agents))]
