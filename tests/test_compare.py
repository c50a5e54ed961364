"""`gridhvac compare`: table, compare.json shape and figures on the real env (short agents)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gridhvac_env.baselines.compare import aggregate, format_table, percent_changes
from gridhvac_env.baselines.reference import PAPER_REFERENCE
from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.cli import main


class AlwaysOffAgent(BatchAgent):
    """A trivial module:Class agent: AC always off."""

    def act_array(self, observations):
        return np.zeros(len(observations), dtype=np.int64)


def test_paper_reference_numbers_are_the_published_ones():
    assert PAPER_REFERENCE["GridHVAC-NoSync-v0"] == {"net_energy_pct": -12.0, "vfi_pct": -20.0, "taps_pct": -14.0}
    assert PAPER_REFERENCE["GridHVAC-Sync-v0"]["vfi_pct"] == -18.0
    assert PAPER_REFERENCE["GridHVAC-Sync-v0"]["taps_pct"] == -5.0


def _metrics(net, vfi, taps):
    return {"net_energy_kwh": net, "vfi_mean": vfi, "tap_changes_total": taps, "hvac_energy_kwh": 10.0,
            "self_consumption": 0.5, "comfort_violation_deg_h": 1.0,
            "violations": {"count": 1, "minutes": 4.0, "max_pu": 1.06, "min_pu": 0.94}}


def test_aggregate_means_over_days_and_changes_vs_base():
    per_day = {"GridHVAC-NoSync-v0": {
        "deadband": {"07-15": {"metrics": _metrics(100, 0.002, 50), "wall_time_s": 1.0},
                     "07-08": {"metrics": _metrics(200, 0.004, 100), "wall_time_s": 3.0}},
        "x": {"07-15": {"metrics": _metrics(90, 0.001, 50), "wall_time_s": 2.0},
              "07-08": {"metrics": _metrics(160, 0.004, 75), "wall_time_s": 2.0}}}}
    out = aggregate(per_day)
    assert out["GridHVAC-NoSync-v0"]["x"]["net_energy_kwh"] == 125.0
    assert out["GridHVAC-NoSync-v0"]["deadband"]["wall_time_per_day_s"] == 2.0
    ch = out["change_vs_base"]["GridHVAC-NoSync-v0"]["x"]
    assert ch["net_energy_pct"] == pytest.approx(-15.0)   # mean of -10 % and -20 %
    assert ch["vfi_pct"] == pytest.approx(-25.0) and ch["taps_pct"] == pytest.approx(-12.5)
    assert ch["net_energy_pct_std"] == pytest.approx(5.0)
    assert set(out["per_day"]["GridHVAC-NoSync-v0"]["x"]) == {"07-15", "07-08"}
    text = format_table(out, 2)
    assert "paper (DPC vs base): net_energy -12%" in text and "-15.0% ±5.0" in text
    assert percent_changes(_metrics(1, 1, 0), _metrics(1, 1, 0))["taps_pct"] is None


def test_compare_fast_writes_json_table_and_figures(tmp_path, capsys):
    off = f"{__name__}:AlwaysOffAgent"
    assert main(["compare", "--fast", "--agents", "deadband", off, "--minutes", "90",
                 "--out", str(tmp_path), "--quiet"]) == 0
    out = json.loads((tmp_path / "compare.json").read_text())
    for env_id in ("GridHVAC-NoSync-v0", "GridHVAC-Sync-v0"):
        assert set(out[env_id]) == {"deadband", off}
        assert out[env_id][off]["hvac_energy_kwh"] == 0.0 <= out[env_id]["deadband"]["hvac_energy_kwh"]
        assert out["per_day"][env_id]["deadband"]["07-15"]["steps"] == 90
        # always off: no control or switching cost, so only the comfort term remains
        assert out[env_id][off]["dpc_objective_per_home"] >= 0.0
    assert out["config"]["days"] == ["07-15"]
    assert "== GridHVAC-Sync-v0" in capsys.readouterr().out
    figures = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert "nosync_voltage_envelope_" + off in " ".join(figures) or len(figures) >= 10
    assert "sync_vfi_by_bus.png" in figures and "nosync_tap_changes.png" in figures


@pytest.mark.slow
def test_compare_fast_with_the_shipped_agents_on_whole_days(tmp_path):
    assert main(["compare", "--fast", "--out", str(tmp_path), "--quiet", "--no-figures"]) == 0
    out = json.loads((tmp_path / "compare.json").read_text())
    assert not out["config"]["skipped"]
    for env_id in ("GridHVAC-NoSync-v0", "GridHVAC-Sync-v0"):
        assert set(out[env_id]) == {"deadband", "dpc", "ppo"}
        for agent in ("dpc", "ppo"):
            ch = out["change_vs_base"][env_id][agent]
            assert all(np.isfinite(ch[k]) for k in ("net_energy_pct", "vfi_pct", "taps_pct"))
            assert out[env_id][agent]["steps"] == 1440
