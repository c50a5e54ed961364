"""Leaderboard tracks: agents declare them, evaluate and verify refuse a false one (the autonomy
probe itself: test_leaderboard_probe.py); the coordinator's PV nameplate comes from the feeder
its homes' loads belong to (IEEE 34 and IEEE 123); shipped entries re-run (slow)."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

from gridhvac_env.agents.base import TRACKS, BatchAgent, agent_track
from gridhvac_env.agents.coordinator import CoordinatorAgent, feeder_of_loads, feeder_pv_kw
from gridhvac_env.agents.registry import env_agent_metadata
from gridhvac_env.evaluation import env_id_for, make_env
from gridhvac_env.leaderboard import probe, suite
from gridhvac_env.leaderboard.evaluate import evaluate, evaluate_to_file, write_entry
from gridhvac_env.leaderboard.schema import metrics_hash
from gridhvac_env.leaderboard.tracks import ENTRY_TRACKS, builtin_controllers, track_of
from gridhvac_env.leaderboard.verify import verify_entry


class Off(BatchAgent):
    def act_array(self, observations):
        return np.zeros(len(observations), dtype=np.int64)


class SecretlyCoordinated(CoordinatorAgent):
    """The coordinator, claiming the autonomous track."""

    track = "autonomous"


class OddTrack(Off):
    track = "solo"


OFF, LIAR, ODD = (f"{__name__}:{c}" for c in ("Off", "SecretlyCoordinated", "OddTrack"))


def test_tracks_are_declared_on_the_class():
    assert TRACKS == ("autonomous", "coordinated") and ENTRY_TRACKS == (*TRACKS, "oracle")
    assert BatchAgent.track == "autonomous" and agent_track(Off) == agent_track(Off([])) == "autonomous"
    assert agent_track(CoordinatorAgent) == "coordinated"

    class DictForm:                    # a plain dict-form agent has no attribute: autonomous
        def act(self, observations):
            return {}

    assert agent_track(DictForm) == "autonomous"
    with pytest.raises(ValueError, match="OddTrack.track is 'solo'.*autonomous, coordinated"):
        agent_track(OddTrack)
    assert {a: track_of(a) for a in builtin_controllers()} == {
        a: ("coordinated" if a in ("coordinator", "dpc-coord") else "autonomous") for a in builtin_controllers()}
    assert track_of("mpc") == "oracle"


@pytest.fixture()
def short_suite(monkeypatch):
    """One cell of 10 minutes; the autonomy probe's episodes too, but for the tests that need
    its power (whole days: :func:`whole_day_probe`)."""
    monkeypatch.setattr(suite, "EPISODE_MINUTES", 10)
    monkeypatch.setattr(probe, "PROBE_EPISODE_MINUTES", 10)
    monkeypatch.setattr(suite, "HOME_SEEDS", (0,))
    env_id = suite.SUITE["paper"].env_ids[0]
    monkeypatch.setitem(suite.SUITE, "paper", suite.Layout("paper", (env_id,), suite.SUITE_DAYS[:1]))


@pytest.fixture()
def whole_day_probe(short_suite, monkeypatch):
    monkeypatch.setattr(probe, "PROBE_EPISODE_MINUTES", None)


def test_a_false_or_unknown_track_is_refused_before_any_output(whole_day_probe, tmp_path, cli_error):
    out = tmp_path / "liar.json"
    with pytest.raises(ValueError, match="declared 'autonomous', but .* autonomy probe"):
        evaluate_to_file(LIAR, out, layouts=("paper",), progress=False)
    with pytest.raises(ValueError, match="'solo'"):
        evaluate_to_file(ODD, out, layouts=("paper",), progress=False)
    cli_error(["leaderboard", "evaluate", LIAR, "--layout", "paper", "--out", str(out), "--quiet"],
              "autonomy probe")
    assert not list(tmp_path.iterdir())


def test_verify_checks_the_track_of_the_agent_it_re_runs(whole_day_probe, tmp_path):
    entry = evaluate(OFF, name="off", layouts=("paper",), progress=False)
    assert entry["track"] == "autonomous"
    path = write_entry(entry, tmp_path / "off.json")
    assert verify_entry(path, agent=OFF, progress=False).ok
    # the same entry re-run with an agent that only claims autonomy: refused before the cells
    report = verify_entry(path, agent=LIAR, progress=False)
    assert not report.ok and report.cells_checked == 0
    assert report.problems[0].startswith("track: declared 'autonomous'")
    # an entry whose track is not the agent's declaration
    forged = copy.deepcopy(entry)
    forged["track"] = "coordinated"
    forged["autonomy_probe"] = None
    forged["metrics_hash"] = metrics_hash(forged["results"])
    report = verify_entry(write_entry(forged, tmp_path / "forged.json"), agent=OFF, progress=False)
    assert not report.ok and report.problems[0].startswith("track: the entry says 'coordinated'")


@pytest.mark.parametrize("agent, track", [("dithered", "autonomous"), ("slotted", "autonomous"),
                                          ("coordinator", "coordinated")])
def test_new_agents_round_trip_through_evaluate_and_verify_on_a_tiny_suite(short_suite, tmp_path, agent, track):
    entry = evaluate(agent, layouts=("paper",), progress=False)
    assert entry["track"] == track and len(entry["results"]) == 1
    row = entry["results"][0]
    if agent == "dithered":
        assert row["metrics"] == row["reference_metrics"]["dithered"]     # run once, as itself
        assert entry["score"]["dithered"]["all"] == 0.0
    report = verify_entry(write_entry(entry, tmp_path / f"{agent}.json"), progress=False)
    assert report.ok, report.problems
    assert report.cells_checked == 1 and report.agent == agent


# --- the coordinator's PV nameplate comes from the feeder of its loads ---------------------

@pytest.mark.parametrize("scenario, feeder", [("nosync", "ieee34"), ("ieee123_nosync", "ieee123")])
def test_coordinator_takes_the_pv_nameplate_of_the_feeder_it_runs_on(scenario, feeder):
    env = make_env(env_id_for(scenario, "paper"), episode_minutes=2)
    try:
        homes = env_agent_metadata(env)
        with warnings.catch_warnings():
            warnings.simplefilter("error")               # every load has a nameplate: no warning
            agent = CoordinatorAgent(homes)
    finally:
        env.close()
    table = feeder_pv_kw(feeder)
    assert feeder_of_loads([h.load for h in homes]) == feeder
    assert agent.pv_kw.tolist() == [table[name] for name in agent.load_names]
    assert agent.pv_kw.sum() > 0
    from gridhvac_env.feeders import feeder_spec

    by_spec = CoordinatorAgent(homes, pv_kw_by_load=feeder_spec(feeder))
    assert by_spec.pv_kw.tolist() == agent.pv_kw.tolist()


def test_feeder_of_loads_names_the_feeder_or_none():
    assert feeder_of_loads(["S890", "S844"]) == "ieee34"
    assert feeder_of_loads(["S1a", "S2b"]) == "ieee123"
    assert feeder_of_loads(["S890", "NOT_A_LOAD"]) == "ieee34"       # most of them: the rest warned
    assert feeder_of_loads(["NOT_A_LOAD"]) is None


# --- shipped entries of the new agents re-run (whole entries: slow) ----------------------------

@pytest.mark.slow
@pytest.mark.parametrize("name", ["dithered", "slotted", "coordinator"])
def test_shipped_entry_of_a_new_agent_verifies(name):
    from gridhvac_env.leaderboard.render import entries_dir

    path = entries_dir() / f"{name}.json"
    report = verify_entry(path, progress=False)
    assert report.ok, report.problems[:5]
    assert report.cells_checked == len(suite.cells())


def test_reference_runs_shared_between_entries_give_the_same_entry(short_suite, tmp_path):
    shared: dict = {}
    evaluate("dithered", layouts=("paper",), progress=False, reference_runs=shared)
    assert {spec for spec, _key in shared} == set(suite.REFERENCES) and len(shared) == 2
    reused = evaluate("slotted", layouts=("paper",), progress=False, reference_runs=shared)
    fresh = evaluate("slotted", layouts=("paper",), progress=False)
    strip = [{k: v for k, v in row.items() if k != "wall_time_s"} for row in reused["results"]]
    assert strip == [{k: v for k, v in row.items() if k != "wall_time_s"} for row in fresh["results"]]
    assert reused["score"] == fresh["score"] and len(shared) == 2       # nothing new to share
    report = verify_entry(write_entry(reused, tmp_path / "slotted.json"), progress=False)
    assert report.ok, report.problems
