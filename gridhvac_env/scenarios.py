"""Named scenarios and the registered environment variants, as data (one table each).

A *scenario* says which feeder is simulated, how the rooftop PV systems see the sun
(``nosync``: the three PV models of S844 and S890 see irradiance shifted by 0, 3 and 6
minutes, per ``feeders/ieee34/pv_systems.csv``; ``sync``: no shift, the worst case of the
paper, Section IV-C), and the seeds of the home population and of the weather.
A *layout* says how homes are instantiated (``paper``: Table IV building-model instances,
each representing ``scaling`` homes; ``individual``: every represented home simulated).

The Gymnasium ids are rows of :data:`ENV_VARIANTS`: keyword arguments on one class.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LAYOUTS: tuple[str, ...] = ("paper", "individual")
"""Valid home layouts (see module docstring)."""


@dataclass(frozen=True)
class Scenario:
    """One named configuration of feeder, PV timing and seeds."""

    name: str
    description: str
    feeder: str = "ieee34"
    pv_offsets: str = "nosync"
    """``"nosync"``: the per-PV-system offsets of the feeder tables; ``"sync"``: all zero."""
    home_seed: int = 0
    """Seed of the home population (archetypes, setpoints, parameters)."""
    weather_seed: int = 0
    """Seed of the generated 1-minute cloud irradiance (same for every controller)."""


SCENARIOS: dict[str, Scenario] = {
    "nosync": Scenario(
        name="nosync",
        description="PV models of S844/S890 offset by 3 minutes from each other (paper IV-C.2)",
        pv_offsets="nosync",
    ),
    "sync": Scenario(
        name="sync",
        description="all PV systems see the same irradiance at the same minute (paper IV-C.3)",
        pv_offsets="sync",
    ),
}
"""Every named scenario, by name."""


@dataclass(frozen=True)
class EnvVariant:
    """One registered Gymnasium id: a scenario and a layout (kwargs of the same class)."""

    env_id: str
    scenario: str
    layout: str


ENV_VARIANTS: tuple[EnvVariant, ...] = (
    EnvVariant("GridHVAC-NoSync-v0", "nosync", "paper"),
    EnvVariant("GridHVAC-Sync-v0", "sync", "paper"),
    EnvVariant("GridHVAC-NoSync-Individual-v0", "nosync", "individual"),
    EnvVariant("GridHVAC-Sync-Individual-v0", "sync", "individual"),
)
"""The registered ids (``import gridhvac_env`` registers them)."""

ENV_IDS: tuple[str, ...] = tuple(v.env_id for v in ENV_VARIANTS)
DEFAULT_ENV_ID: str = ENV_IDS[0]


def get_scenario(name: str) -> Scenario:
    """The scenario called `name`; ValueError listing the valid names otherwise."""
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; valid scenarios: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


def check_layout(layout: str) -> str:
    """Return `layout` if valid; ValueError listing the valid layouts otherwise."""
    if not isinstance(layout, str) or layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; valid layouts: {', '.join(LAYOUTS)}")
    return layout


def get_variant(env_id: str) -> EnvVariant:
    """The variant registered as `env_id`; ValueError listing the valid ids otherwise."""
    for variant in ENV_VARIANTS:
        if variant.env_id == env_id:
            return variant
    raise ValueError(f"unknown environment id {env_id!r}; valid ids: {', '.join(ENV_IDS)}")


def pv_offsets_min(scenario: Scenario, table_offsets_min: np.ndarray) -> np.ndarray:
    """Irradiance time shift of each PV system (minutes, int array like the table's)."""
    try:
        return offsets_for_pv_profile(scenario.pv_offsets, table_offsets_min)
    except ValueError:
        raise ValueError(f"scenario {scenario.name!r}: unknown pv_offsets {scenario.pv_offsets!r}") from None


def offsets_for_pv_profile(pv_profile: str, table_offsets_min: np.ndarray) -> np.ndarray:
    """The one rule for PV offsets: ``nosync`` uses the table's per-system shifts (minutes),
    ``sync`` none. ValueError for any other profile name."""
    offsets = np.asarray(table_offsets_min, dtype=np.int64)
    if pv_profile == "nosync":
        return offsets.copy()
    if pv_profile == "sync":
        return np.zeros_like(offsets)
    raise ValueError(f"unknown PV profile {pv_profile!r}; known: nosync, sync")
