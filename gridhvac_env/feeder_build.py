"""Feeder tables and the OpenDSS circuit builder (owned by the feeder area).

Reads the project's own description of a feeder (``feeders/<name>/*.csv`` + ``circuit.toml``) and
turns it into the list of OpenDSS commands that defines the circuit, either the unmodified IEEE
feeder or the paper's modified feeder (Table IV: residential loads driven per step, S844/S890 keep
half of their IEEE load as non-residential, 18 PV systems). Text commands are used only here, at
construction; the per-step path (:mod:`gridhvac_env.feeder`) never sends text.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from gridhvac_env.constants import RESIDENTIAL_POWER_FACTOR
from gridhvac_env.paths import feeder_dir

_OMEGA_60HZ = 2.0 * math.pi * 60.0
RESIDENTIAL_LOAD_PREFIX = ""          # residential OpenDSS loads carry the Table IV name
NONRESIDENTIAL_SUFFIX = "_nonres"     # the non-residential half of S844 / S890
DEFAULT_DAILY_SHAPE = "default"       # OpenDSS's built-in 24-hour load shape
RESIDENTIAL_VMAXPU = 1.2              # residential loads stay constant PQ up to 1.2 p.u. (OpenDSS
                                      # default 1.05 would turn them to constant Z above 1.05)


@dataclass(frozen=True)
class FeederTables:
    """The paper's residential loads and PV systems (Table IV), in the fixed CSV order."""

    load_names: tuple[str, ...]            # (14,) residential loads, CSV order (Table IV)
    load_bus: tuple[str, ...]              # (14,)
    n_models: np.ndarray                   # (14,) int, building-model instances (`paper` layout)
    scaling: np.ndarray                    # (14,) int, homes represented by each instance
    max_load_kw: np.ndarray                # (14,) the paper's peak residential load (kW)
    residential_fraction: np.ndarray       # (14,) share of the IEEE load replaced by homes
    pv_names: tuple[str, ...]              # (18,)
    pv_load_index: np.ndarray              # (18,) int index into load_names
    pv_kw_rated: np.ndarray                # (18,) kW rating of each PV system
    ieee_load: tuple[str, ...] = ()        # (14,) the IEEE load each residential load replaces


def _read_csv(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, comment="#", dtype=str, keep_default_na=False)


def load_feeder_tables(name: str = "ieee34") -> FeederTables:
    """Residential-load and PV tables of feeder `name` (ValueError on an unknown feeder)."""
    folder = feeder_dir(name)
    loads = _read_csv(folder / "residential_loads.csv")
    pv = _read_csv(folder / "pv_systems.csv")
    load_names = tuple(loads["load"])
    unknown = sorted(set(pv["load"]) - set(load_names))
    if unknown:
        raise ValueError(f"pv_systems.csv names loads not in residential_loads.csv: {unknown}")
    pv_load_index = np.array([load_names.index(x) for x in pv["load"]], dtype=np.int64)
    n_pv_on_load = np.bincount(pv_load_index, minlength=len(load_names))
    load_pv_kw = loads["pv_kw"].astype(float).to_numpy()
    ieee = tuple(loads["ieee_load"]) if "ieee_load" in loads else load_names
    return FeederTables(
        load_names=load_names,
        load_bus=tuple(loads["bus"]),
        n_models=loads["n_models"].astype(int).to_numpy(),
        scaling=loads["scaling"].astype(int).to_numpy(),
        max_load_kw=loads["max_load_kw"].astype(float).to_numpy(),
        residential_fraction=loads["residential_fraction"].astype(float).to_numpy(),
        pv_names=tuple(pv["pv"]),
        pv_load_index=pv_load_index,
        pv_kw_rated=load_pv_kw[pv_load_index] / n_pv_on_load[pv_load_index],
        ieee_load=ieee,
    )


@dataclass(frozen=True)
class FeederNetwork:
    """The IEEE description of a feeder, as read from its tables."""

    circuit: dict
    lines: pd.DataFrame
    configurations: pd.DataFrame
    loads: pd.DataFrame
    capacitors: pd.DataFrame
    regulators: pd.DataFrame


def read_network(name: str = "ieee34") -> FeederNetwork:
    """Read the tables of feeder `name` (lines, configurations, loads, capacitors, regulators)."""
    folder = feeder_dir(name)
    with (folder / "circuit.toml").open("rb") as fh:
        circuit = tomllib.load(fh)
    return FeederNetwork(
        circuit=circuit,
        lines=_read_csv(folder / "lines.csv"),
        configurations=_read_csv(folder / "line_configurations.csv"),
        loads=_read_csv(folder / "loads.csv"),
        capacitors=_read_csv(folder / "capacitors.csv"),
        regulators=_read_csv(folder / "regulators.csv"),
    )


def _matrix(rows: pd.DataFrame, column: str, scale: float = 1.0) -> str:
    """OpenDSS lower-triangle matrix syntax '[a | b c | ...]' from long-format rows."""
    n = int(rows["row"].astype(int).max())
    out = []
    for i in range(1, n + 1):
        vals = rows[rows["row"].astype(int) == i].sort_values("col", key=lambda s: s.astype(int))
        out.append(" ".join(f"{float(v) * scale:.10g}" for v in vals[column]))
    return "[" + " | ".join(out) + "]"


def _bus(bus: str, nodes: str) -> str:
    return f"{bus}.{nodes}"


def _load_command(name: str, row: pd.Series, kw: float, kvar: float | None, model: int,
                  vminpu: float, daily: str | None) -> str:
    phases = 3 if row["nodes"].count(".") == 2 else 1
    power = f"kW={kw:.10g} kvar={kvar:.10g}" if kvar is not None else f"kW={kw:.10g} pf={RESIDENTIAL_POWER_FACTOR}"
    cmd = (f"new load.{name} bus1={_bus(row['bus'], row['nodes'])} phases={phases} conn={row['conn']} "
           f"model={model} kv={row['kv']} {power} vminpu={vminpu}")
    return cmd + (f" daily={daily}" if daily else "")


def circuit_commands(name: str = "ieee34", *, modified: bool = True) -> list[str]:
    """OpenDSS commands defining feeder `name`: the IEEE feeder, or the paper's modified one."""
    net = read_network(name)
    c = net.circuit
    src, sub, xf = c["source"], c["substation"], c["xfm1"]
    vmin = c["solution"]["load_vminpu"]
    cmds = [
        "clear",
        "set DefaultBaseFrequency=60",
        f"new circuit.{name} bus1={src['bus']} basekv={src['base_kv']} pu={src['pu']} "
        f"angle={src['angle_deg']} mvasc3={src['mvasc3']}",
        f"new transformer.subxf phases=3 windings=2 xhl={sub['xhl_pct']} ppm=0 "
        f"buses=({sub['bus_high']} {sub['bus_low']}) conns=({sub['conn_high']} {sub['conn_low']}) "
        f"kvs=({sub['kv_high']} {sub['kv_low']}) kvas=({sub['kva']} {sub['kva']}) "
        f"%rs=({sub['r_pct']} {sub['r_pct']})",
    ]
    for config, rows in net.configurations.groupby("config", sort=False):
        n = int(rows["row"].astype(int).max())
        c_nf_scale = 1e3 / _OMEGA_60HZ  # uS/mile -> nF/mile
        cmds.append(f"new linecode.{config} nphases={n} basefreq=60 units=mi "
                    f"rmatrix={_matrix(rows, 'r_ohm_per_mile')} xmatrix={_matrix(rows, 'x_ohm_per_mile')} "
                    f"cmatrix={_matrix(rows, 'b_us_per_mile', c_nf_scale)}")
    # Mod 2: a segment whose to-bus B carries a distributed load at 'midB' is split in two halves.
    load_buses = set(net.loads["bus"].str.lower())
    for _, ln in net.lines.iterrows():
        phases = ln["nodes"].count(".") + 1
        mid = f"mid{ln['bus2']}".lower()
        length = float(ln["length_ft"])
        if mid in load_buses:
            halves = [(ln["bus1"], mid, "a"), (mid, ln["bus2"], "b")]
            for b1, b2, tag in halves:
                cmds.append(f"new line.{ln['line']}{tag} phases={phases} bus1={_bus(b1, ln['nodes'])} "
                            f"bus2={_bus(b2, ln['nodes'])} linecode={ln['config']} length={length / 2:.10g} units=ft")
        else:
            cmds.append(f"new line.{ln['line']} phases={phases} bus1={_bus(ln['bus1'], ln['nodes'])} "
                        f"bus2={_bus(ln['bus2'], ln['nodes'])} linecode={ln['config']} length={length:.10g} units=ft")
    cmds.append(f"new transformer.xfm1 phases=3 windings=2 xhl={xf['xhl_pct']} "
                f"buses=({xf['bus_high']} {xf['bus_low']}) conns=({xf['conn_high']} {xf['conn_low']}) "
                f"kvs=({xf['kv_high']} {xf['kv_low']}) kvas=({xf['kva']} {xf['kva']}) %rs=({xf['r_pct']} {xf['r_pct']})")
    for _, cp in net.capacitors.iterrows():
        cmds.append(f"new capacitor.{cp['capacitor']} bus1={_bus(cp['bus'], cp['nodes'])} phases=3 "
                    f"kvar={cp['kvar']} kv={cp['kv']}")
    for _, rg in net.regulators.iterrows():
        node = rg["node"]
        cmds.append(f"new transformer.{rg['regulator']} phases=1 windings=2 bank={rg['bank']} "
                    f"buses=({rg['bus1']}.{node} {rg['bus2']}.{node}) conns=(wye wye) kvs=({rg['kv']} {rg['kv']}) "
                    f"kvas=({rg['kva']} {rg['kva']}) xhl={rg['xhl_pct']} %rs=({rg['r_pct']} {rg['r_pct']}) ppm=0")
        cmds.append(f"new regcontrol.c{rg['regulator']} transformer={rg['regulator']} winding=2 "
                    f"vreg={rg['vreg_v']} band={rg['band_v']} ptratio={rg['pt_ratio']} ctprim={rg['ct_primary_a']} "
                    f"R={rg['r_v']} X={rg['x_v']} delay={rg['delay_s']} tapdelay={rg['tap_delay_s']}")
    cmds += _load_commands(name, net, modified, vmin)
    bases = ", ".join(str(v) for v in c["solution"]["voltage_bases_kv"])
    cmds += [f"set voltagebases=[{bases}]", "calcvoltagebases"]
    return cmds


def _load_commands(name: str, net: FeederNetwork, modified: bool, vmin: float) -> list[str]:
    ieee = net.loads.set_index("load")
    if not modified:
        return [_load_command(n, r, float(r["kw"]), float(r["kvar"]), int(r["model"]), vmin, DEFAULT_DAILY_SHAPE)
                for n, r in ieee.iterrows()]
    tables = load_feeder_tables(name)
    replaced = dict(zip(tables.ieee_load, range(len(tables.load_names))))
    missing = sorted(set(replaced) - set(ieee.index))
    if missing:
        raise ValueError(f"residential_loads.csv replaces IEEE loads that loads.csv lacks: {missing}")
    cmds = []
    for n, r in ieee.iterrows():
        if n not in replaced:  # non-residential: unchanged, default daily shape
            cmds.append(_load_command(n, r, float(r["kw"]), float(r["kvar"]), int(r["model"]), vmin,
                                      DEFAULT_DAILY_SHAPE))
            continue
        i = replaced[n]
        keep = 1.0 - float(tables.residential_fraction[i])
        if keep > 0.0:
            cmds.append(_load_command(f"{n}{NONRESIDENTIAL_SUFFIX}", r, float(r["kw"]) * keep,
                                      float(r["kvar"]) * keep, int(r["model"]), vmin, DEFAULT_DAILY_SHAPE))
        # residential: constant PQ at pf 0.9, kW set every step, no load shape
        cmds.append(_load_command(f"{RESIDENTIAL_LOAD_PREFIX}{tables.load_names[i]}", r, 0.0, None, 1, vmin, None)
                    + f" vmaxpu={RESIDENTIAL_VMAXPU}")
    for j, pv in enumerate(tables.pv_names):
        r = ieee.loc[tables.ieee_load[tables.pv_load_index[j]]]
        phases = 3 if r["nodes"].count(".") == 2 else 1
        cmds.append(f"new generator.{pv} bus1={_bus(r['bus'], r['nodes'])} phases={phases} conn={r['conn']} "
                    f"kv={r['kv']} kW=0 pf=1 model=1 vminpu={vmin} vmaxpu=1.2")
    return cmds
