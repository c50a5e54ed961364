"""The batched env (GridHVAC-Batched-*): against the OpenDSS env at B = 1, the VectorEnv API,
seeding, per-sub-env days and home seeds, errors. Quick tests use short windows; the whole
deadband day against the OpenDSS env is slow-marked."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env import observation as ob
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.envs.batched import BatchedGridHVACEnv, BatchedGridHVACVectorEnv
from gridhvac_env.scenarios import BATCHED_ENV_IDS, ENV_VARIANTS, batched_env_id, env_id

WINDOW = {"start_minute": 960, "episode_minutes": 20}          # 16:00: PV ramping, regulators moving
V_TOL_PU = 1e-4


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def _run_pair(batched, reference, seed: int):
    """Step both single envs with the deadband agent acting on the OpenDSS env's observations;
    return the last observations, every reward pair, and both metrics."""
    agent = DeadbandAgent(reference.unwrapped.agent_metadata())
    o_b, _ = batched.reset(seed=seed)
    o_r, _ = reference.reset(seed=seed)
    rewards, obs_diff = [], [np.abs(o_b - o_r)]
    done = False
    while not done:
        action = agent.act_array(o_r)
        o_b, r_b, _, done, info_b = batched.step(action)
        o_r, r_r, _, _, info_r = reference.step(action)
        rewards.append((r_b, r_r))
        obs_diff.append(np.abs(o_b - o_r))
    return np.array(obs_diff), np.array(rewards), info_b["metrics"], info_r["metrics"]


def assert_metrics_match(m_b: dict, m_r: dict, v_tol: float = V_TOL_PU, tap_pct: float = 0.0,
                         count_pct: float = 0.0) -> None:
    """Everything not derived from voltages equal; voltage-derived values within `v_tol`; tap
    totals within `tap_pct` %; limit-violation counts and minutes within `count_pct` %."""
    fb, fr = _flat(m_b), _flat(m_r)
    assert fb.keys() == fr.keys()
    for key, ref in fr.items():
        got = fb[key]
        if key.startswith("tap_changes"):
            assert abs(got - ref) <= tap_pct / 100.0 * max(ref, 1), key
        elif key == "vfi_tap_minutes_share":                  # a share of the voltage variation
            assert got == pytest.approx(ref, rel=1e-3), key
        elif key.startswith(("vfi", "violations.max_pu", "violations.min_pu", "violations.over.max_pu",
                             "violations.under.min_pu")):
            assert got == pytest.approx(ref, abs=v_tol), key
        elif key.startswith("violations"):                  # counts and minutes
            assert abs(got - ref) <= count_pct / 100.0 * max(ref, 1), key
        else:
            assert got == ref, key


# --- ids ----------------------------------------------------------------------------------------
def test_batched_ids_come_from_the_scenario_table():
    assert batched_env_id("nosync") == "GridHVAC-Batched-NoSync-v1"
    assert batched_env_id("sync") == "GridHVAC-Batched-Sync-v1"
    assert len(BATCHED_ENV_IDS) == len([v for v in ENV_VARIANTS if "IEEE123" not in v.env_id
                                        and "-VoltVar" not in v.env_id])   # torch: unity-pf PV only
    for name in BATCHED_ENV_IDS:
        spec = gym.spec(name)
        assert spec.vector_entry_point.endswith("BatchedGridHVACVectorEnv")
        assert spec.entry_point.endswith("BatchedGridHVACEnv")
    with pytest.raises(ValueError, match="no batched env"):
        batched_env_id("ieee123_nosync")


# --- against the OpenDSS env ------------------------------------------------------------------
def test_one_sub_env_matches_the_opendss_env_on_a_window():
    """B = 1, same seed, the deadband agent: observations equal but the bus voltage (within
    1e-4 p.u.), rewards equal, metrics equal but the voltage-derived values (within 1e-4 p.u.)."""
    batched = gym.make(batched_env_id("nosync"), dtype="float64", **WINDOW)
    reference = gym.make(env_id("nosync"), **WINDOW)
    diff, rewards, m_b, m_r = _run_pair(batched, reference, seed=3)
    others = np.delete(diff, ob.V_BUS, axis=-1)
    assert others.max() == 0.0
    assert diff[..., ob.V_BUS].max() <= V_TOL_PU / (ob.V_MAX_PU - ob.V_MIN_PU)
    assert np.array_equal(rewards[:, 0], rewards[:, 1])
    assert m_r["tap_changes_total"] > 0                 # the regulators moved in the window
    assert_metrics_match(m_b, m_r)
    batched.close()
    reference.close()


def test_per_sub_env_days_and_home_seeds_match_the_opendss_env():
    """Sub-env i of a vector env is the OpenDSS env with day i and home seed i, reset with seed + i."""
    window = {"start_minute": 700, "episode_minutes": 6}
    vec = gym.make_vec(batched_env_id("sync"), num_envs=2, days=["07-15", "07-20"], home_seeds=[0, 4], **window)
    obs, info = vec.reset(seed=10)
    assert list(info["day"]) == ["07-15", "07-20"]
    assert vec.agent_metadata(0) != vec.agent_metadata(1)           # different home seeds
    ref = gym.make(env_id("sync"), day="07-20", home_seed=4, **window)
    o_r, _ = ref.reset(seed=11)
    agent = DeadbandAgent(ref.unwrapped.agent_metadata())
    for _ in range(window["episode_minutes"]):
        assert np.abs(np.delete(obs[1] - o_r, ob.V_BUS, axis=-1)).max() == 0.0
        assert np.abs(obs[1][:, ob.V_BUS] - o_r[:, ob.V_BUS]).max() <= 1e-3
        a1 = agent.act_array(o_r)
        actions = np.stack([DeadbandAgent(vec.agent_metadata(0)).act_array(obs[0]), a1])
        obs, rewards, _, _, _ = vec.step(actions)
        o_r, r_r, _, _, _ = ref.step(a1)
        assert rewards[1] == r_r
    assert_metrics_match(vec.metrics(1), ref.unwrapped.metrics())
    vec.close()
    ref.close()


# --- the VectorEnv API ---------------------------------------------------------------------------
def test_vector_env_spaces_shapes_and_next_step_autoreset():
    vec = gym.make_vec(batched_env_id("nosync"), num_envs=3, start_minute=600, episode_minutes=3)
    assert isinstance(vec, BatchedGridHVACVectorEnv) and vec.num_envs == 3
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    n = vec.n_agents
    assert vec.single_observation_space.shape == (n, ob.OBS_DIM)
    assert vec.observation_space.shape == (3, n, ob.OBS_DIM) and vec.action_space.shape == (3, n)
    obs, info = vec.reset(seed=0)
    assert obs in vec.observation_space and info["_day"].all() and list(info["step"]) == [0, 0, 0]
    for k in range(3):
        obs, rew, term, trunc, info = vec.step(vec.action_space.sample())
        assert obs in vec.observation_space and rew.shape == (3,) and rew.dtype == np.float64
        assert not term.any() and trunc.all() == (k == 2)
        assert info["comfort_violation_c"].shape == (3, n) and info["n_overridden"].shape == (3,)
    assert len(vec.metrics()) == 3 and vec.metrics(2)["tap_changes_total"] >= 0
    obs, rew, term, trunc, info = vec.step(vec.action_space.sample())     # the NextStep reset
    assert not rew.any() and not trunc.any() and list(info["step"]) == [0, 0, 0]
    obs, *_ = vec.step(vec.action_space.sample())
    assert obs in vec.observation_space
    vec.close()


def test_same_step_and_disabled_autoreset():
    same = gym.make_vec(batched_env_id("nosync"), num_envs=2, start_minute=600, episode_minutes=2,
                        autoreset_mode="SameStep", info_metrics=True)
    same.reset(seed=1)
    same.step(np.zeros((2, same.n_agents), dtype=int))
    obs, _, _, trunc, info = same.step(np.zeros((2, same.n_agents), dtype=int))
    assert trunc.all() and info["_final_obs"].all() and info["final_obs"][0].shape == obs[0].shape
    assert len(info["final_info"]["metrics"]) == 2 and list(info["step"]) == [0, 0]
    assert not np.array_equal(info["final_obs"][0], obs[0])          # the reset's observation
    off = BatchedGridHVACVectorEnv(1, autoreset_mode=AutoresetMode.DISABLED, start_minute=600, episode_minutes=2)
    off.reset(seed=0)
    for _ in range(2):
        off.step(np.zeros((1, off.n_agents), dtype=int))
    with pytest.raises(gym.error.ResetNeeded, match="ended"):
        off.step(np.zeros((1, off.n_agents), dtype=int))
    same.close()
    off.close()


def test_same_seed_same_result_bit_for_bit_and_sub_env_i_draws_from_seed_plus_i():
    from gymnasium.utils import seeding

    days = ["07-15", "07-20"]
    vec = BatchedGridHVACVectorEnv(3, start_minute=960, episode_minutes=6, day=days)

    def run(seed):
        obs, info = vec.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(6):
            obs, rew, *_ = vec.step(rng.integers(0, 2, (3, vec.n_agents)))
            out += [obs, rew]
        return list(info["day"]), out, vec.core.feeder.tap_positions().clone()

    a, b, c = run(7), run(7), run(8)
    assert a[0] == b[0] and all(np.array_equal(x, y) for x, y in zip(a[1], b[1])) and bool((a[2] == b[2]).all())
    assert a[0] == [days[int(seeding.np_random(7 + i)[0].integers(2))] for i in range(3)]
    assert not np.array_equal(a[1][-2], c[1][-2])
    vec.close()


def test_gymnasium_check_env_passes_on_the_single_env():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(batched_env_id("nosync"), start_minute=600, episode_minutes=4)
    assert isinstance(env.unwrapped, BatchedGridHVACEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")           # the checker's advice on Box bounds and render modes
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_returned_observations_are_not_overwritten_and_copy_false_reuses_the_buffer():
    vec = BatchedGridHVACVectorEnv(2, start_minute=600, episode_minutes=5)
    first, _ = vec.reset(seed=0)
    kept = first.copy()
    zeros = np.zeros((2, vec.n_agents), dtype=int)
    for _ in range(4):
        vec.step(zeros)
    assert np.array_equal(first, kept)                # held by the caller: never written again
    nocopy = BatchedGridHVACVectorEnv(2, start_minute=600, episode_minutes=5, copy=False)
    o0, _ = nocopy.reset(seed=0)
    o1, *_ = nocopy.step(zeros)
    assert o0 is o1
    vec.close()
    nocopy.close()


# --- errors ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    ({"num_envs": 0}, "num_envs"),
    ({"num_envs": 2, "days": ["07-15"]}, "one day per sub-env"),
    ({"num_envs": 2, "days": ["07-15", "13-01"]}, "sub-env 1 of 2"),
    ({"forecast": "noisy"}, "perfect"),
    ({"home_model": "ochre"}, "etp"),
    ({"scenario": "ieee123_nosync"}, "ieee34"),
    ({"dtype": "float16"}, "dtype"),
    ({"autoreset_mode": "Later"}, "autoreset_mode"),
    ({"bogus": 1}, "bogus"),
])
def test_bad_arguments_raise_value_error_naming_them(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BatchedGridHVACVectorEnv(**{"num_envs": 1, **kwargs})


def test_bad_actions_raise_and_simulate_nothing_and_record_false_has_no_metrics():
    vec = BatchedGridHVACVectorEnv(2, start_minute=600, episode_minutes=5, record=False)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((2, vec.n_agents + 1)))
    bad = np.zeros((2, vec.n_agents))
    bad[1, 3] = 2
    with pytest.raises(ValueError, match="0 \\(off\\) or 1"):
        vec.step(bad)
    assert vec.core.steps_done == 0
    vec.step(np.zeros((2, vec.n_agents), dtype=bool))
    with pytest.raises(ValueError, match="record=False"):
        vec.metrics(0)
    with pytest.raises(ValueError, match="seed"):
        vec.reset(seed=[1])
    vec.close()


# --- slow: the whole deadband day ------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_a_whole_deadband_day_matches_the_opendss_env(dtype):
    """The base-case day (seed 0): voltage-derived metrics within 1e-4 p.u., tap totals within 2 %,
    every other metric equal; in float32 the violation counts within 0.1 % (a node-minute
    within the float32 feeder's ~2e-5 p.u. of a limit counts on either side: measured on an
    AMD EPYC, 2018 against 2017 node events), in float64 equal."""
    batched = gym.make(batched_env_id("nosync"), dtype=dtype)
    reference = gym.make(env_id("nosync"))
    diff, rewards, m_b, m_r = _run_pair(batched, reference, seed=0)
    assert diff[..., ob.V_BUS].max() <= V_TOL_PU / (ob.V_MAX_PU - ob.V_MIN_PU)
    assert np.abs(np.delete(diff, ob.V_BUS, axis=-1)).max() == 0.0
    assert np.array_equal(rewards[:, 0], rewards[:, 1])
    assert_metrics_match(m_b, m_r, tap_pct=2.0, count_pct=0.1 if dtype == "float32" else 0.0)
    batched.close()
    reference.close()
