"""The evaluation harness (gridhvac_env.evaluation): cells, errors that say where, paired
statistics; the leaderboard suite on top of it (run_cell contract, home seeds, score, CIs)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.stats import t as student_t

from gridhvac_env import evaluation as ev
from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.days import PAIRED_EVALUATION_DAYS
from gridhvac_env.grid.feeder import FeederError
from gridhvac_env.scenarios import ENV_VARIANTS

NOSYNC = ev.env_id_for("nosync", "paper")


class NaNAgent(BatchAgent):
    """Acts NaN from the second minute on."""

    def reset(self, seed=None):
        self.n = 0

    def act_array(self, observations):
        self.n += 1
        return np.full(len(observations), np.nan if self.n >= 2 else 0.0)


class KeyErrorAgent(BatchAgent):
    def act_array(self, observations):
        return {"d863_838b_02": 1}["nope"]


def _env(minutes=5, start=600):
    return ev.make_env(NOSYNC, start_minute=start, episode_minutes=minutes)


def test_env_ids_come_from_the_scenario_table():
    for v in ENV_VARIANTS:
        assert ev.env_id_for(v.scenario, v.layout) == v.env_id
    with pytest.raises(ValueError, match="no env id for scenario 'moon'"):
        ev.env_id_for("moon", "paper")
    with pytest.raises(ValueError, match="unknown environment id"):
        ev.make_env("GridHVAC-Nope-v9")


def test_a_cell_is_deterministic_and_reports_what_it_ran():
    cell = ev.Cell(NOSYNC, "07-19", 1, 3, episode_minutes=6, start_minute=660)
    a = ev.run_cell("deadband", cell)
    b = ev.run_cell("deadband", cell)
    assert a["metrics"] == b["metrics"] and a["return"] == b["return"]
    assert a["run"] == {"env_id": NOSYNC, "agent": "deadband", "day": "07-19", "home_seed": 1, "seed": 3,
                        "reward": "linear_comfort", "start_minute": 660, "episode_minutes": 6,
                        "n_agents": 66}
    other = ev.run_cell("deadband", ev.Cell(NOSYNC, "07-19", 0, 3, episode_minutes=6, start_minute=660))
    assert other["metrics"]["hvac_energy_kwh"] != a["metrics"]["hvac_energy_kwh"]   # another population
    assert cell.label == "07-19/h1/s3"


def test_paired_cells_cover_days_then_home_seeds_with_a_fixed_reset_seed():
    cells = ev.paired_cells([NOSYNC])
    assert [(c.day, c.home_seed, c.seed) for c in cells[:3]] == [
        (PAIRED_EVALUATION_DAYS[0], 0, 0), (PAIRED_EVALUATION_DAYS[0], 1, 0), (PAIRED_EVALUATION_DAYS[1], 0, 0)]
    assert len(cells) == len(PAIRED_EVALUATION_DAYS) * len(ev.PAIRED_HOME_SEEDS) >= 10


def test_an_invalid_action_is_an_agent_error_naming_where():
    env = _env()
    with pytest.raises(ev.AgentError) as err:
        ev.run_episode(env, NaNAgent(env.unwrapped.agent_metadata()), seed=4, agent_name="nan-agent",
                       progress=False)
    msg = str(err.value)
    assert isinstance(err.value, ValueError)
    for part in ("nan-agent", NOSYNC, "day 07-15", "home_seed 0", "reset seed 4", "minute 601",
                 "action contains NaN"):
        assert part in msg, part
    assert err.value.where == {"agent": "nan-agent", "env_id": NOSYNC, "day": "07-15", "home_seed": 0,
                               "seed": 4, "minute": 601}


def test_an_exception_inside_the_agent_is_an_agent_error_naming_where():
    env = _env()
    with pytest.raises(ev.AgentError, match=r"minute 600\): KeyError: 'nope'"):
        ev.run_episode(env, KeyErrorAgent(env.unwrapped.agent_metadata()), progress=False)


def test_a_failed_step_is_an_episode_error_naming_where(monkeypatch):
    env = _env()
    feeder = env.unwrapped.core.feeder
    real = feeder.step
    calls = {"n": 0}

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise FeederError("forced non-convergence", step=602)
        return real(*a, **k)

    monkeypatch.setattr(feeder, "step", flaky)
    from gridhvac_env.agents.deadband import DeadbandAgent

    with pytest.raises(ev.EpisodeError) as err:
        ev.run_episode(env, DeadbandAgent(env.unwrapped.agent_metadata()), progress=False, agent_name="deadband")
    assert isinstance(err.value, RuntimeError) and not isinstance(err.value, ValueError)
    assert "minute 602" in str(err.value) and "forced non-convergence" in str(err.value)
    assert isinstance(err.value.__cause__, FeederError)


def test_metric_lookup_percent_change_and_t_interval():
    m = {"a": 2.0, "b": {"c": 3, "d": None, "e": float("nan")}}
    assert ev.metric_value(m, "b.c") == 3.0 and ev.metric_value(m, "b.d") is None
    assert ev.metric_value(m, "b.e") is None
    assert ev.has_metric(m, "b.c") and not ev.has_metric(m, "b.x")
    with pytest.raises(KeyError, match="b.x"):
        ev.metric_value(m, "b.x")
    assert ev.percent_change(90.0, 100.0) == pytest.approx(-10.0)
    assert ev.percent_change(1.0, 0.0) is None and ev.percent_change(None, 1.0) is None
    x = [1.0, 2.0, 4.0, 7.0]
    mean, half, n = ev.t_interval(x)
    assert (mean, n) == (3.5, 4)
    assert half == pytest.approx(student_t.ppf(0.975, 3) * np.std(x, ddof=1) / 2.0)
    assert ev.t_interval([5.0])[0] == 5.0 and math.isnan(ev.t_interval([5.0])[1])
    assert ev.t_interval([])[2] == 0


def test_mean_metrics_is_undefined_where_any_cell_is_and_keeps_agreeing_labels():
    runs = [{"a": 1.0, "b": {"c": None}, "opt": {"pv": "1min", "delay": None}, "ok": True},
            {"a": 3.0, "b": {"c": 2.0}, "opt": {"pv": "1min", "delay": None}, "ok": False}]
    assert ev.mean_metrics(runs) == {"a": 2.0, "b": {"c": None}, "opt": {"pv": "1min", "delay": None},
                                     "ok": None}
    assert ev.mean_metrics([{"pv": "1min"}, {"pv": "5min-hold"}]) == {"pv": None}


# -- the leaderboard suite on the harness --------------------------------------------------------

def test_suite_v2_pairs_the_held_out_days_with_two_home_seeds():
    from gridhvac_env.leaderboard import suite

    assert suite.SUITE_ID == "gridhvac-suite-v2"
    assert suite.SUITE["paper"].days == suite.SUITE["individual"].days == PAIRED_EVALUATION_DAYS
    assert suite.HOME_SEEDS == (0, 1) and suite.SEEDS == (0,)
    assert suite.SUITE["paper"].env_ids == (NOSYNC, ev.env_id_for("sync", "paper"))
    assert suite.REFERENCES == ("deadband", "dithered")
    keys = suite.cells(("paper",))
    assert len(keys) == 2 * 5 * 2 and keys[0] == ("paper", NOSYNC, PAIRED_EVALUATION_DAYS[0], 0, 0)
    assert "comfort_hot_deg_h" in suite.METRIC_KEYS and "violations.over.count" in suite.METRIC_KEYS


def test_suite_run_cell_keeps_its_contract(monkeypatch):
    from gridhvac_env.leaderboard import suite

    monkeypatch.setattr(suite, "EPISODE_MINUTES", 3)
    flat, wall = suite.run_cell("deadband", NOSYNC, "07-15", 0)
    assert set(flat) == set(suite.METRIC_KEYS) and wall > 0
    seeded, _ = suite.run_cell("deadband", NOSYNC, "07-15", 0, home_seed=1)
    assert seeded != flat


def test_score_uses_the_hot_side_of_comfort_only():
    from gridhvac_env.leaderboard.score import cell_score, headline, score_block

    base = {"net_energy_kwh": 100.0, "vfi_mean": 0.01, "tap_changes_total": 100,
            "comfort_hot_deg_h": 0.1, "comfort_cold_deg_h": 5.0}
    colder = dict(base, comfort_cold_deg_h=9.0)
    hotter = dict(base, comfort_hot_deg_h=0.6)
    assert cell_score(colder, base) == 0.0
    assert cell_score(hotter, base) == pytest.approx(-5.0)
    rows = [{"layout": "paper", "metrics": dict(base, net_energy_kwh=v),
             "reference_metrics": {"deadband": base, "dithered": dict(base, comfort_hot_deg_h=0.2)}}
            for v in (90.0, 80.0, 100.0)]
    h = headline(rows, "paper", "deadband")
    pct = np.array([-10.0, -20.0, 0.0])
    assert h["net_energy_pct"] == pytest.approx(-10.0) and h["n_cells"] == 3
    assert h["net_energy_pct_ci95"] == pytest.approx(student_t.ppf(0.975, 2) * pct.std(ddof=1) / np.sqrt(3))
    assert h["score"] == pytest.approx(100.0 / 3.0 * 0.1) and h["score_ci95"] > 0
    assert h["comfort_hot_deg_h"] == pytest.approx(0.1) and h["ref_comfort_hot_deg_h"] == pytest.approx(0.1)
    # against a warmer reference the comfort term costs nothing; the ranking takes the lower score
    block = score_block(rows, ("deadband", "dithered"))
    assert block["deadband"]["paper"] == block["deadband"]["all"] == pytest.approx(100.0 / 3.0 * 0.1)
    assert block["dithered"]["all"] == pytest.approx(block["deadband"]["all"])
    colder_ref = [dict(r, reference_metrics={"deadband": base, "dithered": dict(base, net_energy_kwh=80.0)})
                  for r in rows]
    block = score_block(colder_ref, ("deadband", "dithered"))
    assert block["dithered"]["all"] < block["deadband"]["all"]
    assert block["ranking"] == block["dithered"]["all"]


@pytest.fixture()
def tiny_suite(monkeypatch):
    """One env id, one day, both home seeds, 10-minute episodes."""
    from gridhvac_env.leaderboard import suite

    monkeypatch.setattr(suite, "EPISODE_MINUTES", 10)
    monkeypatch.setitem(suite.SUITE, "paper", suite.Layout("paper", (NOSYNC,), ("07-15",)))


def test_leaderboard_evaluate_deadband_end_to_end_then_verify(tiny_suite, tmp_path, capsys, cli_error):
    from gridhvac_env.cli import main
    from gridhvac_env.leaderboard.schema import metrics_hash

    out = tmp_path / "entries" / "deadband.json"
    assert main(["leaderboard", "evaluate", "deadband", "--layout", "paper", "--out", str(out),
                 "--quiet"]) == 0
    entry = json.loads(out.read_text())
    assert [(r["day"], r["home_seed"], r["seed"]) for r in entry["results"]] == [("07-15", 0, 0), ("07-15", 1, 0)]
    assert entry["suite"]["home_seeds"] == [0, 1] and entry["suite"]["id"] == "gridhvac-suite-v2"
    assert entry["score"]["deadband"]["paper"] == 0.0 and entry["headline"]["paper"]["deadband"]["n_cells"] == 2
    assert entry["score"]["ranking"] == min(entry["score"]["dithered"]["all"], 0.0)
    assert entry["metrics_hash"] == metrics_hash(entry["results"])
    assert not [p for p in out.parent.iterdir() if p.name != "deadband.json"]   # no temp, no lock
    capsys.readouterr()
    assert main(["leaderboard", "verify", str(out), "--quiet"]) == 0
    assert "2 cells re-run" in capsys.readouterr().out
    # the hash covers the home seed: swapping it is caught
    swapped = json.loads(out.read_text())
    swapped["results"][0]["home_seed"], swapped["results"][1]["home_seed"] = 1, 0
    assert metrics_hash(swapped["results"]) != entry["metrics_hash"]
    # an existing entry needs --overwrite, refused before the suite runs
    cli_error(["leaderboard", "evaluate", "deadband", "--layout", "paper", "--out", str(out), "--quiet"],
              "already exists")


def test_building_an_env_never_moves_the_working_directory(tmp_path):
    """OpenDSS moved the process to the folder it was imported in at the first feeder built
    (relative --out paths then landed there); the feeder now forbids it."""
    import subprocess
    import sys

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    code = ("import os; os.chdir('a'); import gridhvac_env.grid.feeder; os.chdir('../b'); "
            "from gridhvac_env.evaluation import make_env; make_env('" + NOSYNC + "', episode_minutes=2).close(); "
            "print(os.path.basename(os.getcwd()))")
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "b"
