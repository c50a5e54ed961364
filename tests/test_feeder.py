"""The IEEE 34-bus feeder on OpenDSS: validation, the Feeder API, errors, contexts, determinism."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from gridhvac_env.cli._common import to_jsonable
from gridhvac_env.grid.day import day_metrics, day_profiles, run_day
from gridhvac_env.grid.feeder import Feeder, FeederError, load_feeder_tables
from gridhvac_env.grid.validate import published_voltages, validate

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture(scope="module")
def feeder() -> Feeder:
    return Feeder()


@pytest.fixture(scope="module")
def validation() -> dict:
    return validate("ieee34")


def test_validation_meets_published_bound(validation):
    assert validation["max_abs_err_pu"] <= 0.001
    assert validation["mean_abs_err_pu"] <= validation["max_abs_err_pu"]
    assert validation["max_angle_err_deg"] < 0.2
    assert validation["meets_bound"] is True


def test_validation_covers_every_published_node_but_xf10(validation):
    ref = published_voltages()
    expected = {(r.node, r.phase) for r in ref.itertuples() if r.node != "XF10"}
    got = {(n["bus"], n["phase"]) for n in validation["nodes"]}
    assert got == expected and validation["n_nodes"] == len(expected) == 92
    assert set(validation["nodes"][0]) >= {"bus", "phase", "vmag_pu", "vang_deg"}


def test_validation_reports_free_running_taps_near_published(validation):
    free, pub = validation["free_running_taps"], validation["published_taps"]
    assert pub == {"RG10.A": 12, "RG10.B": 5, "RG10.C": 5, "RG11.A": 13, "RG11.B": 11, "RG11.C": 12}
    assert set(free) == set(pub)
    assert all(abs(free[k] - pub[k]) <= 2 for k in pub)


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared (reference files) not present")
def test_transcribed_reference_matches_shared_csv():
    src = SHARED / "reference" / "ieee34" / "IEEE34_published_voltage_profile.csv"
    with src.open() as fh:
        rows = [(r["node"], r["phase"], float(r["vmag_pu"]), float(r["vang_deg"])) for r in csv.DictReader(fh)]
    ours = published_voltages()
    assert [(r.node, r.phase, r.vmag_pu, r.vang_deg) for r in ours.itertuples()] == rows


def test_tables_follow_table_iv():
    t = load_feeder_tables()
    assert len(t.load_names) == 14 and len(t.pv_names) == 18
    assert t.load_names[0] == "S860" and t.load_names[-1] == "D863_838b"
    i844 = t.load_names.index("S844")
    on_844 = t.pv_load_index == i844
    assert on_844.sum() == 3 and t.pv_kw_rated[on_844].sum() == pytest.approx(175.0)
    assert t.pv_kw_rated.sum() == pytest.approx(27 + 15 + 175 + 35 + 155 + 12 + 11 + 16 + 56 + 21 + 32 + 12 + 18 + 10)


def test_feeder_shapes_and_names(feeder):
    assert len(feeder.regulator_names) == 6 and feeder.regulator_names[0] == "RG10.A"
    assert feeder.voltages_pu().shape == (len(feeder.node_names),)
    assert feeder.load_voltages_pu().shape == (14,)
    assert feeder.tap_positions().dtype.kind == "i" and feeder.tap_positions().shape == (6,)
    assert feeder.capacitor_states().tolist() == [1, 1]
    for bus in ("sourcebus", "800"):   # the source and the substation bus it holds at 1.05 pu
        assert not feeder.customer_node_mask[feeder.node_names.index(f"{bus}.1")]
    assert feeder.customer_node_mask.sum() == len(feeder.node_names) - 6
    assert feeder.bus_names[feeder.node_bus_index[feeder.node_names.index("890.2")]] == "890"


def test_residential_and_pv_power_reach_opendss():
    f = Feeder()
    t = f.tables
    f.step(np.zeros(14), np.zeros(18))
    p0, _ = f.substation_power()
    f.step(t.max_load_kw, np.zeros(18))
    p1, _ = f.substation_power()
    f.step(t.max_load_kw, t.pv_kw_rated)
    p2, _ = f.substation_power()
    # more load, more import (losses make it larger than the load itself); PV offsets it plus
    # some of the losses it saves
    assert p1 - p0 > 0.9 * t.max_load_kw.sum()
    assert 0.95 * t.pv_kw_rated.sum() < p1 - p2 < 1.2 * t.pv_kw_rated.sum()
    assert f.losses_kw() > 0
    assert f.minute == 3


def test_step_rejects_bad_input_and_keeps_state(feeder):
    feeder.reset()
    before = feeder.voltages_pu()
    for res, pv, msg in [(np.zeros(13), np.zeros(18), "shape"), (np.full(14, np.nan), np.zeros(18), "finite"),
                         (np.zeros(14), -np.ones(18), ">= 0"), (np.zeros(14), np.full(18, np.inf), "finite")]:
        with pytest.raises(ValueError, match=msg):
            feeder.step(res, pv)
    assert feeder.step_count == 0
    np.testing.assert_array_equal(feeder.voltages_pu(), before)


def test_feeder_error_names_step_and_state_stays_consistent():
    # one control iteration per step cannot settle a time step: OpenDSS reports max control iterations
    f = Feeder(max_control_iter=1)
    with pytest.raises(FeederError) as info:
        f.step(f.tables.max_load_kw, np.zeros(18))
    err = info.value
    assert err.step == 0 and "control iterations" in err.cause.lower()
    assert "step 0" in str(err)
    assert f.step_count == 0 and f.minute == 0
    with pytest.raises(FeederError):     # the feeder is still usable and fails the same way
        f.step(f.tables.max_load_kw, np.zeros(18))
    assert f.step_count == 0


def test_nonconvergence_raises_feeder_error():
    with pytest.raises(FeederError, match="did not converge"):
        Feeder(max_iterations=1)


def test_reset_is_repeatable(feeder):
    feeder.reset()
    v0, t0 = feeder.voltages_pu(), feeder.tap_positions()
    feeder.step(feeder.tables.max_load_kw, np.zeros(18))
    feeder.reset()
    np.testing.assert_array_equal(feeder.voltages_pu(), v0)
    np.testing.assert_array_equal(feeder.tap_positions(), t0)
    assert feeder.step_count == 0


def test_two_contexts_step_independently():
    a, b, ref = Feeder(), Feeder(), Feeder()
    t = a.tables
    heavy, none = t.max_load_kw, np.zeros(18)
    for _ in range(5):                       # interleaved: a heavy, b light
        a.step(heavy, none)
        b.step(0.1 * heavy, t.pv_kw_rated)
    for _ in range(5):
        ref.step(heavy, none)
    np.testing.assert_array_equal(a.voltages_pu(), ref.voltages_pu())
    assert not np.allclose(a.voltages_pu(), b.voltages_pu())
    assert a.substation_power()[0] > b.substation_power()[0]


def _same(a: dict, b: dict) -> bool:
    return json.dumps(to_jsonable(a), sort_keys=True) == json.dumps(to_jsonable(b), sort_keys=True)


def _window(steps: int) -> tuple[np.ndarray, np.ndarray, dict]:
    f = Feeder()
    prof = day_profiles(f, steps=steps)
    rec = run_day(f, prof)
    return rec.voltages_pu, rec.taps, day_metrics(f, prof, rec)


def test_day_window_is_deterministic():
    v1, t1, m1 = _window(90)
    v2, t2, m2 = _window(90)
    np.testing.assert_array_equal(v1, v2)
    np.testing.assert_array_equal(t1, t2)
    assert _same(m1, m2)


@pytest.mark.slow
def test_full_day_is_deterministic_and_moves_taps():
    v1, t1, m1 = _window(1440)
    v2, t2, m2 = _window(1440)
    np.testing.assert_array_equal(v1, v2)
    assert _same(m1, m2)
    assert m1["steps"] == 1440 and m1["tap_changes_total"] > 0 and m1["vfi_mean"] > 0


def test_reset_settles_regulators_for_the_start_minute(feeder):
    t = feeder.tables
    res, pv = 0.6 * t.max_load_kw, 0.5 * t.pv_kw_rated
    feeder.reset(res, pv, start_minute=600)
    assert feeder.minute == 600
    v0, taps0 = feeder.voltages_pu(), feeder.tap_positions()
    feeder.step(res, pv)          # same injections at the same minute: nothing left to settle
    np.testing.assert_array_equal(feeder.tap_positions(), taps0)
    assert np.abs(feeder.voltages_pu() - v0).max() < 1e-3
    assert feeder.minute == 601
    with pytest.raises(ValueError, match="start_minute"):
        feeder.reset(start_minute=1440)


def test_modified_feeder_elements_follow_table_iv(feeder):
    c = feeder._circuit  # noqa: SLF001 - inspect the OpenDSS model itself
    c.Loads.Name = "S844_nonres"
    assert c.Loads.kW == pytest.approx(405.0 / 2) and c.Loads.daily.lower() == "default"
    c.Loads.Name = "S890_nonres"
    assert c.Loads.kW == pytest.approx(450.0 / 2)
    c.Loads.Name = "D863_838b"
    assert c.ActiveCktElement.BusNames[0].lower() == "mid838.2"
    for name in feeder.tables.load_names:
        c.Loads.Name = name
        assert c.Loads.PF == pytest.approx(0.9) and c.Loads.daily == "" and c.Loads.Model == 1
    names = [n.lower() for n in c.Loads.AllNames]
    assert "d862_838b" not in names and "s860" in names and "s830a" in names
    assert c.Generators.Count == 18


def test_validate_command_prints_json(capsys):
    from gridhvac_env.cli import main

    assert main(["feeder", "validate", "ieee34", "--json", "--summary"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_nodes"] == 92 and out["max_abs_err_pu"] <= 0.001 and "nodes" not in out


def test_day_command_prints_the_required_metrics(capsys):
    from gridhvac_env.cli import main

    assert main(["feeder", "day", "--steps", "30", "--no-progress", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"tap_changes_total", "tap_changes_by_regulator", "vfi_mean", "violations"} <= set(out)
    assert out["steps"] == 30


def test_bench_feeder_reports_the_three_numbers():
    import argparse

    from gridhvac_env.benchmarks import feeder as bench

    out = bench.run(argparse.Namespace(steps=20, repeats=1))
    assert {"feeder_step_us", "bare_opendss_step_us", "overhead_ratio"} <= set(out)
    assert out["same_voltages"] is True


@pytest.mark.slow
@pytest.mark.skipif(not (SHARED / "reference" / "ieee34").is_dir(), reason="../shared (reference files) not present")
def test_derive_script_reproduces_the_shipped_ieee34_tables(tmp_path):
    import subprocess
    import sys

    repo = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, str(repo / "scripts" / "derive_feeder_tables.py"), "--out", str(tmp_path)],
                   check=True, capture_output=True)
    for p in tmp_path.iterdir():
        assert p.read_bytes() == (repo / "feeders" / "ieee34" / p.name).read_bytes(), p.name


def test_regulator_delay_s_overrides_banks_and_refuses_unknown_ones():
    f = Feeder(regulator_delay_s={"RG11": 90})
    assert f.regulator_banks == ("RG10", "RG11")
    assert f.regulator_delay_s == {"RG10": 15.0, "RG11": 90.0}
    rc = f._circuit.RegControls  # noqa: SLF001 - the value OpenDSS holds
    rc.Name = f.spec.regulator_banks["RG11"][0]
    assert rc.Delay == 90.0
    for bad, msg in [({"RG12": 30.0}, "valid: RG10, RG11"), ({"RG10": -1}, "finite"),
                     ({"RG10": float("nan")}, "finite"), ([("RG10", 1.0)], "mapping")]:
        with pytest.raises(ValueError, match=msg):
            Feeder(regulator_delay_s=bad)
    # a first-tap delay longer than the 1-minute step makes the taps lag (docs/feeder.md)
    prof = day_profiles(f, steps=720)
    slow, ref = run_day(Feeder(regulator_delay_s={"RG10": 150.0, "RG11": 150.0}), prof), run_day(Feeder(), prof)
    assert not np.array_equal(slow.taps, ref.taps)


def test_feeder_specs_are_discovered_and_carry_the_ieee34_facts():
    from gridhvac_env.feeders import feeder_names, feeder_spec
    from gridhvac_env.paths import feeder_dir

    assert {"ieee34", "ieee123"} <= set(feeder_names())
    spec = feeder_spec("ieee34")
    assert spec.panel_load == "S890" and spec.title == "IEEE 34-bus"
    assert spec.regulator_aliases["RG10.A"] == "creg1a" and spec.regulator_banks["RG11"] == ("creg2a", "creg2b", "creg2c")
    assert spec.source_held_buses == ("sourcebus", "800") and not spec.is_customer_node("800.1")
    assert spec.is_customer_node("890.2")
    with pytest.raises(ValueError, match="known feeders: .*ieee123.*ieee34"):
        feeder_dir("ieee13")
    with pytest.raises(ValueError, match="known feeders"):
        Feeder("ieee13")


# Feeder-specific names may appear only in the feeder packages and tests. The files of other
# areas listed here still carry them until the coordinator wires the FeederSpec API in (report).
FEEDER_LITERALS = ("S890", "RG10", "sourcebus")
PENDING_OTHER_OWNERS: set[str] = set()


def test_no_feeder_specific_literal_outside_the_feeder_packages():
    repo = Path(__file__).resolve().parents[1]
    offenders = set()
    for top in ("gridhvac_env", "agents", "baselines", "leaderboard"):
        for path in (repo / top).rglob("*.py"):
            rel = path.relative_to(repo).as_posix()
            if any(lit in path.read_text() for lit in FEEDER_LITERALS):
                offenders.add(rel)
    assert offenders <= PENDING_OTHER_OWNERS, sorted(offenders - PENDING_OTHER_OWNERS)
