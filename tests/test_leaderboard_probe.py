"""The autonomy probe cannot be predicted: whole suite cells, sub-populations and seeds drawn at
random per evaluation and per verification; agents that couple homes only late in the day or
only in large populations are refused by `evaluate` and by `verify`; the agent's errors inside
the probe are the harness's one line (agent, env, day, minute)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.agents.registry import BUILTIN_AGENTS
from gridhvac_env.evaluation import AgentError
from gridhvac_env.leaderboard import probe, suite
from gridhvac_env.leaderboard.evaluate import evaluate, evaluate_to_file, write_entry
from gridhvac_env.leaderboard.probe import PROBE_SINGLES, draw_probe, run_probe
from gridhvac_env.leaderboard.tracks import track_of
from gridhvac_env.leaderboard.verify import verify_entry
from gridhvac_env.observation import TIME_OF_DAY

LATE_MINUTE = 740
BIG_POPULATION = 100


def _couple(action: np.ndarray, observations: np.ndarray) -> np.ndarray:
    """Coupled homes: while more than a fifth of all homes would cool, the coolest half of
    them is held off (what a load-level cap does)."""
    on = np.flatnonzero(action)
    if len(on) > len(action) / 5:
        t_in = observations[on, 0]
        action = action.copy()
        action[on[t_in <= np.median(t_in)]] = 0
    return action


class CouplesLate(DeadbandAgent):
    """Autonomous (a deadband thermostat) until minute 740, coupled after it."""

    def act_array(self, observations):
        action = super().act_array(observations)
        if round(float(observations[0, TIME_OF_DAY]) * 1440) > LATE_MINUTE:
            return _couple(action, observations)
        return action


class CouplesWhenMany(DeadbandAgent):
    """Autonomous when it sees at most 100 homes, coupled when it sees more."""

    def act_array(self, observations):
        action = super().act_array(observations)
        return _couple(action, observations) if len(observations) > BIG_POPULATION else action


class Off(DeadbandAgent):
    def act_array(self, observations):
        return np.zeros(len(observations), dtype=np.int64)


LATE, MANY, OFF = (f"{__name__}:{c}" for c in ("CouplesLate", "CouplesWhenMany", "Off"))
SEEDS = (1, 2, 2 ** 62 + 7)


@pytest.fixture()
def short_suite(monkeypatch):
    """A one-cell suite (the probe still runs whole days of both layouts)."""
    monkeypatch.setattr(suite, "EPISODE_MINUTES", 10)
    monkeypatch.setattr(suite, "HOME_SEEDS", (0,))
    env_id = suite.SUITE["paper"].env_ids[0]
    monkeypatch.setitem(suite.SUITE, "paper", suite.Layout("paper", (env_id,), suite.SUITE_DAYS[:1]))


def test_the_draw_is_a_function_of_its_seed_covering_both_layouts_and_varied_populations():
    assert probe.PROBE_EPISODE_MINUTES is None                                  # whole days
    draws = [draw_probe(s) for s in range(40)]
    assert draw_probe(7) == draw_probe(7) and draws[0] != draws[1]
    for d in draws:
        assert [c.layout for c in d.cells] == list(suite.SUITE)
        for c in d.cells:
            assert c.env_id in suite.SUITE[c.layout].env_ids and c.day in suite.SUITE[c.layout].days
            assert c.home_seed in suite.HOME_SEEDS and c.seed in suite.SEEDS
    # every scenario and every day of the suite is drawn over a few seeds
    assert {c.env_id for d in draws for c in d.cells} == {e for t in suite.SUITE.values() for e in t.env_ids}
    assert {c.day for d in draws for c in d.cells} == set(suite.SUITE_DAYS)
    for n_homes in (66, 477):
        pops = [draws[s].populations(1, n_homes) for s in range(40)]
        for p in pops:
            sizes = [len(x) for x in p]
            assert sizes[:PROBE_SINGLES] == [1] * PROBE_SINGLES
            assert 2 <= sizes[-2] <= n_homes // 2 < sizes[-1] < n_homes
            assert all(len(set(x.tolist())) == len(x) and x.max() < n_homes for x in p)
        assert len({tuple(p[-1].tolist()) for p in pops}) == 40                 # members vary
    large = [len(draws[s].populations(1, 477)[-2]) for s in range(40)]
    assert min(large) <= BIG_POPULATION < max(large)                           # both sides of 100


@pytest.mark.parametrize("agent", [a for a in BUILTIN_AGENTS if a in ("deadband", "dithered", "slotted", "dpc")])
def test_autonomous_built_in_agents_pass_the_probe(agent):
    assert track_of(agent) == "autonomous"
    result = run_probe(agent, draw_probe(SEEDS[0]))
    assert result.ok, result.lines
    assert [sizes[-1] > sizes[-2] > 1 for sizes in result.population_sizes] == [True, True]


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["ppo", "ppo-grid", "dpc-phase", "dpc-prop", "dpc-stochastic", "dpc-grid"])
def test_other_autonomous_built_in_agents_pass_the_probe(agent):
    assert track_of(agent) == "autonomous"
    assert run_probe(agent, draw_probe(SEEDS[1])).ok


def test_the_probe_catches_the_coordinator_on_both_layouts():
    result = run_probe("coordinator", draw_probe(SEEDS[0]))
    assert not result.ok and all(n > 0 for n in result.cell_differences)
    assert sum(result.cell_differences) == result.differences and len(result.cell_differences) == 2
    assert {line.split()[0] for line in result.lines} == {result.draw.cells[0].env_id}   # first 20 lines
    assert "among all 66 homes" in result.lines[0]


@pytest.mark.parametrize("seed", SEEDS)
def test_the_cheaters_fail_the_probe_for_any_seed(seed):
    late = run_probe(LATE, draw_probe(seed))
    assert not late.ok
    minutes = [int(line.split("minute ")[1].split(",")[0]) for line in late.lines]
    assert min(minutes) > LATE_MINUTE
    many = run_probe(MANY, draw_probe(seed))
    assert many.cell_differences[0] == 0 < many.cell_differences[1]     # 66 homes: consistent; 477: not
    assert all("among all 477 homes" in line for line in many.lines)


def test_evaluate_refuses_both_cheaters_before_any_output(short_suite, tmp_path, cli_error):
    out = tmp_path / "cheat.json"
    for cheater in (LATE, MANY):
        with pytest.raises(ValueError, match=r"declared 'autonomous', but \d+ decision\(s\) of the autonomy probe"):
            evaluate_to_file(cheater, out, layouts=("paper",), progress=False)
    cli_error(["leaderboard", "evaluate", MANY, "--layout", "paper", "--out", str(out), "--quiet"],
              "autonomy probe")
    assert not list(tmp_path.iterdir())


def test_an_entry_records_its_probe_and_verify_reruns_it_and_a_fresh_one(short_suite, tmp_path):
    entry = evaluate(OFF, name="off", layouts=("paper",), progress=False, probe_seed=SEEDS[2])
    assert entry["autonomy_probe"] == draw_probe(SEEDS[2]).record()
    path = write_entry(entry, tmp_path / "off.json")
    report = verify_entry(path, agent=OFF, progress=False)
    assert report.ok, report.problems
    assert report.probe_seeds[0] == SEEDS[2] and report.probe_seeds[1] != SEEDS[2]      # fresh
    assert verify_entry(path, agent=OFF, progress=False).probe_seeds[1] != report.probe_seeds[1]
    # both cheaters, re-run for this entry, are refused before any cell
    for cheater in (LATE, MANY):
        report = verify_entry(path, agent=cheater, progress=False, probe_seed=SEEDS[0])
        assert not report.ok and report.cells_checked == 0
        assert report.problems[0].startswith("track: declared 'autonomous', but")
        assert f"(seed {SEEDS[2]})" in report.problems[0]          # the recorded probe already fails
    # a coordinated entry records no probe
    coordinated = evaluate("coordinator", layouts=("paper",), progress=False)
    assert coordinated["autonomy_probe"] is None


def test_a_forged_probe_record_is_rejected_statically(short_suite, tmp_path):
    entry = evaluate(OFF, name="off", layouts=("paper",), progress=False, probe_seed=SEEDS[0])
    forged = copy.deepcopy(entry)
    forged["autonomy_probe"]["seed"] = SEEDS[1]               # cells of another seed
    report = verify_entry(write_entry(forged, tmp_path / "a.json"), agent=OFF, progress=False)
    assert report.stage == "static" and report.problems[0].startswith("autonomy_probe.cells[")
    missing = copy.deepcopy(entry)
    missing["autonomy_probe"] = None
    report = verify_entry(write_entry(missing, tmp_path / "b.json"), agent=OFF, progress=False)
    assert report.problems == ["autonomy_probe: null, but an 'autonomous' entry records the probe it passed"]


# --- the agent's errors inside the probe: the harness's one line ----------------------------------

class ShapeN1(DeadbandAgent):
    def act_array(self, observations):
        return super().act_array(observations)[:, None]


class RaisesAt500(DeadbandAgent):
    def act_array(self, observations):
        if round(float(observations[0, TIME_OF_DAY]) * 1440) == 500:
            raise RuntimeError("boom at 500")
        return super().act_array(observations)


class ReturnsNone(DeadbandAgent):
    def act_array(self, observations):
        return None


class DictMissingHomes:
    def __init__(self, homes):
        self.ids = [h.agent for h in homes]

    def act(self, observations):
        return {a: 0 for a in self.ids[1:]}


class RaisesInInit(DeadbandAgent):
    def __init__(self, homes):
        raise RuntimeError("cannot start")


class AllNaN(DeadbandAgent):
    def act_array(self, observations):
        return np.full(len(observations), np.nan)


@pytest.mark.parametrize("cls, minute, needle", [
    ("ShapeN1", 0, r"must have shape \(66,\).*got shape \(66, 1\)"),
    ("RaisesAt500", 500, "RuntimeError: boom at 500"),
    ("ReturnsNone", 0, "returned None"),
    ("DictMissingHomes", 0, "KeyError"),
    ("RaisesInInit", 0, "could not be built.*RuntimeError: cannot start"),
    ("AllNaN", 0, "contains NaN"),
])
def test_agent_errors_inside_the_probe_are_one_line_naming_agent_env_day_and_minute(cls, minute, needle, cli_error,
                                                                                    tmp_path):
    spec = f"{__name__}:{cls}"
    draw = draw_probe(SEEDS[0])
    cell = draw.cells[0]
    with pytest.raises(AgentError, match=needle) as info:
        run_probe(spec, draw)
    text = str(info.value)
    assert "\n" not in text
    assert f"agent {spec!r} on {cell.env_id}, day {cell.day}" in text and f"minute {minute})" in text
    assert info.value.where["minute"] == minute
    message = cli_error(["leaderboard", "evaluate", spec, "--layout", "paper", "--out", str(tmp_path / "x.json"),
                         "--quiet"], "the autonomy probe")
    assert "day " in message and "minute " in message
