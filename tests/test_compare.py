"""`gridhvac compare`: paired statistics, the table, compare.json on the real env (short
episodes), argument errors before any output, no skipped agents."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import t as student_t

from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.baselines.compare import PAIRED_KEYS, aggregate, format_table, scenario_env_ids
from gridhvac_env.baselines.reference import PAPER_REFERENCE
from gridhvac_env.cli import main
from gridhvac_env.constants import W1_CONTROL, W2_PV_TRACKING
from gridhvac_env.evaluation import AgentError, paired_stats

NOSYNC, SYNC = scenario_env_ids("paper")


class AlwaysOnAgent(BatchAgent):
    """A trivial module:Class agent: AC always on."""

    def act_array(self, observations):
        return np.ones(len(observations), dtype=np.int64)


class BrokenAgent(BatchAgent):
    """Raises a ValueError from its own code at the third minute."""

    def reset(self, seed=None):
        self.calls = 0

    def act_array(self, observations):
        self.calls += 1
        if self.calls == 3:
            raise ValueError("weights disagree with the observation")
        return np.zeros(len(observations), dtype=np.int64)


ON = f"{__name__}:AlwaysOnAgent"
BROKEN = f"{__name__}:BrokenAgent"


def test_paper_reference_numbers_are_the_published_ones():
    assert PAPER_REFERENCE["nosync"] == {"net_energy_pct": -12.0, "vfi_pct": -20.0, "taps_pct": -14.0}
    assert PAPER_REFERENCE["sync"]["vfi_pct"] == -18.0
    assert PAPER_REFERENCE["sync"]["taps_pct"] == -5.0


def _metrics(net, vfi, taps):
    return {"net_energy_kwh": net, "vfi_mean": vfi, "tap_changes_total": taps, "hvac_energy_kwh": 10.0,
            "self_consumption": 0.5, "comfort_hot_deg_h": 1.0,
            "violations": {"count": 1, "minutes": 4.0, "max_pu": 1.06, "min_pu": 0.94}}


def _per_cell(x_runs, base_runs):
    cells = [f"07-15/h{h}/s0" for h in range(len(base_runs))]
    return {NOSYNC: {
        "deadband": {c: {"metrics": m, "wall_time_s": 1.0} for c, m in zip(cells, base_runs)},
        "x": {c: {"metrics": m, "wall_time_s": 3.0} for c, m in zip(cells, x_runs)}}}


def test_aggregate_gives_means_and_paired_changes_with_t_intervals():
    base = [_metrics(100, 0.002, 50), _metrics(200, 0.004, 100), _metrics(100, 0.004, 0)]
    x = [_metrics(90, 0.001, 50), _metrics(160, 0.004, 75), _metrics(110, 0.003, 10)]
    out = aggregate(_per_cell(x, base))
    assert out[NOSYNC]["x"]["net_energy_kwh"] == pytest.approx(120.0)
    assert out[NOSYNC]["x"]["wall_time_per_day_s"] == 3.0
    p = out["paired"]["deadband"][NOSYNC]["x"]["net_energy_kwh"]
    pct = np.array([-10.0, -20.0, 10.0])
    half = student_t.ppf(0.975, 2) * pct.std(ddof=1) / np.sqrt(3)
    assert p["n"] == 3 and p["mean_pct"] == pytest.approx(pct.mean())
    assert p["ci95_pct"] == pytest.approx(half)
    assert p["mean_diff"] == pytest.approx((-10 - 40 + 10) / 3)
    # a zero base has no percent change: that cell is left out and n says so
    taps = out["paired"]["deadband"][NOSYNC]["x"]["tap_changes_total"]
    assert taps["n"] == 2 and taps["mean_pct"] == pytest.approx((0.0 - 25.0) / 2)
    assert "deadband" not in out["paired"]["deadband"][NOSYNC]    # a reference is not paired with itself
    assert list(out["paired"]) == ["deadband"]                       # only references that ran
    assert set(out["per_cell"][NOSYNC]["x"]) == {"07-15/h0/s0", "07-15/h1/s0", "07-15/h2/s0"}
    assert out["paper_reference"][NOSYNC] == PAPER_REFERENCE["nosync"]
    text = format_table(out, 3)
    assert "paper (DPC vs base): net_energy -12%" in text
    assert f"net_energy {pct.mean():+.1f}% ±{half:.1f}" in text


def test_one_cell_has_no_confidence_interval_and_mismatched_cells_are_refused():
    out = aggregate(_per_cell([_metrics(90, 0.001, 50)], [_metrics(100, 0.002, 50)]))
    p = out["paired"]["deadband"][NOSYNC]["x"]["net_energy_kwh"]
    assert p["n"] == 1 and p["mean_pct"] == pytest.approx(-10.0) and np.isnan(p["ci95_pct"])
    assert "(-10.0%)" in format_table(out, 1)
    runs = _per_cell([_metrics(90, 0.001, 50)], [_metrics(100, 0.002, 50)])
    runs[NOSYNC]["x"] = {"07-19/h0/s0": runs[NOSYNC]["x"]["07-15/h0/s0"]}
    with pytest.raises(ValueError, match="same cells"):
        aggregate(runs)


def test_compare_writes_paired_statistics_table_and_figures(tmp_path, capsys, cli_error):
    out = tmp_path / "cmp"
    assert main(["compare", "--agents", "deadband", ON, "--days", "2", "--minutes", "20",
                 "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "compare.json").read_text())
    assert result["config"]["days"] == ["07-08", "07-15"] and result["config"]["home_seeds"] == [0, 1]
    assert result["config"]["references"] == ["deadband", "dithered"]
    for env_id in (NOSYNC, SYNC):
        assert set(result[env_id]) == {"deadband", "dithered", ON}        # both references always run
        cells = result["per_cell"][env_id]
        assert sorted(cells[ON]) == sorted(cells["deadband"]) == [
            "07-08/h0/s0", "07-08/h1/s0", "07-15/h0/s0", "07-15/h1/s0"]
        # the night's deadband does not cool; always-on does, and switches every home at once
        assert result[env_id]["deadband"]["hvac_energy_kwh"] == 0.0 < result[env_id][ON]["hvac_energy_kwh"]
        assert result[env_id][ON]["synchrony"]["max_fraction_switching"] == 1.0
        assert result[env_id]["deadband"]["synchrony"]["max_fraction_switching"] == 0.0
        # at least 20 minutes of control cost and one switch against a flat PV signal per home
        assert result[env_id][ON]["dpc_objective_per_home"] >= 20 * W1_CONTROL + W2_PV_TRACKING - 1e-9
        # paired statistics are those of the stored cells
        for ref in ("deadband", "dithered"):
            want = paired_stats([cells[ON][c] for c in sorted(cells[ON])],
                                [cells[ref][c] for c in sorted(cells[ON])], PAIRED_KEYS)
            got = result["paired"][ref][env_id][ON]
            for key in ("net_energy_kwh", "vfi_mean", "synchrony.residential_step_kw_total"):
                assert got[key]["n"] == want[key]["n"] == 4
                assert got[key]["mean_pct"] == pytest.approx(want[key]["mean_pct"], rel=1e-12)
                assert got[key]["ci95_pct"] == pytest.approx(want[key]["ci95_pct"], rel=1e-12)
            assert got["hvac_energy_kwh"]["n"] == 0 and got["hvac_energy_kwh"]["mean_diff"] > 0
        assert "deadband" in result["paired"]["dithered"][env_id]
    table = (out / "table.txt").read_text()
    assert f"== {SYNC}: mean over 4 cell(s)" in table and "± 95 % CI" in table
    assert f"-- {SYNC}: paired change vs dithered ± 95 % CI --" in table
    assert f"ours  ({ON} vs dithered):" in table
    summary = capsys.readouterr().out.split("\nwrote ")[0]          # stdout: the headline rows
    assert len(summary.strip().splitlines()) <= 25 and f"== {SYNC}: mean over 4 cell(s)" in summary
    assert "tap changes" in summary and "PV exported" not in summary and "vs dithered" not in summary
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert len(figures) == 18      # per scenario: 4 comparison figures, 2 envelopes, 3 S890 panels
    for kind in ("vfi_by_bus", "tap_changes", "net_energy_by_bus", "residential_net_load",
                 "s890_panel_deadband", "voltage_envelope_dithered"):
        assert sum(kind in f for f in figures) == 2, kind
    # an existing output needs --overwrite (refused before anything runs)
    cli_error(["compare", "--agents", "deadband", "--days", "1", "--minutes", "5", "--out", str(out),
               "--quiet", "--no-figures"], "already exists.*--overwrite")
    assert main(["compare", "--agents", "deadband", "--days", "1", "--home-seeds", "0", "--minutes", "5",
                 "--out", str(out), "--quiet", "--no-figures", "--overwrite"]) == 0
    again = json.loads((out / "compare.json").read_text())
    assert again["config"]["agents"] == ["deadband", "dithered"] and not (out / "figures").exists()


def test_unknown_agent_is_a_value_error_before_any_output(tmp_path, cli_error):
    out = tmp_path / "never"
    cli_error(["compare", "--agents", "deadband", "foo", "--out", str(out), "--quiet"], "unknown agent 'foo'")
    assert not out.exists() and not list(tmp_path.iterdir())


def test_an_agent_error_is_raised_naming_where_never_skipped(tmp_path, cli_error):
    out = tmp_path / "cmp"
    argv = ["compare", "--agents", BROKEN, "--days", "1", "--home-seeds", "0", "--minutes", "5",
            "--out", str(out), "--quiet", "--no-figures"]
    msg = cli_error(argv, "weights disagree")             # one line on the CLI, exit 2
    for part in (BROKEN, NOSYNC, "day 07-08", "home_seed 0", "reset seed 0", "minute 2"):
        assert part in msg
    with pytest.raises(AgentError) as err:               # the library raises it, naming where
        main([*argv, "--debug"])
    assert isinstance(err.value, ValueError) and err.value.where["minute"] == 2
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize("argv, match", [
    (["--days", "9"], "--days must be 1..5"),
    (["--day", "13-45"], "unknown day"),
    (["--fast", "--days", "2"], "--fast runs one cell"),
    (["--minutes", "1"], "episode_minutes"),
])
def test_bad_arguments_are_value_errors_before_any_output(tmp_path, argv, match, cli_error):
    cli_error(["compare", "--out", str(tmp_path / "x"), "--quiet", *argv], match)
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_compare_fast_with_the_shipped_agents_on_whole_days(tmp_path):
    assert main(["compare", "--fast", "--out", str(tmp_path / "c"), "--quiet", "--no-figures"]) == 0
    out = json.loads((tmp_path / "c" / "compare.json").read_text())
    for env_id in (NOSYNC, SYNC):
        assert set(out[env_id]) == {"deadband", "dithered", "dpc", "ppo"}
        for agent in ("dpc", "ppo"):
            p = out["paired"]["dithered"][env_id][agent]
            assert all(np.isfinite(p[k]["mean_pct"]) and p[k]["n"] == 1
                       for k in ("net_energy_kwh", "vfi_mean", "tap_changes_total"))
            assert out[env_id][agent]["steps"] == 1440


def test_compare_json_prints_compare_json(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--agents", "deadband", "--fast", "--start-minute", "600", "--minutes", "5",
                 "--out", str(out), "--quiet", "--no-figures", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads((out / "compare.json").read_text())
