"""The DPC variants: what each one changes, in one table (torch-free).

A variant is the shipped DPC with one of these changes:

* ``default`` — the paper's DPC as shipped (`gridhvac train dpc`, agent ``dpc``).
* ``phase`` — run time only: home h feeds the default policy its binary PV signal delayed by
  its own offset of 0..``PHASE_MAX_MIN`` minutes (drawn per home from the episode seed); the
  agent keeps the home's past signal to realise the delay. No policy is trained.
* ``stochastic`` — run time only: u ~ Bernoulli(classifier output) instead of the 0.5
  threshold, one uniform per home and minute (per-home stream seeded by the episode seed).
  No policy is trained.
* ``prop`` — a new policy: the load's PV fraction (observation columns ``pv_fraction``)
  replaces the binary PV signal as the policy's input and in the paper's tracking term.
* ``grid`` — a new policy trained for the homes of one load jointly through their NODEs
  (:mod:`gridhvac_env.agents.dpc.grid`): PV-fraction input as ``prop`` plus the home's present
  AC state; the loss adds a term on the load's aggregate AC step against its PV step and on
  the largest such step (and the per-home terms count the switch from the present state).
* ``feeder`` — a new policy, shared by all homes, trained in closed loop over whole feeders
  through the batched torch feeder (:mod:`gridhvac_env.agents.dpc.feeder_train`): the paper's
  per-home objective plus the feeder's VFI and the regulators' band excursion; stochastic
  actions (U < p, per-home uniforms) and clock / per-home phase inputs
  (:mod:`gridhvac_env.agents.dpc.feeder_policy`). It runs on the env's ETP homes, not on the
  NODE, so it reuses nothing of the default weights.
* ``feeder-slotted`` — the ``feeder`` policy and training, started from an imitation of the
  ``slotted`` rule (DAgger over whole training days,
  :mod:`gridhvac_env.agents.dpc.expert_init`) instead of the noisy deadband thermostat
  (agent ``dpc-slotted``, weights ``agents/dpc/weights/feeder_slotted``).

Trained variants reuse the shipped NODE and classifier of every archetype (their sha256 is
in the variant's cards and checked when the policy is loaded); only the policy is trained.
"""

from __future__ import annotations

from dataclasses import dataclass

from gridhvac_env.constants import HORIZON_STEPS

PV_INPUTS: tuple[str, ...] = ("signal", "fraction")
ROUNDINGS: tuple[str, ...] = ("threshold", "bernoulli")
PHASE_MAX_MIN: int = 15
"""Largest per-home delay of the PV signal in ``phase`` (minutes; the issue's experiment)."""


@dataclass(frozen=True)
class Variant:
    """One DPC variant: the policy it uses and what the agent does at run time."""

    name: str
    agent: str                  # built-in agent name (agents.registry)
    summary: str                # one line
    trains_policy: bool         # `train dpc --variant NAME` trains a policy (else records the default)
    pv_input: str = "signal"    # policy input and tracking signal: binary PV signal or PV fraction
    ac_state_input: bool = False  # the policy also reads the home's present AC state
    rounding: str = "threshold"   # classifier output > 0.5, or u ~ Bernoulli(classifier output)
    phase_max_min: int = 0        # per-home PV-signal delay 0..phase_max_min (0: none)
    aggregate_loss: bool = False  # loss on the load's aggregate step (grid)
    closed_loop_start: str = ""   # trained through the torch feeder from this start ("": not closed-loop)

    def __post_init__(self) -> None:
        if self.pv_input not in PV_INPUTS:
            raise ValueError(f"variant {self.name}: pv_input must be one of {PV_INPUTS}")
        if self.rounding not in ROUNDINGS:
            raise ValueError(f"variant {self.name}: rounding must be one of {ROUNDINGS}")

    @property
    def policy_inputs(self) -> int:
        """Width of the policy's input: T_in, bounds (2H), PV (H), T_out (H)[, AC state]."""
        return 1 + 4 * HORIZON_STEPS + int(self.ac_state_input)

    @property
    def weights_folder(self) -> str:
        """Folder of the variant's weights under agents/dpc/weights (``-`` written ``_``)."""
        return self.name.replace("-", "_")

    @property
    def policy_variant(self) -> str:
        """The variant whose trained policy this one runs (its own, or ``default``)."""
        return self.name if self.trains_policy else "default"


VARIANTS: dict[str, Variant] = {v.name: v for v in (
    Variant("default", "dpc", "the paper's DPC (binary PV signal, 0.5 threshold)", trains_policy=True),
    Variant("phase", "dpc-phase", "default policy; each home's PV signal delayed by its own "
            f"0-{PHASE_MAX_MIN} min offset", trains_policy=False, phase_max_min=PHASE_MAX_MIN),
    Variant("prop", "dpc-prop", "policy trained on the load's PV fraction instead of the binary "
            "signal (input and tracking term)", trains_policy=True, pv_input="fraction"),
    Variant("stochastic", "dpc-stochastic", "default policy; u ~ Bernoulli(classifier output) "
            "instead of the 0.5 threshold", trains_policy=False, rounding="bernoulli"),
    Variant("grid", "dpc-grid", "policy trained for the homes of a load jointly, loss on the load's "
            "aggregate AC step vs its PV step; PV fraction and AC state as inputs",
            trains_policy=True, pv_input="fraction", ac_state_input=True, aggregate_loss=True),
    Variant("feeder", "dpc-feeder", "one policy for all homes trained in closed loop through the batched "
            "torch feeder (per-home DPC objective + VFI + regulator band excursion); stochastic actions, "
            "clock and per-home phase inputs", trains_policy=True, pv_input="fraction", ac_state_input=True,
            closed_loop_start="deadband"),
    Variant("feeder-slotted", "dpc-slotted", "the feeder variant started from an imitation of the slotted rule "
            "(DAgger over whole training days) instead of the deadband thermostat, then trained in closed loop "
            "through the batched torch feeder", trains_policy=True, pv_input="fraction", ac_state_input=True,
            closed_loop_start="slotted"),
)}
"""Every variant by name (``default`` is today's shipped DPC)."""


def get_variant(name: str) -> Variant:
    """The variant `name`; ValueError listing the valid names otherwise."""
    if name not in VARIANTS:
        raise ValueError(f"unknown DPC variant {name!r}; valid: {', '.join(VARIANTS)}")
    return VARIANTS[name]
