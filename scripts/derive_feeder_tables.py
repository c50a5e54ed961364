"""Derive the project's IEEE 34-bus feeder tables (feeders/ieee34/*.csv) from public sources.

Reads the OpenDSS reference models and the transcribed IEEE published results kept beside the
repository (``../shared/reference/ieee34/``; see its SOURCES.md) and writes the project's own
tables of facts: line segments, line configurations 300-304 (converted to the IEEE document's
units, ohm/mile and uS/mile), spot and distributed loads, capacitors, regulators and the published
voltage profile. The OpenDSS files are only *read* (compiled in a private OpenDSS context and
queried through the API); nothing of their text is copied. Run once from the repository root::

    python scripts/derive_feeder_tables.py [--shared PATH]

The run-time package never needs ../shared: it uses the CSVs this script writes.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np
from dss import DSS as _DSS

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SHARED = REPO.parent / "shared" / "reference" / "ieee34"
OUT = REPO / "feeders" / "ieee34"
FT_PER_MILE = 5280.0
OMEGA = 2 * math.pi * 60.0

HEADER_SOURCE = (
    "# Derived by scripts/derive_feeder_tables.py from the IEEE 34 Node Test Feeder data as modelled in the\n"
    "# public OpenDSS test cases (dss-extensions/electricdss-tst @ 3b20839, ieee34Mod1/Mod2, IEEELineCodes);\n"
    "# facts of the IEEE PES test feeder document (feeder34, results of 6-24-2004, 9-17-10 correction).\n"
)


def _write(path: Path, comment: str, header: list[str], rows: list[list]) -> None:
    with path.open("w", newline="") as fh:
        fh.write(HEADER_SOURCE)
        for line in comment.strip().splitlines():
            fh.write(f"# {line}\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)
    print(f"wrote {path} ({len(rows)} rows)")


def _compile(path: Path):
    ctx = _DSS.NewContext()
    ctx.Text.Command = f'compile "{path}"'
    return ctx, ctx.ActiveCircuit


def _num(x: float, nd: int = 6) -> float:
    return float(f"{x:.{nd}g}")


def derive(shared: Path) -> None:
    _, mod1 = _compile(shared / "ieee34Mod1.dss")
    _, mod2 = _compile(shared / "ieee34Mod2.dss")

    # --- line configurations (line codes 300-304), IEEE units --------------------------------
    rows = []
    lc = mod1.LineCodes
    for name in ("300", "301", "302", "303", "304"):
        lc.Name = name
        n = lc.Phases
        r = np.asarray(lc.Rmatrix).reshape(n, n)  # ohm per unit length (kft)
        x = np.asarray(lc.Xmatrix).reshape(n, n)
        cm = np.asarray(lc.Cmatrix).reshape(n, n)  # nF per kft
        scale = FT_PER_MILE / 1000.0  # kft per mile
        for i in range(n):
            for j in range(i + 1):
                rows.append([name, i + 1, j + 1, _num(r[i, j] * scale), _num(x[i, j] * scale),
                             _num(OMEGA * cm[i, j] * 1e-9 * scale * 1e6)])
    _write(OUT / "line_configurations.csv",
           "Phase impedance matrices of IEEE configurations 300-304 (lower triangle, conductor order as\n"
           "the line's nodes): series r and x in ohm/mile, shunt susceptance b in microsiemens/mile at 60 Hz.",
           ["config", "row", "col", "r_ohm_per_mile", "x_ohm_per_mile", "b_us_per_mile"], rows)

    # --- line segments (Mod 1 topology: one row per IEEE segment) ------------------------------
    rows = []
    ln = mod1.Lines
    for i in range(1, ln.Count + 1):
        ln.idx = i
        b1, b2 = ln.Bus1.split("."), ln.Bus2.split(".")
        nodes = ".".join(b1[1:]) or "1.2.3"
        rows.append([ln.Name.upper(), b1[0], b2[0], nodes, ln.LineCode, _num(ln.Length * 1000.0)])
    _write(OUT / "lines.csv",
           "Line segments: from/to bus, phase nodes (1=A 2=B 3=C), IEEE configuration, length in feet.\n"
           "Regulators sit between 814-814r (RG10) and 852-852r (RG11); 814r/852r are their output buses.",
           ["line", "bus1", "bus2", "nodes", "config", "length_ft"], rows)

    # --- loads (Mod 2: distributed loads at the mid-point bus 'mid<to-bus>') -------------------
    rows = []
    lo = mod2.Loads
    for i in range(1, lo.Count + 1):
        lo.idx = i
        el = mod2.ActiveCktElement
        parts = el.BusNames[0].split(".")
        nodes = ".".join(parts[1:]) or "1.2.3"
        rows.append([lo.Name[:1].upper() + lo.Name[1:], parts[0].lower(), nodes,
                     "delta" if lo.IsDelta else "wye", lo.Model, _num(lo.kV), _num(lo.kW), _num(lo.kvar)])
    _write(OUT / "loads.csv",
           "IEEE spot loads (S...) and distributed loads (D<from>_<to><phase>), the latter placed at the\n"
           "mid-point bus of their segment ('Mod 2'). model: OpenDSS load model (1 = constant PQ, 2 = constant\n"
           "Z, 5 = constant |I|), i.e. IEEE Y/D-PQ, -Z, -I. kv: rated kV of the connection (L-L for delta and\n"
           "three-phase, L-N for single-phase wye). kw/kvar: total of the load.",
           ["load", "bus", "nodes", "conn", "model", "kv", "kw", "kvar"], rows)

    # --- capacitors ---------------------------------------------------------------------------
    rows = []
    cp = mod2.Capacitors
    for i in range(1, cp.Count + 1):
        cp.idx = i
        bus = mod2.ActiveCktElement.BusNames[0].split(".")[0]
        rows.append([cp.Name.upper(), bus, "1.2.3", _num(cp.kvar), _num(cp.kV)])
    _write(OUT / "capacitors.csv", "Shunt capacitor banks (three-phase total kvar, rated kV L-L); fixed (no control).",
           ["capacitor", "bus", "nodes", "kvar", "kv"], rows)

    # --- in-line transformers (XFM-1; the substation is described in circuit.toml) -------------
    rows = []
    tr, rc = mod2.Transformers, mod2.RegControls
    mod2.Vsources.First
    source_bus = mod2.ActiveCktElement.BusNames[0].split(".")[0]
    regulated = set()
    for i in range(1, rc.Count + 1):
        rc.idx = i
        regulated.add(rc.Transformer.lower())
    for name in tr.AllNames:
        tr.Name = name
        buses = [b.split(".")[0] for b in mod2.ActiveCktElement.BusNames]
        if name in regulated or source_bus in buses:      # regulators; the substation (circuit.toml)
            continue
        tr.Wdg = 1
        high = (tr.kV, tr.kVA, tr.R, "delta" if tr.IsDelta else "wye")
        tr.Wdg = 2
        low = (tr.kV, tr.R, "delta" if tr.IsDelta else "wye")
        assert math.isclose(high[2], low[1])
        rows.append([name, mod2.ActiveCktElement.NumPhases, buses[0], buses[1], high[3], low[2],
                     _num(high[0]), _num(low[0]), _num(high[1]), _num(tr.Xhl), _num(high[2])])
    _write(OUT / "transformers.csv",
           "In-line transformers: XFM-1, 24.9/4.16 kV 500 kVA grounded wye - grounded wye, R = 1.9 % (r_pct per\n"
           "winding), X = 4.08 %. The substation (69/24.9 kV) is described in circuit.toml.",
           ["transformer", "phases", "bus_high", "bus_low", "conn_high", "conn_low", "kv_high", "kv_low", "kva",
            "xhl_pct", "r_pct"], rows)

    # --- regulators ---------------------------------------------------------------------------
    pub = {}
    with (shared / "IEEE34_published_regulator_taps.csv").open() as fh:
        for r in csv.DictReader(fh):
            pub[(r["from_node"], r["phase"])] = r
    rows = []
    for i in range(1, rc.Count + 1):
        rc.idx = i
        tr.Name = rc.Transformer
        buses = mod2.ActiveCktElement.BusNames
        b1, node = buses[0].split(".")
        phase = "ABC"[int(node) - 1]
        p = pub[(b1, phase)]
        bank = p["regulator"]                        # the IEEE document's name of the bank
        assert math.isclose(float(p["vreg_120V_base"]), rc.ForwardVreg)
        assert math.isclose(float(p["R_volt"]), rc.ForwardR) and math.isclose(float(p["X_volt"]), rc.ForwardX)
        tr.Wdg = 1
        kv, kva, r_pct = tr.kV, tr.kVA, tr.R
        rows.append([tr.Name.upper(), rc.Name, bank, b1, buses[1].split(".")[0], node, _num(kv), _num(kva),
                     _num(tr.Xhl), _num(r_pct), _num(rc.ForwardVreg), _num(rc.ForwardBand),
                     _num(rc.PTratio), _num(rc.CTPrimary), _num(rc.ForwardR), _num(rc.ForwardX),
                     _num(rc.Delay), _num(rc.TapDelay), int(p["tap"])])
    _write(OUT / "regulators.csv",
           "Single-phase step regulators (two banks of three, +/-16 steps of 0.625 %). regcontrol: the OpenDSS\n"
           "RegControl element; bank: the IEEE document's name. vreg_v/band_v/r_v/x_v on the\n"
           "120 V base (line-drop compensator R and X in volts); pt_ratio, ct_primary_a as published. delay_s: time\n"
           "delay of the first tap change (RG10 15 s = OpenDSS default, RG11 30 s as in the Mod 2 model; the IEEE\n"
           "document gives none); tap_delay_s: delay between consecutive taps. published_tap: IEEE result.\n"
           "kv/kva/xhl_pct/r_pct: the regulator's series transformer (nearly ideal, as in the Mod 2 model).",
           ["regulator", "regcontrol", "bank", "bus1", "bus2", "node", "kv", "kva", "xhl_pct", "r_pct", "vreg_v",
            "band_v", "pt_ratio", "ct_primary_a", "r_v", "x_v", "delay_s", "tap_delay_s", "published_tap"], rows)

    # --- published voltage profile (reference for validation) ---------------------------------
    rows = []
    with (shared / "IEEE34_published_voltage_profile.csv").open() as fh:
        for r in csv.DictReader(fh):
            rows.append([r["node"], r["phase"], r["vmag_pu"], r["vang_deg"]])
    _write(OUT / "ieee_published_voltages.csv",
           "IEEE published power-flow result ('VOLTAGE PROFILE' table): L-N magnitude (pu) and angle (deg) per\n"
           "node and phase. RG10/RG11 = regulator outputs (OpenDSS buses 814r/852r); XF10 = internal node of the\n"
           "24.9/4.16 kV transformer (no counterpart in the model, not compared).",
           ["node", "phase", "vmag_pu", "vang_deg"], rows)


def main() -> None:
    global OUT
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=DEFAULT_SHARED, help="folder with the reference files")
    ap.add_argument("--out", type=Path, default=OUT, help="folder to write (default: feeders/ieee34)")
    args = ap.parse_args()
    OUT = args.out.resolve()
    derive(args.shared)


if __name__ == "__main__":
    main()
