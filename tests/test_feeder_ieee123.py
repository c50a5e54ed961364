"""IEEE 123: the second FeederSpec. Tables, validation against EPRI's OpenDSS model, layout, stepping."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gridhvac_env.feeders import feeder_spec
from gridhvac_env.grid.build import load_feeder_tables, read_network
from gridhvac_env.grid.day import day_metrics, day_profiles, run_day
from gridhvac_env.grid.feeder import Feeder
from gridhvac_env.grid.validate import passed, published_voltages, validate

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "reference" / "ieee123"
# Transcribed from ../shared/reference/ieee123/SOURCES.md (measured there with dss-python 0.15.7).
SOURCES_FREE_TAPS = {"creg1a": 6, "creg2a": 0, "creg3a": 2, "creg3c": 0, "creg4a": 8, "creg4b": 4, "creg4c": 6}
SOURCES_N_NODES, SOURCES_N_LOADS, SOURCES_SOURCE_KW = 278, 91, 3611.7


@pytest.fixture(scope="module")
def validation() -> dict:
    return validate("ieee123")


def test_validation_within_1e6_pu_of_the_reference_model_on_every_node(validation):
    assert validation["n_nodes"] == SOURCES_N_NODES == len(published_voltages("ieee123"))
    assert validation["max_abs_err_pu"] <= 1e-6 and validation["meets_bound"]
    assert validation["max_angle_err_deg"] < 1e-4
    assert set(validation) >= {"max_abs_err_pu", "n_nodes", "nodes", "published_taps", "free_running_taps"}
    assert passed(validation)


def test_free_running_taps_are_the_reference_models(validation):
    aliases = feeder_spec("ieee123").regulator_aliases
    expected = {name: SOURCES_FREE_TAPS[element] for name, element in aliases.items()}
    assert validation["free_running_taps"] == validation["reference_free_running_taps"] == expected
    assert validation["free_running_taps_match"] is True


def test_validate_cli_prints_the_same_shape_as_ieee34(capsys):
    from gridhvac_env.cli import main

    assert main(["feeder", "validate", "ieee123", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_nodes"] == 278 and out["max_abs_err_pu"] <= 1e-6 and len(out["nodes"]) == 278
    assert {"bus", "phase", "vmag_pu", "vang_deg"} <= set(out["nodes"][0])


def test_network_matches_the_model_description():
    net = read_network("ieee123")
    spec = feeder_spec("ieee123")
    assert len(net.loads) == SOURCES_N_LOADS and len(net.capacitors) == 4
    assert len(spec.regulator_aliases) == 7 and len(spec.regulator_banks) == 4     # 4 banks, 7 phases
    assert set(net.switches["state"]) == {"open", "closed"} and len(net.switches) == 8
    assert spec.source_held_buses == ("150",) and spec.no_customer_buses == ("300_open", "94_open")


def test_residential_layout_follows_the_rules():
    t = load_feeder_tables("ieee123")
    ieee_kw = read_network("ieee123").loads.set_index("load")["kw"].astype(float)
    homes = int((t.n_models * t.scaling).sum())
    assert homes >= 1500                                          # `individual` layout
    np.testing.assert_allclose(t.residential_fraction, 0.5)        # about half of each load
    np.testing.assert_allclose(t.max_load_kw, 0.5 * ieee_kw[list(t.ieee_load)].to_numpy())
    pv_by_load = np.bincount(t.pv_load_index, weights=t.pv_kw_rated, minlength=len(t.load_names))
    assert np.all(np.abs(pv_by_load - t.max_load_kw / 2) <= 0.5 + 1e-9)   # PV about half of the peak
    assert np.bincount(t.pv_load_index).max() == 3 and (np.bincount(t.pv_load_index) == 3).sum() == 2
    assert set(t.ieee_load) == set(ieee_kw.index)


def test_the_env_core_parts_build_from_the_ieee123_tables():
    from gridhvac_env.homes import make_population

    t = load_feeder_tables("ieee123")
    pop = make_population("individual", t.load_names, t.n_models, t.scaling, 0)
    assert pop.n >= 1500 and np.bincount(pop.load_index).tolist() == (t.n_models * t.scaling).tolist()
    paper = make_population("paper", t.load_names, t.n_models, t.scaling, 0)
    assert paper.n == int(t.n_models.sum())
    assert len(t.pv_kw_rated) == len(t.pv_names) and (t.pv_kw_rated > 0).all()


def test_feeder_steps_ieee123_through_the_bulk_path_without_text():
    f = Feeder("ieee123")
    t = f.tables
    assert len(f.node_names) == 278 and f.customer_node_mask.sum() == 278 - 3 - 3 - 1   # 150, 300_open, 94_open
    assert f.regulator_names[0] == "REG1.ABC" and len(f.regulator_names) == 7
    text = f._dss                     # noqa: SLF001 - no per-step text: the step never touches it
    f._dss = None                     # noqa: SLF001
    try:
        for k in range(5):
            f.step(t.max_load_kw * (0.5 + 0.1 * k), t.pv_kw_rated * 0.5)
    finally:
        f._dss = text                 # noqa: SLF001
    p, _ = f.substation_power()
    assert 0.9 * (t.max_load_kw.sum() * 0.9) < p and f.minute == 5
    assert f.load_voltages_pu().shape == (len(t.load_names),)
    assert ((f.voltages_pu() > 0.9) & (f.voltages_pu() < 1.1)).all()


def test_a_short_ieee123_day_moves_taps_and_is_deterministic():
    def window():
        f = Feeder("ieee123")
        prof = day_profiles(f, steps=60 * 11)
        rec = run_day(f, prof)
        return rec, day_metrics(f, prof, rec)

    (r1, m1), (r2, _) = window(), window()
    np.testing.assert_array_equal(r1.voltages_pu, r2.voltages_pu)
    assert m1["steps"] == 660 and m1["tap_changes_total"] > 0


def test_regulator_delay_override_by_bank():
    f = Feeder("ieee123", regulator_delay_s={"REG3": 45.0})
    assert f.regulator_delay_s == {"REG1": 15.0, "REG2": 15.0, "REG3": 45.0, "REG4": 15.0}
    rc = f._circuit.RegControls  # noqa: SLF001
    for element, want in (("creg3a", 45.0), ("creg3c", 45.0), ("creg4a", 15.0)):
        rc.Name = element
        assert rc.Delay == want
    with pytest.raises(ValueError, match="valid: REG1, REG2, REG3, REG4"):
        Feeder("ieee123", regulator_delay_s={"RG10": 30.0})


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/reference/ieee123 (EPRI's model) not present")
def test_stored_reference_is_the_models_solution():
    """Re-solve EPRI's model from ../shared: the stored reference voltages and free taps are its."""
    from dss import DSS

    ctx = DSS.NewContext()
    ctx.Text.Command = f'compile "{SHARED / "IEEE123Master.dss"}"'
    c = ctx.ActiveCircuit
    c.Solution.Solve()   # (the default solve of the compiled model converges)
    ref = published_voltages("ieee123")
    regs = read_network("ieee123").regulators
    ctx.Text.Command = "set mode=snapshot controlmode=off"
    for reg, tap in zip(regs["regulator"], regs["published_tap"]):
        c.Transformers.Name = reg
        c.Transformers.Wdg = 2
        c.Transformers.Tap = 1.0 + 0.00625 * int(tap)
    c.Solution.Solve()
    index = {n.lower(): i for i, n in enumerate(c.AllNodeNames)}
    vmag = np.asarray(c.AllBusVmagPu)
    got = np.array([vmag[index[f"{n}.{'ABC'.index(p) + 1}"]] for n, p in zip(ref["node"], ref["phase"])])
    np.testing.assert_allclose(got, ref["vmag_pu"].to_numpy(), rtol=0, atol=1e-11)
    assert abs(-c.TotalPower[0] - SOURCES_SOURCE_KW) < 200      # with the posted taps, near SOURCES' 3,611.7


@pytest.mark.slow
@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/reference/ieee123 (EPRI's model) not present")
def test_derive_script_reproduces_the_shipped_tables(tmp_path):
    folder = REPO / "feeders" / "ieee123"
    subprocess.run([sys.executable, str(REPO / "scripts" / "derive_ieee123_tables.py"), "--out", str(tmp_path)],
                   check=True, capture_output=True)
    # (load_sizing_table_iv.csv is made by scripts/derive_load_sizing.py, checked by its --check)
    shipped = {p.name: p.read_bytes() for p in folder.iterdir()
               if p.suffix in (".csv", ".toml") and p.name != "load_sizing_table_iv.csv"}
    derived = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert derived == shipped
