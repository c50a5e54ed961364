"""The leaderboard's scores of an entry, against each reference, and the one it is ranked by.

For one cell (env id × day × home seed × reset seed), with ``x`` the agent's metric and ``b``
a reference's on the same cell::

    score = 100 * ( W_NET  * (1 - net_energy / b_net_energy)
                  + W_VFI  * (1 - vfi_mean   / b_vfi_mean)
                  + W_TAPS * (1 - taps       / b_taps) )
            - COMFORT_POINTS_PER_DEG_H * max(0, comfort_hot - b_comfort_hot)

i.e. the weighted mean percent reduction of the three grid/bill quantities the paper reports
(net energy drawn from the grid, voltage fluctuation index, regulator tap changes), minus
``COMFORT_POINTS_PER_DEG_H`` points per extra °C·h per home above the comfort band
(``comfort_hot_deg_h``: the side a cooling-only AC can change; nights below the band count
for no one) worse than the reference's; being cooler earns nothing. A reference scores 0
against itself; higher is better.

Every entry is scored against both references (:data:`~gridhvac_env.leaderboard.suite.REFERENCES`:
``deadband``, the paper's base case, and ``dithered``, the desynchronized thermostat), per
layout and over all its cells (``all``). It is **ranked by the lower of its two ``all``
scores** (:func:`ranking_score`): a controller ranks above 0 only if it beats the plain *and*
the desynchronized thermostat, and neither reference's particular weakness can carry it
(``dithered`` is far better than ``deadband`` on VFI and taps, but slightly warmer and uses
slightly more energy, so either one alone would flatter some controllers). The headline gives,
per layout and reference, the score and the paired percent changes with their 95 % t
intervals over the cells.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from gridhvac_env.evaluation import percent_change, t_interval

W_NET: float = 1.0 / 3.0
W_VFI: float = 1.0 / 3.0
W_TAPS: float = 1.0 / 3.0
COMFORT_POINTS_PER_DEG_H: float = 10.0
"""Points lost per °C·h per home above the band beyond the reference's."""
COMFORT_KEY = "comfort_hot_deg_h"
SCORED_KEYS: tuple[str, ...] = ("net_energy_kwh", "vfi_mean", "tap_changes_total", COMFORT_KEY)
"""Metrics the score uses: always finite numbers in an entry."""
ALL = "all"
"""Key of the score over every cell of the entry (both layouts)."""

SCORE_DEFINITION: str = (
    "100 * (1/3 (1 - net_energy/ref) + 1/3 (1 - vfi_mean/ref) + 1/3 (1 - tap_changes/ref))"
    " - 10 * max(0, comfort_hot_deg_h - ref), per cell vs a reference (deadband; dithered) on"
    " the same cell; mean over cells, per layout and over all; a reference scores 0 against"
    " itself, higher is better; ranked by the lower of the two all-cell scores"
)

HEADLINE_CHANGES: tuple[tuple[str, str], ...] = (
    ("net_energy_kwh", "net_energy_pct"), ("vfi_mean", "vfi_pct"), ("tap_changes_total", "taps_pct"))


def _reduction(x: float, base: float) -> float:
    """1 - x / base (0 when both are 0; a zero base with x > 0 counts as -1)."""
    if base == 0.0:
        return 0.0 if x == 0.0 else -1.0
    return 1.0 - x / base


def cell_score(metrics: Mapping[str, float], base: Mapping[str, float]) -> float:
    """Score of one cell against one reference's metrics `base` (module docstring)."""
    gain = (W_NET * _reduction(metrics["net_energy_kwh"], base["net_energy_kwh"])
            + W_VFI * _reduction(metrics["vfi_mean"], base["vfi_mean"])
            + W_TAPS * _reduction(metrics["tap_changes_total"], base["tap_changes_total"]))
    extra = max(0.0, metrics[COMFORT_KEY] - base[COMFORT_KEY])
    return 100.0 * gain - COMFORT_POINTS_PER_DEG_H * extra


def _mean(values: Sequence[float]) -> float:
    return float(sum(values) / len(values))


def scores(rows: Iterable[Mapping[str, Any]], references: Sequence[str]) -> dict[str, dict[str, float]]:
    """``{reference: {layout: mean cell score, "all": mean over every row}}`` of result rows
    (keys ``layout``, ``metrics``, ``reference_metrics``)."""
    rows = list(rows)
    out: dict[str, dict[str, float]] = {}
    for ref in references:
        per: dict[str, list[float]] = {}
        for row in rows:
            per.setdefault(row["layout"], []).append(cell_score(row["metrics"], row["reference_metrics"][ref]))
        out[ref] = {layout: _mean(v) for layout, v in per.items()}
        out[ref][ALL] = _mean([x for v in per.values() for x in v])
    return out


def ranking_score(score: Mapping[str, Any], references: Sequence[str]) -> float:
    """The score an entry is ranked by: the lower of its ``all`` scores over `references`."""
    return min(float(score[ref][ALL]) for ref in references)


def score_block(rows: Sequence[Mapping[str, Any]], references: Sequence[str]) -> dict[str, Any]:
    """An entry's ``score``: per reference its scores, ``ranking``, ``definition``."""
    per = scores(rows, references)
    return {**per, "ranking": ranking_score(per, references), "definition": SCORE_DEFINITION}


def _ci(half: float) -> float | None:
    return None if half != half else half          # NaN (one cell) -> None


def headline(rows: Iterable[Mapping[str, Any]], layout: str, reference: str) -> dict[str, float | int | None]:
    """Over the cells of `layout`, against `reference`: the score's mean and 95 % CI half-width
    (``score``, ``score_ci95``); the mean paired % change of net energy, VFI and taps with
    their CIs (``net_energy_pct`` / ``net_energy_pct_ci95`` ...; cells with a zero reference
    value left out); the mean comfort above the band, agent and reference (°C·h per home),
    with the CI of their paired difference; ``n_cells``."""
    sel = [(r["metrics"], r["reference_metrics"][reference]) for r in rows if r["layout"] == layout]
    if not sel:
        return {}
    score, score_ci, n = t_interval(cell_score(m, b) for m, b in sel)
    out: dict[str, float | int | None] = {"score": score, "score_ci95": _ci(score_ci), "n_cells": n}
    for key, name in HEADLINE_CHANGES:
        vals = [v for v in (percent_change(m[key], b[key]) for m, b in sel) if v is not None]
        mean, half, _ = t_interval(vals)
        out[name] = mean if vals else None
        out[name + "_ci95"] = _ci(half) if vals else None
    _, diff_ci, _ = t_interval(m[COMFORT_KEY] - b[COMFORT_KEY] for m, b in sel)
    out["comfort_hot_deg_h"] = _mean([m[COMFORT_KEY] for m, _ in sel])
    out["ref_comfort_hot_deg_h"] = _mean([b[COMFORT_KEY] for _, b in sel])
    out["comfort_hot_diff_ci95"] = _ci(diff_ci)
    return out


def headline_block(rows: Sequence[Mapping[str, Any]], layouts: Sequence[str],
                   references: Sequence[str]) -> dict[str, dict[str, Any]]:
    """An entry's ``headline``: ``{layout: {reference: headline}}``."""
    return {t: {ref: headline(rows, t, ref) for ref in references} for t in layouts}
