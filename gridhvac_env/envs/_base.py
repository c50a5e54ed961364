"""What the PettingZoo and Gymnasium facades share: the core, the day choice, input checks,
metrics, time series, the privileged oracle view, agent metadata and rendering."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
import pandas as pd

from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.core import CoSimulation
from gridhvac_env.days import DEFAULT_DAY, EVALUATION_DAYS, TRAINING_DAYS, parse_day
from gridhvac_env.envs import episode
from gridhvac_env.envs.oracle import OracleView, make_oracle_view
from gridhvac_env.envs.render import render_frame
from gridhvac_env.rewards import RewardFn

DAY_SETS: dict[str, tuple[str, ...]] = {"training": TRAINING_DAYS, "evaluation": EVALUATION_DAYS}
"""Names accepted for ``day`` that draw one day of a list at every reset."""

RENDER_MODES: tuple[str, ...] = ("rgb_array",)


class EpisodeOverError(gymnasium.error.ResetNeeded, ValueError):
    """``step`` was called after the episode ended (call ``reset`` first)."""


def resolve_days(day: str | Sequence[str] | None) -> tuple[str, ...]:
    """The days an episode may be drawn from: None -> the default day; "MM-DD"; a name of
    :data:`DAY_SETS`; or a sequence of "MM-DD". ValueError for anything else."""
    if day is None:
        return (DEFAULT_DAY,)
    if isinstance(day, str):
        if day in DAY_SETS:
            return DAY_SETS[day]
        parse_day(day)
        return (day,)
    if not isinstance(day, Sequence) or len(day) == 0:
        raise ValueError(
            f"day must be 'MM-DD', one of {', '.join(DAY_SETS)}, a non-empty list of days or "
            f"None, got {day!r}"
        )
    for d in day:
        parse_day(d)
    return tuple(day)


def check_binary_values(values: np.ndarray, what: str) -> np.ndarray:
    """(n,) numeric 0/1 -> bool; ValueError naming `what` for NaN, non-numbers, other values."""
    if values.dtype.kind not in "biuf":
        raise ValueError(f"{what} must be numbers 0 or 1, got dtype {values.dtype}")
    if values.dtype.kind == "f":
        if np.isnan(values).any():
            bad = np.flatnonzero(np.isnan(values))[:5].tolist()
            raise ValueError(f"{what} contains NaN (positions {bad})")
    if values.dtype.kind != "b":
        ok = (values == 0) | (values == 1)
        if not ok.all():
            bad = np.flatnonzero(~ok)[:5].tolist()
            raise ValueError(f"{what} must be 0 (off) or 1 (on); invalid at positions {bad}: "
                             f"{values[bad].tolist()}")
    return values.astype(bool)


class GridHVACBase:
    """Mixin holding a :class:`CoSimulation` and the API both env forms expose."""

    core: CoSimulation

    def _init_base(
        self,
        *,
        scenario: str,
        layout: str,
        day: str | Sequence[str] | None,
        home_seed: int | None,
        reward: str | RewardFn,
        start_minute: int,
        episode_minutes: int | None,
        render_mode: str | None,
        forecast: str | dict = "perfect",
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {', '.join(RENDER_MODES)} or None")
        self._days = resolve_days(day)
        self.core = CoSimulation(scenario=scenario, layout=layout, home_seed=home_seed,
                                 reward=reward, start_minute=start_minute,
                                 episode_minutes=episode_minutes, forecast=forecast)
        self.render_mode = render_mode
        self.scenario_name = self.core.scenario.name
        self.layout = self.core.layout
        self._metadata = self._build_metadata()

    def _choose_day(self, rng: np.random.Generator, options: dict[str, Any] | None) -> str:
        if options and options.get("day") is not None:
            day = options["day"]
            parse_day(day)
            return day
        if len(self._days) == 1:
            return self._days[0]
        return self._days[int(rng.integers(len(self._days)))]

    def _check_can_step(self) -> None:
        if self.core.data is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        if self.core.done:
            raise EpisodeOverError(
                f"the episode ended after {self.core.steps_done} steps; call reset() before step()"
            )

    def _build_metadata(self) -> list[HomeInfo]:
        pop, t = self.core.population, self.core.tables
        return [
            HomeInfo(agent=name, load=t.load_names[li], bus=t.load_bus[li],
                     archetype=int(arch), weight=float(w))
            for name, li, arch, w in zip(pop.names, pop.load_index, pop.archetype, pop.weight)
        ]

    # -- public API (both forms) -----------------------------------------------------------
    def agent_metadata(self) -> list[HomeInfo]:
        """Public nameplate of every home, in ``possible_agents`` order."""
        return list(self._metadata)

    def metrics(self) -> dict[str, Any]:
        """Episode metrics so far (keys of docs/design.md), by ``metrics.episode_metrics``."""
        if self.core.record is None:
            raise gymnasium.error.ResetNeeded("call reset() before metrics()")
        return episode.episode_metrics_of(self.core)

    def timeseries(self, homes: str = "sample") -> pd.DataFrame:
        """The episode so far, one row per simulated minute (see ``envs/episode.py``).

        ``homes="sample"`` adds temperature/AC columns for one home per load; ``"all"``
        for every home.
        """
        if self.core.record is None:
            raise gymnasium.error.ResetNeeded("call reset() before timeseries()")
        return episode.timeseries_of(self.core, homes=homes)

    def oracle(self) -> OracleView:
        """PRIVILEGED read-only view of the simulator (for the MPC oracle only).

        A real controller never knows the thermal model or the future weather; agents
        compared on the leaderboard must use observations and ``agent_metadata()`` only.
        """
        if self.core.data is None:
            raise gymnasium.error.ResetNeeded("call reset() before oracle()")
        return make_oracle_view(self.core)

    def render(self) -> np.ndarray | None:
        """An RGB frame (uint8 H x W x 3) of bus voltages and home temperatures, or None."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        if self.core.data is None:
            raise gymnasium.error.ResetNeeded("call reset() before render()")
        return render_frame(self.core)
