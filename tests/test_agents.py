"""Every built-in agent keeps the agent contract in both env forms; the registry builds any
class that keeps it and names the contract in one line for a class that does not."""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env.agents.base import BatchAgent, HomeInfo
from gridhvac_env.agents.registry import AGENT_CONTRACT, BUILTIN_AGENTS, is_oracle, make_agent
from gridhvac_env.envs.gym import GridHVACEnv
from gridhvac_env.envs.parallel import GridHVACParallelEnv

KW = dict(scenario="sync", layout="paper", start_minute=690, episode_minutes=3)


def _optional_files(spec: str) -> list:
    """Shipped files an agent needs (weights, models); empty for agents that need none."""
    if spec == "dpc":
        from gridhvac_env.agents.dpc.store import shipped_weights_dir, weights_path
        from gridhvac_env.homes import N_ARCHETYPES

        return [weights_path(shipped_weights_dir(), a) for a in range(N_ARCHETYPES)]
    if spec == "ppo":
        from gridhvac_env.agents.ppo import MODEL_FILE, shipped_model_dir

        return [shipped_model_dir() / MODEL_FILE]
    return []


def _make(spec, env):
    """Build `spec`; skip only when a shipped file it needs is absent (named), never on an error."""
    missing = [str(p) for p in _optional_files(spec) if not p.is_file()]
    if missing:
        pytest.skip(f"{spec}: shipped file(s) not present: {', '.join(missing[:3])}")
    return make_agent(spec, env)


def _pettingzoo_episode(agent, env):
    """Actions of a whole (3-minute) episode after reset(seed=0), checked against the contract."""
    agent.reset(seed=0)
    obs, _ = env.reset(seed=0)
    taken = []
    while env.agents:
        actions = agent.act(obs)
        assert isinstance(actions, dict) and set(actions) == set(env.agents)
        assert all(isinstance(a, (int, np.integer)) and a in (0, 1) for a in actions.values())
        taken.append([int(actions[a]) for a in env.possible_agents])
        obs, *_ = env.step(actions)
    return np.array(taken)


@pytest.mark.parametrize("spec", list(BUILTIN_AGENTS))
def test_agent_keeps_the_contract_in_pettingzoo_form(spec):
    env = GridHVACParallelEnv(**KW)
    agent = _make(spec, env)
    first = _pettingzoo_episode(agent, env)
    assert first.shape == (3, len(env.possible_agents))
    # reset(seed) starts a new episode: the same seed on the same day gives the same actions
    again = _pettingzoo_episode(agent, env)
    assert np.array_equal(first, again)


@pytest.mark.parametrize("spec", list(BUILTIN_AGENTS))
def test_agent_runs_short_episode_in_gymnasium_form_and_predicts(spec):
    env = GridHVACEnv(**KW)
    agent = _make(spec, env)
    # the dict form and the array form are the same policy: a twin agent (same seed) driven
    # through act() makes the same decisions (stateful agents advance once per call)
    twin = None if is_oracle(spec) else _make(spec, env)
    obs, _ = env.reset(seed=0)
    agent.reset(seed=0)
    if twin is not None:
        twin.reset(seed=0)
    truncated = False
    while not truncated:
        action, state = agent.predict(obs, deterministic=True)
        assert state is None and action.shape == (env.n_agents,) and action.dtype == np.int64
        assert set(np.unique(action)) <= {0, 1}
        if twin is not None:
            as_dict = twin.act({a: obs[i] for i, a in enumerate(env.possible_agents)})
            assert [as_dict[a] for a in env.possible_agents] == action.tolist()
        obs, _, _, truncated, info = env.step(action)
    assert "metrics" in info


def test_only_the_mpc_is_an_oracle():
    assert [s for s in BUILTIN_AGENTS if is_oracle(s)] == ["mpc"]


def test_unknown_agent_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown agent"):
        make_agent("nonsense", GridHVACParallelEnv(**KW))


# --- classes a user writes ---------------------------------------------------------------

class PlainPreCool:
    """The README's protocol only (reset, act), no constructor argument."""

    def reset(self, seed=None):
        self.steps = 0

    def act(self, observations):
        self.steps += 1
        return {a: 1 for a in observations}


class NeedsTwo:
    def __init__(self, homes, tariff):
        self.homes = homes

    def act(self, observations):
        return {a: 0 for a in observations}


class CannotAct:
    def __init__(self, homes):
        self.homes = homes


class HalfBatch(BatchAgent):
    """Subclasses BatchAgent but forgot act_array."""


class WithHomes:
    def __init__(self, homes):
        self.homes = homes

    def act(self, observations):
        return {a: 0 for a in observations}


def test_class_without_constructor_argument_runs():
    env = GridHVACParallelEnv(**KW)
    agent = make_agent(f"{__name__}:PlainPreCool", env)
    assert np.all(_pettingzoo_episode(agent, env) == 1) and agent.steps == 3


def test_class_with_homes_gets_the_public_home_list():
    env = GridHVACParallelEnv(**KW)
    agent = make_agent(f"{__name__}:WithHomes", env)
    assert all(isinstance(h, HomeInfo) for h in agent.homes)
    assert [h.agent for h in agent.homes] == list(env.possible_agents)


@pytest.mark.parametrize("cls, needle", [("NeedsTwo", "cannot be called with the homes"),
                                         ("CannotAct", "has neither act() nor act_array()")])
def test_class_breaking_the_contract_fails_in_one_line_naming_it(cls, needle):
    with pytest.raises(ValueError) as err:
        make_agent(f"{__name__}:{cls}", GridHVACParallelEnv(**KW))
    text = str(err.value)
    assert needle in text and AGENT_CONTRACT in text and "\n" not in text


def test_batch_agent_without_act_array_names_what_is_missing():
    env = GridHVACParallelEnv(**KW)
    agent = make_agent(f"{__name__}:HalfBatch", env)
    obs, _ = env.reset(seed=0)
    with pytest.raises(NotImplementedError, match="must implement act_array"):
        agent.act(obs)
