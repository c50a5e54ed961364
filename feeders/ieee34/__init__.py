"""The IEEE 34 Node Test Feeder and the paper's modification of it (Salter et al., Table IV).

Tables: see docs/feeder.md. What is particular to this feeder lives here:

- validation against the IEEE published voltage profile, where the document's regulator output
  nodes RG10/RG11 are the OpenDSS buses 814r/852r and XF10 (inside the 24.9/4.16 kV transformer)
  has no model counterpart;
- the Mod-2 modelling of distributed loads: a segment whose to-bus B carries a distributed load at
  'midB' is split into two halves (the better match to the IEEE distributed-load model);
- the paper's panel figure shows load S890.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd

from gridhvac_env.grid.build import (
    FeederNetwork,
    open_switch_buses,
    read_circuit,
    regulator_facts,
    source_held_buses,
)
from gridhvac_env.types import FeederSpec, FeederValidation

FOLDER = Path(__file__).resolve().parent
MID_BUS_PREFIX = "mid"


def split_at_distributed_loads(net: FeederNetwork) -> FeederNetwork:
    """Mod 2: each segment whose to-bus B has a load at 'midB' becomes two halves, A-midB-B
    (named <line>a, <line>b), in place of the segment."""
    load_buses = set(net.loads["bus"].str.lower())
    rows = []
    for _, ln in net.lines.iterrows():
        mid = f"{MID_BUS_PREFIX}{ln['bus2']}".lower()
        if mid not in load_buses:
            rows.append(ln.to_dict())
            continue
        half = repr(float(ln["length_ft"]) / 2)
        rows.append({**ln.to_dict(), "line": f"{ln['line']}a", "bus2": mid, "length_ft": half})
        rows.append({**ln.to_dict(), "line": f"{ln['line']}b", "bus1": mid, "length_ft": half})
    return replace(net, lines=pd.DataFrame(rows, columns=net.lines.columns))


def spec() -> FeederSpec:
    """The FeederSpec of the IEEE 34-bus feeder."""
    circuit = read_circuit(FOLDER)
    aliases, banks = regulator_facts(FOLDER)
    return FeederSpec(
        name="ieee34",
        title="IEEE 34-bus",
        folder=FOLDER,
        source_bus=str(circuit["source"]["bus"]).lower(),
        source_held_buses=source_held_buses(circuit),
        no_customer_buses=open_switch_buses(FOLDER),
        regulator_aliases=aliases,
        regulator_banks=banks,
        panel_loads=("S890",),
        validation=FeederValidation(
            reference="IEEE published power flow (IEEE 34 Node Test Feeder, 6-24-2004, 9-17-10 correction)",
            reference_file="ieee_published_voltages.csv",
            bound_pu=0.001,
            node_aliases={"RG10": "814r", "RG11": "852r"},
            not_modelled=("XF10",),
        ),
        prepare_network=split_at_distributed_loads,
    )
