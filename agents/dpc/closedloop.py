"""Closed-loop DPC on the true home simulator (no feeder), against the deadband thermostat.

For each held-out test day of each archetype, the archetype's nominal home is simulated for
the whole day by :class:`gridhvac_env.homes.HomeThermalModel` with the project's compressor
lockout and stochastic internal gains, its comfort band following that test day's random
schedule, and the AC always available. Every minute the controller sees the observation
vector of :mod:`gridhvac_env.observation` (perfect 30-minute forecasts; comfort bounds
beyond midnight hold their last value; bus voltage fixed at 1 p.u.) and requests on/off.

Per home-day it reports the comfort violation ∫ distance outside the band dt (°C·h; two-sided
as in the environment's metric, and its part above the band, the only part a cooling-only AC
can reduce: on cool Golden nights the free-floating air falls below the band), the PV
tracking term Σ_t ((pv_t − pv_{t−1}) − (u_t − u_{t−1}))², the AC minutes Σ u_t, HVAC energy
(kWh) and the DPC objective W1·Σu + W2·tracking + W_COMFORT·Σ v_t² (v in °C, per minute;
:func:`gridhvac_env.rewards.dpc_objective`, squared comfort).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from tqdm.auto import tqdm

from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS, STEPS_PER_DAY
from gridhvac_env.days import TRAINING_DAYS
from gridhvac_env.exogenous.baseload import daily_baseload
from gridhvac_env.exogenous.pv import pv_ac_per_kw, pv_signal
from gridhvac_env.homes import HomeThermalModel, archetype_params, is_double_wide
from gridhvac_env.homes.thermostat import NO_LOCKOUT_MIN, CompressorLockout, deadband_request
from gridhvac_env.metrics import comfort_distance_c
from gridhvac_env.rewards import comfort_penalty, pv_tracking_error, weighted_sum

from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.dpc.agent import DPCAgent
from gridhvac_env.agents.dpc.data import _seed, day_exogenous
from gridhvac_env.agents.dpc.dataset import DPCDataset

H = HORIZON_STEPS
T = STEPS_PER_DAY
METRICS = ("comfort_violation_deg_h", "comfort_violation_above_deg_h", "pv_tracking", "ac_minutes",
           "hvac_kwh", "objective")


def _pad(arr: np.ndarray, extra: int) -> np.ndarray:
    """(n, T) -> (n, T + extra), repeating the last column."""
    return np.concatenate([arr, np.repeat(arr[:, -1:], extra, axis=1)], axis=1)


def run_day(controller: Callable[[np.ndarray, np.ndarray], np.ndarray], archetypes: np.ndarray,
            low_c: np.ndarray, high_c: np.ndarray, t_in0_c: np.ndarray, day: str, seed: int) -> dict[str, np.ndarray]:
    """Simulate one day for homes of `archetypes` (n,) with comfort bands low_c/high_c (n, T).

    `controller(obs (n, OBS_DIM), t_air_c (n,)) -> requested on/off (n,)`. Returns the
    METRICS per home, each (n,), plus the traces ``t_air_c``/``ac_on`` (T, n) and ``pv_signal`` (T + H,).
    """
    n = archetypes.size
    t_out, ghi, _, wx = day_exogenous(day, _seed(seed, 1000 + TRAINING_DAYS.index(day)))
    t_out_all = wx.t_out_c[:T + H]
    pv_frac = pv_ac_per_kw(wx)[:T + H]
    signal = pv_signal(pv_frac[:, None])[:, 0]
    params = archetype_params(archetypes)
    model = HomeThermalModel(params)
    gains = daily_baseload(params.floor_area_m2, is_double_wide(archetypes), seed=_seed(seed, 3000 + TRAINING_DAYS.index(day)),
                           n_minutes=T).internal_gain_w
    low, high = _pad(low_c, H), _pad(high_c, H)
    lock = CompressorLockout()
    t_air, t_mass = t_in0_c.astype(np.float64).copy(), t_in0_c.astype(np.float64).copy()
    ac_on = np.zeros(n, dtype=bool)
    minutes = np.full(n, NO_LOCKOUT_MIN, dtype=np.int64)
    obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
    air = np.empty((T, n))
    on = np.empty((T, n), dtype=bool)
    kwh = np.zeros(n)
    for t in range(T):
        ob.build_observations(obs, t_in_c=t_air, comfort_low_c=low[:, t:t + H], comfort_high_c=high[:, t:t + H],
                              t_out_c=t_out_all[t:t + H], pv_fraction=pv_frac[t:t + H], pv_signal=signal[t:t + H],
                              minute=t, ac_on=ac_on, locked=lock.locked(ac_on, minutes), v_bus_pu=np.ones(n))
        request = np.asarray(controller(obs, t_air), dtype=bool)
        ac_on, _, minutes = lock.apply(request, ac_on, minutes)
        air[t], on[t] = t_air, ac_on
        t_air, t_mass, p_kw = model.step(t_air, t_mass, ac_on, t_out[t], ghi[t], gains[t])
        kwh += p_kw / 60.0
    # violation of the state reached after each minute, against that minute's next bounds
    after = np.vstack([air[1:], t_air[None, :]])                        # (T, n) T_in at t+1
    above = np.maximum(after - high[:, 1:T + 1].T, 0.0)
    v = comfort_distance_c(after, low[:, 1:T + 1].T, high[:, 1:T + 1].T)
    u = on.astype(np.float64)
    pv = signal[:T, None]
    d = pv_tracking_error(u[1:], u[:-1], pv[1:], pv[:-1])
    tracking = (d * d).sum(axis=0)
    return {"comfort_violation_deg_h": v.sum(axis=0) / 60.0,
            "comfort_violation_above_deg_h": above.sum(axis=0) / 60.0, "pv_tracking": tracking,
            "ac_minutes": u.sum(axis=0), "hvac_kwh": kwh,
            "objective": weighted_sum(u.sum(axis=0), tracking, comfort_penalty(v, "squared").sum(axis=0)),
            "t_air_c": air, "ac_on": on, "pv_signal": signal}


def deadband_controller(low_c: np.ndarray, high_c: np.ndarray) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The base-case thermostat on the same comfort band (reads T_in and the band from obs)."""
    del low_c, high_c

    def control(obs: np.ndarray, t_air: np.ndarray) -> np.ndarray:
        lo = ob.denormalize_temperature(obs[:, ob.COMFORT_LOW.start])
        hi = ob.denormalize_temperature(obs[:, ob.COMFORT_HIGH.start])
        return deadband_request(t_air, lo, hi, obs[:, ob.AC_ON] > 0.5)

    return control


def evaluate_test_days(ds: DPCDataset, weights_dir=None, progress: bool = True) -> dict[str, dict[str, np.ndarray]]:
    """DPC and deadband over every (archetype, test day) of `ds`; metrics (n_home_days,) each.

    Also returns ``archetype`` and ``day`` per home-day and the first test day's traces.
    """
    test_days = sorted({int(d) for a in range(ds.archetypes.size) for d in np.flatnonzero(ds.split[a] == 2)})
    result: dict[str, dict[str, list]] = {"dpc": {k: [] for k in METRICS}, "deadband": {k: [] for k in METRICS}}
    meta: dict[str, list] = {"archetype": [], "day": []}
    traces: dict[str, object] = {}
    for d in tqdm(test_days, desc="closed loop (test days)", disable=not progress, leave=False):
        rows = np.flatnonzero(ds.split[:, d] == 2)
        arch = ds.archetypes[rows]
        low, high = ds.comfort_low_c[rows, d].astype(np.float64), ds.comfort_high_c[rows, d].astype(np.float64)
        t0 = ds.t_in_c[rows, d, 0].astype(np.float64)
        day = TRAINING_DAYS[int(ds.days[rows[0], d])]
        homes = [HomeInfo(agent=f"a{a:02d}", load="", bus="", archetype=int(a), weight=1.0) for a in arch]
        agent = DPCAgent(homes, weights_dir)
        for name, ctrl in (("dpc", lambda o, _t: agent.act_array(o)), ("deadband", deadband_controller(low, high))):
            out = run_day(ctrl, arch, low, high, t0, day, ds.seed)
            for k in METRICS:
                result[name][k].append(out[k])
            if not traces.get(name):
                traces[name] = {"day": day, "archetype": int(arch[0]), "t_air_c": out["t_air_c"][:, 0],
                                "ac_on": out["ac_on"][:, 0], "pv_signal": out["pv_signal"][:T],
                                "low_c": low[0], "high_c": high[0]}
        meta["archetype"].append(arch)
        meta["day"].append(np.full(arch.size, d))
    final = {name: {k: np.concatenate(v) for k, v in res.items()} for name, res in result.items()}
    final["meta"] = {k: np.concatenate(v) for k, v in meta.items()}
    final["traces"] = traces  # type: ignore[assignment]
    return final
