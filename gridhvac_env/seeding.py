"""Named random streams: every seeded draw of the package, from one seed and a stream's tag.

A stream is ``SeedSequence([seed, <tag>, *keys])`` (or ``[seed, *keys, <tag>]`` where the
stream was laid out that way: :data:`STREAMS` says where each tag goes). The tags are fixed
integers: changing one changes every number drawn from its stream.

=====================  =====  ==========================================================
stream                 tag    draws
=====================  =====  ==========================================================
``INITIAL_STATE``      1      ETP homes' start of day (air in the comfort band)
``BASELOAD``           2      occupants and appliance schedules of the base load
``DPC_DATA``           4      the DPC trainer's episodes and home draws
``SCHEDULE``           7      a home's random setpoint schedule of a day (validation)
``OCHRE``              12     one OCHRE dwelling's own seed
``PV_SPREAD``          0x5EED5  rooftop PV offsets of ``pv_timing="spread"``
=====================  =====  ==========================================================

:func:`home_stream_seed` is a home's stream of an agent: the episode seed and a stable hash
of the home's id, so a home's draws do not depend on which other homes an agent controls; an
agent with several draws per home appends a :class:`HomeStream` tag
(``[*home_stream_seed(seed, id), tag]``; the dithered thermostat and PPO's sampling use the
untagged stream).
"""

from __future__ import annotations

import zlib
from enum import IntEnum

import numpy as np

__all__ = ["HomeStream", "Stream", "home_stream_seed", "stream_rng", "stream_seed"]


class Stream(IntEnum):
    """The tag of each named stream (module docstring)."""

    INITIAL_STATE = 1
    BASELOAD = 2
    DPC_DATA = 4
    SCHEDULE = 7
    OCHRE = 12
    PV_SPREAD = 0x5EED5


class HomeStream(IntEnum):
    """The tags appended to a home's stream by the agents that draw more than one thing."""

    VARIANT_PHASE = 1          # DPC variants: a home's fixed phase offset
    VARIANT_STOCHASTIC = 2     # DPC variants: the stochastic variant's uniforms
    FEEDER_PHASE = 3           # the feeder-aware DPC policy: a home's phase offset
    FEEDER_UNIFORM = 4         # the feeder-aware DPC policy: its uniforms


def stream_rng(*entropy: int) -> np.random.Generator:
    """A generator on ``SeedSequence(entropy)`` (seed, tags and keys in the stream's order)."""
    return np.random.default_rng(np.random.SeedSequence([int(e) for e in entropy]))


def stream_seed(*entropy: int) -> int:
    """One 32-bit integer seed of ``SeedSequence(entropy)`` (for a library that takes an int)."""
    return int(np.random.SeedSequence([int(e) for e in entropy]).generate_state(1)[0])


def home_stream_seed(seed: int, agent_id: str) -> list[int]:
    """Entropy of one home's random stream: the episode seed and a stable hash of its id."""
    return [int(seed), zlib.crc32(agent_id.encode("utf-8"))]
