"""Per-load coordinator (the ``coordinated`` track): the homes of one feeder load switch in pairs.

One controller per residential load sees all its homes' observations (``HomeInfo.load``
groups them) and decides, every minute, which of them switch, so that the load's AC power
changes by a *target* amount: the change of the load's PV power this minute (cancelling it
in the net load), or zero. It is a thermostatically-controlled-load aggregator in the line of
the priority-stack / queue controllers (Lu & Chassin 2004; Callaway 2009; Mathieu, Koch &
Callaway 2013): the order in which homes switch is set by how close each is to its bound,
but here no home is ever pushed far from the deadband's own timing:

1. *Must*: a home past its bound by more than the slack (``hot_slack_c`` above the upper
   bound while off, ``cold_slack_c`` below the lower one while on) switches.
2. *Due*: a home past its bound, most urgent first, switches if that moves the load toward
   the target; else together with a *partner* switching the other way (another due home, or
   a *voluntary* one: predicted to reach its own bound within ``early_on_min`` /
   ``early_off_min`` minutes); else it waits, but only while a partner is predicted to
   become due before its slack runs out (or while it is less than ``blind_hot_c`` past
   the upper bound); otherwise it switches alone, like the deadband would.
3. The remaining gap to the target is closed with due or voluntary homes.

Predictions use each home's own heating and cooling rates, learned from its last minutes
(exponential average). A home inside its compressor lockout (observation column ``locked``)
is never asked to switch. The AC power of a home is its archetype's nameplate (public, like
``HomeInfo.weight``) at the observed outdoor temperature, times its weight; the PV of a
load is its PV fraction (observed) times the PV nameplate of the load (``pv_kw_by_load``; by
default the table of the feeder the homes' loads belong to, :func:`feeder_of_loads` and
:func:`feeder_pv_kw`: published input data, like ``HomeInfo``, so it works on any shipped feeder).

The parameters were chosen on training days (never the evaluation days); see
docs/controllers.md for the measured effect of each.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from gridhvac_env.agents.base import COORDINATED, BatchAgent, HomeInfo, thermostat_view
from gridhvac_env.homes import archetype_params, capacity_multiplier, eir_multiplier
from gridhvac_env.observation import LOCKED, PV_FRACTION, T_OUT, denormalize_temperature
from gridhvac_env.types import FeederSpec

FEEDER_PV = "feeder"
"""``pv_kw_by_load`` default: the PV nameplate of the feeder table the homes' loads are in."""

MIN_RATE_C_PER_MIN = 1e-4
"""Heating/cooling rates below this (°C/min) count as unknown: no prediction from them."""


def feeder_pv_kw(feeder: str | FeederSpec) -> dict[str, float]:
    """PV nameplate (kW, all PV systems of the load) of every residential load of `feeder`
    (a shipped feeder's name or its FeederSpec)."""
    from gridhvac_env.grid.build import load_feeder_tables

    t = load_feeder_tables(feeder)
    kw = np.bincount(t.pv_load_index, weights=t.pv_kw_rated, minlength=len(t.load_names))
    return {name: float(v) for name, v in zip(t.load_names, kw)}


def feeder_of_loads(loads: Sequence[str]) -> str | None:
    """The shipped feeder whose residential-load table holds every load of `loads` (else the
    one holding most of them; None if none holds any). ValueError if several hold them all
    (then give ``pv_kw_by_load`` explicitly)."""
    from gridhvac_env.grid.build import load_feeder_tables
    from gridhvac_env.paths import feeder_names

    wanted = set(loads)
    held = {name: len(wanted & set(load_feeder_tables(name).load_names)) for name in feeder_names()}
    full = [name for name, k in held.items() if k == len(wanted)]
    if len(full) > 1:
        raise ValueError(f"the loads {sorted(wanted)[:5]} belong to several feeders ({', '.join(full)}); "
                         "give pv_kw_by_load (a feeder name or a mapping load -> kW)")
    best = max(held, key=held.get, default=None)
    return full[0] if full else (best if best is not None and held[best] > 0 else None)


class HomeRates:
    """Each home's own air-temperature rate while off (heating) and on (cooling), °C/min,
    as an exponential average over the minutes it held its state (vectorized over homes)."""

    def __init__(self, n: int, alpha: float):
        self.alpha = alpha
        self.rate = np.zeros((2, n))                 # rows: off, on
        self.known = np.zeros((2, n), dtype=bool)
        self._t_prev: np.ndarray | None = None
        self._on_prev: np.ndarray | None = None

    def update(self, t_c: np.ndarray, on: np.ndarray) -> None:
        """Learn from the minute that ended at `t_c` (n,) with AC state `on` (n,)."""
        if self._t_prev is not None:
            held = on == self._on_prev
            r = t_c - self._t_prev
            for state in (0, 1):
                m = held & (on == bool(state))
                avg = np.where(self.known[state], (1 - self.alpha) * self.rate[state] + self.alpha * r, r)
                self.rate[state] = np.where(m, avg, self.rate[state])
                self.known[state] |= m
        self._t_prev, self._on_prev = t_c, on

    def minutes_to(self, gap_c: np.ndarray, on: np.ndarray) -> np.ndarray:
        """Minutes until a home moves `gap_c` (°C, >= 0) in the direction of its present state
        (down while on, up while off); inf where the rate is unknown or too small."""
        speed = np.where(on, -self.rate[1], self.rate[0])
        ok = np.where(on, self.known[1], self.known[0]) & (speed > MIN_RATE_C_PER_MIN)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(ok, gap_c / np.where(ok, speed, 1.0), np.inf)


class CoordinatorAgent(BatchAgent):
    """Pairs the homes' switches within each feeder load (see module docstring).

    Parameters
    ----------
    homes:
        The homes in environment order (``env.agent_metadata()``).
    hot_slack_c, cold_slack_c:
        How far (°C) past its upper / lower bound a home may wait for a partner.
    early_on_min, early_off_min:
        A home predicted to reach its upper / lower bound within this many minutes may switch
        early as a partner (early on costs energy, early off saves it).
    blind_hot_c:
        A due home past its upper bound by less than this waits even when no partner is
        predicted (the coarse loads of the ``paper`` layout find one more often that way).
    pv_kw_by_load:
        PV nameplate per load (kW): ``"feeder"`` (default) = the table of the shipped feeder
        the homes' loads belong to (:func:`feeder_of_loads`); a feeder name or FeederSpec; a
        mapping load -> kW; or None: no PV tracking (target 0). Loads without a nameplate are
        not tracked (warning).
    predict_partner:
        Wait for a partner only when one is predicted (False: always wait up to the slack).
    pair_tol:
        A pair is accepted if it worsens the mismatch by at most this fraction of the due
        home's kW.
    rate_alpha:
        Weight of the newest minute in the rate averages.
    """

    track = COORDINATED     # one controller per load sees all its homes

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], hot_slack_c: float = 0.3,
                 cold_slack_c: float = 0.1, early_on_min: float = 5.0, early_off_min: float = 10.0,
                 blind_hot_c: float = 0.1, pv_kw_by_load: Mapping[str, float] | FeederSpec | str | None = FEEDER_PV,
                 predict_partner: bool = True, pair_tol: float = 0.25, rate_alpha: float = 0.3):
        super().__init__(homes)
        if not self.homes:
            raise ValueError("CoordinatorAgent needs at least one home")
        for name, value in (("hot_slack_c", hot_slack_c), ("cold_slack_c", cold_slack_c),
                            ("early_on_min", early_on_min), ("early_off_min", early_off_min),
                            ("blind_hot_c", blind_hot_c), ("pair_tol", pair_tol)):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not 0 < rate_alpha <= 1:
            raise ValueError(f"rate_alpha must be in (0, 1], got {rate_alpha!r}")
        self.hot_slack_c, self.cold_slack_c = float(hot_slack_c), float(cold_slack_c)
        self.early_on_min, self.early_off_min = float(early_on_min), float(early_off_min)
        self.blind_hot_c, self.predict_partner = float(blind_hot_c), bool(predict_partner)
        self.pair_tol, self.rate_alpha = float(pair_tol), float(rate_alpha)
        self.load_names: tuple[str, ...] = tuple(dict.fromkeys(h.load for h in self.homes))
        where = {name: g for g, name in enumerate(self.load_names)}
        self.load_index = np.array([where[h.load] for h in self.homes], dtype=np.int64)   # (n,)
        self.groups = [np.flatnonzero(self.load_index == g) for g in range(len(self.load_names))]
        params = archetype_params(np.array([h.archetype for h in self.homes]))
        self._elec_rated_w = params.ac_capacity_w / params.ac_cop                   # (n,) W
        self._fan_w = params.fan_w                                                   # (n,) W
        self.weight = np.array([h.weight for h in self.homes], dtype=float)          # (n,)
        self.pv_kw = self._pv_nameplate(pv_kw_by_load)                              # (L,) or None
        self.reset()

    def _pv_nameplate(self, pv_kw_by_load: Mapping[str, float] | FeederSpec | str | None) -> np.ndarray | None:
        if pv_kw_by_load is None:
            return None
        if isinstance(pv_kw_by_load, str) and pv_kw_by_load == FEEDER_PV:
            feeder = feeder_of_loads(self.load_names)
            table = {} if feeder is None else feeder_pv_kw(feeder)
        elif isinstance(pv_kw_by_load, (str, FeederSpec)):
            table = feeder_pv_kw(pv_kw_by_load)
        else:
            table = dict(pv_kw_by_load)
        missing = [name for name in self.load_names if name not in table]
        if missing:
            warnings.warn(f"CoordinatorAgent: no PV nameplate for loads {missing[:5]}; their PV is "
                          "not tracked", stacklevel=3)
        kw = np.array([float(table.get(name, 0.0)) for name in self.load_names])
        if not np.isfinite(kw).all() or (kw < 0).any():
            raise ValueError("pv_kw_by_load must give finite kW >= 0")
        return kw

    def reset(self, seed: int | None = None) -> None:
        """New episode: forget the learned rates and the last PV reading (deterministic)."""
        self._rates = HomeRates(len(self.homes), self.rate_alpha)
        self._pvf_prev: np.ndarray | None = None

    def ac_kw(self, t_out_c: np.ndarray) -> np.ndarray:
        """(n,) kW a home's switch moves: nameplate AC power at `t_out_c` (n,) °C x weight."""
        w = self._elec_rated_w * capacity_multiplier(t_out_c) * eir_multiplier(t_out_c) + self._fan_w
        return self.weight * (w / 1000.0)

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """Actions (n_agents,) int64 in {0, 1} from observations (n_agents, 155) float32."""
        obs, t, low, high, on = thermostat_view(observations, len(self.homes))   # (n,) °C, bool
        free = obs[:, LOCKED] < 0.5
        self._rates.update(t, on)
        p = self.ac_kw(denormalize_temperature(obs[:, T_OUT.start]))      # (n,) kW
        past = np.where(on, low - t, t - high)                 # °C past the bound (>= 0: due)
        slack = np.where(on, self.cold_slack_c, self.hot_slack_c)
        due = free & (past >= 0)
        must = due & (past >= slack)
        eta = self._rates.minutes_to(np.maximum(-past, 0.0), on)          # to the bound
        slack_left = self._rates.minutes_to(slack - past, on)              # to the slack's end
        slack_left = np.where(np.isfinite(slack_left), slack_left, 0.0)
        vol = free & ~due & (eta <= np.where(on, self.early_off_min, self.early_on_min))
        blind = np.where(on, 0.0, self.blind_hot_c)
        sign = np.where(on, -1.0, 1.0)                         # kW direction of a switch
        pvf = obs[:, PV_FRACTION.start]                        # (n,) PV fraction this minute
        target = np.zeros(len(self.load_names))                # (L,) kW
        if self.pv_kw is not None and self._pvf_prev is not None:
            first = [g[0] for g in self.groups]
            target = self.pv_kw * (pvf[first] - self._pvf_prev[first])
        self._pvf_prev = pvf
        busy = np.bincount(self.load_index, weights=(due | vol), minlength=len(self.load_names)) > 0
        flip = np.zeros(len(self.homes), dtype=bool)
        for g in np.flatnonzero(busy):                         # idle loads: nothing to decide
            rows = self.groups[g]
            flip[rows] = self._decide(p[rows], sign[rows], due[rows], must[rows], vol[rows],
                                      past[rows], eta[rows], slack_left[rows], blind[rows],
                                      float(target[g]))
        return (on ^ flip).astype(np.int64)

    def _decide(self, p, sign, due, must, vol, past, eta, slack_left, blind, target) -> np.ndarray:
        """Which homes of one load switch, (m,) bool; arguments are the load's rows."""
        taken = must.copy()
        net = float((sign * p)[must].sum())                    # kW change chosen so far
        waiting = due & ~must
        for i in np.flatnonzero(waiting)[np.argsort(-past[waiting], kind="stable")]:
            if taken[i]:
                continue
            s, err = sign[i], net - target
            if abs(err + s * p[i]) <= abs(err):                # moves toward the target alone
                taken[i] = True
                net += s * p[i]
                continue
            partners = np.flatnonzero(~taken & (due | vol) & (sign == -s))
            if partners.size:
                j = partners[np.argmin(np.abs(err + s * p[i] - s * p[partners]))]
                if abs(err + s * p[i] - s * p[j]) <= abs(err) + self.pair_tol * p[i]:
                    taken[i] = taken[j] = True
                    net += s * (p[i] - p[j])
                    continue
            if self.predict_partner:
                coming = ~taken & (sign == -s) & (eta <= slack_left[i]) & (p >= 0.5 * p[i])
                if not coming.any() and past[i] >= blind[i]:   # nobody to wait for: go alone
                    taken[i] = True
                    net += s * p[i]
        while True:                                            # close the gap to the target
            err = net - target
            cand = np.flatnonzero(~taken & (due | vol) & (sign == -np.sign(err)))
            if err == 0 or not cand.size:
                break
            gain = abs(err) - np.abs(err + sign[cand] * p[cand])
            k = int(np.argmax(gain))
            if gain[k] <= 0:
                break
            taken[cand[k]] = True
            net += sign[cand[k]] * p[cand[k]]
        return taken
