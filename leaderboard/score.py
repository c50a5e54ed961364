"""The leaderboard's single score of an entry, relative to the deadband base case.

For one cell (env id × day × home seed × reset seed), with ``x`` the agent's metric and ``b``
the base case's on the same cell::

    score = 100 * ( W_NET  * (1 - net_energy / b_net_energy)
                  + W_VFI  * (1 - vfi_mean   / b_vfi_mean)
                  + W_TAPS * (1 - taps       / b_taps) )
            - COMFORT_POINTS_PER_DEG_H * max(0, comfort_hot - b_comfort_hot)

i.e. the weighted mean percent reduction of the three grid/bill quantities the paper reports
(net energy drawn from the grid, voltage fluctuation index, regulator tap changes), minus
``COMFORT_POINTS_PER_DEG_H`` points per extra °C·h per home above the comfort band
(``comfort_hot_deg_h``: the side a cooling-only AC can change; nights below the band count
for no one) worse than the base case; being cooler earns nothing. The deadband base case
scores 0; higher is better. A track's score is the mean over its cells; the headline gives
it and the paired percent changes with their 95 % t intervals over the cells.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from gridhvac_env.evaluation import percent_change, t_interval

W_NET: float = 1.0 / 3.0
W_VFI: float = 1.0 / 3.0
W_TAPS: float = 1.0 / 3.0
COMFORT_POINTS_PER_DEG_H: float = 10.0
"""Points lost per °C·h per home above the band beyond the base case's."""
COMFORT_KEY = "comfort_hot_deg_h"
SCORED_KEYS: tuple[str, ...] = ("net_energy_kwh", "vfi_mean", "tap_changes_total", COMFORT_KEY)
"""Metrics the score uses: always finite numbers in an entry."""

SCORE_DEFINITION: str = (
    "100 * (1/3 (1 - net_energy/base) + 1/3 (1 - vfi_mean/base) + 1/3 (1 - tap_changes/base))"
    " - 10 * max(0, comfort_hot_deg_h - base), per cell vs the deadband base case on"
    " the same cell; mean over the track's cells; deadband = 0, higher is better"
)

HEADLINE_CHANGES: tuple[tuple[str, str], ...] = (
    ("net_energy_kwh", "net_energy_pct"), ("vfi_mean", "vfi_pct"), ("tap_changes_total", "taps_pct"))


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
    extra = max(0.0, metrics[COMFORT_KEY] - base[COMFORT_KEY])
    return 100.0 * gain - COMFORT_POINTS_PER_DEG_H * extra


def track_scores(rows: Iterable[Mapping[str, Any]]) -> dict[str, float]:
    """Mean cell score per track of result rows (keys ``track``, ``metrics``, ``baseline_metrics``)."""
    per: dict[str, list[float]] = {}
    for row in rows:
        per.setdefault(row["track"], []).append(cell_score(row["metrics"], row["baseline_metrics"]))
    return {t: float(sum(v) / len(v)) for t, v in per.items()}


def _ci(half: float) -> float | None:
    return None if half != half else half          # NaN (one cell) -> None


def headline(rows: Iterable[Mapping[str, Any]], track: str) -> dict[str, float | int | None]:
    """Over the cells of `track`: the score's mean and 95 % CI half-width (``score``,
    ``score_ci95``); the mean paired % change vs base of net energy, VFI and taps with their
    CIs (``net_energy_pct`` / ``net_energy_pct_ci95`` ...; cells with a zero base left out);
    the mean comfort above the band, agent and base (°C·h per home), with the CI of their
    paired difference; ``n_cells``."""
    sel = [r for r in rows if r["track"] == track]
    if not sel:
        return {}
    score, score_ci, n = t_interval(cell_score(r["metrics"], r["baseline_metrics"]) for r in sel)
    out: dict[str, float | int | None] = {"score": score, "score_ci95": _ci(score_ci), "n_cells": n}
    for key, name in HEADLINE_CHANGES:
        vals = [percent_change(r["metrics"][key], r["baseline_metrics"][key]) for r in sel]
        vals = [v for v in vals if v is not None]
        mean, half, _ = t_interval(vals)
        out[name] = mean if vals else None
        out[name + "_ci95"] = _ci(half) if vals else None
    diff_mean, diff_ci, _ = t_interval(r["metrics"][COMFORT_KEY] - r["baseline_metrics"][COMFORT_KEY] for r in sel)
    out["comfort_hot_deg_h"] = float(sum(r["metrics"][COMFORT_KEY] for r in sel) / len(sel))
    out["base_comfort_hot_deg_h"] = float(sum(r["baseline_metrics"][COMFORT_KEY] for r in sel) / len(sel))
    out["comfort_hot_diff_ci95"] = _ci(diff_ci)
    return out
