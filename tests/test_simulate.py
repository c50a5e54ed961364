"""`gridhvac simulate` and `gridhvac bench env` end to end, and the plot functions."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from gridhvac_env.evaluation import plots
from gridhvac_env.cli import main
from gridhvac_env.cli.simulate_cmd import default_out_dir

METRIC_KEYS = {
    "net_energy_kwh", "net_energy_kwh_by_bus", "pv_exported_kwh", "self_consumption", "vfi_mean",
    "vfi_by_bus", "vfi_tap_minutes_share", "violations", "tap_changes_total",
    "tap_changes_by_regulator", "comfort_hot_deg_h", "comfort_cold_deg_h", "comfort_violation_deg_h",
    "hvac_energy_kwh", "synchrony", "steps", "data_options"}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_simulate_writes_metrics_timeseries_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--env", "GridHVAC-NoSync-v1", "--agent", "deadband",
                 "--start-minute", "600", "--episode-minutes", "30", "--out", str(out),
                 "--no-progress", "--json"])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == METRIC_KEYS and metrics["steps"] == 30
    assert printed["metrics"] == metrics
    ts = pd.read_csv(out / "timeseries.csv", index_col="minute")
    assert len(ts) == 30 and ts.index[0] == 600
    assert ts.filter(like="v_pu:").shape[1] > 100
    for name in plots.FIGURE_FILES.values():
        assert (out / name.format(panel_load="s890")).read_bytes()[:8] == PNG_MAGIC
    run = json.loads((out / "run.json").read_text())
    assert run["env"] == "GridHVAC-NoSync-v1" and run["agent"] == "deadband"
    assert printed["files"]["timeseries"] == str(out / "timeseries.csv")


def test_simulate_prints_a_short_summary_by_default(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--agent", "slotted", "--day", "07-12", "--home-seed", "3",
                 "--start-minute", "600", "--episode-minutes", "20", "--out", str(out),
                 "--no-progress", "--no-plots"]) == 0
    text = capsys.readouterr().out
    lines = text.strip().splitlines()
    assert len(lines) == 12
    with pytest.raises(json.JSONDecodeError):
        json.loads(text)
    metrics = json.loads((out / "metrics.json").read_text())
    v = metrics["violations"]
    assert lines[0].startswith("slotted on GridHVAC-NoSync-v1, day 07-12, home seed 3")
    assert f"ANSI node events     {v['count']}: over {v['over']['count']}, under {v['under']['count']}" in text
    assert f"tap changes          {metrics['tap_changes_total']}" in text
    for needle in ("VFI mean", "net energy", "comfort              hot", "cold", f"wrote {out}/"):
        assert needle in text


def _legend_boxes_outside_axes(fig) -> None:
    """Every legend of `fig` (drawn) overlaps no axes' data area."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()                       # lays the figure out as savefig does
    renderer = canvas.get_renderer()
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert legends
    for leg in legends:
        box = leg.get_window_extent(renderer)
        for ax in fig.axes:
            assert not box.overlaps(ax.get_window_extent(renderer)), (leg, ax)


def test_figures_name_the_run_and_bus_voltages_are_a_band_with_the_worst_buses(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--start-minute", "600", "--episode-minutes", "60", "--out", str(out),
                 "--no-progress", "--timeseries-format", "csv"]) == 0
    capsys.readouterr()
    from gridhvac_env.envs.episode import read_timeseries

    ts = read_timeseries(out / "timeseries.csv")
    run = json.loads((out / "run.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    label = plots.run_label(run)
    assert label == "deadband · GridHVAC-NoSync-v1 · day 07-15 · home seed 0"
    fig = plots.plot_bus_voltages(ts, label=label)
    ax = fig.axes[0]
    assert ax.get_title().endswith(label)
    assert len(ax.get_lines()) <= 2 + 2 * 2          # median, no more than 2 worst buses a side
    names = [t.get_text() for t in fig.legends[0].get_texts()]
    worst = plots.worst_buses(plots.customer_voltages(ts))
    assert any(n.startswith(f"bus {worst['under'][0][0]}") for n in names)
    assert any(n.startswith(f"bus {worst['over'][0][0]}") for n in names)
    # the worst under-voltage bus is the one with the episode's lowest customer voltage here
    assert worst["under"][0][1] == metrics["violations"]["min_pu"]
    _legend_boxes_outside_axes(fig)
    two = {"base": metrics, "other": metrics}
    for fig in (plots.plot_vfi_by_bus(metrics, label=label), plots.plot_tap_changes(two, label=label),
                plots.plot_net_energy(metrics, label=label)):
        assert fig.axes[0].get_title().endswith(label)
    _legend_boxes_outside_axes(plots.plot_tap_changes(two))
    panel = plots.plot_load_panel(ts, label=label)
    assert panel.get_suptitle().endswith(label)
    _legend_boxes_outside_axes(panel)


def test_simulate_help_explains_and_defaults_are_the_nosync_deadband_day(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "metrics.json" in text and "GridHVAC-NoSync-v1" in text and "deadband" in text
    assert str(default_out_dir("GridHVAC-NoSync-v1", "deadband")) == "runs/nosync-deadband"
    assert str(default_out_dir("GridHVAC-Sync-Individual-v1", "pkg.mod:MyAgent")) == \
        "runs/sync-individual-myagent"


def test_simulate_unknown_agent_is_a_clear_error(tmp_path, capsys):
    assert main(["simulate", "--agent", "nobody", "--episode-minutes", "2", "--out", str(tmp_path),
                 "--no-progress", "--no-plots"]) == 2
    assert "unknown agent 'nobody'" in capsys.readouterr().err


def test_plots_compare_two_runs(tmp_path):
    out = tmp_path / "a"
    main(["simulate", "--start-minute", "700", "--episode-minutes", "5", "--out", str(out),
          "--no-progress", "--no-plots"])
    m = json.loads((out / "metrics.json").read_text())
    fig = plots.plot_vfi_by_bus({"base": m, "other": m})
    lines = fig.axes[0].get_lines()  # one marker series per run, one point per bus
    assert [len(line.get_ydata()) for line in lines] == [len(m["vfi_by_bus"])] * 2
    fig.savefig(tmp_path / "x.png")


@pytest.mark.slow
def test_bench_env_prints_the_documented_keys(capsys):
    assert main(["bench", "env", "--json", "--repeats", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {"day_seconds", "env_step_us", "bare_opendss_step_us", "overhead_ratio",
                           "solve_us"}
    assert set(result["day_seconds"]) == {"paper", "individual"}
    assert set(result["solve_us"]) == {"env", "bare"} and min(result["solve_us"].values()) > 0
    assert result["overhead_ratio"] == pytest.approx(
        result["env_step_us"] / result["bare_opendss_step_us"], rel=1e-2)


def test_bench_env_solve_timing_leaves_the_env_as_it_was():
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.benchmarks.env import _solve_seconds
    from gridhvac_env.benchmarks.feeder import BareOpenDSSLoop
    from gridhvac_env.envs.gym import GridHVACEnv

    env = GridHVACEnv(episode_minutes=5)
    agent = DeadbandAgent(env.agent_metadata())
    env_s, bare_s = _solve_seconds(env, agent, BareOpenDSSLoop(env.core.feeder), seed=0)
    assert len(env_s) == len(bare_s) == 5 and min(env_s + bare_s) > 0
    assert "_solve" not in vars(env.core.feeder)          # the method again, not the timer
    obs, _ = env.reset(seed=0)
    env.step(agent.act_array(obs))
    env.close()


@pytest.mark.slow
def test_simulate_whole_day_default(tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path), "--no-progress"]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["steps"] == 1440 and metrics["hvac_energy_kwh"] > 0
