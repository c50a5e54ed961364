"""Derive the project's IEEE 123-bus feeder tables (feeders/ieee123/*) from EPRI's OpenDSS model.

Reads the OpenDSS model kept beside the repository (``../shared/reference/ieee123/``; see its
SOURCES.md), compiled in a private OpenDSS context and queried through the API (nothing of its
text is copied), and writes the project's own tables of facts: source, line configurations
(ohm/mile, uS/mile), lines, switches, the in-line transformer, capacitors, regulators, loads, and
two sets of reference results for ``gridhvac feeder validate ieee123``: the node voltages of the
model solved as a snapshot with the taps fixed at Kersting's posted values (as EPRI's run script
fixes them) and the taps its controls settle on when running free (every RegControl
``maxtapchange=1``, ``maxcontroliter=50``, one STATIC solve, as in SOURCES.md). It also writes the
residential layout (residential_loads.csv, pv_systems.csv) by the rules of docs/feeder.md.
Run once from the repository root::

    python scripts/derive_ieee123_tables.py [--shared PATH]

The run-time package never needs ../shared: it uses the files this script writes.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np
import pandas as pd
from dss import DSS as _DSS

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SHARED = REPO.parent / "shared" / "reference" / "ieee123"
OUT = REPO / "feeders" / "ieee123"
IEEE34 = REPO / "feeders" / "ieee34"
FT_PER_MILE = 5280.0
FT_PER_UNIT = {2: 1000.0, 5: 1.0, 1: FT_PER_MILE}          # OpenDSS length units: kft, ft, mi
OMEGA = 2 * math.pi * 60.0
TAP_STEP_PU = 0.00625

# Kersting's posted taps, as EPRI's run script (Run_IEEE123Bus.dss) fixes them (SOURCES.md):
# reg 1: 7; reg 2 A: -1; reg 3 A: 0, C: -1; reg 4 A: 8, B: 1, C: 5.
POSTED_TAPS = {"reg1a": 7, "reg2a": -1, "reg3a": 0, "reg3c": -1, "reg4a": 8, "reg4b": 1, "reg4c": 5}
FREE_RUN_MAX_TAP_CHANGE, FREE_RUN_MAX_CONTROL_ITER = 1, 50

# Residential layout rules (docs/feeder.md, "IEEE 123: residential layout").
RESIDENTIAL_FRACTION = 0.5      # about half of each load is replaced by homes
N_MODELS = 3                    # building-model instances per load (Table IV: 3 ...
N_MODELS_LARGEST = 15           # ... and 15 on its two largest residential loads)
N_LARGEST = 2                   # loads with 15 models and three PV models (Table IV: S844, S890)
PV_OFFSETS_MIN = (0, 3, 6)      # the three PV models' `nosync` irradiance shifts (Table IV loads)

HEADER_SOURCE = (
    "# Derived by scripts/derive_ieee123_tables.py from EPRI's OpenDSS model of the IEEE 123 Node Test Feeder\n"
    "# (dss-extensions/electricdss-tst @ 3b20839, Version8/Distrib/IEEETestCases/123Bus: IEEE123Master.dss,\n"
    "# IEEE123Regulators.DSS, IEEE123Loads.DSS, IEEELineCodes.DSS), compiled and queried through the API.\n"
)


def _write(path: Path, comment: str, header: list[str], rows: list[list], source: str = HEADER_SOURCE) -> None:
    with path.open("w", newline="") as fh:
        fh.write(source)
        for line in comment.strip().splitlines():
            fh.write(f"# {line}\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)
    print(f"wrote {path} ({len(rows)} rows)")


def _num(x: float, nd: int = 12) -> float:
    """`x` to `nd` significant digits (the validation needs agreement to 1e-6 p.u.)."""
    return float(f"{x:.{nd}g}")


def _compile(shared: Path):
    ctx = _DSS.NewContext()
    ctx.AllowForms = False
    ctx.Text.Command = f'compile "{shared / "IEEE123Master.dss"}"'
    return ctx, ctx.ActiveCircuit


def _nodes(bus_spec: str) -> str:
    parts = [p for p in bus_spec.split(".")[1:] if p != "0"]
    return ".".join(parts) or "1.2.3"


def _bus(bus_spec: str) -> str:
    return bus_spec.split(".")[0].lower()


def _regulators(c) -> list[tuple[str, str]]:
    """(RegControl, transformer) names in the model's order."""
    rc, out = c.RegControls, []
    for i in range(1, rc.Count + 1):
        rc.idx = i
        out.append((rc.Name, rc.Transformer.lower()))
    return out


def derive_network(shared: Path) -> None:
    ctx, c = _compile(shared)
    el = c.ActiveCktElement

    # --- source and solution ------------------------------------------------------------------
    c.Vsources.First
    prop = {p: el.Properties(p).Val for p in ("bus1", "basekv", "pu", "angle", "R1", "X1", "R0", "X0")}
    bases = ", ".join(f"{float(b):g}" for b in c.Settings.VoltageBases)
    (OUT / "circuit.toml").write_text(
        HEADER_SOURCE
        + "# Source: a stiff 4.16 kV source at bus 150 (1.00 pu), no substation transformer (the model's own\n"
          "# choice: Kersting's test case starts at the regulator at the head of the feeder).\n\n"
          "[source]\n"
          f'bus = "{prop["bus1"].split(".")[0].lower()}"\n'
          f"base_kv = {float(prop['basekv'])}\n"
          f"pu = {float(prop['pu'])}\n"
          f"angle_deg = {float(prop['angle'])}\n"
          f"r1_ohm = {float(prop['R1'])}\n"
          f"x1_ohm = {float(prop['X1'])}\n"
          f"r0_ohm = {float(prop['R0'])}\n"
          f"x0_ohm = {float(prop['X0'])}\n\n"
          "[solution]\n"
          f"voltage_bases_kv = [{bases}]\n"
          "load_vminpu = 0.85        # loads keep their model down to 0.85 pu, as on IEEE 34 (the reference\n"
          "                          # model's default is 0.95; its solution stays above, so both agree)\n")
    print(f"wrote {OUT / 'circuit.toml'}")

    # --- lines and switches -------------------------------------------------------------------
    ln = c.Lines
    lines, switches, codes = [], [], []
    for i in range(1, ln.Count + 1):
        ln.idx = i
        nodes, nodes2 = _nodes(ln.Bus1), _nodes(ln.Bus2)
        assert nodes == nodes2, (ln.Name, ln.Bus1, ln.Bus2)
        if ln.IsSwitch:
            assert math.isclose(ln.R1, ln.R0) and math.isclose(ln.X1, ln.X0) and ln.C1 == 0 == ln.C0
            bus2 = _bus(ln.Bus2)
            state = "open" if bus2.endswith("_open") else "closed"
            switches.append([ln.Name.capitalize(), _bus(ln.Bus1), bus2.removesuffix("_open"), nodes, state,
                             _num(ln.R1 * ln.Length), _num(ln.X1 * ln.Length)])
            continue
        length_ft = ln.Length * FT_PER_UNIT[ln.Units]
        lines.append([ln.Name.upper(), _bus(ln.Bus1), _bus(ln.Bus2), nodes, ln.LineCode, _num(length_ft)])
        if ln.LineCode not in codes:
            codes.append(ln.LineCode)
    _write(OUT / "lines.csv",
           "Line segments: from/to bus, phase nodes (1=A 2=B 3=C), IEEE configuration (line code), length in feet.\n"
           "Regulators sit between 150-150r (1), 9-9r (2), 25-25r (3) and 160-160r (4); the *r buses are their outputs.",
           ["line", "bus1", "bus2", "nodes", "config", "length_ft"], lines)
    _write(OUT / "switches.csv",
           "Switches, as in the model: short lines of r_ohm (total series resistance per phase, positive and zero\n"
           "sequence) and no shunt capacitance. state=open: a normally open switch, modelled (as in the model) as a\n"
           "short line from bus1 to an otherwise unconnected bus '<bus2>_open', so the open point's voltage is seen.",
           ["switch", "bus1", "bus2", "nodes", "state", "r_ohm", "x_ohm"], switches)

    rows = []
    lc = c.LineCodes
    for name in sorted(codes, key=int):
        lc.Name = name
        n = lc.Phases
        scale = FT_PER_MILE / FT_PER_UNIT[lc.Units]          # model units per mile
        r = np.asarray(lc.Rmatrix).reshape(n, n)
        x = np.asarray(lc.Xmatrix).reshape(n, n)
        cm = np.asarray(lc.Cmatrix).reshape(n, n)             # nF per unit length
        for a in range(n):
            for b in range(a + 1):
                rows.append([name, a + 1, b + 1, _num(r[a, b] * scale), _num(x[a, b] * scale),
                             _num(OMEGA * cm[a, b] * 1e-9 * scale * 1e6)])
    _write(OUT / "line_configurations.csv",
           "Phase impedance matrices of the line codes the lines use (lower triangle, conductor order as the line's\n"
           "nodes): series r and x in ohm/mile, shunt susceptance b in microsiemens/mile at 60 Hz.",
           ["config", "row", "col", "r_ohm_per_mile", "x_ohm_per_mile", "b_us_per_mile"], rows)

    # --- transformers (not regulators) ----------------------------------------------------------
    regs = _regulators(c)
    regulated = {t for _, t in regs}
    tr, rows = c.Transformers, []
    for name in tr.AllNames:
        if name in regulated:
            continue
        tr.Name = name
        buses = [_bus(b) for b in el.BusNames]
        tr.Wdg = 1
        high = (tr.kV, tr.kVA, tr.R, "delta" if tr.IsDelta else "wye")
        tr.Wdg = 2
        low = (tr.kV, tr.R, "delta" if tr.IsDelta else "wye")
        assert math.isclose(high[2], low[1])
        rows.append([name, el.NumPhases, buses[0], buses[1], high[3], low[2], _num(high[0]), _num(low[0]),
                     _num(high[1]), _num(tr.Xhl), _num(high[2])])
    _write(OUT / "transformers.csv",
           "In-line transformers: XFM-1, 4.16/0.48 kV 150 kVA delta-delta at 61s-610 (r_pct per winding).",
           ["transformer", "phases", "bus_high", "bus_low", "conn_high", "conn_low", "kv_high", "kv_low", "kva",
            "xhl_pct", "r_pct"], rows)

    # --- capacitors ---------------------------------------------------------------------------
    cp, rows = c.Capacitors, []
    for i in range(1, cp.Count + 1):
        cp.idx = i
        spec = el.BusNames[0]
        rows.append([cp.Name.upper(), _bus(spec), _nodes(spec), _num(cp.kvar), _num(cp.kV)])
    _write(OUT / "capacitors.csv",
           "Shunt capacitor banks (total kvar; rated kV: L-L for three-phase, L-N for single-phase); fixed.",
           ["capacitor", "bus", "nodes", "kvar", "kv"], rows)

    # --- regulators, with the reference's free-running taps ---------------------------------------
    free = _free_running_taps(shared)
    rc, rows = c.RegControls, []
    for rcname, trname in regs:
        rc.Name = rcname
        tr.Name = trname
        buses = el.BusNames
        tr.Wdg = 1
        rows.append([trname.upper(), rcname, trname[:-1].upper(), _bus(buses[0]), _bus(buses[1]), _nodes(buses[0]),
                     _num(tr.kV), _num(tr.kVA), _num(tr.Xhl), _num(tr.R), _num(rc.ForwardVreg),
                     _num(rc.ForwardBand), _num(rc.PTratio), _num(rc.CTPrimary), _num(rc.ForwardR),
                     _num(rc.ForwardX), _num(rc.Delay), _num(rc.TapDelay), POSTED_TAPS[trname], free[rcname]])
    _write(OUT / "regulators.csv",
           "Step regulators (+/-16 steps of 0.625 %): REG1 three-phase ganged at the head (150-150r), REG2 (phase A),\n"
           "REG3 (A, C), REG4 (A, B, C) single-phase. vreg_v/band_v/r_v/x_v on the 120 V base; delay_s/tap_delay_s\n"
           "the OpenDSS defaults the model keeps. published_tap: Kersting's posted taps (as EPRI's run script fixes\n"
           "them). reference_free_tap: the taps of the model solved with its controls free (maxtapchange=1,\n"
           "maxcontroliter=50, STATIC). kv/kva/xhl_pct/r_pct: the series transformer (nearly ideal, as in the model).",
           ["regulator", "regcontrol", "bank", "bus1", "bus2", "node", "kv", "kva", "xhl_pct", "r_pct", "vreg_v",
            "band_v", "pt_ratio", "ct_primary_a", "r_v", "x_v", "delay_s", "tap_delay_s", "published_tap",
            "reference_free_tap"], rows)

    # --- loads --------------------------------------------------------------------------------
    lo, rows = c.Loads, []
    for i in range(1, lo.Count + 1):
        lo.idx = i
        spec = el.BusNames[0]
        rows.append([lo.Name[:1].upper() + lo.Name[1:], _bus(spec), _nodes(spec), "delta" if lo.IsDelta else "wye",
                     lo.Model, _num(lo.kV), _num(lo.kW), _num(lo.kvar)])
    _write(OUT / "loads.csv",
           "IEEE 123 spot loads. model: OpenDSS load model (1 = constant PQ, 2 = constant Z, 5 = constant |I|).\n"
           "kv: rated kV of the connection (L-L for delta and three-phase, L-N for single-phase wye). kw/kvar: total.",
           ["load", "bus", "nodes", "conn", "model", "kv", "kw", "kvar"], rows)

    # --- reference voltages at the posted taps ---------------------------------------------------
    ctx.Text.Command = "set mode=snapshot controlmode=off"
    for trname, tap in POSTED_TAPS.items():
        tr.Name = trname
        tr.Wdg = 2
        tr.Tap = 1.0 + TAP_STEP_PU * tap
    c.Solution.Solve()
    assert c.Solution.Converged
    names = [n.lower() for n in c.AllNodeNames]
    vmag = np.asarray(c.AllBusVmagPu)
    volts = np.asarray(c.AllBusVolts).reshape(-1, 2)
    vang = np.degrees(np.arctan2(volts[:, 1], volts[:, 0]))
    rows = [[n.split(".")[0], "ABC"[int(n.split(".")[1]) - 1], _num(vmag[k]), _num(vang[k])]
            for k, n in enumerate(names)]
    _write(OUT / "reference_voltages.csv",
           "Reference of the validation: every node of the model solved as a snapshot (controls off) with the\n"
           "regulator taps fixed at published_tap (regulators.csv): L-N magnitude (pu) and angle (deg).",
           ["node", "phase", "vmag_pu", "vang_deg"], rows)


def _free_running_taps(shared: Path) -> dict[str, int]:
    """Taps of the model solved with its controls free, as SOURCES.md measured them."""
    ctx, c = _compile(shared)
    rc = c.RegControls
    for i in range(1, rc.Count + 1):
        rc.idx = i
        rc.MaxTapChange = FREE_RUN_MAX_TAP_CHANGE
    ctx.Text.Command = f"set maxcontroliter={FREE_RUN_MAX_CONTROL_ITER}"
    c.Solution.Solve()
    assert c.Solution.Converged
    out = {}
    for i in range(1, rc.Count + 1):
        rc.idx = i
        out[rc.Name] = int(rc.TapNumber)
    return out


def home_peak_kw() -> float:
    """Peak kW per represented home used for sizing: the median over Table IV's distributed loads
    (feeders/ieee34/residential_loads.csv, names D...) of max_load_kw / (n_models x scaling)."""
    t = pd.read_csv(IEEE34 / "residential_loads.csv", comment="#")
    d = t[t["load"].str.startswith("D")]
    return float(np.median(d["max_load_kw"] / (d["n_models"] * d["scaling"])))


def derive_layout() -> None:
    loads = pd.read_csv(OUT / "loads.csv", comment="#", dtype={"bus": str})
    peak = home_peak_kw()
    max_kw = RESIDENTIAL_FRACTION * loads["kw"].to_numpy()
    largest = set(np.argsort(-max_kw, kind="stable")[:N_LARGEST])
    rows, pv_rows = [], []
    for i, r in loads.iterrows():
        n_models = N_MODELS_LARGEST if i in largest else N_MODELS
        scaling = max(1, round(max_kw[i] / (n_models * peak)))
        pv_kw = max(1, round(max_kw[i] / 2))
        rows.append([r["load"], r["bus"], n_models, scaling, _num(max_kw[i], 6), pv_kw, RESIDENTIAL_FRACTION, r["load"]])
        offsets = PV_OFFSETS_MIN if i in largest else (0,)
        for j, _ in enumerate(offsets):
            name = f"PV_{r['load']}" + (f"_{j + 1}" if len(offsets) > 1 else "")
            pv_rows.append([name, r["load"], r["bus"]])
    homes = sum(r[2] * r[3] for r in rows)
    res_kw = sum(r[4] for r in rows)
    layout_source = ("# Derived by scripts/derive_ieee123_tables.py from feeders/ieee123/loads.csv by the residential-layout\n"
                     "# rules of docs/feeder.md (the paper's rules for IEEE 34, Salter et al. Sec. III-C and Table IV).\n")
    _write(OUT / "residential_loads.csv",
           f"Residential loads of the modified IEEE 123 feeder: every IEEE load, residential_fraction {RESIDENTIAL_FRACTION}\n"
           "of it replaced by homes (the rest keeps its model and follows the default daily shape), design peak\n"
           "max_load_kw = residential_fraction x the IEEE kW; pv_kw about half of it. n_models building-model\n"
           f"instances ({N_MODELS}; {N_MODELS_LARGEST} on the {N_LARGEST} largest loads), each representing `scaling` homes,\n"
           f"scaling = round(max_load_kw / (n_models x {peak:.4g} kW)), the median peak per home of Table IV's distributed\n"
           f"loads. Totals: {len(rows)} loads, {homes} homes (`individual` layout), {res_kw:.1f} kW design peak.",
           ["load", "bus", "n_models", "scaling", "max_load_kw", "pv_kw", "residential_fraction", "ieee_load"],
           rows, source=layout_source)
    _write(OUT / "pv_systems.csv",
           "Rooftop PV systems of the modified IEEE 123 feeder, one aggregate per residential load; the two largest\n"
           "loads carry three PV models sharing the load's pv_kw (as S844/S890 on IEEE 34). The irradiance timing of\n"
           "each system is a scenario fact (gridhvac_env/scenarios.py).",
           ["pv", "load", "bus"], pv_rows, source=layout_source)


def main() -> None:
    global OUT
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=DEFAULT_SHARED, help="folder with EPRI's IEEE 123 model")
    ap.add_argument("--out", type=Path, default=OUT, help="folder to write (default: feeders/ieee123)")
    args = ap.parse_args()
    shared, OUT = args.shared, args.out.resolve()
    OUT.mkdir(exist_ok=True)
    derive_network(shared)
    derive_layout()


if __name__ == "__main__":
    main()
