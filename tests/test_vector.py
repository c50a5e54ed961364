"""Vectorized envs (`gridhvac_env.envs.vector`, ``gym.make_vec``, SB3 ``SubprocVecEnv``): each
env is its own single env step for step, per-env days and home seeds, bad arguments refused
before any worker starts; the PettingZoo action spaces' block sampling; `bench vec`'s keys."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.days import EVALUATION_DAYS
from gridhvac_env.envs.parallel import BlockSampledDiscrete
from gridhvac_env.envs.vector import env_fns, env_kwargs, make_vec_env
from gridhvac_env.scenarios import env_id

ENV_ID = env_id("nosync", "paper")
MINUTES = 4


def _single_run(kwargs, seed, actions):
    """(obs of the reset, [(obs, reward) per step]) of one env, as the vector env's env i."""
    env = gym.make(ENV_ID, **kwargs)
    obs, info = env.reset(seed=seed)
    steps = [env.step(a)[:2] for a in actions]
    day = info["day"]
    env.close()
    return obs, steps, day


@pytest.mark.parametrize("mode", ["async", "sync"])
def test_each_env_of_a_vector_env_is_its_own_single_env_with_its_day_and_home_seed(mode):
    days, home_seeds = ["07-08", "training"], [0, 1]
    vec = make_vec_env(ENV_ID, 2, vectorization_mode=mode, days=days, home_seeds=home_seeds,
                       episode_minutes=MINUTES)
    try:
        assert vec.observation_space.shape == (2, 66, 155) and vec.action_space.shape == (2, 66)
        obs, info = vec.reset(seed=7)
        actions = np.random.default_rng(0).integers(0, 2, (MINUTES, 2, 66))
        got = [vec.step(a) for a in actions]
        vec_days = list(info["day"])
    finally:
        vec.close()
    assert got[-1][3].all() and not got[-2][3].any()          # both truncated at the last minute
    for i in range(2):
        kw = {"day": days[i], "home_seed": home_seeds[i], "episode_minutes": MINUTES}
        obs_i, steps_i, day_i = _single_run(kw, 7 + i, actions[:, i])
        assert vec_days[i] == day_i and np.array_equal(obs[i], obs_i)
        for (o, r, *_), (oi, ri) in zip(got, steps_i):
            assert np.array_equal(o[i], oi) and r[i] == ri
    assert vec_days[0] == "07-08" and vec_days[1] != "07-08"
    assert not np.array_equal(obs[0], obs[1])                 # different homes, days and states


def test_gym_make_vec_async_draws_a_day_per_env_from_its_seed_and_auto_resets():
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="async", day="evaluation",
                       episode_minutes=2)
    try:
        _, info = vec.reset(seed=3)
        first = list(info["day"])
        _, info2 = vec.reset(seed=3)
        assert list(info2["day"]) == first and set(first) <= set(EVALUATION_DAYS)
        zeros = np.zeros((2, 66), dtype=np.int64)
        vec.step(zeros)
        *_, truncated, _ = vec.step(zeros)
        assert truncated.all()
        _, _, _, truncated, info = vec.step(zeros)             # Gymnasium's next-step auto-reset
        assert not truncated.any() and list(info["minute"]) == [0, 0]
    finally:
        vec.close()
    single = gym.make(ENV_ID, day="evaluation", episode_minutes=2)
    assert [single.reset(seed=3 + i)[1]["day"] for i in range(2)] == first     # env i: seed 3 + i
    assert len({single.reset(seed=s)[1]["day"] for s in range(8)}) > 1          # the seed picks the day
    single.close()


@pytest.mark.parametrize("kwargs, match", [
    ({"num_envs": 0}, "num_envs must be an int >= 1"),
    ({"num_envs": 2, "days": ["07-15"]}, "one day per env"),
    ({"num_envs": 2, "days": "07-15"}, "one day per env"),
    ({"num_envs": 2, "days": ["07-15", "13-45"]}, "env 1 of 2: .*13-45"),
    ({"num_envs": 2, "home_seeds": [0, 1], "home_seed": 3}, "either for all envs"),
    ({"num_envs": 2, "foo": 1}, "env 0 of 2: unknown keyword argument"),
])
def test_bad_vector_arguments_are_value_errors_before_any_worker(kwargs, match):
    with pytest.raises(ValueError, match=match):
        env_kwargs(ENV_ID, **kwargs)
    with pytest.raises(ValueError, match=match):
        make_vec_env(ENV_ID, **kwargs)


def test_unknown_ids_and_modes_are_refused():
    with pytest.raises(ValueError, match="unknown environment id"):
        env_fns("GridHVAC-Nope-v1", 2)
    with pytest.raises(ValueError, match="vectorization_mode"):
        make_vec_env(ENV_ID, 2, vectorization_mode="ray")


def test_sb3_subprocvecenv_recipe_steps_each_env_as_its_single_env_and_trains():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import SubprocVecEnv

    fns = env_fns(ENV_ID, 2, home_seeds=[0, 1], day="07-15", episode_minutes=MINUTES)
    vec = SubprocVecEnv(fns, start_method="fork")
    try:
        vec.seed(11)
        obs = vec.reset()
        actions = np.random.default_rng(1).integers(0, 2, (2, 2, 66))
        out = [vec.step(a) for a in actions]
        for i in range(2):
            obs_i, steps_i, _ = _single_run({"day": "07-15", "home_seed": i, "episode_minutes": MINUTES},
                                            11 + i, actions[:, i])
            assert np.array_equal(obs[i], obs_i)
            assert all(np.array_equal(o[i], oi) and r[i] == ri
                       for (o, r, *_), (oi, ri) in zip(out, steps_i))
        model = PPO("MlpPolicy", vec, n_steps=4, batch_size=8, n_epochs=1, seed=0, device="cpu")
        model.learn(total_timesteps=8)
        assert model.num_timesteps == 8
    finally:
        vec.close()


# -- PettingZoo action spaces ---------------------------------------------------------------

def test_block_sampled_discrete_is_a_seeded_discrete_2():
    space = BlockSampledDiscrete(2, seed=5)
    assert isinstance(space, spaces.Discrete) and space == spaces.Discrete(2) and repr(space) == "Discrete(2)"
    draws = [space.sample() for _ in range(3 * BlockSampledDiscrete.BLOCK + 7)]
    assert all(type(d) is np.int64 and space.contains(d) for d in draws)
    assert 0.45 < np.mean(draws) < 0.55
    space.seed(5)
    assert [space.sample() for _ in range(len(draws))] == draws          # seed repeats the draws
    other = BlockSampledDiscrete(2, seed=6)
    assert [other.sample() for _ in range(64)] != draws[:64]
    space.seed(5)
    assert space.sample() == draws[0]
    twin = copy.deepcopy(space)                                           # a copy goes on the same way
    assert [twin.sample() for _ in range(300)] == [space.sample() for _ in range(300)]
    assert space.sample(mask=np.array([0, 1], dtype=np.int8)) == 1
    assert space.sample(probability=np.array([1.0, 0.0])) == 0
    shifted = BlockSampledDiscrete(3, seed=0, start=-1)
    assert {int(shifted.sample()) for _ in range(300)} == {-1, 0, 1}
    for clone in (copy.deepcopy(space), pickle.loads(pickle.dumps(space))):
        assert clone == space and clone.contains(clone.sample())


def test_parallel_env_hands_out_block_sampled_spaces_that_step_the_env():
    penv = gridhvac_env.parallel_env(episode_minutes=2)
    penv.reset(seed=0)
    assert all(type(penv.action_space(a)) is BlockSampledDiscrete for a in penv.agents)
    assert penv.action_space(penv.agents[0]) is penv.action_space(penv.agents[0])
    _, rewards, *_ = penv.step({a: penv.action_space(a).sample() for a in penv.agents})
    assert set(rewards) == set(penv.possible_agents)


@pytest.mark.slow
def test_bench_vec_reports_its_keys():
    import argparse

    from gridhvac_env.benchmarks import vec

    out = vec.run(argparse.Namespace(minutes=5, repeats=1, scenario="nosync"))
    assert set(out["steps_per_s"]) == {"1", "2", "4"} and set(out["speedup"]) == {"2", "4"}
    assert set(out["rss_mb"]) == {"paper", "individual"}
    assert all(v > 0 for v in out["steps_per_s"].values())
    assert out["speedup"]["2"] == round(out["steps_per_s"]["2"] / out["steps_per_s"]["1"], 3)
    assert out["rss_mb"]["individual"] > out["rss_mb"]["paper"] > 50
    assert set(out["step_us"]) == {"in_process", "in_worker", "async_1", "null_round_trip"}
    assert all(v > 0 for v in out["step_us"].values())
    # a vector step waits for the worker's step and the round trip: never shorter than either
    assert out["step_us"]["async_1"] > max(out["step_us"]["in_worker"], out["step_us"]["null_round_trip"])
    assert set(out["pettingzoo_individual_s"]) == {"minutes", "sampled", "gymnasium_discrete", "one_draw"}
