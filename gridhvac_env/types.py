"""The parts a co-simulation is composed of, as small typed descriptions.

Section FeederSpec (owned by the feeder area): what the generic feeder code needs to know about
one feeder. Each feeder package ``gridhvac_env.feeders.<name>`` has a factory ``spec()`` that
returns one; ``gridhvac_env.feeders.feeder_spec(name)`` finds it. Every fact particular to a
feeder lives in its package (tables + factory), never in the generic code.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only: types never imports the core at run time
    from gridhvac_env.feeder_build import FeederNetwork


# --- FeederSpec ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class FeederValidation:
    """How ``gridhvac feeder validate <name>`` checks the unmodified feeder.

    The feeder is solved as a snapshot with the regulator taps fixed at ``published_tap``
    (regulators.csv) and every node of `reference_file` (CSV: node, phase A/B/C, vmag_pu,
    vang_deg) is compared; then once with the regulator controls running free
    (``controlmode=static``), whose taps are reported (and compared with regulators.csv's
    ``reference_free_tap`` when `compare_free_running_taps`).
    """

    reference: str                          # what the reference is, in words
    reference_file: str                     # CSV in the feeder folder
    bound_pu: float                         # max |V - V_ref| allowed (p.u.)
    node_aliases: Mapping[str, str] = field(default_factory=dict)   # reference node -> model bus
    not_modelled: tuple[str, ...] = ()      # reference nodes without a model counterpart
    free_run_max_control_iter: int = 100    # MaxControlIter of the free-running solve
    free_run_max_tap_change: int | None = None   # RegControl MaxTapChange there (None: OpenDSS's 16)
    compare_free_running_taps: bool = False


@dataclass(frozen=True, eq=False)
class FeederSpec:
    """One feeder: where its tables are and the facts the generic code must not hard-code."""

    name: str                                # id: the package name, e.g. "ieee34"
    title: str                               # for figures and docs, e.g. "IEEE 34-bus"
    folder: Path                             # the feeder's tables (CSV + circuit.toml)
    source_bus: str                          # bus of the OpenDSS source (Vsource)
    source_held_buses: tuple[str, ...]       # buses the source holds at its set point (no customer)
    no_customer_buses: tuple[str, ...]       # other model buses no customer sees (open switch ends)
    regulator_aliases: Mapping[str, str]     # display name "<bank>.<phases>" -> RegControl element
    regulator_banks: Mapping[str, tuple[str, ...]]   # bank -> its RegControl elements
    panel_loads: tuple[str, ...]             # residential loads the "panel" figures show
    validation: FeederValidation
    prepare_network: Callable[[FeederNetwork], FeederNetwork] | None = None
    """Feeder-specific modelling applied to the tables before the circuit is built (IEEE 34:
    the Mod-2 split of segments that carry a distributed load at their mid-point)."""

    @property
    def panel_load(self) -> str:
        """The residential load of the default panel figure (IEEE 34: its bus 890 load)."""
        return self.panel_loads[0]

    @property
    def regulator_names(self) -> tuple[str, ...]:
        """Display names of the regulators, in regulators.csv order."""
        return tuple(self.regulator_aliases)

    def is_customer_node(self, node: str) -> bool:
        """Whether node ``"<bus>.<phase>"`` (or a bus name) is one a customer sees."""
        bus = node.split(".")[0].lower()
        return bus not in self.source_held_buses and bus not in self.no_customer_buses
