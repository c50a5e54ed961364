"""The leaderboard's single score of an entry, relative to the deadband base case.

For one cell (env id × day × seed), with ``x`` the agent's metric and ``b`` the base case's
on the same cell::

    score = 100 * ( W_NET  * (1 - net_energy / b_net_energy)
                  + W_VFI  * (1 - vfi_mean   / b_vfi_mean)
                  + W_TAPS * (1 - taps       / b_taps) )
            - COMFORT_POINTS_PER_DEG_H * max(0, comfort - b_comfort)

i.e. the weighted mean percent reduction of the three grid/bill quantities the paper reports
(net energy drawn from the grid, voltage fluctuation index, regulator tap changes), minus
``COMFORT_POINTS_PER_DEG_H`` points per extra °C·h per home of comfort violation (worse
than the base case; being more comfortable earns nothing). The deadband base case scores 0;
higher is better. A track's score is the mean over its cells.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

W_NET: float = 1.0 / 3.0
W_VFI: float = 1.0 / 3.0
W_TAPS: float = 1.0 / 3.0
COMFORT_POINTS_PER_DEG_H: float = 10.0
"""Points lost per °C·h per home of comfort violation above the base case's."""

SCORE_DEFINITION: str = (
    "100 * (1/3 (1 - net_energy/base) + 1/3 (1 - vfi_mean/base) + 1/3 (1 - tap_changes/base))"
    " - 10 * max(0, comfort_violation_deg_h - base), per cell vs the deadband base case on"
    " the same cell; mean over the track's cells; deadband = 0, higher is better"
)


def _reduction(x: float, base: float) -> float:
    """1 - x / base (0 when both are 0; a zero base with x > 0 counts as -1)."""
    if base == 0.0:
        return 0.0 if x == 0.0 else -1.0
    return 1.0 - x / base


def cell_score(metrics: Mapping[str, float], base: Mapping[str, float]) -> float:
    """Score of one cell (see module docstring)."""
    gain = (W_NET * _reduction(metrics["net_energy_kwh"], base["net_energy_kwh"])
            + W_VFI * _reduction(metrics["vfi_mean"], base["vfi_mean"])
            + W_TAPS * _reduction(metrics["tap_changes_total"], base["tap_changes_total"]))
    extra = max(0.0, metrics["comfort_violation_deg_h"] - base["comfort_violation_deg_h"])
    return 100.0 * gain - COMFORT_POINTS_PER_DEG_H * extra


def percent_change(x: float, base: float) -> float | None:
    """100 * (x - base) / base, None for a zero base."""
    return None if base == 0.0 else 100.0 * (x - base) / base


def track_scores(rows: Iterable[Mapping[str, Any]]) -> dict[str, float]:
    """Mean cell score per track of result rows (keys ``track``, ``metrics``, ``baseline_metrics``)."""
    per: dict[str, list[float]] = {}
    for row in rows:
        per.setdefault(row["track"], []).append(cell_score(row["metrics"], row["baseline_metrics"]))
    return {t: float(sum(v) / len(v)) for t, v in per.items()}


def headline(rows: Iterable[Mapping[str, Any]], track: str) -> dict[str, float | None]:
    """Mean % change vs base of net energy, VFI and taps, and mean comfort (°C·h per home),
    over the cells of `track`."""
    sel = [r for r in rows if r["track"] == track]
    if not sel:
        return {}
    out: dict[str, float | None] = {}
    for key, name in (("net_energy_kwh", "net_energy_pct"), ("vfi_mean", "vfi_pct"),
                      ("tap_changes_total", "taps_pct")):
        vals = [percent_change(r["metrics"][key], r["baseline_metrics"][key]) for r in sel]
        out[name] = None if any(v is None for v in vals) else float(sum(vals) / len(vals))
    out["comfort_deg_h"] = float(sum(r["metrics"]["comfort_violation_deg_h"] for r in sel) / len(sel))
    out["base_comfort_deg_h"] = float(sum(r["baseline_metrics"]["comfort_violation_deg_h"] for r in sel) / len(sel))
    return out
