"""Feeder tables and the generic OpenDSS circuit builder (owned by the feeder area).

Reads the project's own description of a feeder (``feeders/<name>/*.csv`` + ``circuit.toml``),
checks every table at load time (required columns, parsable and finite numbers in range: one
`FeederTableError` naming the file, the column and the row), and turns the tables into the list
of OpenDSS commands that defines the circuit: either the unmodified feeder, or the modified one
(residential loads driven per step, each keeping ``1 - residential_fraction`` of its load as
non-residential, PV systems as generators, or as PVSystems under an InvControl when an
``inverter_control`` other than ``"none"`` is asked: :mod:`gridhvac_env.grid.inverters`). Anything
particular to one feeder comes from its `FeederSpec` (``spec.prepare_network``), never from
here. Text commands are used only here, at construction; the per-step path (:mod:`gridhvac_env.grid.feeder`) never sends text.

:func:`build_circuit` is the factory of a feeder's built network (:class:`FeederCircuit`: spec,
tables, network tables, OpenDSS commands), what a :class:`~gridhvac_env.grid.feeder.Feeder` receives.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from gridhvac_env.constants import RESIDENTIAL_POWER_FACTOR
from gridhvac_env.grid.inverters import check_inverter_control, invcontrol_commands, pvsystem_command
from gridhvac_env.types import FeederSpec

_OMEGA_60HZ = 2.0 * math.pi * 60.0
RESIDENTIAL_LOAD_PREFIX = ""          # residential OpenDSS loads carry the table's name
NONRESIDENTIAL_SUFFIX = "_nonres"     # the non-residential part of a partly replaced load
OPEN_SWITCH_SUFFIX = "_open"          # an open switch ends at bus "<bus2>_open" (no customer)
DEFAULT_DAILY_SHAPE = "default"       # OpenDSS's built-in 24-hour load shape
RESIDENTIAL_VMAXPU = 1.2              # residential loads stay constant PQ up to 1.2 p.u. (OpenDSS
                                      # default 1.05 would turn them to constant Z above 1.05)


class FeederTableError(ValueError):
    """A feeder table is missing, lacks a column, or holds a bad value (names file, column, row)."""


# --- table schemas ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Col:
    """One column: kind ("str", "nodes" = phase nodes like '1.2.3', "int", "float"), optional
    bounds, allowed values."""

    kind: str = "str"
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False                 # lo itself not allowed
    choices: tuple[str, ...] = ()
    optional: bool = False


def _num(lo=None, hi=None, *, lo_open=False, optional=False) -> Col:
    return Col("float", lo, hi, lo_open, optional=optional)


def _int(lo=None, hi=None, *, optional=False) -> Col:
    return Col("int", lo, hi, optional=optional)


_S = Col()
_NODES = Col("nodes")
_POS = _num(0.0, lo_open=True)
_NONNEG = _num(0.0)
_CONN = Col(choices=("wye", "delta"))

SCHEMAS: dict[str, dict[str, Col]] = {
    "residential_loads.csv": {
        "load": _S, "bus": _S, "n_models": _int(1), "scaling": _int(1), "max_load_kw": _POS,
        "pv_kw": _NONNEG, "residential_fraction": _num(0.0, 1.0), "ieee_load": Col(optional=True)},
    "pv_systems.csv": {"pv": _S, "load": _S, "bus": _S},
    "lines.csv": {"line": _S, "bus1": _S, "bus2": _S, "nodes": _NODES, "config": _S, "length_ft": _POS},
    "line_configurations.csv": {
        "config": _S, "row": _int(1, 3), "col": _int(1, 3), "r_ohm_per_mile": _NONNEG,
        "x_ohm_per_mile": _num(), "b_us_per_mile": _num()},
    "loads.csv": {"load": _S, "bus": _S, "nodes": _NODES, "conn": _CONN, "model": _int(1, 8), "kv": _POS,
                  "kw": _NONNEG, "kvar": _num()},
    "capacitors.csv": {"capacitor": _S, "bus": _S, "nodes": _NODES, "kvar": _NONNEG, "kv": _POS},
    "regulators.csv": {
        "regulator": _S, "regcontrol": _S, "bank": _S, "bus1": _S, "bus2": _S, "node": _NODES, "kv": _POS,
        "kva": _POS, "xhl_pct": _POS, "r_pct": _NONNEG, "vreg_v": _POS, "band_v": _POS, "pt_ratio": _POS,
        "ct_primary_a": _POS, "r_v": _num(), "x_v": _num(), "delay_s": _NONNEG, "tap_delay_s": _NONNEG,
        "published_tap": _int(-16, 16), "reference_free_tap": _int(-16, 16, optional=True)},
    "transformers.csv": {
        "transformer": _S, "phases": _int(1, 3), "bus_high": _S, "bus_low": _S, "conn_high": _CONN,
        "conn_low": _CONN, "kv_high": _POS, "kv_low": _POS, "kva": _POS, "xhl_pct": _POS, "r_pct": _NONNEG},
    "switches.csv": {"switch": _S, "bus1": _S, "bus2": _S, "nodes": _NODES,
                     "state": Col(choices=("closed", "open")), "r_ohm": _NONNEG, "x_ohm": _NONNEG},
    "reference_voltages": {"node": _S, "phase": Col(choices=("A", "B", "C")), "vmag_pu": _NONNEG,
                           "vang_deg": _num()},
}
"""Required (and optional) columns of every feeder table; `read_table` enforces them."""
OPTIONAL_TABLES = ("transformers.csv", "switches.csv")


def _data_line_numbers(path: Path) -> list[int]:
    """1-based line numbers of the data rows (after the header; comments and blanks skipped)."""
    lines = [i for i, text in enumerate(path.read_text().splitlines(), start=1)
             if text.strip() and not text.lstrip().startswith("#")]
    return lines[1:]


def _parse(value: str, col: Col) -> float | None:
    """The number in `value` (None if it is not one of `col.kind`)."""
    try:
        x = float(value)
    except ValueError:
        return None
    if col.kind == "int" and not (math.isfinite(x) and x == int(x)):
        return None
    return x


def read_table(folder: Path, file: str, *, schema: str | None = None) -> pd.DataFrame:
    """Table `file` of a feeder folder, as strings, checked against ``SCHEMAS[schema or file]``.

    Raises `FeederTableError` naming the file and what is wrong: a missing required column, an
    empty cell, a value that is not a (finite) number of the column's kind, one out of range.
    A missing optional table (``OPTIONAL_TABLES``) gives an empty frame with the schema columns.
    """
    path = Path(folder) / file
    cols = SCHEMAS[schema or file]
    if not path.is_file():
        if file in OPTIONAL_TABLES:
            return pd.DataFrame({c: pd.Series(dtype=str) for c, spec in cols.items() if not spec.optional})
        raise FeederTableError(f"{path}: feeder table not found")
    try:
        df = pd.read_csv(path, comment="#", dtype=str, keep_default_na=False).fillna("")
    except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as exc:
        raise FeederTableError(f"{path}: not a readable CSV table ({exc})") from exc
    df.columns = [c.strip() for c in df.columns]
    missing = [c for c, spec in cols.items() if not spec.optional and c not in df.columns]
    if missing:
        raise FeederTableError(f"{path}: missing required column(s) {missing} (columns: {list(df.columns)})")
    lines = _data_line_numbers(path)
    key = df.columns[0]
    for c, spec in cols.items():
        if c not in df.columns:
            continue
        for i, raw in enumerate(df[c]):
            problem = _cell_problem(raw.strip(), spec)
            if problem:
                line = f", line {lines[i]}" if i < len(lines) else ""
                raise FeederTableError(f"{path}: column {c!r}, row {i + 1} ({key} {df[key].iloc[i]!r}{line}): "
                                       f"{problem}")
    return df.apply(lambda s: s.str.strip())


def _cell_problem(raw: str, col: Col) -> str | None:
    if raw == "":
        return "empty"
    if col.kind == "str":
        return f"{raw!r} is not one of {list(col.choices)}" if col.choices and raw not in col.choices else None
    if col.kind == "nodes":
        parts = raw.split(".")
        ok = all(p in ("1", "2", "3") for p in parts) and len(set(parts)) == len(parts)
        return None if ok else f"{raw!r} is not a list of phase nodes like '1.2.3'"
    x = _parse(raw, col)
    if x is None or not math.isfinite(x):
        return f"{raw!r} is not a finite {'integer' if col.kind == 'int' else 'number'}"
    if col.lo is not None and (x < col.lo or (col.lo_open and x == col.lo)):
        return f"{raw} must be {'>' if col.lo_open else '>='} {col.lo:g}"
    if col.hi is not None and x > col.hi:
        return f"{raw} must be <= {col.hi:g}"
    return None


def _folder(feeder: str | FeederSpec) -> Path:
    return feeder.folder if isinstance(feeder, FeederSpec) else as_spec(feeder).folder


def as_spec(feeder: str | FeederSpec) -> FeederSpec:
    """`feeder` itself if a FeederSpec, else the shipped feeder of that name."""
    if isinstance(feeder, FeederSpec):
        return feeder
    from gridhvac_env.feeders import feeder_spec   # the registry imports the feeder packages

    return feeder_spec(feeder)


# --- residential loads and PV --------------------------------------------------------------------

@dataclass(frozen=True)
class FeederTables:
    """The residential loads and PV systems of the modified feeder, in the fixed CSV order."""

    load_names: tuple[str, ...]            # (n_loads,) residential loads, CSV order
    load_bus: tuple[str, ...]              # (n_loads,)
    n_models: np.ndarray                   # (n_loads,) int, building-model instances (`paper` layout)
    scaling: np.ndarray                    # (n_loads,) int, homes represented by each instance
    max_load_kw: np.ndarray                # (n_loads,) design peak residential load (kW; Table IV)
    residential_fraction: np.ndarray       # (n_loads,) share of the IEEE load replaced by homes
    pv_names: tuple[str, ...]              # (n_pv,)
    pv_load_index: np.ndarray              # (n_pv,) int index into load_names
    pv_kw_rated: np.ndarray                # (n_pv,) kW rating of each PV system
    ieee_load: tuple[str, ...] = ()        # (n_loads,) the IEEE load each residential load replaces


def _unique(df: pd.DataFrame, column: str, path: Path) -> None:
    dup = sorted(df[column][df[column].duplicated()].unique())
    if dup:
        raise FeederTableError(f"{path}: column {column!r} repeats {dup}")


def load_feeder_tables(feeder: str | FeederSpec = "ieee34") -> FeederTables:
    """Residential-load and PV tables of `feeder` (a name or a FeederSpec), checked."""
    folder = _folder(feeder)
    loads = read_table(folder, "residential_loads.csv")
    pv = read_table(folder, "pv_systems.csv")
    _unique(loads, "load", folder / "residential_loads.csv")
    _unique(pv, "pv", folder / "pv_systems.csv")
    load_names = tuple(loads["load"])
    unknown = sorted(set(pv["load"]) - set(load_names))
    if unknown:
        raise FeederTableError(f"{folder / 'pv_systems.csv'}: names loads not in residential_loads.csv: {unknown}")
    pv_load_index = np.array([load_names.index(x) for x in pv["load"]], dtype=np.int64)
    n_pv_on_load = np.bincount(pv_load_index, minlength=len(load_names))
    load_pv_kw = loads["pv_kw"].astype(float).to_numpy()
    ieee = tuple(loads["ieee_load"]) if "ieee_load" in loads else load_names
    return FeederTables(
        load_names=load_names,
        load_bus=tuple(loads["bus"]),
        n_models=loads["n_models"].astype(float).astype(int).to_numpy(),
        scaling=loads["scaling"].astype(float).astype(int).to_numpy(),
        max_load_kw=loads["max_load_kw"].astype(float).to_numpy(),
        residential_fraction=loads["residential_fraction"].astype(float).to_numpy(),
        pv_names=tuple(pv["pv"]),
        pv_load_index=pv_load_index,
        pv_kw_rated=load_pv_kw[pv_load_index] / n_pv_on_load[pv_load_index],
        ieee_load=ieee,
    )


# --- the network ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class FeederNetwork:
    """The description of a feeder's network, as read from its tables (strings)."""

    circuit: dict
    lines: pd.DataFrame
    configurations: pd.DataFrame
    loads: pd.DataFrame
    capacitors: pd.DataFrame
    regulators: pd.DataFrame
    transformers: pd.DataFrame             # in-line transformers (may be empty)
    switches: pd.DataFrame                 # switches (may be empty)


def _toml_number(circuit: dict, section: str, key: str, path: Path, *, lo: float | None = None,
                 lo_open: bool = False, default: float | None = None) -> None:
    sec = circuit.get(section)
    if key not in (sec or {}):
        if default is not None:
            return
        raise FeederTableError(f"{path}: [{section}] lacks {key!r}")
    x = sec[key]
    ok = isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
    if ok and lo is not None:
        ok = x > lo if lo_open else x >= lo
    if not ok:
        bound = "" if lo is None else f" {'>' if lo_open else '>='} {lo:g}"
        raise FeederTableError(f"{path}: [{section}] {key} must be a finite number{bound}, got {x!r}")


def _check_circuit(circuit: dict, path: Path) -> None:
    """Required sections and keys of circuit.toml, with finite numbers in range."""
    for section in ("source", "solution"):
        if not isinstance(circuit.get(section), dict):
            raise FeederTableError(f"{path}: missing section [{section}]")
    if not isinstance(circuit["source"].get("bus"), str):
        raise FeederTableError(f"{path}: [source] lacks the bus name 'bus'")
    for key in ("base_kv", "pu"):
        _toml_number(circuit, "source", key, path, lo=0.0, lo_open=True)
    _toml_number(circuit, "source", "angle_deg", path, default=0.0)
    if "mvasc3" in circuit["source"]:
        _toml_number(circuit, "source", "mvasc3", path, lo=0.0, lo_open=True)
    else:
        for key in ("r1_ohm", "x1_ohm", "r0_ohm", "x0_ohm"):
            _toml_number(circuit, "source", key, path, lo=0.0)
    if "substation" in circuit:
        for key in ("bus_high", "bus_low", "conn_high", "conn_low"):
            if not isinstance(circuit["substation"].get(key), str):
                raise FeederTableError(f"{path}: [substation] lacks {key!r}")
        for key in ("kva", "kv_high", "kv_low", "xhl_pct"):
            _toml_number(circuit, "substation", key, path, lo=0.0, lo_open=True)
        _toml_number(circuit, "substation", "r_pct", path, lo=0.0)
    bases = circuit["solution"].get("voltage_bases_kv")
    if not (isinstance(bases, list) and bases and all(isinstance(b, int | float) and math.isfinite(b) and b > 0
                                                      for b in bases)):
        raise FeederTableError(f"{path}: [solution] voltage_bases_kv must be a list of numbers > 0, got {bases!r}")
    _toml_number(circuit, "solution", "load_vminpu", path, lo=0.0, lo_open=True)


def read_circuit(feeder: str | FeederSpec | Path) -> dict:
    """circuit.toml of a feeder (name, spec or folder), checked."""
    folder = feeder if isinstance(feeder, Path) else _folder(feeder)
    path = folder / "circuit.toml"
    try:
        with path.open("rb") as fh:
            circuit = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise FeederTableError(f"{path}: feeder table not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise FeederTableError(f"{path}: not valid TOML ({exc})") from exc
    _check_circuit(circuit, path)
    return circuit


def read_network(feeder: str | FeederSpec = "ieee34") -> FeederNetwork:
    """The checked network tables of `feeder` (before its spec's ``prepare_network``)."""
    folder = _folder(feeder)
    net = FeederNetwork(
        circuit=read_circuit(folder),
        lines=read_table(folder, "lines.csv"),
        configurations=read_table(folder, "line_configurations.csv"),
        loads=read_table(folder, "loads.csv"),
        capacitors=read_table(folder, "capacitors.csv"),
        regulators=read_table(folder, "regulators.csv"),
        transformers=read_table(folder, "transformers.csv"),
        switches=read_table(folder, "switches.csv"),
    )
    for table, column in (("lines.csv", "line"), ("loads.csv", "load"), ("regulators.csv", "regulator"),
                          ("regulators.csv", "regcontrol")):
        df = {"lines.csv": net.lines, "loads.csv": net.loads, "regulators.csv": net.regulators}[table]
        _unique(df, column, folder / table)
    unknown = sorted(set(net.lines["config"]) - set(net.configurations["config"]))
    if unknown:
        raise FeederTableError(f"{folder / 'lines.csv'}: configurations not in line_configurations.csv: {unknown}")
    return net


# --- facts derived from the tables (used by the feeder specs) ----------------------------------

def phase_letters(nodes: str) -> str:
    """'1' -> 'A', '1.2.3' -> 'ABC'."""
    return "".join("ABC"[int(n) - 1] for n in nodes.split("."))


def regulator_facts(folder: Path) -> tuple[dict[str, str], dict[str, tuple[str, ...]]]:
    """(display name "<bank>.<phases>" -> RegControl element, bank -> its RegControl elements)."""
    regs = read_table(folder, "regulators.csv")
    aliases = {f"{b}.{phase_letters(n)}": rc.lower()
               for b, n, rc in zip(regs["bank"], regs["node"], regs["regcontrol"])}
    if len(aliases) != len(regs):
        raise FeederTableError(f"{folder / 'regulators.csv'}: two regulators share a bank and phase")
    banks: dict[str, tuple[str, ...]] = {}
    for b, rc in zip(regs["bank"], regs["regcontrol"]):
        banks[b] = banks.get(b, ()) + (rc.lower(),)
    return aliases, banks


def source_held_buses(circuit: dict) -> tuple[str, ...]:
    """The source bus, and the substation's low-voltage bus when the source feeds a nearly
    ideal substation (it holds that bus at the source's set point): buses no customer sees."""
    held = [str(circuit["source"]["bus"]).lower()]
    if "substation" in circuit:
        held.append(str(circuit["substation"]["bus_low"]).lower())
    return tuple(held)


def open_switch_buses(folder: Path) -> tuple[str, ...]:
    """Buses at which the open switches end (modelled as short lines to '<bus2>_open')."""
    sw = read_table(folder, "switches.csv")
    return tuple(f"{b}{OPEN_SWITCH_SUFFIX}".lower() for b, s in zip(sw["bus2"], sw["state"]) if s == "open")


# --- OpenDSS commands ----------------------------------------------------------------------------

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


def _phases(nodes: str) -> int:
    """Phases of a load/generator/capacitor on `nodes`: three-phase on '1.2.3', else one."""
    return 3 if nodes.count(".") == 2 else 1


def _load_command(name: str, row: pd.Series, kw: float, kvar: float | None, model: int,
                  vminpu: float, daily: str | None) -> str:
    phases = _phases(row["nodes"])
    power = f"kW={kw:.10g} kvar={kvar:.10g}" if kvar is not None else f"kW={kw:.10g} pf={RESIDENTIAL_POWER_FACTOR}"
    cmd = (f"new load.{name} bus1={_bus(row['bus'], row['nodes'])} phases={phases} conn={row['conn']} "
           f"model={model} kv={row['kv']} {power} vminpu={vminpu}")
    return cmd + (f" daily={daily}" if daily else "")


def _source_command(name: str, src: dict) -> str:
    impedance = (f"mvasc3={src['mvasc3']}" if "mvasc3" in src else
                 f"r1={src['r1_ohm']} x1={src['x1_ohm']} r0={src['r0_ohm']} x0={src['x0_ohm']}")
    return (f"new circuit.{name} bus1={src['bus']} basekv={src['base_kv']} pu={src['pu']} "
            f"angle={src.get('angle_deg', 0.0)} {impedance}")


def _transformer_command(t: pd.Series) -> str:
    return (f"new transformer.{t['transformer']} phases={t['phases']} windings=2 xhl={t['xhl_pct']} "
            f"buses=({t['bus_high']} {t['bus_low']}) conns=({t['conn_high']} {t['conn_low']}) "
            f"kvs=({t['kv_high']} {t['kv_low']}) kvas=({t['kva']} {t['kva']}) %rs=({t['r_pct']} {t['r_pct']})")


@dataclass(frozen=True, eq=False)
class FeederCircuit:
    """A feeder's built network: what :class:`~gridhvac_env.grid.feeder.Feeder` loads into OpenDSS."""

    spec: FeederSpec
    tables: FeederTables                   # residential loads and PV systems
    network: FeederNetwork                 # the network tables (before the spec's prepare_network)
    commands: tuple[str, ...]              # the OpenDSS commands that define the circuit
    modified: bool                         # with the residential loads and PV (else the IEEE feeder)
    inverter_control: str                  # gridhvac_env.grid.inverters.INVERTER_CONTROLS


def build_circuit(feeder: str | FeederSpec = "ieee34", *, modified: bool = True,
                  inverter_control: str = "none") -> FeederCircuit:
    """The :class:`FeederCircuit` of `feeder` (a name or a FeederSpec), its tables read once."""
    check_inverter_control(inverter_control)
    spec = as_spec(feeder)
    tables, net = load_feeder_tables(spec), read_network(spec)
    commands = circuit_commands(spec, modified=modified, inverter_control=inverter_control, network=net,
                                tables=tables)
    return FeederCircuit(spec=spec, tables=tables, network=net, commands=tuple(commands), modified=modified,
                         inverter_control=inverter_control)


def circuit_commands(feeder: str | FeederSpec = "ieee34", *, modified: bool = True,
                     inverter_control: str = "none", network: FeederNetwork | None = None,
                     tables: FeederTables | None = None) -> list[str]:
    """OpenDSS commands defining `feeder`: the unmodified feeder, or the modified one
    (`network`, `tables`: the feeder's, already read; default: read here).

    Order: source, substation, line codes, lines, switches, transformers, capacitors,
    regulators, loads (and PV: generators under ``inverter_control="none"``, else PVSystems
    and their InvControl), voltage bases.
    """
    check_inverter_control(inverter_control)
    spec = as_spec(feeder)
    net = read_network(spec) if network is None else network
    if spec.prepare_network is not None:
        net = spec.prepare_network(net)
    c = net.circuit
    vmin = c["solution"]["load_vminpu"]
    cmds = ["clear", "set DefaultBaseFrequency=60", _source_command(spec.name, c["source"])]
    if "substation" in c:
        sub = c["substation"]
        cmds.append(
            f"new transformer.{sub.get('name', 'subxf')} phases=3 windings=2 xhl={sub['xhl_pct']} ppm=0 "
            f"buses=({sub['bus_high']} {sub['bus_low']}) conns=({sub['conn_high']} {sub['conn_low']}) "
            f"kvs=({sub['kv_high']} {sub['kv_low']}) kvas=({sub['kva']} {sub['kva']}) "
            f"%rs=({sub['r_pct']} {sub['r_pct']})")
    for config, rows in net.configurations.groupby("config", sort=False):
        n = int(rows["row"].astype(int).max())
        c_nf_scale = 1e3 / _OMEGA_60HZ  # uS/mile -> nF/mile
        cmds.append(f"new linecode.{config} nphases={n} basefreq=60 units=mi "
                    f"rmatrix={_matrix(rows, 'r_ohm_per_mile')} xmatrix={_matrix(rows, 'x_ohm_per_mile')} "
                    f"cmatrix={_matrix(rows, 'b_us_per_mile', c_nf_scale)}")
    for _, ln in net.lines.iterrows():
        phases = ln["nodes"].count(".") + 1
        cmds.append(f"new line.{ln['line']} phases={phases} bus1={_bus(ln['bus1'], ln['nodes'])} "
                    f"bus2={_bus(ln['bus2'], ln['nodes'])} linecode={ln['config']} "
                    f"length={float(ln['length_ft']):.10g} units=ft")
    for _, sw in net.switches.iterrows():
        bus2 = sw["bus2"] + (OPEN_SWITCH_SUFFIX if sw["state"] == "open" else "")
        cmds.append(f"new line.{sw['switch']} phases={sw['nodes'].count('.') + 1} switch=yes "
                    f"bus1={_bus(sw['bus1'], sw['nodes'])} bus2={_bus(bus2, sw['nodes'])} "
                    f"r1={sw['r_ohm']} r0={sw['r_ohm']} x1={sw['x_ohm']} x0={sw['x_ohm']} c1=0 c0=0 "
                    f"length=1 units=none")
    cmds += [_transformer_command(t) for _, t in net.transformers.iterrows()]
    for _, cp in net.capacitors.iterrows():
        cmds.append(f"new capacitor.{cp['capacitor']} bus1={_bus(cp['bus'], cp['nodes'])} "
                    f"phases={_phases(cp['nodes'])} kvar={cp['kvar']} kv={cp['kv']}")
    for _, rg in net.regulators.iterrows():
        node = rg["node"]
        cmds.append(f"new transformer.{rg['regulator']} phases={node.count('.') + 1} windings=2 bank={rg['bank']} "
                    f"buses=({rg['bus1']}.{node} {rg['bus2']}.{node}) conns=(wye wye) kvs=({rg['kv']} {rg['kv']}) "
                    f"kvas=({rg['kva']} {rg['kva']}) xhl={rg['xhl_pct']} %rs=({rg['r_pct']} {rg['r_pct']}) ppm=0")
        cmds.append(f"new regcontrol.{rg['regcontrol']} transformer={rg['regulator']} winding=2 "
                    f"vreg={rg['vreg_v']} band={rg['band_v']} ptratio={rg['pt_ratio']} ctprim={rg['ct_primary_a']} "
                    f"R={rg['r_v']} X={rg['x_v']} delay={rg['delay_s']} tapdelay={rg['tap_delay_s']}")
    cmds += _load_commands(spec, net, modified, vmin, inverter_control, tables)
    bases = ", ".join(str(v) for v in c["solution"]["voltage_bases_kv"])
    cmds += [f"set voltagebases=[{bases}]", "calcvoltagebases"]
    return cmds


def _load_commands(spec: FeederSpec, net: FeederNetwork, modified: bool, vmin: float,
                   inverter_control: str = "none", tables: FeederTables | None = None) -> list[str]:
    ieee = net.loads.set_index("load")
    if not modified:
        return [_load_command(n, r, float(r["kw"]), float(r["kvar"]), int(r["model"]), vmin, DEFAULT_DAILY_SHAPE)
                for n, r in ieee.iterrows()]
    tables = load_feeder_tables(spec) if tables is None else tables
    replaced = dict(zip(tables.ieee_load, range(len(tables.load_names))))
    missing = sorted(set(replaced) - set(ieee.index))
    if missing:
        raise FeederTableError(f"{spec.folder / 'residential_loads.csv'}: replaces loads that loads.csv lacks: "
                               f"{missing}")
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
    line_to_line = {}                      # single-phase delta PV: monitored line to line
    for j, pv in enumerate(tables.pv_names):
        r = ieee.loc[tables.ieee_load[tables.pv_load_index[j]]]
        if _phases(r["nodes"]) == 1 and r["conn"] == "delta":
            line_to_line[pv] = (_bus(r["bus"], r["nodes"]), float(r["kv"]))
        if inverter_control == "none":
            cmds.append(f"new generator.{pv} bus1={_bus(r['bus'], r['nodes'])} phases={_phases(r['nodes'])} "
                        f"conn={r['conn']} kv={r['kv']} kW=0 pf=1 model=1 vminpu={vmin} vmaxpu=1.2")
        else:
            cmds.append(pvsystem_command(pv, _bus(r["bus"], r["nodes"]), _phases(r["nodes"]), r["conn"], r["kv"],
                                         float(tables.pv_kw_rated[j]), vmin))
    return cmds + invcontrol_commands(inverter_control, tables.pv_names, line_to_line=line_to_line)
