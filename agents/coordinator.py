"""Per-load coordinator (research version): balanced switching of the homes of each load.

One controller per residential feeder load sees all its homes' observations. Every minute it
decides which homes switch so that the load's AC power changes by a target amount (0, or the
PV change of the load to cancel it), keeping every home near its comfort band:

* a home past its bound by more than the slack must switch (unless locked);
* a home past its bound (due) switches if that moves the load toward the target, or with a
  partner switching the other way (due, or voluntarily: about to reach its own bound);
* otherwise it waits, but only while a partner is predicted within its slack;
* finally the remaining gap to the target is closed with due or voluntary switches.

Locked homes are never asked to switch.
"""

from __future__ import annotations

import numpy as np

from gridhvac_env.agents.base import BatchAgent, HomeInfo
from gridhvac_env.homes import archetype_params, capacity_multiplier, eir_multiplier
from gridhvac_env.observation import (AC_ON, COMFORT_HIGH, COMFORT_LOW, LOCKED, OBS_DIM, PV_FRACTION,
                                      T_IN, T_OUT, denormalize_temperature)

INF = np.inf


def ac_kw(archetype: np.ndarray, t_out_c: np.ndarray) -> np.ndarray:
    """Electrical AC power when on (kW) of homes of `archetype` at outdoor `t_out_c`."""
    p = archetype_params(np.asarray(archetype))
    rated_w = p.ac_capacity_w / p.ac_cop
    return (rated_w * capacity_multiplier(t_out_c) * eir_multiplier(t_out_c) + p.fan_w) / 1000.0


class CoordinatorAgent(BatchAgent):
    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], hot_slack_c: float = 0.3,
                 cold_slack_c: float = 0.1, early_on_min: float = 3.0, early_off_min: float = 3.0,
                 pv_kw_by_load: dict | str | None = None, pair_tol: float = 0.25,
                 vol_on_penalty: float = 0.0, vol_off_penalty: float = 0.0, predict: bool = True,
                 rate_alpha: float = 0.3, blind_hot_c: float = 0.0, blind_cold_c: float = 0.0,
                 ):
        super().__init__(homes)
        self.hot_slack_c, self.cold_slack_c = float(hot_slack_c), float(cold_slack_c)
        self.early_on_min, self.early_off_min = float(early_on_min), float(early_off_min)
        self.pair_tol, self.predict, self.rate_alpha = float(pair_tol), bool(predict), float(rate_alpha)
        self.vol_on_penalty, self.vol_off_penalty = float(vol_on_penalty), float(vol_off_penalty)
        self.blind_hot_c, self.blind_cold_c = float(blind_hot_c), float(blind_cold_c)
        loads = [h.load for h in self.homes]
        self.load_names = list(dict.fromkeys(loads))
        self.groups = [np.flatnonzero(np.array(loads) == name) for name in self.load_names]
        self.arch = np.array([h.archetype for h in self.homes])
        self.weight = np.array([h.weight for h in self.homes], dtype=float)
        if isinstance(pv_kw_by_load, str):
            from gridhvac_env.feeder_build import load_feeder_tables
            ft = load_feeder_tables(pv_kw_by_load)
            pv_kw_by_load = dict(zip(ft.load_names, np.bincount(ft.pv_load_index, ft.pv_kw_rated,
                                                                len(ft.load_names))))
        self.pv_kw = None if pv_kw_by_load is None else np.array(
            [float(pv_kw_by_load.get(name, 0.0)) for name in self.load_names])
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        n = len(self.homes)
        self._pvf_prev = None
        self._t_prev = None
        self._on_prev = None
        self._rate = np.zeros((2, n))          # (off, on) °C/min estimates
        self._rate_known = np.zeros((2, n), dtype=bool)

    def _update_rates(self, t: np.ndarray, on: np.ndarray) -> None:
        if self._t_prev is None:
            return
        same = on == self._on_prev                 # held its state over the last minute
        r = t - self._t_prev
        for s in (0, 1):
            m = same & (on == bool(s))
            known = self._rate_known[s]
            upd = np.where(known, (1 - self.rate_alpha) * self._rate[s] + self.rate_alpha * r, r)
            self._rate[s] = np.where(m, upd, self._rate[s])
            self._rate_known[s] |= m

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        obs = np.asarray(observations, dtype=np.float64)
        if obs.ndim != 2 or obs.shape != (len(self.homes), OBS_DIM):
            raise ValueError(f"observations must have shape ({len(self.homes)}, {OBS_DIM}), got {obs.shape}")
        t = denormalize_temperature(obs[:, T_IN])
        low = denormalize_temperature(obs[:, COMFORT_LOW.start])
        high = denormalize_temperature(obs[:, COMFORT_HIGH.start])
        on = obs[:, AC_ON] >= 0.5
        free = obs[:, LOCKED] < 0.5
        self._update_rates(t, on)
        p = self.weight * ac_kw(self.arch, denormalize_temperature(obs[:, T_OUT.start]))
        rise = np.where(self._rate_known[0], self._rate[0], 0.0)       # off: °C/min up
        fall = np.where(self._rate_known[1], -self._rate[1], 0.0)      # on: °C/min down
        with np.errstate(divide="ignore", invalid="ignore"):
            eta = np.where(on, np.where(fall > 1e-4, (t - low) / fall, INF),
                           np.where(rise > 1e-4, (high - t) / rise, INF))      # min to bound
            slack_left = np.where(on, np.where(fall > 1e-4, (t - low + self.cold_slack_c) / fall, 0.0),
                                  np.where(rise > 1e-4, (high + self.hot_slack_c - t) / rise, 0.0))
        past = np.where(on, low - t, t - high)                 # °C past the bound (>= 0: due)
        due = free & (past >= 0)
        must = due & (past >= np.where(on, self.cold_slack_c, self.hot_slack_c))
        vol = free & ~due & (eta <= np.where(on, self.early_off_min, self.early_on_min))
        sign = np.where(on, -1.0, 1.0)
        pen = np.where(due, 0.0, np.where(on, self.vol_off_penalty, self.vol_on_penalty))
        pvf = obs[:, PV_FRACTION.start]
        blind = np.where(on, self.blind_cold_c, self.blind_hot_c)
        flip = np.zeros(len(self.homes), dtype=bool)
        for g, rows in enumerate(self.groups):
            target = 0.0
            if self.pv_kw is not None and self._pvf_prev is not None:
                target = self.pv_kw[g] * (pvf[rows[0]] - self._pvf_prev[rows[0]])
            flip[rows] = self._decide(p[rows], sign[rows], due[rows], must[rows], vol[rows],
                                      past[rows], eta[rows], slack_left[rows], pen[rows], blind[rows],
                                      target)
        self._pvf_prev = pvf
        self._t_prev, self._on_prev = t, on
        return (on ^ flip).astype(np.int64)

    def _decide(self, p, sign, due, must, vol, past, eta, slack_left, pen, blind, target) -> np.ndarray:
        """Which homes of one load switch (bool per home)."""
        taken = must.copy()
        net = float((sign * p)[must].sum())
        for i in np.flatnonzero(due & ~must)[np.argsort(-past[due & ~must], kind="stable")]:
            if taken[i]:
                continue
            s, err = sign[i], net - target
            if abs(err + s * p[i]) <= abs(err):                      # moves toward the target
                taken[i] = True
                net += s * p[i]
                continue
            partners = np.flatnonzero(~taken & (due | vol) & (sign == -s))
            if partners.size:
                new_err = np.abs(err + s * p[i] - s * p[partners])
                j = partners[np.argmin(new_err + pen[partners] * p[i])]
                if abs(err + s * p[i] - s * p[j]) <= abs(err) + self.pair_tol * p[i]:
                    taken[i] = taken[j] = True
                    net += s * (p[i] - p[j])
                    continue
            if self.predict:
                # wait only if a partner should become due before this home's slack runs out
                coming = ~taken & (sign == -s) & (eta <= slack_left[i]) & (p >= 0.5 * p[i])
                if not coming.any() and past[i] >= blind[i]:
                    taken[i] = True
                    net += s * p[i]
        while True:                                  # close the remaining gap to the target
            err = net - target
            if err == 0:
                break
            cand = np.flatnonzero(~taken & (due | vol) & (sign == -np.sign(err)))
            if not cand.size:
                break
            gain = abs(err) - np.abs(err + sign[cand] * p[cand])
            k = int(np.argmax(gain - pen[cand] * p[cand]))
            if gain[k] <= 0:
                break
            taken[cand[k]] = True
            net += sign[cand[k]] * p[cand[k]]
        return taken
