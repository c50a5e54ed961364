"""Smart-inverter control of the feeder's PV: the modes, the IEEE 1547-2018 curves and the
OpenDSS commands that define them (owned by the feeder area).

Under ``inverter_control="none"`` the PV systems stay OpenDSS ``Generator`` elements at unity
power factor (the feeder's dynamics of today). Any other mode builds every PV system as an
OpenDSS ``PVSystem`` (``Pmpp`` = its kW rating, ``kVA`` = `PV_KVA_PER_KW` × that, the per-minute
kW set in bulk as ``irradiance`` = kW / rating) under one OpenDSS ``InvControl``:

- ``volt-var``: reactive power on `CATEGORY_B_VOLT_VAR` (p.u. of the kVA rating, positive =
  injection), OpenDSS ``RefReactivePower=VARMAX`` with ``kvarMax`` = kVA;
- ``volt-watt``: active power limited to `CATEGORY_B_VOLT_WATT` (p.u. of the kW rating,
  ``VoltwattYAxis=PMPPPU``);
- ``volt-var+volt-watt``: both (``CombiMode=VV_VW``).

The curves are IEEE 1547-2018's Category B defaults (Table 8: V1..V4 = 0.92, 0.98, 1.02,
1.08 p.u., Q = +0.44 / 0 / 0 / -0.44 of the nameplate apparent power; Table 10: P = 1.0 at
1.06 p.u. falling to 0.2 at 1.10 p.u., P2 = the lesser of 0.2 and Pmin for a generate-only
DER, with Pmin taken >= 0.2; sources checked in feeders/ieee34/README.md), held constant
outside their first and last points
(OpenDSS's XYCurve extrapolates linearly, so the commands pad both ends). The response is
OpenDSS's iterative InvControl inside each one-minute solution (control iterations in
``ControlMode=TIME``) with tight tolerances (`VAR_CHANGE_TOLERANCE_PU`, ...): at a one-minute
step the inverters sit on the curve (the 1547 open-loop response times are 5 s and 10 s).
The torch feeder reproduces that iteration (:mod:`gridhvac_env.torchfeeder.inverters`).
OpenDSS's PVSystem gives reactive power priority by default: when the curve's kvar and the
available kW exceed the kVA rating, active power is curtailed (counted in ``pv_curtailed_kwh``).

This module is light (standard library only): the scenario table imports its names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

__all__ = ["INVERTER_CONTROLS", "InverterCurve", "CATEGORY_B_VOLT_VAR", "CATEGORY_B_VOLT_WATT",
           "PV_KVA_PER_KW", "check_inverter_control", "invcontrol_commands", "pvsystem_command"]

INVERTER_CONTROLS: tuple[str, ...] = ("none", "volt-var", "volt-watt", "volt-var+volt-watt")
"""Values of ``EnvConfig.inverter_control``; ``none``: PV as unity-pf generators (today's)."""

PV_KVA_PER_KW: float = 1.1
"""Inverter kVA rating over the PV system's kW rating (10 % headroom: at full output
sqrt(1.1² - 1) = 0.458 p.u. of kW, 0.417 of kVA, is left for vars). A common sizing in
volt-var studies (e.g. EPRI's and NREL's hosting-capacity work size inverters 1.1 × the array);
stated in feeders/ieee34/README.md."""

VAR_CHANGE_TOLERANCE_PU = 1e-4
"""InvControl ``VarChangeTolerance``: control iterations stop within this many p.u. of the
curve's kvar (OpenDSS default 0.025 leaves the response up to ~2.5 % of kVA off the curve)."""
VOLTAGE_CHANGE_TOLERANCE_PU = 1e-5
"""InvControl ``VoltageChangeTolerance`` (OpenDSS default 1e-4)."""
ACTIVE_P_CHANGE_TOLERANCE_PU = 1e-4
"""InvControl ``ActivePChangeTolerance`` (OpenDSS default 0.01)."""
PV_VMAX_PU = 1.2
"""PVSystem ``VMaxpu``: constant power up to 1.2 p.u. (OpenDSS default 1.10 turns it into a
constant impedance above that), as the generators of ``none``."""
_PAD_LO_PU, _PAD_HI_PU = 0.5, 1.5    # XYCurve end points that hold the curve's end values


@dataclass(frozen=True)
class InverterCurve:
    """A piecewise-linear curve y(v): voltages ``v_pu`` (strictly increasing, p.u. of the
    nominal voltage) and values ``y`` (volt-var: Q in p.u. of the kVA rating, + = injection;
    volt-watt: P limit in p.u. of the kW rating), constant outside its first and last points."""

    v_pu: tuple[float, ...]
    y: tuple[float, ...]

    def __post_init__(self) -> None:
        v, y = tuple(float(x) for x in self.v_pu), tuple(float(x) for x in self.y)
        if len(v) < 2 or len(v) != len(y):
            raise ValueError(f"an inverter curve needs >= 2 points and as many values, got {v} and {y}")
        if not all(_PAD_LO_PU < a < b < _PAD_HI_PU for a, b in zip(v, v[1:])):
            raise ValueError(f"curve voltages must increase strictly within ({_PAD_LO_PU}, {_PAD_HI_PU}) "
                             f"p.u., got {v}")
        if not all(-1.0 <= x <= 1.0 for x in y):
            raise ValueError(f"curve values must be in [-1, 1] p.u., got {y}")
        object.__setattr__(self, "v_pu", v)
        object.__setattr__(self, "y", y)

    def __call__(self, v_pu: float) -> float:
        """The curve's value at `v_pu` (linear between points, constant outside)."""
        v, y = self.v_pu, self.y
        if v_pu <= v[0]:
            return y[0]
        for (a, ya), (b, yb) in zip(zip(v, y), zip(v[1:], y[1:])):
            if v_pu <= b:
                return ya + (yb - ya) * (v_pu - a) / (b - a)
        return y[-1]

    def xycurve_command(self, name: str) -> str:
        """``new xycurve.<name>`` with the curve padded at 0.5 and 1.5 p.u. (constant ends)."""
        xs = (_PAD_LO_PU, *self.v_pu, _PAD_HI_PU)
        ys = (self.y[0], *self.y, self.y[-1])
        return (f"new xycurve.{name} npts={len(xs)} xarray=[{' '.join(f'{x:.10g}' for x in xs)}] "
                f"yarray=[{' '.join(f'{x:.10g}' for x in ys)}]")


CATEGORY_B_VOLT_VAR = InverterCurve((0.92, 0.98, 1.02, 1.08), (0.44, 0.0, 0.0, -0.44))
"""IEEE 1547-2018 Table 8, Category B default volt-var (Q in p.u. of nameplate kVA)."""
CATEGORY_B_VOLT_WATT = InverterCurve((1.06, 1.10), (1.0, 0.2))
"""IEEE 1547-2018 Table 10 default volt-watt (P limit in p.u. of rated kW)."""


def check_inverter_control(value: object) -> str:
    """`value` if one of :data:`INVERTER_CONTROLS`; ValueError naming them otherwise."""
    if not isinstance(value, str) or value not in INVERTER_CONTROLS:
        raise ValueError(f"unknown inverter_control {value!r}; valid: {', '.join(INVERTER_CONTROLS)}")
    return value


def pvsystem_command(name: str, bus: str, phases: int, conn: str, kv: str | float, kw_rated: float,
                     vminpu: float, kva_per_kw: float = PV_KVA_PER_KW) -> str:
    """``new pvsystem.<name>``: Pmpp = `kw_rated`, kVA = `kva_per_kw` × that, irradiance 0
    (set per step), no cut-in/out, no efficiency or temperature curves (output = Pmpp ×
    irradiance), constant power between `vminpu` and `PV_VMAX_PU`."""
    return (f"new pvsystem.{name} bus1={bus} phases={phases} conn={conn} kv={kv} "
            f"pmpp={kw_rated:.10g} kva={kw_rated * kva_per_kw:.10g} irradiance=0 pf=1 "
            f"%cutin=0 %cutout=0 model=1 vminpu={vminpu} vmaxpu={PV_VMAX_PU}")


def invcontrol_commands(mode: str, pv_names: Sequence[str], *,
                        line_to_line: Mapping[str, tuple[str, float]] | None = None,
                        volt_var: InverterCurve = CATEGORY_B_VOLT_VAR,
                        volt_watt: InverterCurve = CATEGORY_B_VOLT_WATT) -> list[str]:
    """The XYCurves and the InvControls of `mode` over the PVSystems `pv_names` ([] for
    ``none`` or no PV): one InvControl for the PV systems that read their own terminal
    voltage, and one per system of `line_to_line` ``{name: (bus.n1.n2, kV line to line)}``,
    the single-phase delta ones, monitored at that bus's line-to-line voltage (OpenDSS's
    InvControl reads a single-phase delta element's node voltages against its line-to-line
    base: about 0.58 p.u. at nominal voltage, so it would sit at full injection)."""
    check_inverter_control(mode)
    if mode == "none" or not pv_names:
        return []
    line_to_line = dict(line_to_line or {})
    tol = (f"VoltageChangeTolerance={VOLTAGE_CHANGE_TOLERANCE_PU:g} "
           f"VarChangeTolerance={VAR_CHANGE_TOLERANCE_PU:g} "
           f"ActivePChangeTolerance={ACTIVE_P_CHANGE_TOLERANCE_PU:g}")
    vv = "vvc_curve1=inv_vv RefReactivePower=VARMAX"
    vw = "voltwatt_curve=inv_vw VoltwattYAxis=PMPPPU"
    how = {"volt-var": f"mode=VOLTVAR {vv}", "volt-watt": f"mode=VOLTWATT {vw}",
           "volt-var+volt-watt": f"CombiMode=VV_VW {vv} {vw}"}[mode]
    common = f"{how} voltage_curvex_ref=rated EventLog=no {tol}"
    cmds = [volt_var.xycurve_command("inv_vv"), volt_watt.xycurve_command("inv_vw")]
    own = [n for n in pv_names if n not in line_to_line]
    if own:
        ders = " ".join(f"pvsystem.{n}" for n in own)
        cmds.append(f"new invcontrol.pv_inverters DERList=[{ders}] {common}")
    for name in pv_names:
        if name in line_to_line:
            bus, kv_ll = line_to_line[name]
            cmds.append(f"new invcontrol.pv_inverter_{name} DERList=[pvsystem.{name}] {common} "
                        f"MonBus=[{bus}] MonBusesVBase=[{float(kv_ll) * 1000.0:.10g}]")
    return cmds
