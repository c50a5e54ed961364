"""The messages of the GridHVAC federation: names, HELICS types and units (docs/helics.md).

All are HELICS *values* (global publications, one subscription each), exchanged once per
minute. Exchange ``j`` (``j = 0``: the reset, ``j = 1..N``: the episode's minutes) happens at
HELICS time ``EXCHANGE_S * j`` s for the homes' side and ``EXCHANGE_S * j + REPLY_OFFSET_S``
s for the feeder's reply; both federates are uninterruptible, so each is granted exactly the
times it asks for and always reads the other side's values of the same exchange.
"""

from __future__ import annotations

PREFIX = "gridhvac"
EXCHANGE_S = 60.0
"""HELICS seconds between exchanges: one simulated minute."""
REPLY_OFFSET_S = 30.0
"""The feeder answers half a minute after the homes publish (same exchange)."""

# homes -> feeder
COMMAND = f"{PREFIX}/homes/command"
"""string: ``"reset <start_minute>"``, ``"step <minute>"`` or ``"stop"``."""


def load_kw(load: str) -> str:
    """double, kW: the residential power drawn at feeder load `load` (its homes x weight,
    plus their base load); the feeder applies pf 0.9."""
    return f"{PREFIX}/load/{load}/p_kw"


def pv_kw(pv: str) -> str:
    """double, kW: the output of PV system `pv` this minute (unity pf)."""
    return f"{PREFIX}/pv/{pv}/p_kw"


# feeder -> homes
META = f"{PREFIX}/feeder/meta"
"""string (JSON), published once in initializing mode: ``feeder``, ``load_names``,
``pv_names``, ``node_names``, ``regulator_names``, ``capacitor_names``."""
STATUS = f"{PREFIX}/feeder/status"
"""string: ``"ok <exchange>"`` or ``"error <exchange> <cause>"`` (a FeederError; the feeder is
left as before the step)."""
NODE_V_PU = f"{PREFIX}/feeder/node_v_pu"
"""vector of double, p.u.: every node's voltage magnitude after the solve (``node_names``)."""
TAP_POSITIONS = f"{PREFIX}/feeder/tap_positions"
"""vector of double (integers), steps of 0.625 %: the regulators' taps (``regulator_names``)."""
CAPACITOR_STATES = f"{PREFIX}/feeder/capacitor_states"
"""vector of double (0/1): capacitor banks in service (``capacitor_names``)."""


def load_v_pu(load: str) -> str:
    """double, p.u.: the voltage at feeder load `load` (mean magnitude over its nodes)."""
    return f"{PREFIX}/load/{load}/v_pu"


UNITS: dict[str, str] = {"p_kw": "kW", "v_pu": "pu"}
"""HELICS unit strings of the per-load/per-PV values, by name suffix."""

FEDERATES: tuple[str, ...] = ("feeder", "homes")
"""The federates' names (HELICS names and the names in error messages)."""
