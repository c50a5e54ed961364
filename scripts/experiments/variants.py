"""Research-only controllers of the grid challenge, kept so that every row of docs/controllers.md can be rerun.

``RuleVariantAgent`` (harness name ``variant``): autonomous thermostat variants, each home
sees only its own observation. The shipped autonomous controller is
:class:`gridhvac_env.agents.slotted.SlottedAgent` (slots + widened band + stochastic PV
response, per-home random streams); this class holds every rule that was tried, with one
shared random stream. ``CoordinatorV1Agent`` (harness name ``coord_v1``): the first per-load
coordinator (voluntary partners chosen by band position, always waiting up to the slack);
the shipped one is :class:`gridhvac_env.agents.coordinator.CoordinatorAgent`.

Autonomous options

Options (all off = the deadband thermostat):

* ``widen_hot_c`` / ``widen_cold_c``: switch on at high + widen_hot, off at low - widen_cold;
* ``slot_min``: make a due switch only at a slot minute (minute of day ≡ phase mod slot_min);
* ``volt_gain_c_per_pu``: shift both thresholds by -gain x (v_bus - its slow average): a low
  bus voltage (heavy load) delays turn-ons and advances turn-offs; voltage steps larger than
  ``tap_jump_pu`` (regulator taps) move the average with them.
"""

from __future__ import annotations

import numpy as np

from gridhvac_env.agents.base import BatchAgent, HomeInfo
from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.observation import (AC_ON, COMFORT_HIGH, COMFORT_LOW, LOCKED, OBS_DIM, PV_FRACTION, T_IN, TIME_OF_DAY,
                                      V_BUS, denormalize_temperature, denormalize_voltage)


class RuleVariantAgent(BatchAgent):
    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], slot_min: int = 1,
                 phase: int = 0, widen_hot_c: float = 0.0, widen_cold_c: float = 0.0,
                 volt_gain_c_per_pu: float = 0.0, volt_tau_min: float = 30.0,
                 tap_jump_pu: float = 0.004, volt_clip_c: float = 0.5,
                 align_edge: float = 0.0, align_early_min: float = 3.0, align_hot_c: float = 0.3,
                 align_cold_c: float = 0.1, rate_alpha: float = 0.3,
                 on_period_min: int = 0, on_early_c: float = 0.0, on_hot_slack_c: float = 0.5,
                 phase_rule: str = "golden", pv_gain: float = 0.0, pv_elig_frac: float = 0.3,
                 quiet_var: float = 0.0, quiet_widen_c: float = 0.0):
        super().__init__(homes)
        if slot_min < 1:
            raise ValueError(f"slot_min must be >= 1, got {slot_min}")
        self.slot_min, self.phase = int(slot_min), int(phase)
        self.widen_hot_c, self.widen_cold_c = float(widen_hot_c), float(widen_cold_c)
        self.volt_gain, self.volt_tau = float(volt_gain_c_per_pu), float(volt_tau_min)
        self.tap_jump_pu, self.volt_clip_c = float(tap_jump_pu), float(volt_clip_c)
        self.align_edge, self.align_early_min = float(align_edge), float(align_early_min)
        self.align_hot_c, self.align_cold_c, self.rate_alpha = float(align_hot_c), float(align_cold_c), float(rate_alpha)
        self.pv_gain, self.pv_elig_frac = float(pv_gain), float(pv_elig_frac)
        self.quiet_var, self.quiet_widen_c = float(quiet_var), float(quiet_widen_c)
        self.on_period, self.on_early_c, self.on_hot_slack_c = int(on_period_min), float(on_early_c), float(on_hot_slack_c)
        # each home's phase: its index among the homes of its load, spread by the golden ratio
        idx = np.zeros(len(self.homes))
        count: dict[str, int] = {}
        for i, h in enumerate(self.homes):
            idx[i] = count.get(h.load, 0)
            count[h.load] = idx[i] + 1
        if phase_rule == "golden":
            frac = (idx * 0.6180339887498949) % 1.0
        else:
            import zlib
            frac = np.array([zlib.crc32(h.agent.encode()) / 2**32 for h in self.homes])
        self._phase = np.floor(frac * max(self.on_period, 1)).astype(int)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        n = len(self.homes)
        self._v_avg = None
        self._v_prev = None
        self._t_prev = None
        self._on_prev = None
        self._pvf_prev = None
        self._rate = np.zeros((2, n))
        self._rate_known = np.zeros((2, n), dtype=bool)
        import zlib
        s0 = 0 if seed is None else int(seed)
        self._rng = np.random.default_rng([s0, 12345])
        self._pv0_prev = None

    def _update_rates(self, t, on):
        if self._t_prev is not None:
            same = on == self._on_prev
            r = t - self._t_prev
            for s in (0, 1):
                m = same & (on == bool(s))
                upd = np.where(self._rate_known[s], (1 - self.rate_alpha) * self._rate[s] + self.rate_alpha * r, r)
                self._rate[s] = np.where(m, upd, self._rate[s])
                self._rate_known[s] |= m
        self._t_prev, self._on_prev = t, on

    def _align(self, obs, t, low, high, on, wish):
        """PV-edge alignment: switch at a forecast PV edge of the compensating direction."""
        self._update_rates(t, on)
        pvf = obs[:, PV_FRACTION]                                    # (n, H) t .. t+H-1
        prev = pvf[:, 0] if self._pvf_prev is None else self._pvf_prev
        self._pvf_prev = pvf[:, 0].copy()
        d = np.diff(np.concatenate([prev[:, None], pvf], axis=1), axis=1)   # (n, H): edge at t+k
        sgn = np.where(on, -1.0, 1.0)                                # an on-home wants a PV drop
        edge = sgn[:, None] * d >= self.align_edge                   # (n, H) compensating edges
        rise = np.where(self._rate_known[0], self._rate[0], 0.0)
        fall = np.where(self._rate_known[1], -self._rate[1], 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            # minutes until the bound (natural switch) and until the slack beyond it is used
            eta = np.where(on, np.where(fall > 1e-4, (t - low) / fall, np.inf),
                           np.where(rise > 1e-4, (high - t) / rise, np.inf))
            last = np.where(on, np.where(fall > 1e-4, (t - low + self.align_cold_c) / fall, 0.0),
                            np.where(rise > 1e-4, (high + self.align_hot_c - t) / rise, 0.0))
        k = np.arange(pvf.shape[1])[None, :]
        ok = edge & (k >= eta[:, None] - self.align_early_min) & (k <= last[:, None])
        now = ok[:, 0]
        later = ok[:, 1:].any(axis=1)
        past_slack = np.where(on, t <= low - self.align_cold_c, t >= high + self.align_hot_c)
        # switch now at an edge; wait (hold) for a coming edge unless the slack is used up
        return np.where(now, ~on, np.where(later & ~past_slack, on, wish))

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        obs = np.asarray(observations, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] != OBS_DIM:
            raise ValueError(f"observations must have shape (n, {OBS_DIM}), got {obs.shape}")
        t = denormalize_temperature(obs[:, T_IN])
        low = denormalize_temperature(obs[:, COMFORT_LOW.start])
        high = denormalize_temperature(obs[:, COMFORT_HIGH.start])
        on = obs[:, AC_ON] >= 0.5
        shift = 0.0
        if self.volt_gain:
            v = denormalize_voltage(obs[:, V_BUS])
            if self._v_avg is None:
                self._v_avg = v.copy()
            else:
                jump = v - self._v_prev
                tap = np.abs(jump) >= self.tap_jump_pu
                self._v_avg = np.where(tap, self._v_avg + jump, self._v_avg)
                self._v_avg += (v - self._v_avg) / self.volt_tau
            self._v_prev = v
            shift = np.clip(-self.volt_gain * (v - self._v_avg), -self.volt_clip_c, self.volt_clip_c)
        widen = 0.0
        if self.quiet_var > 0:
            var = np.abs(np.diff(obs[:, PV_FRACTION], axis=1)).sum(axis=1)     # (n,) over 30 min
            widen = np.where(var >= self.quiet_var, self.quiet_widen_c, 0.0)
        on_at = high + self.widen_hot_c + shift + widen
        off_at = low - self.widen_cold_c + shift - widen
        wish = np.where(t >= on_at, True, np.where(t <= off_at, False, on))
        if self.on_period > 0:
            minute = int(round(float(obs[0, TIME_OF_DAY]) * STEPS_PER_DAY))
            my_slot = (minute - self._phase) % self.on_period == 0
            go_on = ~on & ((my_slot & (t >= high - self.on_early_c)) | (t >= high + self.on_hot_slack_c))
            wish = np.where(on, t > low - self.widen_cold_c + shift, go_on)
        if self.slot_min > 1:
            minute = int(round(float(obs[0, TIME_OF_DAY]) * STEPS_PER_DAY))
            if (minute - self.phase) % self.slot_min != 0:
                wish = on
        if self.pv_gain > 0:
            pv0 = obs[:, PV_FRACTION.start]
            if self._pv0_prev is not None:
                d = pv0 - self._pv0_prev
                band = high - low
                u = self._rng.random(len(t))
                q = np.minimum(1.0, self.pv_gain * np.abs(d))
                free = obs[:, LOCKED] < 0.5
                off_now = on & free & (d < 0) & (t <= low + self.pv_elig_frac * band) & (u < q)
                on_now = ~on & free & (d > 0) & (t >= high - self.pv_elig_frac * band) & (u < q)
                wish = np.where(off_now, False, np.where(on_now, True, wish))
            self._pv0_prev = pv0.copy()
        if self.align_edge > 0:
            wish = self._align(obs, t, low, high, on, wish)
        return wish.astype(np.int64)


# -- the first coordinator (superseded by agents/coordinator.py) -----------------------------
from gridhvac_env.agents.coordinator import CoordinatorAgent as _Shipped  # noqa: E402
from gridhvac_env.observation import T_OUT  # noqa: E402


class CoordinatorV1Agent(BatchAgent):
    """Per-load pairing with band-position pools: must at the slack, due homes pair with the
    due/voluntary home that best cancels them (voluntary: within ``early_on_frac`` /
    ``early_off_frac`` of the band from its bound), otherwise wait up to the slack."""

    def __init__(self, homes, hot_slack_c=0.3, cold_slack_c=0.3, early_frac=0.3, pv_kw_by_load=None,
                 pair_tol=0.25, early_on_frac=None, early_off_frac=None, vol_on_penalty=0.0,
                 vol_off_penalty=0.0):
        super().__init__(homes)
        self._power = _Shipped(homes, pv_kw_by_load=pv_kw_by_load)     # nameplate kW, PV kW, groups
        self.hot_slack_c, self.cold_slack_c, self.pair_tol = float(hot_slack_c), float(cold_slack_c), float(pair_tol)
        self.early_on_frac = float(early_frac if early_on_frac is None else early_on_frac)
        self.early_off_frac = float(early_frac if early_off_frac is None else early_off_frac)
        self.vol_on_penalty, self.vol_off_penalty = float(vol_on_penalty), float(vol_off_penalty)
        self.reset()

    def reset(self, seed=None):
        self._pvf_prev = None

    def act_array(self, observations):
        obs = np.asarray(observations, dtype=np.float64)
        t = denormalize_temperature(obs[:, T_IN])
        low = denormalize_temperature(obs[:, COMFORT_LOW.start])
        high = denormalize_temperature(obs[:, COMFORT_HIGH.start])
        on = obs[:, AC_ON] >= 0.5
        free = obs[:, LOCKED] < 0.5
        p = self._power.ac_kw(denormalize_temperature(obs[:, T_OUT.start]))
        band = high - low
        up_due = ~on & free & (t >= high)
        down_due = on & free & (t <= low)
        up_must = up_due & (t >= high + self.hot_slack_c)
        down_must = down_due & (t <= low - self.cold_slack_c)
        up_vol = ~on & free & ~up_due & (t >= high - self.early_on_frac * band)
        down_vol = on & free & ~down_due & (t <= low + self.early_off_frac * band)
        urgency = np.where(on, low - t, t - high)
        pvf = obs[:, PV_FRACTION.start]
        act = on.copy()
        for g, rows in enumerate(self._power.groups):
            target = 0.0
            if self._power.pv_kw is not None and self._pvf_prev is not None:
                target = self._power.pv_kw[g] * (pvf[rows[0]] - self._pvf_prev[rows[0]])
            self._decide(rows, p, up_due, down_due, up_must, down_must, up_vol, down_vol, urgency, target, act)
        self._pvf_prev = pvf
        return act.astype(np.int64)

    def _decide(self, rows, p, up_due, down_due, up_must, down_must, up_vol, down_vol, urgency, target, act):
        sign = np.where(act[rows], -1.0, 1.0)
        taken = np.zeros(rows.size, dtype=bool)
        must = (up_must | down_must)[rows]
        taken |= must
        net = float((sign * p[rows])[must].sum())
        due = ((up_due | down_due)[rows]) & ~must
        vol = (up_vol | down_vol)[rows]
        pr = p[rows]
        pen = np.where(due, 0.0, np.where(sign > 0, self.vol_on_penalty, self.vol_off_penalty))
        for i in np.flatnonzero(due)[np.argsort(-urgency[rows][due], kind="stable")]:
            if taken[i]:
                continue
            s = sign[i]
            err = net - target
            if abs(err + s * pr[i]) <= abs(err):
                taken[i] = True
                net += s * pr[i]
                continue
            partners = np.flatnonzero(~taken & (due | vol) & (sign == -s))
            if partners.size:
                new_err = np.abs(err + s * pr[i] - s * pr[partners])
                j = partners[np.argmin(new_err + pen[partners] * pr[i] + 1e-9 * ~due[partners])]
                if abs(err + s * pr[i] - s * pr[j]) <= abs(err) + self.pair_tol * pr[i]:
                    taken[i] = taken[j] = True
                    net += s * pr[i] - s * pr[j]
        while True:
            err = net - target
            cand = np.flatnonzero(~taken & (due | vol) & (sign == -np.sign(err)))
            if not cand.size or err == 0:
                break
            gain = np.abs(err) - np.abs(err + sign[cand] * pr[cand])
            k = int(np.argmax(gain - pen[cand] * pr[cand]))
            if gain[k] <= 0:
                break
            taken[cand[k]] = True
            net += sign[cand[k]] * pr[cand[k]]
        act[rows[taken]] = ~act[rows[taken]]
