"""The dithered thermostat: the deadband rule with a random delay on every switch (a baseline).

Every home runs :class:`~gridhvac_env.agents.deadband.DeadbandAgent`'s rule on its own
observation. When that rule would switch the AC (on at the upper comfort bound, off at the
lower one), the switch is requested only after a random whole number of minutes drawn
uniformly from ``0 .. max_delay_min``, independently for every switch and every home. While
a switch is pending the AC keeps its state; once due it is requested every minute until the
compressor lockout lets it through. No PV or grid input: it is the simplest
desynchronized thermostat, the reference a grid-helping controller must beat.

Randomness is per home: ``reset(seed)`` gives home ``h`` its own stream, seeded by
``(seed, crc32(agent id))`` (:func:`gridhvac_env.seeding.home_stream_seed`), so a home's delays do not depend on which other homes the agent
controls, and the same seed gives the same actions bit for bit.
"""

from __future__ import annotations

import numpy as np

from gridhvac_env.agents.base import BatchAgent, HomeInfo
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.observation import AC_ON
from gridhvac_env.seeding import home_stream_seed

DEFAULT_MAX_DELAY_MIN = 3
"""Longest delay of a switch (minutes); the delay is uniform on 0..max inclusive."""
DRAW_BLOCK = 128
"""Delays drawn per home at a time (a day has about 40 switches per home)."""


class DitheredAgent(BatchAgent):
    """Deadband thermostat with an independent uniform 0..`max_delay_min` minute delay on
    every switch, seeded per home (see module docstring).

    Parameters
    ----------
    homes:
        The homes in environment order (``env.agent_metadata()``).
    max_delay_min:
        Longest delay in whole minutes (>= 0; 0 is the plain deadband thermostat).
    """

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...],
                 max_delay_min: int = DEFAULT_MAX_DELAY_MIN):
        super().__init__(homes)
        if isinstance(max_delay_min, bool) or not isinstance(max_delay_min, (int, np.integer)) \
                or max_delay_min < 0:
            raise ValueError(f"max_delay_min must be an int >= 0, got {max_delay_min!r}")
        self.max_delay_min = int(max_delay_min)
        self._deadband = DeadbandAgent(self.homes)
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        """New episode: clear pending switches and reseed every home's stream (None -> 0)."""
        seed = 0 if seed is None else int(seed)
        n = len(self.homes)
        self._rngs = [np.random.default_rng(home_stream_seed(seed, a)) for a in self.agent_ids]
        self._table = np.empty((n, 0), dtype=np.int64)        # (n, drawn) delays, minutes
        self._draw_more()
        self._used = np.zeros(n, dtype=np.int64)               # (n,) delays consumed
        self._pending = np.zeros(n, dtype=bool)                # (n,) a switch is waiting
        self._wait = np.zeros(n, dtype=np.int64)               # (n,) minutes left to wait

    def _draw_more(self) -> None:
        block = np.stack([g.integers(0, self.max_delay_min + 1, DRAW_BLOCK) for g in self._rngs]) \
            if self._rngs else np.empty((0, DRAW_BLOCK), dtype=np.int64)
        self._table = np.concatenate([self._table, block], axis=1)

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """Actions (n_agents,) int64 in {0, 1} from observations (n_agents, 155) float32."""
        wish = self._deadband.act_array(observations).astype(bool)      # (n,) validates obs
        ac_on = np.asarray(observations)[:, AC_ON] >= 0.5                # (n,)
        wants = wish != ac_on
        self._pending &= wants                 # the switch happened (or is no longer wanted)
        new = wants & ~self._pending
        if new.any():
            rows = np.flatnonzero(new)
            if self._used[rows].max() >= self._table.shape[1]:
                self._draw_more()
            self._wait[rows] = self._table[rows, self._used[rows]]
            self._used[rows] += 1
            self._pending[rows] = True
        due = self._pending & (self._wait <= 0)
        waiting = self._pending & ~due
        self._wait[waiting] -= 1
        return np.where(due, wish, ac_on).astype(np.int64)

    @property
    def delays_drawn_min(self) -> tuple[np.ndarray, ...]:
        """Delays (minutes) of the switches started so far this episode, one array per home."""
        return tuple(self._table[i, :u].copy() for i, u in enumerate(self._used))
