"""Validation of the torch feeder against OpenDSS (`gridhvac feeder validate ieee34 --backend torch`).

Three comparisons, one JSON-ready dict (`validate`):

1. **Snapshot** (`snapshot_errors`): random residential/PV kW, minutes and regulator taps; the
   same power flows solved by OpenDSS in its own context (daily mode at that minute, controls
   off) with the OpenDSS `Feeder`'s solution settings and, separately, with a 1e-10 tolerance
   (the model difference alone). Error = max over nodes of | |V_torch| - |V_opendss| | (p.u.).
2. **The deadband base-case day, same taps**: the OpenDSS env (`scenarios.DEFAULT_ENV_ID`,
   deadband agent) records residential kW, PV kW, node voltages and taps of every minute; the
   torch feeder solves every minute with those injections and taps, all minutes in one batch.
3. **The same day, regulators free**: a `BatchedFeeder` starts from the env's initial taps and
   steps the recorded injections with its own RegControl logic; its taps are compared with
   OpenDSS's minute by minute (fraction equal) and in tap-change totals per regulator
   (sum |dtap| including the first minute's change from the initial taps, as the metrics count).

Under an ``inverter_control`` (``validate(..., inverter_control="volt-var")``) every comparison
runs with the PV inverters on their curves: the torch feeder with
:mod:`gridhvac_env.torchfeeder.inverters`, the snapshots in an OpenDSS context with the PVSystems
and InvControls (``ControlMode=STATIC`` with the regulators disabled at the given taps, so only
the InvControls iterate, to ``INVERTER_MAX_CONTROL_ITER``), and the day is the OpenDSS env's
with that ``inverter_control``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
from dss import DSS as _DSS_PRIME

from gridhvac_env.constants import STEP_MINUTES
from gridhvac_env.grid.feeder import DEFAULT_MAX_ITERATIONS, INVERTER_MAX_CONTROL_ITER
from gridhvac_env.grid.build import circuit_commands
from gridhvac_env.torchfeeder.batched import BatchedFeeder

V_BOUND_PU = 1e-4
TAP_AGREEMENT_BOUND = 0.99
TAP_TOTAL_BOUND_PCT = 2.0


@dataclass(frozen=True)
class RecordedDay:
    """What the OpenDSS env sent to and read from its feeder over an episode (T minutes)."""

    minutes: np.ndarray          # (T,) int, minute of the day of each step
    residential_kw: np.ndarray   # (T, n_res)
    pv_kw: np.ndarray            # (T, n_pv)
    v_pu: np.ndarray             # (T, n_nodes) node voltages after each step
    taps: np.ndarray             # (T, R) taps after each step
    node_names: tuple[str, ...]  # (n_nodes,) columns of v_pu
    initial_taps: np.ndarray     # (R,) taps after reset
    env_id: str
    seed: int
    day: str


def record_opendss_day(env_id: str | None = None, *, seed: int = 0, episode_minutes: int | None = None,
                       **env_kwargs) -> RecordedDay:
    """Run the OpenDSS env `env_id` (default `scenarios.DEFAULT_ENV_ID`) under the deadband agent
    for one episode and return its feeder record (from ``env.unwrapped.timeseries()``)."""
    import gymnasium as gym

    import gridhvac_env  # noqa: F401  (registers the ids)
    from gridhvac_env import scenarios
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.episode import columns
    from gridhvac_env.evaluation import run_episode

    env_id = env_id or scenarios.DEFAULT_ENV_ID
    kwargs = dict(env_kwargs)
    if episode_minutes is not None:
        kwargs["episode_minutes"] = int(episode_minutes)
    env = gym.make(env_id, **kwargs)
    try:
        base = env.unwrapped
        run_episode(env, DeadbandAgent(base.agent_metadata()), seed=seed, progress=False)
        ts = base.timeseries()
    finally:
        env.close()
    v, taps = columns(ts, "v_pu"), columns(ts, "tap")
    res, pv = columns(ts, "res_kw"), columns(ts, "pv_kw")
    init = ts.attrs["initial_taps"]
    return RecordedDay(minutes=ts.index.to_numpy().astype(int), residential_kw=res.to_numpy(float),
                       node_names=tuple(v.columns),
                       pv_kw=pv.to_numpy(float), v_pu=v.to_numpy(float), taps=taps.to_numpy().astype(int),
                       initial_taps=np.array([init[c] for c in taps.columns], dtype=int),
                       env_id=env_id, seed=int(seed), day=str(ts.attrs.get("day", "")))


def _opendss_context(feeder: BatchedFeeder, tolerance: float | None):
    ctx = _DSS_PRIME.NewContext()
    ctx.AllowForms = False
    smart = feeder.inverter_control != "none"
    ctx.Text.Commands(circuit_commands(feeder.name, modified=feeder.network.modified,
                                       inverter_control=feeder.inverter_control))
    ctx.ActiveCircuit.Solution.MaxIterations = DEFAULT_MAX_ITERATIONS   # as the Feeder
    if tolerance is not None:
        ctx.Text.Command = f"set tolerance={tolerance:g} maxiterations=500"
    if smart:                         # only the InvControls act: regulators held at the given taps
        ctx.Text.Command = "batchedit regcontrol..* enabled=no"
        ctx.ActiveCircuit.Solution.MaxControlIterations = INVERTER_MAX_CONTROL_ITER
    ctx.Text.Command = (f"set mode=daily stepsize={STEP_MINUTES}m number=1 "
                        f"controlmode={'static' if smart else 'off'}")
    return ctx


def opendss_snapshot(ctx, feeder: BatchedFeeder, res_kw, pv_kw, minute: int, taps) -> np.ndarray:
    """(n_nodes,) |V| p.u. of one OpenDSS solve at `minute` with these kW and taps (controls
    off; under an inverter control the InvControls settle, from the last snapshot's output)."""
    c = ctx.ActiveCircuit
    for name, kw in zip(feeder.tables.load_names, res_kw):
        c.Loads.Name = name
        c.Loads.kW = float(kw)
    smart = feeder.inverter_control != "none"
    for name, kw, rated in zip(feeder.tables.pv_names, pv_kw, feeder.tables.pv_kw_rated):
        if smart:
            c.PVSystems.Name = name
            c.PVSystems.Irradiance = float(kw) / float(rated)
        else:
            c.Generators.Name = name
            c.Generators.kW = float(kw)
    for name, tap in zip(feeder.regulator_elements, taps):
        c.RegControls.Name = name
        c.RegControls.TapNumber = int(tap)
    seconds = (int(minute) - STEP_MINUTES) * 60          # the solve adds one step first
    c.Solution.Hour = int(seconds // 3600)
    c.Solution.Seconds = float(seconds % 3600)
    c.Solution.Solve()
    if not c.Solution.Converged:
        raise RuntimeError("OpenDSS snapshot did not converge")
    return np.asarray(c.AllBusVmagPu, dtype=float)


def random_cases(feeder: BatchedFeeder, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """n random (residential kW, PV kW, minute, taps): loads 0-130 % of Table IV peak, PV 0-100 %
    of rating, any minute, taps in [-8, 16] (covers the low/high voltage model switches)."""
    rng = np.random.default_rng(seed)
    t = feeder.tables
    r = len(feeder.regulator_elements)
    return {"res": t.max_load_kw * rng.uniform(0.0, 1.3, (n, len(t.load_names))),
            "pv": t.pv_kw_rated * rng.uniform(0.0, 1.0, (n, len(t.pv_names))),
            "minute": rng.integers(0, 1440, n), "taps": rng.integers(-8, 17, (n, r))}


def snapshot_errors(feeder: BatchedFeeder, cases: dict[str, np.ndarray], tolerance: float | None = None) -> np.ndarray:
    """(n,) max |dV| p.u. over nodes between the torch feeder and OpenDSS for each case."""
    ctx = _opendss_context(feeder, tolerance)
    with torch.no_grad():
        v = feeder.solve_voltages(cases["res"], cases["pv"], cases["minute"], cases["taps"])
        v_pu = v.abs().double().cpu().numpy()
    ref = np.stack([opendss_snapshot(ctx, feeder, cases["res"][k], cases["pv"][k], cases["minute"][k],
                                     cases["taps"][k]) for k in range(len(cases["minute"]))])
    return np.abs(v_pu - ref).max(axis=1)


def day_same_taps_error(feeder: BatchedFeeder, day: RecordedDay) -> np.ndarray:
    """(T,) max |dV| p.u. over nodes, every minute solved with OpenDSS's taps of that minute."""
    with torch.no_grad():
        v = feeder.solve_voltages(day.residential_kw, day.pv_kw, day.minutes, day.taps)
        v_pu = v.abs().double().cpu().numpy()
    return np.abs(v_pu - day.v_pu).max(axis=1)


def free_running_day(feeder: BatchedFeeder, day: RecordedDay) -> tuple[np.ndarray, np.ndarray]:
    """Step a B=1 feeder through the recorded day from OpenDSS's initial taps with its own
    regulator control: ((T, R) taps, (T, n_nodes) |V| p.u.)."""
    if feeder.batch_size != 1:
        raise ValueError("free_running_day needs a batch_size=1 feeder")
    feeder.reset(day.residential_kw[0], day.pv_kw[0], start_minute=int(day.minutes[0]))
    feeder.set_taps(day.initial_taps)
    taps, v = np.zeros_like(day.taps), np.zeros_like(day.v_pu)
    for k in range(len(day.minutes)):
        feeder.step(day.residential_kw[k], day.pv_kw[k])
        taps[k] = feeder.tap_positions()[0].cpu().numpy()
        v[k] = feeder.voltages_pu()[0].cpu().numpy()
    return taps, v


def tap_change_totals(taps: np.ndarray, initial_taps: np.ndarray) -> np.ndarray:
    """(R,) sum |dtap| per regulator over the day, counting the first step's change."""
    full = np.vstack([initial_taps[None, :], taps])
    return np.abs(np.diff(full, axis=0)).sum(axis=0)


def validate(name: str = "ieee34", *, n_snapshots: int = 20, seed: int = 0, env_id: str | None = None,
             day: RecordedDay | None = None, dtype: torch.dtype = torch.float64,
             inverter_control: str = "none", episode_minutes: int | None = None) -> dict:
    """The three comparisons of the module docstring; JSON-ready dict (the keys of docs/torch_feeder.md)
    (``max_abs_err_pu_vs_opendss``, ``tap_agreement_fraction``, ``tap_changes_total_err_pct``).
    `inverter_control`: the PV inverters' mode in both feeders (a given `day` must have been
    recorded under it); `episode_minutes`: a shorter recorded day (None: the whole day)."""
    t0 = time.perf_counter()
    feeder = BatchedFeeder(name, batch_size=1, dtype=dtype, inverter_control=inverter_control)
    cases = random_cases(feeder, n_snapshots, seed=seed)
    snap = snapshot_errors(feeder, cases)
    snap_tight = snapshot_errors(feeder, cases, tolerance=1e-10)
    if day is None:
        day = record_opendss_day(env_id, seed=seed, episode_minutes=episode_minutes,
                                 **({} if inverter_control == "none" else {"inverter_control": inverter_control}))
    if tuple(day.node_names) != tuple(feeder.node_names):
        raise ValueError("the recorded day's nodes differ from the torch feeder's")
    same = day_same_taps_error(feeder, day)
    taps, v_free = free_running_day(feeder, day)
    agree = float((taps == day.taps).mean())
    tot_t, tot_o = tap_change_totals(taps, day.initial_taps), tap_change_totals(day.taps, day.initial_taps)
    err_pct = {name: float(abs(a - b) / b * 100.0) if b else (0.0 if a == b else float("inf"))
               for name, a, b in zip(feeder.regulator_names, tot_t, tot_o)}
    free_err = float(np.abs(v_free - day.v_pu).max())
    max_err = float(max(snap.max(), same.max()))
    return {
        "feeder": name,
        "backend": "torch",
        "dtype": str(dtype).replace("torch.", ""),
        "inverter_control": inverter_control,
        "max_abs_err_pu_vs_opendss": max_err,
        "tap_agreement_fraction": agree,
        "tap_changes_total_err_pct": err_pct,
        "snapshot_max_abs_err_pu": float(snap.max()),
        "snapshot_max_abs_err_pu_tol_1e-10": float(snap_tight.max()),
        "n_snapshots": int(n_snapshots),
        "day_same_taps_max_abs_err_pu": float(same.max()),
        "day_free_running_max_abs_err_pu": free_err,
        "tap_changes_total_torch": dict(zip(feeder.regulator_names, tot_t.tolist())),
        "tap_changes_total_opendss": dict(zip(feeder.regulator_names, tot_o.tolist())),
        "day": {"env_id": day.env_id, "seed": day.seed, "day": day.day, "minutes": int(len(day.minutes))},
        "bounds": {"v_pu": V_BOUND_PU, "tap_agreement": TAP_AGREEMENT_BOUND, "tap_total_pct": TAP_TOTAL_BOUND_PCT},
        "meets_bounds": bool(max_err <= V_BOUND_PU and agree >= TAP_AGREEMENT_BOUND
                             and all(e <= TAP_TOTAL_BOUND_PCT for e in err_pct.values())),
        "seconds": round(time.perf_counter() - t0, 2),
    }
