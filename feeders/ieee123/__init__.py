"""The IEEE 123 Node Test Feeder (EPRI's OpenDSS model) with a residential layout by the paper's rules.

Tables: see docs/feeder.md (derived by scripts/derive_ieee123_tables.py). Particular to this
feeder: validation against EPRI's OpenDSS model solved the same way (taps fixed at Kersting's
posted values; free-running taps with every RegControl MaxTapChange=1 and MaxControlIter=50),
and the panel figure shows S48, its largest residential load (three PV models, as S890 on IEEE 34).
"""

from __future__ import annotations

from pathlib import Path

from gridhvac_env.grid.build import open_switch_buses, read_circuit, regulator_facts, source_held_buses
from gridhvac_env.types import FeederSpec, FeederValidation

FOLDER = Path(__file__).resolve().parent


def spec() -> FeederSpec:
    """The FeederSpec of the IEEE 123-bus feeder."""
    circuit = read_circuit(FOLDER)
    aliases, banks = regulator_facts(FOLDER)
    return FeederSpec(
        name="ieee123",
        title="IEEE 123-bus",
        folder=FOLDER,
        source_bus=str(circuit["source"]["bus"]).lower(),
        source_held_buses=source_held_buses(circuit),
        no_customer_buses=open_switch_buses(FOLDER),
        regulator_aliases=aliases,
        regulator_banks=banks,
        panel_loads=("S48",),
        validation=FeederValidation(
            reference="EPRI's OpenDSS model of the IEEE 123 Node Test Feeder (electricdss-tst @ 3b20839), "
                      "solved the same way",
            reference_file="reference_voltages.csv",
            bound_pu=1e-6,
            free_run_max_control_iter=50,
            free_run_max_tap_change=1,
            compare_free_running_taps=True,
        ),
    )
