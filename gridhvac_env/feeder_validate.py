"""Validation of the unmodified feeder against the IEEE published power flow (feeder area).

`validate` builds the unmodified IEEE 34-bus feeder from the project's tables, fixes the regulator
taps at the published positions (RG10 12/5/5, RG11 13/11/12), solves one snapshot and compares every
node of the published voltage profile (``feeders/ieee34/ieee_published_voltages.csv``) except the
internal transformer node XF10. It also solves once with the regulator controls running free and
reports the taps they settle on.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from dss import DSS as _DSS_PRIME

from gridhvac_env.feeder import TAP_STEP_PU
from gridhvac_env.feeder_build import circuit_commands, read_network
from gridhvac_env.paths import feeder_dir

# IEEE document node name -> OpenDSS bus (regulator outputs); nodes without a model counterpart.
IEEE_TO_MODEL_BUS = {"RG10": "814r", "RG11": "852r"}
NOT_MODELLED = ("XF10",)
VALIDATION_BOUND_PU = 0.001


def published_voltages(name: str = "ieee34") -> pd.DataFrame:
    """The IEEE published voltage profile: node, phase (A/B/C), vmag_pu, vang_deg."""
    return pd.read_csv(feeder_dir(name) / "ieee_published_voltages.csv", comment="#", dtype={"node": str})


def _context(name: str):
    ctx = _DSS_PRIME.NewContext()
    ctx.AllowForms = False
    ctx.Text.Commands(circuit_commands(name, modified=False))
    return ctx


def _regulator_taps(ctx, regulators: pd.DataFrame) -> dict[str, int]:
    regs = ctx.ActiveCircuit.RegControls
    out = {}
    for reg, bank, node in zip(regulators["regulator"], regulators["bank"], regulators["node"]):
        regs.Name = f"c{reg}"
        out[f"{bank}.{'ABC'[int(node) - 1]}"] = int(regs.TapNumber)
    return out


def validate(name: str = "ieee34") -> dict:
    """Compare the snapshot at the published taps with the IEEE results; JSON-ready dict."""
    regs = read_network(name).regulators
    ctx = _context(name)
    circuit = ctx.ActiveCircuit
    ctx.Text.Command = "set mode=snapshot controlmode=off"
    for reg, tap in zip(regs["regulator"], regs["published_tap"]):
        circuit.Transformers.Name = reg
        circuit.Transformers.Wdg = 2
        circuit.Transformers.Tap = 1.0 + TAP_STEP_PU * int(tap)
    circuit.Solution.Solve()
    if not circuit.Solution.Converged:
        raise RuntimeError("validation snapshot did not converge")
    node_names = [n.lower() for n in circuit.AllNodeNames]
    vmag = np.asarray(circuit.AllBusVmagPu)
    volts = np.asarray(circuit.AllBusVolts).reshape(-1, 2)
    vang = np.degrees(np.arctan2(volts[:, 1], volts[:, 0]))

    ref = published_voltages(name)
    nodes, mag_err, ang_err, skipped = [], [], [], []
    for row in ref.itertuples(index=False):
        if row.node in NOT_MODELLED:
            skipped.append(f"{row.node}.{row.phase}")
            continue
        bus = IEEE_TO_MODEL_BUS.get(row.node, row.node).lower()
        key = f"{bus}.{'ABC'.index(row.phase) + 1}"
        if key not in node_names:
            raise RuntimeError(f"published node {row.node}.{row.phase} ({key}) is not in the model")
        k = node_names.index(key)
        d_ang = (vang[k] - row.vang_deg + 180.0) % 360.0 - 180.0
        mag_err.append(abs(vmag[k] - row.vmag_pu))
        ang_err.append(abs(d_ang))
        nodes.append({"bus": row.node, "phase": row.phase, "vmag_pu": round(float(vmag[k]), 6),
                      "vang_deg": round(float(vang[k]), 4), "published_vmag_pu": float(row.vmag_pu),
                      "published_vang_deg": float(row.vang_deg)})

    free = _context(name)
    free.Text.Command = "set mode=snapshot controlmode=static maxcontroliter=100"
    free.ActiveCircuit.Solution.Solve()
    return {
        "feeder": name,
        "max_abs_err_pu": float(max(mag_err)),
        "mean_abs_err_pu": float(np.mean(mag_err)),
        "max_angle_err_deg": float(max(ang_err)),
        "n_nodes": len(nodes),
        "bound_pu": VALIDATION_BOUND_PU,
        "meets_bound": bool(max(mag_err) <= VALIDATION_BOUND_PU),
        "published_taps": {f"{b}.{'ABC'[int(n) - 1]}": int(t)
                           for b, n, t in zip(regs["bank"], regs["node"], regs["published_tap"])},
        "free_running_taps": _regulator_taps(free, regs),
        "skipped_nodes": skipped,
        "nodes": nodes,
    }
