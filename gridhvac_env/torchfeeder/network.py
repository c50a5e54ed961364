"""What the torch feeder needs from OpenDSS, read once at build time (numpy arrays out).

`extract_network(feeder)` opens its own OpenDSS context with the same commands as the given
`gridhvac_env.grid.feeder.Feeder` (``circuit_commands(feeder.name, modified=feeder.modified)``) and
reads, through dss-python's API only:

* the nodal admittance matrix of every power-delivery element and voltage source (``Yprim`` of
  each element placed by its node order; ground conductors dropped), with every regulator at
  tap 0, and each regulator transformer's 2x2 ``Yprim`` at every tap;
* the source's Norton current ``i_src = Y0 @ V`` of the no-load circuit (loads and PV disabled);
* every load and PV generator as *branches*: one per phase, between two nodes (delta) or a node
  and ground (wye), with its OpenDSS model (constant PQ / Z / |I|, generator PQ), voltage base,
  ``vlowpu``/``vminpu``/``vmaxpu`` switch points and per-phase power (fixed, driven by the
  residential-load or PV input, times a daily load-shape multiplier per minute);
* every RegControl: nodes, Vreg, band, PT ratio, CT primary, R/X, delays, tap limits.

Nothing OpenDSS-specific happens after this. Node order = ``feeder.node_names``; regulator order
= ``feeder.regulator_elements``; residential loads / PV = ``feeder.tables`` order. Features the
torch feeder does not model (other PC elements, load models other than 1/2/5, reversible or
inverse-time regulators, remote regulated buses, ...) raise ``NotImplementedError`` naming them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from dss import DSS as _DSS_PRIME

from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.grid.build import circuit_commands
from gridhvac_env.grid.feeder import Feeder, FeederTables

GROUND = -1
# Branch kinds (how a branch's current depends on its voltage; see torchfeeder.loads).
LOAD_PQ, LOAD_Z, LOAD_I, GEN_PQ = 0, 1, 2, 3
_LOAD_MODEL_KIND = {1: LOAD_PQ, 2: LOAD_Z, 5: LOAD_I}
_UNSUPPORTED = ("PVSystem", "Storage", "Isource", "WindGen", "IndMach012", "UPFC", "VCCS", "Generic5",
                "GICsource", "VSConverter", "Equivalent",                       # PC elements
                "CapControl", "InvControl", "ExpControl", "StorageController", "GenDispatcher",
                "UPFCControl", "VVControl", "SwtControl")                       # controls other than RegControl
MINUTES_PER_DAY = 1440


@dataclass(frozen=True)
class Branches:
    """Loads and PV generators, one row per phase branch (nb rows)."""

    node_a: np.ndarray          # (nb,) int, node the branch current leaves
    node_b: np.ndarray          # (nb,) int, node it returns to (GROUND for wye)
    kind: np.ndarray            # (nb,) int, LOAD_PQ / LOAD_Z / LOAD_I / GEN_PQ
    vbase_v: np.ndarray         # (nb,) voltage base of the branch (L-N wye, L-L delta; OpenDSS's)
    vlow_pu: np.ndarray         # (nb,) below: constant Z (loads)
    vmin_pu: np.ndarray         # (nb,) below: interpolated (loads) / constant Z (generators)
    vmax_pu: np.ndarray         # (nb,) above: constant Z (constant |I| for model 5)
    vcmp_scale: np.ndarray      # (nb,) |V| * scale is compared with vbase (1/sqrt3 for 3-ph delta gens)
    z_scale: np.ndarray         # (nb,) impedance-branch scale (1/3 for delta generators)
    res_index: np.ndarray       # (nb,) int, residential load driving it, -1 if none
    pv_index: np.ndarray        # (nb,) int, PV system driving it, -1 if none
    share: np.ndarray           # (nb,) 1 / n_phases of its element
    p_fixed_w: np.ndarray       # (nb,) per-phase W of a fixed (non-residential) load, 0 otherwise
    q_fixed_var: np.ndarray     # (nb,) per-phase var of a fixed load
    shape_index: np.ndarray     # (nb,) int, daily shape of a fixed load, -1: multiplier 1
    element: tuple[str, ...]    # (nb,) OpenDSS element name


@dataclass(frozen=True)
class Regulators:
    """Single-phase regulator transformers with their RegControl (R rows)."""

    names: tuple[str, ...]      # (R,) RegControl names (feeder.regulator_elements order)
    node_in: np.ndarray         # (R,) int, winding-1 node
    node_out: np.ndarray        # (R,) int, winding-2 (controlled) node
    yprim_by_tap: np.ndarray    # (R, n_taps, 2, 2) complex, [in, out] admittance at each tap
    tap_min: np.ndarray         # (R,) int
    tap_max: np.ndarray         # (R,) int
    tap_increment_pu: np.ndarray  # (R,) per-unit ratio change per tap: (MaxTap - MinTap) / NumTaps
    ratio_min: np.ndarray       # (R,) MinTap of the regulated winding (per-unit ratio)
    ratio_max: np.ndarray       # (R,) MaxTap
    ratio_mid: np.ndarray       # (R,) (MaxTap + MinTap) / 2: the ratio of tap 0
    vreg_v: np.ndarray          # (R,) on the PT secondary (120 V base)
    band_v: np.ndarray          # (R,)
    pt_ratio: np.ndarray        # (R,)
    ct_primary_a: np.ndarray    # (R,)
    r_v: np.ndarray             # (R,) line-drop compensator R (volts at CT rated current)
    x_v: np.ndarray             # (R,)
    delay_s: np.ndarray         # (R,) time delay of the first tap change
    tap_delay_s: np.ndarray     # (R,) delay between consecutive taps
    max_tap_change: np.ndarray  # (R,) int, taps per change in STATIC mode
    winding_vbase_v: np.ndarray  # (R,) base voltage of the controlled winding


@dataclass(frozen=True)
class Network:
    """A feeder's linear network and injections, as arrays (see the module docstring)."""

    name: str
    modified: bool
    node_names: tuple[str, ...]  # (n,)
    node_vbase_v: np.ndarray     # (n,) L-N voltage base of each node's bus (p.u. base)
    y0: np.ndarray               # (n, n) complex, nodal admittance, all regulators at tap 0
    i_src: np.ndarray            # (n,) complex, Norton current of the voltage source(s)
    source_nodes: np.ndarray     # (n_src,) int, nodes of the voltage source terminal
    y_source: np.ndarray         # (n_src, n_src) complex, the source's own admittance
    branches: Branches
    regulators: Regulators
    shape_p: np.ndarray          # (n_shapes, 1440) P multiplier of each daily shape per minute
    shape_q: np.ndarray          # (n_shapes, 1440) Q multiplier
    load_node_weights: np.ndarray  # (n_res, n) residential load voltage = mean p.u. of its nodes
    n_res: int
    n_pv: int
    res_tan_phi: np.ndarray      # (n_res,) kvar per kW of each residential load (from its PF)
    pv_tan_phi: np.ndarray       # (n_pv,) kvar per kW of each PV generator (0 at unity PF)
    # The Feeder's public facts, so that a torch feeder needs no OpenDSS context of its own:
    tables: FeederTables
    regulator_names: tuple[str, ...]   # (R,) "<bank>.<phase>", regulators order
    capacitor_names: tuple[str, ...]
    customer_node_mask: np.ndarray     # (n,) bool
    source_held_buses: tuple[str, ...]


def _tan_phi(pf: float) -> float:
    """kvar per kW for power factor `pf` (OpenDSS: sqrt(1/pf^2 - 1), negative pf = leading)."""
    t = math.sqrt(1.0 / (pf * pf) - 1.0)
    return -t if pf < 0.0 else t


class _Reader:
    """Own OpenDSS context with the feeder's circuit, and helpers that read the active element."""

    def __init__(self, feeder: Feeder):
        self.ctx = _DSS_PRIME.NewContext()
        self.ctx.AllowForms = False
        self.ctx.Text.Commands(circuit_commands(feeder.name, modified=feeder.modified))
        self.c = self.ctx.ActiveCircuit
        names = tuple(n.lower() for n in self.c.AllNodeNames)
        if names != tuple(feeder.node_names):
            raise RuntimeError("the OpenDSS node order differs from the Feeder's")
        self.node_index = {n: i for i, n in enumerate(names)}

    def command(self, text: str) -> None:
        self.ctx.Text.Command = text

    def solve_fixed(self) -> None:
        """Snapshot, controls off (refreshes every Yprim)."""
        self.command("set mode=snapshot controlmode=off")
        self.c.Solution.Solve()
        if not self.c.Solution.Converged:
            raise RuntimeError("build-time OpenDSS solve did not converge")

    def conductors(self, element: str) -> np.ndarray:
        """Global node index of each conductor of `element` (terminal-major), GROUND for node 0."""
        self.c.SetActiveElement(element)
        e = self.c.ActiveCktElement
        order = np.asarray(e.NodeOrder, dtype=int)
        nc = int(e.NumConductors)
        out = np.empty(len(order), dtype=int)
        for k, node in enumerate(order):
            bus = e.BusNames[k // nc].split(".")[0].lower()
            out[k] = GROUND if node == 0 else self.node_index[f"{bus}.{node}"]
        return out

    def yprim(self, element: str) -> np.ndarray:
        self.c.SetActiveElement(element)
        y = np.asarray(self.c.ActiveCktElement.Yprim, dtype=float).view(complex)
        n = int(round(math.sqrt(y.size)))
        return y.reshape(n, n)

    def prop(self, element: str, name: str) -> str:
        self.c.SetActiveElement(element)
        return self.c.ActiveCktElement.Properties(name).Val


def _stamp(y: np.ndarray, yprim: np.ndarray, nodes: np.ndarray) -> None:
    keep = nodes != GROUND
    idx = nodes[keep]
    y[np.ix_(idx, idx)] += yprim[np.ix_(keep, keep)]


def _all_names(reader: _Reader, cls: str) -> list[str]:
    if cls.lower() not in {k.lower() for k in reader.ctx.Classes}:
        return []
    reader.c.SetActiveClass(cls)
    return [n.lower() for n in reader.c.ActiveClass.AllNames] if reader.c.ActiveClass.Count else []


def _regulators(r: _Reader, elements: tuple[str, ...]) -> tuple[Regulators, set[str]]:
    c = r.c
    rows: dict[str, list] = {k: [] for k in ("node_in", "node_out", "tap_min", "tap_max", "inc", "vreg",
                                             "band", "pt", "ct", "r", "x", "delay", "tapdelay", "maxtap", "vbase",
                                             "rmin", "rmax", "rmid")}
    transformers = []
    for name in elements:
        c.RegControls.Name = name
        rc = c.RegControls
        unsupported = {"reversible": rc.IsReversible, "inversetime": rc.IsInverseTime,
                       "regulated bus": bool(rc.MonitoredBus), "vlimit": rc.VoltageLimit > 0.0,
                       "tapwinding != winding": rc.TapWinding != rc.Winding,
                       "LDC_Z": float(r.prop(f"RegControl.{name}", "LDC_Z") or 0.0) > 0.0,
                       "PTphase != 1": r.prop(f"RegControl.{name}", "PTphase").strip().lower() not in ("1", ""),
                       "cogen": r.prop(f"RegControl.{name}", "Cogen").strip().lower() in ("yes", "true", "y", "t")}
        bad = [k for k, v in unsupported.items() if v]
        if bad:
            raise NotImplementedError(f"RegControl {name}: not modelled by the torch feeder: {bad}")
        xf = rc.Transformer.lower()
        transformers.append(xf)
        cond = r.conductors(f"Transformer.{xf}")
        c.Transformers.Name = xf
        if c.Transformers.NumWindings != 2 or c.ActiveCktElement.NumPhases != 1 or rc.Winding != 2:
            raise NotImplementedError(f"regulator {xf}: only single-phase 2-winding, winding 2 controlled")
        live = cond[cond != GROUND]
        if len(live) != 2:
            raise NotImplementedError(f"regulator {xf}: expected one node per winding, got {cond}")
        c.Transformers.Wdg = rc.TapWinding
        mn, mx, nt = c.Transformers.MinTap, c.Transformers.MaxTap, c.Transformers.NumTaps
        inc = (mx - mn) / nt
        mid = (mx + mn) / 2.0
        c.Transformers.Wdg = rc.Winding
        rows["node_in"].append(live[0])
        rows["node_out"].append(live[1])
        rows["tap_min"].append(int(round((mn - mid) / inc)))
        rows["tap_max"].append(int(round((mx - mid) / inc)))
        rows["inc"].append(inc)
        rows["rmin"].append(mn)
        rows["rmax"].append(mx)
        rows["rmid"].append(mid)
        if rc.Delay <= 0.0 or rc.TapDelay <= 0.0:
            raise NotImplementedError(f"RegControl {name}: delay and tapdelay must be > 0")
        rows["vreg"].append(rc.ForwardVreg)
        rows["band"].append(rc.ForwardBand)
        rows["pt"].append(rc.PTratio)
        rows["ct"].append(rc.CTPrimary)
        rows["r"].append(rc.ForwardR)
        rows["x"].append(rc.ForwardX)
        rows["delay"].append(rc.Delay)
        rows["tapdelay"].append(rc.TapDelay)
        rows["maxtap"].append(rc.MaxTapChange)
        rows["vbase"].append(c.Transformers.kV * 1000.0)    # single phase: the winding's own kV
    tmin, tmax = np.array(rows["tap_min"]), np.array(rows["tap_max"])
    if len(set(tmin)) > 1 or len(set(tmax)) > 1:
        raise NotImplementedError("regulators with different tap ranges")
    taps = range(int(tmin[0]), int(tmax[0]) + 1) if len(elements) else range(0)
    ytap = np.zeros((len(elements), len(taps), 2, 2), dtype=complex)
    for k, tap in enumerate(taps):
        for name in elements:
            c.RegControls.Name = name
            c.RegControls.TapNumber = tap
        r.solve_fixed()
        for i, xf in enumerate(transformers):
            cond = r.conductors(f"Transformer.{xf}")
            keep = cond != GROUND
            ytap[i, k] = r.yprim(f"Transformer.{xf}")[np.ix_(keep, keep)]
    for name in elements:          # back to neutral (the network is read at tap 0)
        c.RegControls.Name = name
        c.RegControls.TapNumber = 0
    regs = Regulators(
        names=tuple(elements), node_in=np.array(rows["node_in"], dtype=int),
        node_out=np.array(rows["node_out"], dtype=int), yprim_by_tap=ytap,
        tap_min=tmin.astype(int), tap_max=tmax.astype(int), tap_increment_pu=np.array(rows["inc"]),
        ratio_min=np.array(rows["rmin"]), ratio_max=np.array(rows["rmax"]), ratio_mid=np.array(rows["rmid"]),
        vreg_v=np.array(rows["vreg"]), band_v=np.array(rows["band"]), pt_ratio=np.array(rows["pt"]),
        ct_primary_a=np.array(rows["ct"]), r_v=np.array(rows["r"]), x_v=np.array(rows["x"]),
        delay_s=np.array(rows["delay"]), tap_delay_s=np.array(rows["tapdelay"]),
        max_tap_change=np.array(rows["maxtap"], dtype=int), winding_vbase_v=np.array(rows["vbase"]),
    )
    return regs, set(transformers)


def _shape_multipliers(r: _Reader, shape: str) -> tuple[np.ndarray, np.ndarray]:
    """(1440,) P and Q multipliers of daily shape `shape` at each minute, as OpenDSS's
    fixed-interval lookup gives them in daily mode: index round(hour / interval) (round half to
    even, Pascal's Round), wrapped to 1..npts, hour = the solution time of that minute."""
    ls = r.c.LoadShapes
    ls.Name = shape
    if ls.UseActual:
        raise NotImplementedError(f"loadshape {shape}: useactual=yes")
    interval = float(ls.HrInterval)
    if interval <= 0.0:
        raise NotImplementedError(f"loadshape {shape}: variable-interval shapes")
    npts = int(ls.Npts)
    pm = np.asarray(ls.Pmult, dtype=float)
    qm = np.asarray(ls.Qmult, dtype=float)
    if len(qm) != npts or npts == 1:   # no Qmult (the API returns [0.0]): Q follows P
        qm = pm
    minute = np.arange(MINUTES_PER_DAY)
    hour = minute // 60 + (minute % 60) * 60 / 3600.0          # intHour + t / 3600
    i = np.rint(hour / interval).astype(int)
    i = np.where(i > npts, i % npts, i)
    i = np.where(i == 0, npts, i) - 1
    return pm[i], qm[i]


def _branch_rows(cond: np.ndarray, n_phases: int, delta: bool, element: str) -> list[tuple[int, int]]:
    nc = len(cond)
    if delta:
        return [(int(cond[i]), int(cond[(i + 1) % nc])) for i in range(n_phases)]
    if cond[nc - 1] != GROUND:
        raise NotImplementedError(f"{element}: wye neutral not grounded")
    return [(int(cond[i]), GROUND) for i in range(n_phases)]


def extract_network(feeder: Feeder | str = "ieee34") -> Network:
    """Read the network of `feeder` (a `Feeder`, or a feeder name) from its own OpenDSS context."""
    if isinstance(feeder, str):
        feeder = Feeder(feeder)
    r = _Reader(feeder)
    c = r.c
    for cls in _UNSUPPORTED:
        if _all_names(r, cls):
            raise NotImplementedError(f"{cls} elements are not modelled by the torch feeder")
    regs, reg_xf = _regulators(r, tuple(feeder.regulator_elements))
    r.solve_fixed()
    n = len(feeder.node_names)
    node_vbase = np.empty(n)
    for name, i in r.node_index.items():
        c.SetActiveBus(name.split(".")[0])
        node_vbase[i] = c.ActiveBus.kVBase * 1000.0

    y0 = np.zeros((n, n), dtype=complex)
    c.PDElements.First
    pd_names = []
    while True:
        pd_names.append(c.PDElements.Name)
        if not c.PDElements.Next:
            break
    for el in pd_names:
        cls, nm = el.split(".", 1)
        if cls.lower() == "transformer" and nm.lower() in reg_xf:
            continue                     # regulators are added at their tap below
        _stamp(y0, r.yprim(el), r.conductors(el))
    for i in range(len(regs.names)):
        k0 = -int(regs.tap_min[i])
        _stamp(y0, regs.yprim_by_tap[i, k0], np.array([regs.node_in[i], regs.node_out[i]]))
    src_nodes, y_src = [], None
    for vs in _all_names(r, "Vsource"):
        cond = r.conductors(f"Vsource.{vs}")
        yp = r.yprim(f"Vsource.{vs}")
        _stamp(y0, yp, cond)
        if y_src is not None:
            raise NotImplementedError("more than one voltage source")
        keep = cond != GROUND
        src_nodes, y_src = cond[keep], yp[np.ix_(keep, keep)]

    tables = feeder.tables
    res_names = [x.lower() for x in tables.load_names] if feeder.modified else []
    pv_names = [x.lower() for x in tables.pv_names] if feeder.modified else []
    rows: list[dict] = []
    shapes: list[str] = []
    res_tan = np.zeros(len(res_names))
    for load in _all_names(r, "Load"):
        c.Loads.Name = load
        L = c.Loads
        if L.Model not in _LOAD_MODEL_KIND:
            raise NotImplementedError(f"load {load}: model {L.Model} (only 1, 2, 5)")
        el = f"Load.{load}"
        cond = r.conductors(el)
        nph, delta = int(L.Phases), bool(L.IsDelta)
        vbase = L.kV * 1000.0 if (delta or nph == 1) else L.kV * 1000.0 / math.sqrt(3.0)
        base = dict(kind=_LOAD_MODEL_KIND[L.Model], vbase=vbase, vlow=float(r.prop(el, "vlowpu")),
                    vmin=L.Vminpu, vmax=L.Vmaxpu, vcmp=1.0, zs=1.0, share=1.0 / nph, el=el)
        if load in res_names:
            i = res_names.index(load)
            res_tan[i] = _tan_phi(L.PF)
            base.update(res=i, pv=-1, p=0.0, q=0.0, shape=-1)
        else:
            daily = L.daily.lower()
            if daily and daily not in shapes:
                shapes.append(daily)
            base.update(res=-1, pv=-1, p=L.kW * 1000.0 / nph, q=L.kvar * 1000.0 / nph,
                        shape=shapes.index(daily) if daily else -1)
        rows += [dict(base, a=a, b=b) for a, b in _branch_rows(cond, nph, delta, el)]
    pv_tan = np.zeros(len(pv_names))
    for gen in _all_names(r, "Generator"):
        if gen not in pv_names:
            raise NotImplementedError(f"generator {gen} is not a PV system of the tables")
        c.Generators.Name = gen
        G = c.Generators
        if G.Model != 1 or G.daily:
            raise NotImplementedError(f"generator {gen}: only model 1 without a daily shape")
        el = f"Generator.{gen}"
        cond = r.conductors(el)
        nph, delta = int(G.Phases), bool(G.IsDelta)
        j = pv_names.index(gen)
        pv_tan[j] = _tan_phi(G.PF)
        vbase = G.kV * 1000.0 / math.sqrt(3.0) if nph in (2, 3) else G.kV * 1000.0
        base = dict(kind=GEN_PQ, vbase=vbase, vlow=0.0, vmin=G.Vminpu, vmax=G.Vmaxpu,
                    vcmp=1.0 / math.sqrt(3.0) if (delta and nph in (2, 3)) else 1.0,
                    zs=1.0 / 3.0 if delta else 1.0, share=1.0 / nph, el=el, res=-1, pv=j,
                    p=0.0, q=0.0, shape=-1)
        rows += [dict(base, a=a, b=b) for a, b in _branch_rows(cond, nph, delta, el)]

    col = lambda k, dt=float: np.array([row[k] for row in rows], dtype=dt)  # noqa: E731
    branches = Branches(
        node_a=col("a", int), node_b=col("b", int), kind=col("kind", int), vbase_v=col("vbase"),
        vlow_pu=col("vlow"), vmin_pu=col("vmin"), vmax_pu=col("vmax"), vcmp_scale=col("vcmp"),
        z_scale=col("zs"), res_index=col("res", int), pv_index=col("pv", int), share=col("share"),
        p_fixed_w=col("p"), q_fixed_var=col("q"), shape_index=col("shape", int),
        element=tuple(row["el"] for row in rows),
    )
    mult = [_shape_multipliers(r, s) for s in shapes]
    shape_p = np.array([m[0] for m in mult]).reshape(len(shapes), MINUTES_PER_DAY)
    shape_q = np.array([m[1] for m in mult]).reshape(len(shapes), MINUTES_PER_DAY)

    # The source's Norton current: the no-load circuit (loads, PV off) solved by OpenDSS.
    r.command("batchedit load..* enabled=false")
    if pv_names:
        r.command("batchedit generator..* enabled=false")
    r.solve_fixed()
    if tuple(n.lower() for n in c.AllNodeNames) != tuple(feeder.node_names):
        raise RuntimeError("disabling the loads changed the node set")
    v_nl = np.asarray(c.AllBusVolts, dtype=float).view(complex)
    i_src = y0 @ v_nl

    weights = np.zeros((len(res_names), n))
    for i, load in enumerate(res_names):
        c.SetActiveElement(f"Load.{load}")
        bus, *nodes = c.ActiveCktElement.BusNames[0].lower().split(".")
        nodes = [x for x in nodes if x != "0"] or ["1", "2", "3"]
        for nd in nodes:
            weights[i, r.node_index[f"{bus}.{nd}"]] = 1.0 / len(nodes)
    assert STEPS_PER_DAY == MINUTES_PER_DAY
    return Network(
        name=feeder.name, modified=feeder.modified, node_names=tuple(feeder.node_names),
        node_vbase_v=node_vbase, y0=y0, i_src=i_src, source_nodes=np.asarray(src_nodes, dtype=int),
        y_source=y_src if y_src is not None else np.zeros((0, 0), complex), branches=branches,
        regulators=regs, shape_p=shape_p, shape_q=shape_q, load_node_weights=weights,
        n_res=len(res_names), n_pv=len(pv_names), res_tan_phi=res_tan, pv_tan_phi=pv_tan,
        tables=feeder.tables, regulator_names=tuple(feeder.regulator_names),
        capacitor_names=tuple(feeder.capacitor_names), customer_node_mask=np.asarray(feeder.customer_node_mask),
        source_held_buses=tuple(feeder.source_held_buses),
    )
