"""What the PettingZoo and Gymnasium facades share: the core, the day choice, input checks,
metrics, time series, the privileged oracle view, agent metadata and rendering."""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
import pandas as pd

from gridhvac_env.envs import episode
from gridhvac_env.envs.oracle import OracleView, make_oracle_view
from gridhvac_env.envs.render import render_frame
from gridhvac_env.scenarios import DAY_SETS, RENDER_MODES, resolve_days  # noqa: F401 - re-exported
from gridhvac_env.scenarios import EnvConfig
from gridhvac_env.sim.compose import compose
from gridhvac_env.sim.core import CoSimulation
from gridhvac_env.types import HomeInfo


class EpisodeOverError(gymnasium.error.ResetNeeded, ValueError):
    """``step`` was called after the episode ended (call ``reset`` first)."""


def config_signature() -> inspect.Signature:
    """``(self, *, <EnvConfig fields with their defaults>)``: the signature shown for the
    facades' ``__init__(self, **kwargs)`` (the kwargs are listed once, in EnvConfig)."""
    kw = inspect.Parameter.KEYWORD_ONLY
    params = [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
    params += [inspect.Parameter(f.name, kw, default=f.default, annotation=f.type)
               for f in dataclasses.fields(EnvConfig)]
    return inspect.Signature(params, return_annotation=None)


def check_binary_values(values: np.ndarray, what: str) -> np.ndarray:
    """(n,) numeric 0/1 -> bool, by value whatever the dtype and byte order; ValueError
    naming `what` for NaN, non-numbers and any other value."""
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
    return values != 0


class GridHVACBase:
    """Mixin holding a :class:`CoSimulation` and the API both env forms expose."""

    core: CoSimulation

    def _init_base(self, kwargs: Mapping[str, Any]) -> None:
        """Validate every kwarg once (:class:`EnvConfig`) and build the core."""
        self.config = EnvConfig.from_kwargs(kwargs)
        self._days = self.config.days
        self.core = compose(self.config)
        self.render_mode = self.config.render_mode
        self.scenario_name = self.core.scenario.name
        self.layout = self.core.layout
        self._metadata = self._build_metadata()

    def _choose_day(self, rng: np.random.Generator, day: str | None) -> str:
        """`day` (from the reset options, already checked) or one of the configured days."""
        if day is not None:
            return day
        if len(self._days) == 1:
            return self._days[0]
        return self._days[int(rng.integers(len(self._days)))]

    def _check_can_step(self) -> None:
        if not self.core.ready:
            raise gymnasium.error.ResetNeeded("call reset() (successfully) before step()")
        if self.core.done:
            raise EpisodeOverError(
                f"the episode ended after {self.core.steps_done} steps; call reset() before step()"
            )

    def _check_ready(self, what: str) -> None:
        if not self.core.ready:
            raise gymnasium.error.ResetNeeded(f"call reset() (successfully) before {what}()")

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
        self._check_ready("metrics")
        return episode.episode_metrics_of(self.core)

    def data_options(self) -> dict[str, Any]:
        """The data options of this env (``pv_resolution``, ``load_sizing``,
        ``regulator_delay_s``, ``pv_timing``, ``pv_spread_max_min``; docs/env.md)."""
        return self.core.data_options

    def timeseries(self, homes: str = "sample") -> pd.DataFrame:
        """The episode so far, one row per simulated minute (see ``envs/episode.py``).

        ``homes="sample"`` adds temperature/AC columns for one home per load; ``"all"``
        for every home.
        """
        self._check_ready("timeseries")
        return episode.timeseries_of(self.core, homes=homes)

    def oracle(self) -> OracleView:
        """PRIVILEGED read-only view of the simulator (for the MPC oracle only).

        A real controller never knows the thermal model or the future weather; agents
        ranked on the leaderboard use observations and ``agent_metadata()`` only (an agent
        that calls this is listed as an oracle, outside the ranking).
        """
        self._check_ready("oracle")
        return make_oracle_view(self.core)

    def render(self) -> np.ndarray | None:
        """An RGB frame (uint8 H x W x 3) of bus voltages and home temperatures, or None."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        self._check_ready("render")
        return render_frame(self.core)
