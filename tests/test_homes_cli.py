"""`gridhvac homes day` and `gridhvac bench homes` run and report what they promise."""

from __future__ import annotations

import json

from gridhvac_env.cli import main

KEYS = {"n_homes", "bus_peak_kw", "bus_energy_kwh", "pv_energy_kwh", "hvac_duty_cycle_mean",
        "indoor_temp_c_min", "indoor_temp_c_max", "outdoor_temp_c_min", "outdoor_temp_c_max"}


def test_homes_day_paper_layout_prints_summary_and_writes_png(tmp_path, capsys):
    assert main(["homes", "day", "--layout", "paper", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert KEYS <= set(out)
    assert out["n_homes"] == 66 and out["homes_represented"] == 477
    assert len(out["bus_peak_kw"]) == 14 and all(v > 0 for v in out["bus_peak_kw"].values())
    assert 16.0 < out["outdoor_temp_c_min"] < 18.0 and 31.0 < out["outdoor_temp_c_max"] < 33.0
    assert 0.0 < out["hvac_duty_cycle_mean"] < 1.0 and out["pv_energy_kwh"] > 0
    png = tmp_path / "homes_day_paper_07-15.png"
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_bench_homes_reports_rates_per_size(capsys):
    assert main(["bench", "homes", "--json", "--homes", "10", "50", "--steps", "20", "--repeats", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["home_steps_per_s"]) == {"10", "50"} and all(v > 0 for v in out["home_steps_per_s"].values())
