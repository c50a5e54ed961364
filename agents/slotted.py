"""Slotted thermostat (the ``autonomous`` track): each home decides from its own observation only.

Three rules on top of the deadband thermostat:

1. **Slots.** A thermostat switch (on at the upper bound, off at the lower one, each widened
   by ``widen_c``) is made only at a slot minute, when the minute of day (the observation's
   clock) is a multiple of ``slot_min``. Between slots the homes' AC load does not move, and
   at a slot the switches of many homes fall together, turn-ons cancelling turn-offs.
2. **Stochastic PV response.** In any minute, when the PV fraction of the home's load (the
   observation's present ``pv_fraction``) falls, a home that is on, unlocked and in the
   lower ``pv_elig_frac`` of its band switches off with probability
   ``min(1, pv_gain x |change|)``; when it rises, a home that is off, unlocked and in the
   upper part switches on with that probability. Each home draws its own random numbers, so
   the homes of a load answer a PV step in proportion to it instead of all together.
3. **Widened band** by ``widen_c`` on both sides: fewer, longer cycles (energy-neutral to
   first order, a little above the upper bound at worst).

Randomness is per home (stream seeded by ``(seed, crc32(agent id))``, one uniform per minute
of day, drawn at ``reset``), so the same seed gives the same actions bit for bit and a home's
draws do not depend on the other homes. The parameters were chosen on training days; see
docs/controllers.md for the measured table and the variants that failed.
"""

from __future__ import annotations

import numpy as np

from gridhvac_env.agents.base import BatchAgent, HomeInfo, thermostat_view
from gridhvac_env.seeding import home_stream_seed
from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.observation import LOCKED, PV_FRACTION, TIME_OF_DAY


def minute_of_day(observations: np.ndarray) -> int:
    """The minute of day (0..1439) an observation batch is for (its ``time_of_day`` column)."""
    return int(round(float(observations[0, TIME_OF_DAY]) * STEPS_PER_DAY)) % STEPS_PER_DAY


class SlottedAgent(BatchAgent):
    """Deadband thermostat switching at shared slot minutes, plus a stochastic PV response
    (see module docstring).

    Parameters
    ----------
    homes:
        The homes in environment order (``env.agent_metadata()``).
    slot_min:
        Minutes between slots (1: every minute, no slots).
    widen_c:
        °C added beyond both comfort bounds before a thermostat switch.
    pv_gain:
        Switch probability per unit change of the PV fraction (0: no PV response).
    pv_elig_frac:
        Part of the band (from the bound the home is heading to) in which it answers PV.
    """

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], slot_min: int = 6,
                 widen_c: float = 0.1, pv_gain: float = 1.0, pv_elig_frac: float = 0.3):
        super().__init__(homes)
        if isinstance(slot_min, bool) or not isinstance(slot_min, (int, np.integer)) or slot_min < 1:
            raise ValueError(f"slot_min must be an int >= 1, got {slot_min!r}")
        for name, value in (("widen_c", widen_c), ("pv_gain", pv_gain)):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not 0 <= pv_elig_frac <= 1:
            raise ValueError(f"pv_elig_frac must be in [0, 1], got {pv_elig_frac!r}")
        self.slot_min, self.widen_c = int(slot_min), float(widen_c)
        self.pv_gain, self.pv_elig_frac = float(pv_gain), float(pv_elig_frac)
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        """New episode: draw every home's uniforms for the day's minutes (None -> seed 0)."""
        seed = 0 if seed is None else int(seed)
        self._uniform = np.stack([np.random.default_rng(home_stream_seed(seed, a)).random(STEPS_PER_DAY)
                                  for a in self.agent_ids]) if self.homes else np.empty((0, STEPS_PER_DAY))
        self._pvf_prev: np.ndarray | None = None               # (n,) PV fraction last minute

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """Actions (n_agents,) int64 in {0, 1} from observations (n_agents, 155) float32."""
        obs, t, low, high, on = thermostat_view(observations, len(self.homes))   # (n,) °C, bool
        minute = minute_of_day(obs)
        act = on.copy()
        if minute % self.slot_min == 0:                        # thermostat switches, widened
            act = np.where(t >= high + self.widen_c, True, np.where(t <= low - self.widen_c, False, on))
        pvf = obs[:, PV_FRACTION.start]
        if self.pv_gain > 0 and self._pvf_prev is not None:
            change = pvf - self._pvf_prev
            band = high - low
            answer = (self._uniform[:, minute] < self.pv_gain * np.abs(change)) & (obs[:, LOCKED] < 0.5)
            off_now = answer & on & (change < 0) & (t <= low + self.pv_elig_frac * band)
            on_now = answer & ~on & (change > 0) & (t >= high - self.pv_elig_frac * band)
            act = np.where(off_now, False, np.where(on_now, True, act))
        self._pvf_prev = pvf
        return act.astype(np.int64)
