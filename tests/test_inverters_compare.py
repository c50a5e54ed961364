"""`gridhvac compare --inverter-control`: the scenario pair with the PV inverters under a mode
(volt-var: the VoltVar ids; a mode without rows: the unity ids with the kwarg), each agent
paired with and without it on the same cells; short midday windows on the OpenDSS feeder."""

from __future__ import annotations

import json

import pytest

from gridhvac_env.baselines.compare import format_inverter_table, inverter_scenarios
from gridhvac_env.cli import build_parser, main
from gridhvac_env.cli.compare_cmd import _plan

WINDOW = ["--start-minute", "720", "--minutes", "10", "--no-figures", "--quiet", "--json"]


def test_volt_var_runs_the_voltvar_rows_and_other_modes_pass_the_kwarg():
    assert inverter_scenarios("ieee34", "volt-var") == (("nosync_voltvar", "sync_voltvar"), ())
    assert inverter_scenarios("ieee34", "none") == (("nosync", "sync"), ())
    assert inverter_scenarios("ieee34", "volt-watt") == (("nosync", "sync"), (("inverter_control", "volt-watt"),))
    args = build_parser().parse_args(["compare", "--fast", "--agents", "slotted", "--inverter-control", "volt-watt"])
    cells = _plan(args)[4]
    assert [c.env_id for c in cells] == ["GridHVAC-NoSync-v1", "GridHVAC-Sync-v1"]
    assert all(c.make_kwargs()["inverter_control"] == "volt-watt" for c in cells)
    args = build_parser().parse_args(["compare", "--challenge", "--days", "1", "--home-seeds", "0",
                                      "--agents", "slotted", "--inverter-control", "volt-var"])
    agents, _, _, layouts, cells, scenarios, pairs = _plan(args)
    assert scenarios == ("nosync_voltvar", "sync_voltvar") and layouts == ["paper", "individual"]
    assert {c.env_id for c in cells} == {"GridHVAC-NoSync-VoltVar-v1", "GridHVAC-Sync-VoltVar-v1",
                                         "GridHVAC-NoSync-VoltVar-Individual-v1",
                                         "GridHVAC-Sync-VoltVar-Individual-v1"} and pairs == {}


def test_with_and_without_volt_var_on_the_same_cells(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--fast", "--agents", "slotted", "--inverter-control", "none", "volt-var",
                 "--out", str(out), *WINDOW]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["config"]["inverter_control"] == ["none", "volt-var"]
    assert list(result["per_cell"]) == ["GridHVAC-NoSync-v1", "GridHVAC-Sync-v1",
                                        "GridHVAC-NoSync-VoltVar-v1", "GridHVAC-Sync-VoltVar-v1"]
    block = result["inverter_paired"]["volt-var"]["GridHVAC-NoSync-VoltVar-v1"]
    assert block["without"] == "GridHVAC-NoSync-v1"
    assert set(block["vs_base_without"]) == {"deadband", "dithered", "slotted"}
    cells = result["per_cell"]
    label = next(iter(cells["GridHVAC-NoSync-v1"]["deadband"]))
    for agent in ("deadband", "slotted"):           # the paired change is the cells' own change
        x = cells["GridHVAC-NoSync-VoltVar-v1"][agent][label]["vfi_mean"]
        base = cells["GridHVAC-NoSync-v1"]["deadband"][label]["vfi_mean"]
        own = cells["GridHVAC-NoSync-v1"][agent][label]["vfi_mean"]
        assert block["vs_base_without"][agent]["vfi_mean"]["mean_pct"] == pytest.approx(100 * (x - base) / base)
        assert block["vs_self_without"][agent]["vfi_mean"]["mean_pct"] == pytest.approx(100 * (x - own) / own)
    assert cells["GridHVAC-NoSync-VoltVar-v1"]["deadband"][label]["inverter_kvarh"] > 0
    table = (out / "inverters.md").read_text()
    assert table == format_inverter_table(result) + "\n" and "(C) with vs itself without" in table


def test_bad_inverter_control_combinations_are_one_line_errors(tmp_path, cli_error):
    cli_error(["compare", "--fast", "--inverter-control", "none", "volt-watt", "--out", str(tmp_path / "a")],
              "both run GridHVAC-NoSync-v1")
    cli_error(["compare", "--challenge", "--inverter-control", "none", "volt-var", "--out", str(tmp_path / "b")],
              "one --inverter-control at a time")
