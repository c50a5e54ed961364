"""The DPC training data as arrays (archetype × day × minute), its NPZ file and its windows.

:class:`DPCDataset` holds what the home simulator produced under the random schedules
(:mod:`.data` makes it); :func:`node_windows` and :func:`policy_windows` cut it into the
30-minute training windows of the NODE and of the policy, as torch tensors shaped for the
stacked models (M archetypes first).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from gridhvac_env.constants import HORIZON_STEPS

from gridhvac_env.agents.dpc.models import TempScale
from gridhvac_env.agents.dpc.objective import HorizonBatch

GHI_SCALE_W_M2: float = 1200.0
"""Irradiance that maps to 1 when GHI is a NODE feature (W/m²)."""
OPTIONAL_FIELDS: tuple[str, ...] = ("pv_fraction",)
"""Dataset fields that older NPZ files may lack."""
TEMP_MARGIN_C: float = 2.0
"""Margin added on both sides of the training temperatures' range for the normalization (°C)."""


@dataclass(frozen=True)
class DPCDataset:
    """Simulated days; minute arrays are (n_archetypes, n_days, STEPS_PER_DAY)."""

    archetypes: np.ndarray      # (A,) int archetype index
    days: np.ndarray            # (A, D) int day id (index into the weather module's days)
    split: np.ndarray           # (A, D) int 0 train / 1 val / 2 test
    ac_available: np.ndarray    # (A, D) bool
    t_in_c: np.ndarray          # (A, D, T) indoor air temperature at the start of the minute
    t_out_c: np.ndarray         # (A, D, T) outdoor temperature
    ghi_w_m2: np.ndarray        # (A, D, T) global horizontal irradiance
    ac_on: np.ndarray           # (A, D, T) uint8 AC mode during the minute
    comfort_low_c: np.ndarray   # (A, D, T)
    comfort_high_c: np.ndarray  # (A, D, T)
    pv_signal: np.ndarray       # (A, D, T) uint8, PV >= 80 % of peak
    hvac_kw: np.ndarray         # (A, D, T) HVAC electric power
    seed: int
    pv_fraction: np.ndarray | None = None  # (A, D, T) float32 PV AC output per rated kW, 0..1
    # (None in datasets written before the PV-fraction variants; `gridhvac dpc data` writes it)

    def save(self, path: str | Path) -> Path:
        """Write the dataset to one compressed NPZ file and return its path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **{f.name: np.asarray(getattr(self, f.name)) for f in fields(self)
                                     if getattr(self, f.name) is not None})
        return path

    @classmethod
    def load(cls, path: str | Path) -> DPCDataset:
        """Read a dataset written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"no DPC dataset at {path}")
        with np.load(path) as z:
            missing = [f.name for f in fields(cls) if f.name not in z and f.name not in OPTIONAL_FIELDS]
            if missing:
                raise ValueError(f"{path} is not a DPC dataset (missing {missing})")
            kw = {f.name: z[f.name] for f in fields(cls) if f.name in z}
        kw["seed"] = int(kw["seed"])
        return cls(**kw)

    def select(self, positions: list[int] | np.ndarray) -> DPCDataset:
        """The archetypes at `positions` (indices into :attr:`archetypes`)."""
        kw = {f.name: getattr(self, f.name)[positions] for f in fields(self)
              if f.name != "seed" and getattr(self, f.name) is not None}
        return DPCDataset(seed=self.seed, **kw)

    def require_pv_fraction(self) -> np.ndarray:
        """The PV fraction (A, D, T); ValueError for a dataset written without it."""
        if self.pv_fraction is None:
            raise ValueError("this DPC dataset has no pv_fraction (written by an older version); "
                             "regenerate it with `gridhvac dpc data`")
        return self.pv_fraction

    def temp_scale(self) -> TempScale:
        """Per-archetype normalization from the train days' indoor and outdoor range ± margin."""
        lows, highs = [], []
        for a in range(self.archetypes.size):
            tr = self.split[a] == 0
            temps = np.concatenate([self.t_in_c[a, tr].ravel(), self.t_out_c[a, tr].ravel(),
                                    self.comfort_low_c[a, tr].ravel(), self.comfort_high_c[a, tr].ravel()])
            lows.append(np.floor(temps.min() - TEMP_MARGIN_C))
            highs.append(np.ceil(temps.max() + TEMP_MARGIN_C))
        return TempScale(np.array(lows), np.array(highs))


def _norm(t_c: np.ndarray, scale: TempScale) -> np.ndarray:
    low = np.asarray(scale.low_c)[:, None, None]
    span = (np.asarray(scale.high_c) - np.asarray(scale.low_c))[:, None, None]
    return ((t_c - low) / span).astype(np.float32)


@dataclass
class SplitTensors:
    """One split of the dataset, normalized, as torch tensors (A, D_split, T)."""

    t_in: torch.Tensor
    t_out: torch.Tensor
    ghi: torch.Tensor
    ac_on: torch.Tensor
    low: torch.Tensor
    high: torch.Tensor
    pv_signal: torch.Tensor
    pv_fraction: torch.Tensor | None = None

    def pv_input(self, pv_input: str) -> torch.Tensor:
        """The policy's PV input (A, D, T): the binary signal or the PV fraction."""
        if pv_input == "signal":
            return self.pv_signal
        if pv_input == "fraction" and self.pv_fraction is not None:
            return self.pv_fraction
        raise ValueError(f"no PV input {pv_input!r} in these tensors (valid: 'signal', or "
                         "'fraction' for a dataset with pv_fraction)")

    @property
    def n_days(self) -> int:
        return int(self.t_in.shape[1])

    def exo(self, use_ghi: bool) -> torch.Tensor:
        """NODE exogenous features (A, D, T, F): normalized T_out [, GHI/GHI_SCALE] (cached)."""
        cache = self.__dict__.setdefault("_exo_cache", {})
        if use_ghi not in cache:
            feats = [self.t_out] + ([self.ghi] if use_ghi else [])
            cache[use_ghi] = torch.stack(feats, dim=-1)
        return cache[use_ghi]


def split_tensors(ds: DPCDataset, scale: TempScale, split: int) -> SplitTensors:
    """Normalized tensors of split `split` (0/1/2); every archetype must have the same count."""
    counts = (ds.split == split).sum(axis=1)
    if counts.min() != counts.max() or counts.min() == 0:
        raise ValueError(f"split {split} has unequal or zero day counts per archetype: {counts}")
    sel = np.stack([np.flatnonzero(ds.split[a] == split) for a in range(ds.archetypes.size)])
    rows = np.arange(ds.archetypes.size)[:, None]

    def take(arr: np.ndarray) -> np.ndarray:
        return arr[rows, sel]

    t = lambda a: torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
    return SplitTensors(
        t_in=t(_norm(take(ds.t_in_c), scale)), t_out=t(_norm(take(ds.t_out_c), scale)),
        ghi=t(take(ds.ghi_w_m2) / GHI_SCALE_W_M2), ac_on=t(take(ds.ac_on)),
        low=t(_norm(take(ds.comfort_low_c), scale)), high=t(_norm(take(ds.comfort_high_c), scale)),
        pv_signal=t(take(ds.pv_signal)),
        pv_fraction=None if ds.pv_fraction is None else t(take(ds.pv_fraction)))


def _gather(arr: torch.Tensor, day: torch.Tensor, start: torch.Tensor, length: int) -> torch.Tensor:
    """arr (A, D, T[, F]) at day (A, B), minutes start..start+length-1 -> (A, B, length[, F])."""
    a = torch.arange(arr.shape[0])[:, None, None]
    minutes = start[:, :, None] + torch.arange(length)[None, None, :]
    return arr[a, day[:, :, None], minutes]


def window_starts(n_days: int, n_minutes: int, length: int, stride: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """All (day, start) pairs of windows of `length` minutes inside a day, every `stride` min."""
    starts = torch.arange(0, n_minutes - length + 1, stride)
    day = torch.arange(n_days).repeat_interleave(starts.numel())
    return day, starts.repeat(n_days)


def node_windows(st: SplitTensors, day: torch.Tensor, start: torch.Tensor, use_ghi: bool,
                 horizon: int = HORIZON_STEPS) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(x0 (A, B), exo (A, B, H, F), u (A, B, H), target (A, B, H)) for NODE windows.

    day, start: (A, B) long. Target is T_in at t+1 ... t+H (normalized).
    """
    x0 = _gather(st.t_in, day, start, 1)[..., 0]
    target = _gather(st.t_in, day, start + 1, horizon)
    u = _gather(st.ac_on, day, start, horizon)
    exo = _gather(st.exo(use_ghi), day, start, horizon)
    return x0, exo, u, target


def policy_batch(st: SplitTensors, day: torch.Tensor, start: torch.Tensor, use_ghi: bool,
                 horizon: int = HORIZON_STEPS, pv_input: str = "signal") -> HorizonBatch:
    """Closed-loop policy windows of 2·H minutes starting at (day, start), each (A, B); the
    PV input is the binary signal or the PV fraction (`pv_input`)."""
    n = 2 * horizon
    return HorizonBatch(
        x0=_gather(st.t_in, day, start, 1)[..., 0],
        low=_gather(st.low, day, start, n), high=_gather(st.high, day, start, n),
        pv_signal=_gather(st.pv_input(pv_input), day, start, n), t_out=_gather(st.t_out, day, start, n),
        exo=_gather(st.exo(use_ghi), day, start, n))


def with_previous_minute(batch: HorizonBatch, st: SplitTensors, day: torch.Tensor, start: torch.Tensor,
                         pv_input: str = "signal") -> HorizonBatch:
    """`batch` with the AC mode and the PV input of minute start − 1 (start >= 1)."""
    if int(start.min()) < 1:
        raise ValueError("windows need the minute before their start (start >= 1)")
    batch.u_prev = _gather(st.ac_on, day, start - 1, 1)
    batch.pv_prev = _gather(st.pv_input(pv_input), day, start - 1, 1)
    return batch
