"""The batched env's PV inverters under an ``inverter_control``: per-minute losses, delivered PV
kW and inverter kvar of the B torch feeders (`InverterRecord`), and one sub-env's view of them
as the feeder history that ``envs.episode`` reads for the inverter metrics and series
(`FeederWithHistory`, as the OpenDSS ``Feeder.step_history``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gridhvac_env.torchfeeder import BatchedFeeder


@dataclass
class InverterRecord:
    """Time-major rows of the B feeders (row k = k-th step)."""

    mode: str
    losses_kw: np.ndarray      # (T, B) kW
    pv_out_kw: np.ndarray      # (T, B, n_pv) kW delivered
    pv_kvar: np.ndarray        # (T, B, n_pv) kvar injected (absorbed < 0)

    @classmethod
    def allocate(cls, feeder: BatchedFeeder, steps: int) -> InverterRecord | None:
        """Rows for `steps` minutes of `feeder` (None at unity power factor)."""
        if feeder.inverters is None:
            return None
        b, n_pv = feeder.batch_size, len(feeder.tables.pv_names)
        return cls(feeder.inverter_control, np.zeros((steps, b)), np.zeros((steps, b, n_pv)),
                   np.zeros((steps, b, n_pv)))

    def write(self, k: int, feeder: BatchedFeeder) -> None:
        """Row `k` from the feeder's last step."""
        self.losses_kw[k] = feeder.losses_kw().double().cpu().numpy()
        self.pv_out_kw[k] = feeder.pv_output_kw().double().cpu().numpy()
        self.pv_kvar[k] = feeder.pv_kvar().double().cpu().numpy()

    def view(self, reference: Any, index: int, steps: int) -> FeederWithHistory:
        """Sub-env `index`'s first `steps` rows beside the `reference` Feeder's facts."""
        return FeederWithHistory(reference, self.mode, (self.losses_kw[:steps, index],
                                                        self.pv_out_kw[:steps, index], self.pv_kvar[:steps, index]))


class FeederWithHistory:
    """An OpenDSS `Feeder`'s names and facts (never stepped) with a recorded step history: what
    ``envs.episode`` reads of the feeder of a sub-env under an inverter control."""

    def __init__(self, reference: Any, inverter_control: str, history: tuple[np.ndarray, np.ndarray, np.ndarray]):
        self._reference, self.inverter_control, self._history = reference, inverter_control, history

    def __getattr__(self, name: str) -> Any:
        return getattr(self._reference, name)

    def step_history(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Losses (steps,) kW, delivered PV and inverter kvar (steps, n_pv): copies."""
        return tuple(a.copy() for a in self._history)
