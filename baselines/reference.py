"""The paper's published comparison numbers (Salter et al., Sec. IV-D), transcribed by hand.

Only the few numbers the text states are here; each is the DPC's change against the
deadband base case, by scenario name (``gridhvac_env.scenarios``), so the numbers follow the
scenario whatever the env id's version.
"""

from __future__ import annotations

PAPER = "Salter et al., 'Differential predictive control of residential HVACs', Sec. IV-D"

PAPER_REFERENCE: dict[str, dict[str, float]] = {
    "nosync": {
        "net_energy_pct": -12.0,   # "averaging to a reduction in net energy by about 12%"
        "vfi_pct": -20.0,          # "achieving a 20% reduction on average"
        "taps_pct": -14.0,         # "reduces the amount of tap changes ... by an average of 14%"
    },
    "sync": {
        "net_energy_pct": -12.0,   # "Both scenarios ... show this behavior at the building level"
        "vfi_pct": -18.0,          # "reducing the VFI by about 18%"
        "taps_pct": -5.0,          # "only experience 5% fewer tap changes"
    },
}
"""DPC vs base case, percent change, by scenario name."""

PAPER_NOTES: dict[str, str] = {
    "nosync": ("base case: 10 overvoltage events and some undervoltage; DPC: no "
               "undervoltage, 3 overvoltage events, worst 1.052 p.u. for 1 minute "
               "(base: similar voltage for 3 minutes)"),
    "sync": "DPC still reduces undervoltage events; new load spikes from synchronized homes",
}
