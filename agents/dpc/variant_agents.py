"""The DPC variants as agents (built-in names ``dpc-phase``, ``dpc-prop``, ``dpc-stochastic``,
``dpc-grid``; what each changes: :mod:`gridhvac_env.agents.dpc.variants`).

``prop`` and ``grid`` only run their own trained policy (:class:`DPCAgent` with that variant).
``phase`` and ``stochastic`` run the default policy and change what happens around it, with
per-home random streams seeded by ``(reset seed, crc32(agent id), variant tag)`` (as the
``dithered`` baseline), so a home's draws do not depend on the other homes and the same seed
gives the same actions bit for bit. Each home still reads only its own observation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS, STEPS_PER_DAY
from gridhvac_env.seeding import HomeStream, home_stream_seed

from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.dpc.agent import DPCAgent, _sigmoid
from gridhvac_env.agents.dpc.variants import PHASE_MAX_MIN

H = HORIZON_STEPS
PHASE_TAG, STOCHASTIC_TAG = HomeStream.VARIANT_PHASE, HomeStream.VARIANT_STOCHASTIC
"""Third entropy word of the per-home streams (keeps them apart from other agents' streams)."""


def minute_of_day(observations: np.ndarray) -> int:
    """The minute of day (0..1439) of an observation batch (its ``time_of_day`` column)."""
    return int(round(float(observations[0, ob.TIME_OF_DAY]) * STEPS_PER_DAY)) % STEPS_PER_DAY


class DPCPropAgent(DPCAgent):
    """DPC whose policy was trained on the load's PV fraction (``dpc-prop``)."""

    variant_name = "prop"


class DPCGridAgent(DPCAgent):
    """DPC whose policy was trained jointly for the homes of a load, with a loss on the load's
    aggregate step (``dpc-grid``); reads the PV fraction and the home's present AC state."""

    variant_name = "grid"


class DPCPhaseAgent(DPCAgent):
    """The default DPC fed its PV signal delayed by a per-home offset (``dpc-phase``).

    Home h draws its offset d_h uniformly from 0..`max_offset_min` minutes at ``reset(seed)``
    (fixed for the episode) and sees the binary signal of minutes t − d_h ... t − d_h + 29
    instead of t ... t + 29: the first d_h values come from the signals it observed in the last
    minutes (kept by the agent), the rest from the present forecast. Before it has observed
    d_h minutes (start of an episode, or a jump in the clock) the oldest signal it knows is
    held back in time.
    """

    variant_name = "phase"

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], weights_dir: str | Path | None = None,
                 max_offset_min: int = PHASE_MAX_MIN):
        super().__init__(homes, weights_dir)
        if not 0 <= int(max_offset_min) <= 24 * 60:
            raise ValueError(f"max_offset_min must be in 0..1440, got {max_offset_min}")
        self.max_offset_min = int(max_offset_min)
        self._obs = np.empty((len(self.homes), ob.OBS_DIM), dtype=np.float32)
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        """New episode: draw every home's offset (None -> seed 0) and forget the past signal."""
        seed = 0 if seed is None else int(seed)
        self.offsets_min = np.array([np.random.default_rng([*home_stream_seed(seed, a), PHASE_TAG])
                                     .integers(0, self.max_offset_min + 1) for a in self.agent_ids],
                                    dtype=np.int64)                                  # (n,)
        self._history: np.ndarray | None = None   # (n, D) signal observed at t − D ... t − 1
        self._last_minute: int | None = None
        d = self.max_offset_min
        self._take = (d - self.offsets_min)[:, None] + np.arange(H)[None, :]         # (n, H)

    def delayed_signal(self, observations: np.ndarray) -> np.ndarray:
        """(n, H) PV signal of minutes t − d_h ... t − d_h + H − 1; updates the kept past."""
        obs = np.asarray(observations, dtype=np.float32)
        if obs.ndim != 2 or obs.shape != (len(self.homes), ob.OBS_DIM):
            raise ValueError(f"observations must be ({len(self.homes)}, {ob.OBS_DIM}), got {obs.shape}")
        now = obs[:, ob.PV_SIGNAL]                                                  # (n, H)
        minute = minute_of_day(obs)
        d = self.max_offset_min
        if self._history is None or self._last_minute is None or minute != (self._last_minute + 1) % STEPS_PER_DAY:
            self._history = np.repeat(now[:, :1], d, axis=1)                        # (n, D)
        ext = np.concatenate([self._history, now], axis=1)                          # (n, D + H)
        self._history = ext[:, 1:d + 1].copy()
        self._last_minute = minute
        return np.take_along_axis(ext, self._take, axis=1)

    def _shifted(self, observations: np.ndarray) -> np.ndarray:
        self._obs[...] = observations
        self._obs[:, ob.PV_SIGNAL] = self.delayed_signal(observations)
        return self._obs

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """On/off (n_homes,) of the default policy on the delayed PV signals."""
        return super().act_array(self._shifted(observations))


class DPCStochasticAgent(DPCAgent):
    """The default DPC with stochastic rounding (``dpc-stochastic``): home h turns its AC on in
    minute t if U[h, t] < classifier output, U uniform on [0, 1) drawn per home and minute of
    day at ``reset(seed)``; the threshold 0.5 is replaced by a random one."""

    variant_name = "stochastic"

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], weights_dir: str | Path | None = None):
        super().__init__(homes, weights_dir)
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        """New episode: draw every home's uniforms for the day's minutes (None -> seed 0)."""
        seed = 0 if seed is None else int(seed)
        u = np.stack([np.random.default_rng([*home_stream_seed(seed, a), STOCHASTIC_TAG]).random(STEPS_PER_DAY)
                      for a in self.agent_ids]).astype(np.float32)                   # (n, T)
        self._uniform_sorted = np.ascontiguousarray(u[self._perm])                   # rows by archetype

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """On/off (n_homes,) int64: Bernoulli(classifier output) with the home's own uniform."""
        p = _sigmoid(self._pre_activation(observations)[:, 0].copy())               # (n,) sorted rows
        on = self._uniform_sorted[:, minute_of_day(observations)] < p
        out = np.empty(len(self.homes), dtype=np.int64)
        out[self._perm] = on
        return out
