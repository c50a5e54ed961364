"""Research harness of the grid challenge: paired multi-day grid metrics of controllers vs the deadband.

Runs every cell (scenario x layout x evaluation day x home seed; reset seed 0) under each
agent and under the plain deadband thermostat, then prints, per scenario and layout, the mean
over cells of the paired change against the deadband with a 95 % confidence interval
(Student t over cells):

* ``net``   net energy drawn from the grid, % change;
* ``vfi``   mean voltage fluctuation index of the customer buses, % change;
* ``taps``  regulator tap changes, % change;
* ``hot``   hot-side comfort: °C·h above the comfort band per home-day, weighted by the
            homes' weights (computed here from the episode record), absolute difference;
* ``sw``    AC switches per home-day (weighted), for insight.

and whether each agent meets the issue's targets (VFI <= -20 %, taps <= -14 %, both CIs
excluding 0, better than ``dithered`` on both, hot +0.25 °C·h at most, net energy +1 % at
most; in sync a tap reduction at least the no-sync one).

Agents are given as ``NAME`` or ``NAME(key=value, ...)``: a built-in name of
:mod:`gridhvac_env.agents.registry`, one of :data:`RESEARCH_AGENTS`, or ``module:Class``;
keyword values are Python literals passed to the class as ``cls(homes, **kwargs)``.
Cell results are cached in a JSON file keyed by the agent spec, the sha256 of the agent's
module source and the cell, so a design iteration reruns only what changed.

Example (about 2 min per agent for the 40 cells on a quiet 2-core machine)::

    nice python scripts/experiments/grid_challenge.py                      # dithered, slotted, coordinator
    nice python scripts/experiments/grid_challenge.py --agents "slotted(pv_gain=0.5)" "variant(slot_min=5)"
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import importlib
import inspect
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

BASE = "deadband"
DAYS = ("07-08", "07-15", "07-19", "07-21", "07-26")
HOME_SEEDS = (0, 1)
RESET_SEED = 0
SCENARIOS = ("nosync", "sync")
LAYOUTS = ("paper", "individual")
RESEARCH_AGENTS: dict[str, str] = {
    "variant": "variants:RuleVariantAgent",
    "coord_v1": "variants:CoordinatorV1Agent",
    "coord": "gridhvac_env.agents.coordinator:CoordinatorAgent",
}
"""Extra names for research classes (``name -> module:Class``; ``variants`` is the module
next to this script)."""
sys.path.insert(0, str(Path(__file__).resolve().parent))
TARGETS = {"vfi": -20.0, "taps": -14.0, "hot": 0.25, "net": 1.0}
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 14: 2.145, 19: 2.093, 29: 2.045, 39: 2.023}
"""Student t quantile 0.975 by degrees of freedom (nearest lower entry is used)."""
DEFAULT_CACHE = Path(__file__).with_name("results") / "cells.json"


# -- agents ---------------------------------------------------------------------------------
def parse_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``"name(a=1, b='x')"`` -> ("name", {"a": 1, "b": "x"}); ValueError if malformed."""
    spec = spec.strip()
    if "(" not in spec:
        return spec, {}
    if not spec.endswith(")"):
        raise ValueError(f"agent spec {spec!r}: expected NAME(key=value, ...)")
    name, _, args = spec[:-1].partition("(")
    call = ast.parse(f"f({args})", mode="eval").body
    if call.args:
        raise ValueError(f"agent spec {spec!r}: only keyword arguments are allowed")
    return name.strip(), {k.arg: ast.literal_eval(k.value) for k in call.keywords}


def agent_class(name: str) -> type:
    from gridhvac_env.agents.registry import resolve_agent_class

    return resolve_agent_class(RESEARCH_AGENTS.get(name, name))


def agent_fingerprint(spec: str) -> str:
    """sha256 (12 hex) of the spec, of the source of the module defining its class and, for a
    DPC agent, of the weights files it loads (a retrained policy invalidates cached cells)."""
    name, kwargs = parse_spec(spec)
    cls = agent_class(name)
    source = inspect.getsource(importlib.import_module(cls.__module__))
    h = hashlib.sha256((spec + "\n" + source).encode())
    for path in dpc_weight_files(cls, kwargs):
        h.update(path.name.encode() + path.read_bytes())
    return h.hexdigest()[:12]


def dpc_weight_files(cls: type, kwargs: dict[str, Any]) -> list[Path]:
    """The NPZ files a DPC agent class would load (none for other agents)."""
    from gridhvac_env.agents.dpc.agent import DPCAgent
    from gridhvac_env.agents.dpc.store import shipped_weights_dir, variant_weights_dir
    from gridhvac_env.agents.dpc.variants import get_variant

    if not (isinstance(cls, type) and issubclass(cls, DPCAgent)):
        return []
    variant = get_variant(kwargs.get("variant") or cls.variant_name)
    files = sorted(Path(kwargs.get("base_weights_dir") or shipped_weights_dir()).glob("archetype_*.npz"))
    if variant.policy_variant != "default":
        files += sorted(Path(kwargs.get("weights_dir") or variant_weights_dir(variant.name)).glob("policy_*.npz"))
    elif kwargs.get("weights_dir"):
        files = sorted(Path(kwargs["weights_dir"]).glob("archetype_*.npz"))
    return files


def build_agent(spec: str, env: Any) -> Any:
    from gridhvac_env.agents.registry import env_agent_metadata

    name, kwargs = parse_spec(spec)
    cls = agent_class(name)
    if callable(getattr(cls, "from_env", None)):
        return cls.from_env(env, **kwargs)
    return cls(env_agent_metadata(env), **kwargs)


# -- cells ----------------------------------------------------------------------------------
def env_id_for(scenario: str, layout: str) -> str:
    """The registered id of (scenario, layout), from the scenario table (v0 or v1)."""
    from gridhvac_env.scenarios import ENV_VARIANTS

    ids = [v.env_id for v in ENV_VARIANTS if v.scenario == scenario and v.layout == layout]
    if not ids:
        raise ValueError(f"no registered env for scenario {scenario!r}, layout {layout!r}")
    return ids[0]


def hot_side_deg_h(t_air_c: np.ndarray, high_c: np.ndarray, weight: np.ndarray,
                   step_minutes: float = 1.0) -> float:
    """°C·h above the band per home over the episode, weighted mean over homes.
    t_air_c (T, n) °C; high_c, weight (n,)."""
    per_home = np.maximum(t_air_c - high_c[None, :], 0.0).sum(axis=0) * step_minutes / 60.0
    return float(per_home @ weight / weight.sum())


def run_cell(spec: str, scenario: str, layout: str, day: str, home_seed: int,
             agent_seed: int = RESET_SEED) -> dict[str, float]:
    """One whole day of the cell under `spec` (env reset seed 0, agent reset `agent_seed`)."""
    import gymnasium as gym

    import gridhvac_env  # noqa: F401 - registers the ids
    from gridhvac_env.evaluation import run_episode

    env = gym.make(env_id_for(scenario, layout), day=day, home_seed=home_seed)
    try:
        t0 = time.perf_counter()
        run_episode(env, build_agent(spec, env), seed=RESET_SEED, agent_seed=agent_seed, progress=False,
                    agent_name=spec)
        wall = time.perf_counter() - t0
        m = env.unwrapped.metrics()
        core = env.unwrapped.core
        rec = core.record
        k = core.steps_done
        switches = np.abs(np.diff(rec.ac_on[:k].astype(np.int8), axis=0)).sum(axis=0)
        res_step = np.abs(np.diff(rec.residential_kw[:k], axis=0))
    finally:
        env.close()
    return {
        "net": float(m["net_energy_kwh"]),
        "vfi": float(m["vfi_mean"]),
        "taps": float(m["tap_changes_total"]),
        "hot": hot_side_deg_h(rec.t_air_c[:k], core.comfort_high_c, core.weight),
        "comfort": float(m["comfort_violation_deg_h"]),
        "sw": float(switches @ core.weight / core.weight.sum()),
        "max_step_kw": float(res_step.max()),
        "wall_s": wall,
    }


class Cache:
    """Cell results on disk (JSON), keyed by agent fingerprint and cell."""

    def __init__(self, path: Path | None):
        self.path = path
        self.data: dict[str, dict[str, float]] = {}
        if path is not None and path.is_file():
            self.data = json.loads(path.read_text())

    @staticmethod
    def key(fp: str, spec: str, cell: tuple) -> str:
        return f"{spec}|{fp}|{'|'.join(map(str, cell))}"

    def get(self, key: str) -> dict[str, float] | None:
        return self.data.get(key)

    def put(self, key: str, value: dict[str, float]) -> None:
        self.data[key] = value
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(".tmp")
            tmp.write_text(json.dumps(self.data, indent=1, sort_keys=True))
            tmp.replace(self.path)


# -- statistics -----------------------------------------------------------------------------
def mean_ci(values: list[float]) -> tuple[float, float]:
    """(mean, half-width of the 95 % Student t interval); half-width NaN for one value."""
    x = np.asarray(values, dtype=float)
    if x.size < 2:
        return float(x.mean()), float("nan")
    dof = x.size - 1
    t = T975[max(d for d in T975 if d <= dof)]
    return float(x.mean()), float(t * x.std(ddof=1) / math.sqrt(x.size))


def paired(agent_rows: list[dict], base_rows: list[dict]) -> dict[str, tuple[float, float]]:
    """Mean ± CI over cells of % change (net, vfi, taps) and differences (hot, sw)."""
    out = {}
    for key in ("net", "vfi", "taps"):
        out[key] = mean_ci([100.0 * (a[key] - b[key]) / b[key] for a, b in zip(agent_rows, base_rows)])
    for key in ("hot", "sw"):
        out[key] = mean_ci([a[key] - b[key] for a, b in zip(agent_rows, base_rows)])
    return out


def verdict(p: dict, vs_dithered: dict | None) -> list[str]:
    """Names of the targets missed in one (scenario, layout) group."""
    miss = []
    for key in ("vfi", "taps"):
        m, ci = p[key]
        if not (m <= TARGETS[key] and m + ci < 0):
            miss.append(key)
    if p["hot"][0] > TARGETS["hot"]:
        miss.append("hot")
    if p["net"][0] > TARGETS["net"]:
        miss.append("net")
    if vs_dithered is not None and not (vs_dithered["vfi"][0] < 0 and vs_dithered["taps"][0] < 0):
        miss.append("dithered")
    return miss


def fmt(mc: tuple[float, float], digits: int = 1) -> str:
    m, ci = mc
    return f"{m:+.{digits}f} ± {ci:.{digits}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agents", nargs="+", default=["dithered", "slotted", "coordinator"],
                    help="agent specs (see module doc)")
    ap.add_argument("--days", nargs="+", default=list(DAYS))
    ap.add_argument("--home-seeds", nargs="+", type=int, default=list(HOME_SEEDS))
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    ap.add_argument("--layouts", nargs="+", default=list(LAYOUTS), choices=LAYOUTS)
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="cell cache (JSON)")
    ap.add_argument("--no-cache", action="store_true", help="rerun every cell, write nothing")
    ap.add_argument("--json", type=Path, help="write the summary table here")
    ap.add_argument("--agent-seed", type=int, default=RESET_SEED,
                    help="seed of agent.reset for the agents other than the deadband (env reset stays 0)")
    args = ap.parse_args(argv)

    cache = Cache(None if args.no_cache else args.cache)
    specs = [BASE] + [s for s in args.agents if s != BASE]
    if "dithered" not in specs:
        specs.insert(1, "dithered")
    groups = [(s, lay) for lay in args.layouts for s in args.scenarios]
    cells = [(s, lay, d, hs) for s, lay in groups for d in args.days for hs in args.home_seeds]
    results: dict[str, dict[tuple, dict]] = {}
    for spec in specs:
        fp = agent_fingerprint(spec)
        seed = RESET_SEED if spec == BASE else args.agent_seed
        results[spec] = {}
        t0 = time.perf_counter()
        for cell in cells:
            key = cache.key(fp, spec if seed == RESET_SEED else f"{spec}@seed{seed}", cell)
            row = cache.get(key)
            if row is None:
                row = run_cell(spec, *cell, agent_seed=seed)
                cache.put(key, row)
            results[spec][cell] = row
        print(f"# {spec}: {len(cells)} cells ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)

    summary: dict[str, Any] = {}
    header = (f"{'agent':<40} {'scenario':<8} {'layout':<10} {'net %':>12} {'VFI %':>14} "
              f"{'taps %':>14} {'hot °C·h':>14} {'sw/day':>9} {'vs dith VFI/taps':>18}  missed")
    print(header)
    print("-" * len(header))
    for spec in specs[1:]:
        summary[spec] = {}
        for s, lay in groups:
            gc = [c for c in cells if c[0] == s and c[1] == lay]
            p = paired([results[spec][c] for c in gc], [results[BASE][c] for c in gc])
            vd = None
            if spec != "dithered":
                vd = paired([results[spec][c] for c in gc], [results["dithered"][c] for c in gc])
            miss = verdict(p, vd)
            dith = f"{vd['vfi'][0]:+.1f}/{vd['taps'][0]:+.1f}" if vd else ""
            print(f"{spec:<40} {s:<8} {lay:<10} {fmt(p['net']):>12} {fmt(p['vfi']):>14} "
                  f"{fmt(p['taps']):>14} {fmt(p['hot'], 3):>14} {p['sw'][0]:>+9.1f} {dith:>18}  "
                  f"{','.join(miss) or 'none'}")
            summary[spec][f"{s}/{lay}"] = {"paired": p, "vs_dithered": vd, "missed": miss}
        for lay in args.layouts:
            if "nosync" in args.scenarios and "sync" in args.scenarios:
                ns, sy = summary[spec][f"nosync/{lay}"], summary[spec][f"sync/{lay}"]
                ok = sy["paired"]["taps"][0] <= ns["paired"]["taps"][0]
                summary[spec][f"sync_taps_at_least_nosync/{lay}"] = ok
                print(f"{'':<40} {lay}: sync tap reduction >= no-sync one: {'yes' if ok else 'NO'}")
    base_abs = {f"{s}/{lay}": {k: float(np.mean([results[BASE][c][k] for c in cells
                                                  if c[0] == s and c[1] == lay]))
                               for k in ("net", "vfi", "taps", "hot", "sw")}
                for s, lay in groups}
    print("deadband means:", json.dumps(base_abs, indent=None))
    if args.json:
        meta = {"command": "python scripts/experiments/grid_challenge.py " + " ".join(argv or sys.argv[1:]),
                "days": args.days, "home_seeds": args.home_seeds, "env_reset_seed": RESET_SEED,
                "agent_seed": args.agent_seed, "scenarios": args.scenarios, "layouts": args.layouts,
                "env_ids": {f"{s}/{lay}": env_id_for(s, lay) for s, lay in groups},
                "fingerprints": {spec: agent_fingerprint(spec) for spec in specs},
                "paired": "per cell 100*(agent-deadband)/deadband (net, vfi, taps), agent-deadband (hot, sw); "
                          "mean and 95 % Student t half-width over cells"}
        args.json.write_text(json.dumps({"meta": meta, "cells": len(cells), "base": base_abs,
                                         "agents": summary}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
