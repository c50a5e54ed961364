"""The one place for day lists: DPC training days, held-out evaluation days, the default day.

A day is named ``"MM-DD"`` (a July or August day of the NREL TMY3 year for Golden, CO; see
:mod:`gridhvac_env.exogenous.weather`). Training commands must call :func:`check_training_days` so that
no evaluation day ever leaks into training.

How the lists were chosen (once, from ``gridhvac_env/data/tmy3_golden_summer.csv``):

* ``DEFAULT_DAY`` = 15 July: 17.0 to 32.0 °C, the paper's "typical summer day in July"
  (17 °C to 32 °C).
* ``EVALUATION_DAYS``: the default day plus nine hot July/August days (Tmax 29-33 °C) spread
  over both months.
* ``PAIRED_EVALUATION_DAYS``: the five July days of ``EVALUATION_DAYS``.
* ``TRAINING_DAYS``: the other 52 July/August days less the 12 coolest (Tmax < 26 °C): 40
  summer days, as in the paper's 40-day training set.
"""

from __future__ import annotations

from collections.abc import Iterable

DEFAULT_DAY: str = "07-15"
"""The paper's evaluation day: a July day spanning about 17-32 °C."""

EVALUATION_DAYS: tuple[str, ...] = (
    "07-15", "07-08", "07-19", "07-21", "07-26", "08-04", "08-06", "08-19", "08-24", "08-27",
)
"""Held-out days: no training command may use them (DEFAULT_DAY first)."""

PAIRED_EVALUATION_DAYS: tuple[str, ...] = ("07-08", "07-15", "07-19", "07-21", "07-26")
"""The held-out days of a paired evaluation (``gridhvac compare``, the leaderboard suite):
the July evaluation days, the paper's day included, in calendar order."""

TRAINING_DAYS: tuple[str, ...] = (
    "07-02", "07-03", "07-04", "07-05", "07-06", "07-07", "07-09", "07-10", "07-11", "07-12",
    "07-13", "07-14", "07-17", "07-18", "07-20", "07-22", "07-29", "07-30", "07-31", "08-01",
    "08-02", "08-03", "08-05", "08-07", "08-08", "08-11", "08-12", "08-13", "08-17", "08-18",
    "08-20", "08-21", "08-22", "08-23", "08-25", "08-26", "08-28", "08-29", "08-30", "08-31",
)
"""The 40 summer days DPC training data are generated from."""
HOME_FIT_DAYS: tuple[str, ...] = ("07-11", "07-12", "07-13")
"""Default fit days of ``gridhvac homes validate``: the three hottest-in-a-row DPC training days
(33-36 °C), so the AC of every OCHRE home runs (on cooler days the heavy OCHRE houses barely
need it)."""
HOME_TEST_DAYS: tuple[str, ...] = (DEFAULT_DAY, "08-06")
"""Default test days of ``gridhvac homes validate``: the paper's July day and an August
evaluation day (both 32 °C)."""

ALL_DAYS: tuple[str, ...] = tuple(
    f"{m:02d}-{d:02d}" for m in (7, 8) for d in range(1, 32)
)
"""Every day the shipped weather file covers (1 July .. 31 August)."""


def parse_day(day: str) -> tuple[int, int]:
    """``"MM-DD"`` -> (month, day); ValueError for a malformed day or one not shipped."""
    if not isinstance(day, str) or day not in ALL_DAYS:
        raise ValueError(
            f"unknown day {day!r}: expected 'MM-DD' between '07-01' and '08-31' "
            f"(the shipped TMY3 July/August days)"
        )
    month, dom = day.split("-")
    return int(month), int(dom)


def check_training_days(days: Iterable[str]) -> tuple[str, ...]:
    """Return `days` as a tuple; ValueError if any is unknown or a held-out evaluation day."""
    days = tuple(days)
    for d in days:
        parse_day(d)
    leaked = sorted(set(days) & set(EVALUATION_DAYS))
    if leaked:
        raise ValueError(f"evaluation days may not be used for training: {', '.join(leaked)}")
    return days


assert not set(TRAINING_DAYS) & set(EVALUATION_DAYS)
assert len(TRAINING_DAYS) == 40 and DEFAULT_DAY in EVALUATION_DAYS
assert set(PAIRED_EVALUATION_DAYS) <= set(EVALUATION_DAYS) and DEFAULT_DAY in PAIRED_EVALUATION_DAYS
