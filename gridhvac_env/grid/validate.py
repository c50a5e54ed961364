"""Validation of an unmodified feeder against its reference power flow (feeder area).

`validate` builds the unmodified feeder from the project's tables, fixes the regulator taps at
``published_tap`` (regulators.csv), solves one snapshot and compares every node of the feeder's
reference voltage profile (``FeederSpec.validation``: IEEE 34 the IEEE published results, IEEE 123
the EPRI OpenDSS model solved the same way) except the nodes the spec marks as not modelled. It
also solves once with the regulator controls running free and reports the taps they settle on
(and, where the reference has them, whether they are the reference's free-running taps).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from dss import DSS as _DSS_PRIME

from gridhvac_env.grid.build import as_spec, circuit_commands, phase_letters, read_network, read_table
from gridhvac_env.grid.feeder import TAP_STEP_PU
from gridhvac_env.types import FeederSpec


def published_voltages(feeder: str | FeederSpec = "ieee34") -> pd.DataFrame:
    """The feeder's reference voltage profile: node, phase (A/B/C), vmag_pu, vang_deg."""
    spec = as_spec(feeder)
    df = read_table(spec.folder, spec.validation.reference_file, schema="reference_voltages")
    df = df[["node", "phase", "vmag_pu", "vang_deg"]].copy()
    df[["vmag_pu", "vang_deg"]] = df[["vmag_pu", "vang_deg"]].astype(float)
    return df


def _context(spec: FeederSpec):
    ctx = _DSS_PRIME.NewContext()
    ctx.AllowForms = False
    ctx.Text.Commands(circuit_commands(spec, modified=False))
    return ctx


def _regulator_taps(ctx, spec: FeederSpec) -> dict[str, int]:
    regs = ctx.ActiveCircuit.RegControls
    out = {}
    for name, element in spec.regulator_aliases.items():
        regs.Name = element
        out[name] = int(regs.TapNumber)
    return out


def free_running_taps(feeder: str | FeederSpec = "ieee34") -> dict[str, int]:
    """Taps the regulators settle on in one snapshot with their controls running free
    (``controlmode=static``, the spec's MaxControlIter and MaxTapChange)."""
    spec = as_spec(feeder)
    v = spec.validation
    ctx = _context(spec)
    if v.free_run_max_tap_change is not None:
        regs = ctx.ActiveCircuit.RegControls
        for element in spec.regulator_aliases.values():
            regs.Name = element
            regs.MaxTapChange = v.free_run_max_tap_change
    ctx.Text.Command = f"set mode=snapshot controlmode=static maxcontroliter={v.free_run_max_control_iter}"
    ctx.ActiveCircuit.Solution.Solve()
    if not ctx.ActiveCircuit.Solution.Converged:
        raise RuntimeError(f"{spec.name}: the free-running snapshot did not converge")
    return _regulator_taps(ctx, spec)


def validate(feeder: str | FeederSpec = "ieee34") -> dict:
    """Compare the snapshot at the published taps with the reference; JSON-ready dict."""
    spec = as_spec(feeder)
    v = spec.validation
    regs = read_network(spec).regulators
    ctx = _context(spec)
    circuit = ctx.ActiveCircuit
    ctx.Text.Command = "set mode=snapshot controlmode=off"
    for reg, tap in zip(regs["regulator"], regs["published_tap"]):
        circuit.Transformers.Name = reg
        circuit.Transformers.Wdg = 2
        circuit.Transformers.Tap = 1.0 + TAP_STEP_PU * int(tap)
    circuit.Solution.Solve()
    if not circuit.Solution.Converged:
        raise RuntimeError(f"{spec.name}: validation snapshot did not converge")
    node_index = {n.lower(): i for i, n in enumerate(circuit.AllNodeNames)}
    vmag = np.asarray(circuit.AllBusVmagPu)
    volts = np.asarray(circuit.AllBusVolts).reshape(-1, 2)
    vang = np.degrees(np.arctan2(volts[:, 1], volts[:, 0]))

    ref = published_voltages(spec)
    nodes, mag_err, ang_err, skipped = [], [], [], []
    for row in ref.itertuples(index=False):
        if row.node in v.not_modelled:
            skipped.append(f"{row.node}.{row.phase}")
            continue
        bus = v.node_aliases.get(row.node, row.node).lower()
        key = f"{bus}.{'ABC'.index(row.phase) + 1}"
        if key not in node_index:
            raise RuntimeError(f"reference node {row.node}.{row.phase} ({key}) is not in the model")
        k = node_index[key]
        d_ang = (vang[k] - row.vang_deg + 180.0) % 360.0 - 180.0
        mag_err.append(abs(vmag[k] - row.vmag_pu))
        ang_err.append(abs(d_ang))
        nodes.append({"bus": row.node, "phase": row.phase, "vmag_pu": round(float(vmag[k]), 6),
                      "vang_deg": round(float(vang[k]), 4), "published_vmag_pu": float(row.vmag_pu),
                      "published_vang_deg": float(row.vang_deg)})

    free = free_running_taps(spec)
    out = {
        "feeder": spec.name,
        "max_abs_err_pu": float(max(mag_err)),
        "mean_abs_err_pu": float(np.mean(mag_err)),
        "max_angle_err_deg": float(max(ang_err)),
        "n_nodes": len(nodes),
        "bound_pu": v.bound_pu,
        "meets_bound": bool(max(mag_err) <= v.bound_pu),
        "published_taps": {f"{b}.{phase_letters(n)}": int(t)
                           for b, n, t in zip(regs["bank"], regs["node"], regs["published_tap"])},
        "free_running_taps": free,
        "skipped_nodes": skipped,
        "nodes": nodes,
    }
    if v.compare_free_running_taps:
        ref_free = {f"{b}.{phase_letters(n)}": int(t)
                    for b, n, t in zip(regs["bank"], regs["node"], regs["reference_free_tap"])}
        out["reference"] = v.reference
        out["reference_free_running_taps"] = ref_free
        out["free_running_taps_match"] = free == ref_free
    return out


def passed(result: dict) -> bool:
    """Whether a `validate` result passes: within the bound (and the same free-running taps
    where the reference has them)."""
    return bool(result["meets_bound"] and result.get("free_running_taps_match", True))
