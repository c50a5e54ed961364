"""The scenario table, the environments' keyword arguments and the registered ids, as data.

A *scenario* (a row of :data:`SCENARIOS`) names the parts of the co-simulation (the feeder,
the home model, the day source: :func:`gridhvac_env.sim.compose.compose` builds them), how the
rooftop PV sees the sun and the seeds: ``nosync`` (the paper's IV-C.2: the PV models of a
load that carries several, on IEEE 34 the three of each of its two largest PV loads, see the
irradiance shifted by 0, 3 and 6 minutes), ``sync`` (IV-C.3: no shift anywhere, the worst
case) and ``spread`` (every home's rooftop sees its load's irradiance shifted by its own
offset, drawn once from 0..``pv_spread_max_min`` minutes: a cloud front crossing a
neighbourhood); ``ieee123_nosync`` / ``ieee123_sync`` are the first two on the IEEE 123
feeder. The ``*_voltvar`` rows are those four scenarios with the PV inverters on IEEE 1547-2018
Category B volt-var (``inverter_control``, :mod:`gridhvac_env.grid.inverters`; every other row:
``none``, unity power factor, today's dynamics). A *layout* says how homes are instantiated (``paper``: the feeder table's
building-model instances, each representing ``scaling`` homes; ``individual``: every
represented home simulated).

The Gymnasium ids are generated from the table (every scenario × layout, version
:data:`ENV_VERSION`) into :data:`ENV_VARIANTS`: keyword arguments on one class; the parts'
names (:data:`HOME_MODELS`, :data:`DAY_SOURCES`) and the CLI choices come from here too. Every keyword
argument of both environment forms is a field of :class:`EnvConfig`, validated once there,
including the paper's data options (``pv_resolution``, ``load_sizing``,
``regulator_delay_s``, ``pv_timing``, ``pv_spread_max_min``; docs/env.md).

This module is light (numpy and the standard library): ``import gridhvac_env`` registers
the ids through it without loading the simulator.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from gridhvac_env.constants import LAYOUTS, PV_RESOLUTIONS, STEPS_PER_DAY
from gridhvac_env.days import DEFAULT_DAY, EVALUATION_DAYS, TRAINING_DAYS, parse_day
from gridhvac_env.grid.inverters import INVERTER_CONTROLS, check_inverter_control
from gridhvac_env.rewards import DEFAULT_REWARD

__all__ = ["INVERTER_CONTROLS", "LAYOUTS", "PV_RESOLUTIONS"]  # re-exported; the rest below

ENV_VERSION: int = 1
"""Version of the current ids. v1 changed the metrics (bus 800 is no customer node, over /
under and bus-level events, hot and cold comfort, synchrony) and added the data options; its
default dynamics are v0's bit for bit. The v0 ids stay registered with v0's metrics
(:mod:`gridhvac_env.metrics_v0`) and Gymnasium's out-of-date warning naming v1."""
METRICS_VERSIONS: tuple[int, ...] = (0, 1)
"""Values of ``EnvConfig.metrics_version``: the metric definitions of an id's version."""

# --- the parts a scenario row names (compose.py builds them; "module:Class") ---------------
HOME_MODELS: dict[str, str] = {
    "etp": "gridhvac_env.homes:EtpHomes",                  # two-node ETP homes (default)
    "ochre": "gridhvac_env.ochre.model:OchreHomeModel",    # OCHRE dwellings (extra 'ochre'; slow)
}
"""Home model backends by name: a class ``(population) -> HomeModel`` (gridhvac_env.types)."""
DAY_SOURCES: dict[str, str] = {
    "table": "gridhvac_env.exogenous.daysource:TableDaySource",       # TMY3 + clouds, pvlib, base load
}
"""Day sources by name: a class building DayData for a feeder and population (see compose.py)."""

# --- data options (the paper's choices the benchmark can reproduce) ----------------------
LOAD_SIZINGS: tuple[str, ...] = ("instances", "table_iv")
"""``load_sizing``: instances × Table IV scaling (default), or re-weighted to Table IV's peaks."""
PV_TIMINGS: tuple[str, ...] = ("paper", "spread")
"""``pv_timing``: per-PV-system offsets of the scenario row, or per-home rooftop offsets."""
DEFAULT_HOME_SEED: int = 0
"""Seed of a scenario row's home population unless the row names another."""
DEFAULT_PV_SPREAD_MAX_MIN: int = 6
"""Largest rooftop offset under ``pv_timing="spread"`` unless ``pv_spread_max_min`` says."""
MAX_PV_SPREAD_MIN: int = 60
LOAD_SIZING_FILE = "load_sizing_table_iv.csv"
"""Per feeder: factors of ``load_sizing="table_iv"`` (scripts/derive_load_sizing.py)."""

RENDER_MODES: tuple[str, ...] = ("rgb_array",)
FORECASTS: tuple[str, ...] = ("perfect", "noisy")
"""Values of the environments' ``forecast`` kwarg (or a dict of NoisyForecast parameters)."""
_NOISY_PARAMS = ("sigma_pv_fraction", "sigma_t_out_c", "rho")
MIN_EPISODE_MINUTES = 2
"""Shortest episode: the VFI metric compares consecutive minutes."""
DAY_SETS: dict[str, tuple[str, ...]] = {"training": TRAINING_DAYS, "evaluation": EVALUATION_DAYS}
"""Names accepted for ``day`` that draw one day of a list at every reset."""
RESET_OPTIONS: tuple[str, ...] = ("day",)
"""Keys ``reset(options=...)`` accepts."""
PETTINGZOO_PROBE_OPTIONS: tuple[str, ...] = ("options",)
"""Keys the PettingZoo form ignores: ``pettingzoo.test.parallel_api_test`` probes ``reset``
with ``options={"options": 1}``, and the official conformance test must pass."""


@dataclass(frozen=True)
class Scenario:
    """One named configuration: the parts, the PV timing and the seeds (a row of :data:`SCENARIOS`)."""

    name: str
    id_name: str
    """The scenario's part of the Gymnasium id (``GridHVAC-<id_name>[-Individual]-v1``)."""
    description: str
    feeder: str = "ieee34"
    """Feeder package (``gridhvac_env.feeders.<feeder>``)."""
    home_model: str = "etp"
    """Default of the ``home_model`` kwarg (:data:`HOME_MODELS`)."""
    day_source: str = "table"
    """:data:`DAY_SOURCES` name."""
    pv_timing: str = "paper"
    """Default of the ``pv_timing`` kwarg (:data:`PV_TIMINGS`)."""
    pv_stagger_min: int = 0
    """Under ``pv_timing="paper"``: the k-th PV system (k = 0, 1, ... in the feeder's table
    order) of a load that carries several sees the irradiance k × this many minutes late
    (``nosync``: 3, so 0 / 3 / 6 minutes); 0: every system the same minute."""
    home_seed: int = DEFAULT_HOME_SEED
    """Seed of the home population (archetypes, setpoints, parameters)."""
    weather_seed: int = 0
    """Seed of the generated 1-minute cloud irradiance (same for every controller)."""
    inverter_control: str = "none"
    """Default of the ``inverter_control`` kwarg (:data:`INVERTER_CONTROLS`)."""

    def pv_offsets(self, pv_loads: Sequence[str]) -> np.ndarray:
        """(n_pv,) int minutes of delay of each PV system, from the load each sits on
        (`pv_loads`, feeder table order): k × ``pv_stagger_min`` for a load's k-th system."""
        seen: dict[str, int] = {}
        out = np.zeros(len(pv_loads), dtype=np.int64)
        for j, load in enumerate(pv_loads):
            k = seen.get(load, 0)
            seen[load] = k + 1
            out[j] = k * self.pv_stagger_min
        return out


_NOSYNC = "the PV models of each load carrying several see the sun 0/3/6 minutes late (paper IV-C.2)"
_SYNC = "all PV systems see the same irradiance at the same minute (paper IV-C.3)"
SCENARIOS: dict[str, Scenario] = {
    "nosync": Scenario(name="nosync", id_name="NoSync", description=_NOSYNC, pv_stagger_min=3),
    "sync": Scenario(name="sync", id_name="Sync", description=_SYNC),
    "spread": Scenario(
        name="spread", id_name="Spread",
        description="each home's rooftop sees its load's irradiance shifted by its own "
                    "offset of 0..pv_spread_max_min minutes (a cloud front crossing)",
        pv_timing="spread",
    ),
    "ieee123_nosync": Scenario(name="ieee123_nosync", id_name="IEEE123-NoSync", feeder="ieee123",
                               description=f"IEEE 123: {_NOSYNC}", pv_stagger_min=3),
    "ieee123_sync": Scenario(name="ieee123_sync", id_name="IEEE123-Sync", feeder="ieee123",
                             description=f"IEEE 123: {_SYNC}"),
}
INVERTER_SCENARIOS: dict[str, tuple[str, str]] = {"voltvar": ("volt-var", "VoltVar")}
"""Inverter-control variants of rows: suffix -> (``inverter_control``, id suffix)."""
INVERTER_BASE_SCENARIOS: tuple[str, ...] = ("nosync", "sync", "ieee123_nosync", "ieee123_sync")
"""The rows that get an inverter-control variant (``<row>_<suffix>``, id ``<Id>-<IdSuffix>``)."""
SCENARIOS.update({
    f"{base}_{suffix}": replace(
        SCENARIOS[base], name=f"{base}_{suffix}", id_name=f"{SCENARIOS[base].id_name}-{tag}",
        inverter_control=mode,
        description=f"{SCENARIOS[base].description}; PV inverters on IEEE 1547-2018 Category B {mode}")
    for suffix, (mode, tag) in INVERTER_SCENARIOS.items() for base in INVERTER_BASE_SCENARIOS
})
"""Every named scenario, by name (a new scenario is one row; its ids follow)."""

PAPER_SCENARIOS: tuple[str, ...] = ("nosync", "sync")
"""The two scenarios of the paper's Section IV-C (compare and the leaderboard run these)."""


@dataclass(frozen=True)
class EnvVariant:
    """One registered Gymnasium id: a scenario and a layout (kwargs of the same class), and
    the version of the metrics it reports."""

    env_id: str
    scenario: str
    layout: str
    metrics_version: int = ENV_VERSION

    @property
    def kwargs(self) -> dict[str, Any]:
        """The registration kwargs of this id (the metrics version only where it is not the
        current one)."""
        out: dict[str, Any] = {"scenario": self.scenario, "layout": self.layout}
        if self.metrics_version != ENV_VERSION:
            out["metrics_version"] = self.metrics_version
        return out


def _make_env_id(scenario: Scenario, layout: str, version: int = ENV_VERSION) -> str:
    suffix = "" if layout == "paper" else f"-{layout.title()}"
    return f"GridHVAC-{scenario.id_name}{suffix}-v{version}"


ENV_VARIANTS: tuple[EnvVariant, ...] = tuple(
    EnvVariant(_make_env_id(s, layout), s.name, layout)
    for layout in LAYOUTS for s in SCENARIOS.values()
)
"""The registered ids, generated from :data:`SCENARIOS` × :data:`LAYOUTS`."""

ENV_IDS: tuple[str, ...] = tuple(v.env_id for v in ENV_VARIANTS)
DEFAULT_ENV_ID: str = ENV_IDS[0]
LEGACY_ENV_VARIANTS: tuple[EnvVariant, ...] = tuple(
    EnvVariant(_make_env_id(SCENARIOS[s], layout, 0), s, layout, metrics_version=0)
    for layout in LAYOUTS for s in PAPER_SCENARIOS
)
"""The v0 ids (the paper's two scenarios in both layouts): today's dynamics, which equal v0's
bit for bit, with v0's metrics; ``gym.make`` warns that they are out of date."""
LEGACY_ENV_IDS: tuple[str, ...] = tuple(v.env_id for v in LEGACY_ENV_VARIANTS)
SUPERSEDED_BY: dict[str, str] = {
    v.env_id: _make_env_id(SCENARIOS[v.scenario], v.layout) for v in LEGACY_ENV_VARIANTS
}
"""v0 id -> the current id that replaces it."""
MAKEABLE_ENV_IDS: tuple[str, ...] = ENV_IDS + LEGACY_ENV_IDS
"""Every id the OpenDSS env forms accept (the CLI's ``--env`` choices): current ids first."""

# --- batched ids: the same rows on B torch feeders (gridhvac_env.envs.batched) -----
TORCH_FEEDERS: tuple[str, ...] = ("ieee34",)
"""Feeders the torch feeder models (its ``extract_network`` refuses IEEE 123's regulators)."""
BATCHED_ENV_VARIANTS: tuple[EnvVariant, ...] = tuple(
    EnvVariant(f"GridHVAC-Batched-{v.env_id.removeprefix('GridHVAC-')}", v.scenario, v.layout)
    for v in ENV_VARIANTS if SCENARIOS[v.scenario].feeder in TORCH_FEEDERS
    and SCENARIOS[v.scenario].inverter_control == "none"
)
"""``GridHVAC-Batched-<id>``: the rows of :data:`ENV_VARIANTS` whose feeder is in
:data:`TORCH_FEEDERS` and whose PV runs at unity power factor (the torch feeder has no
inverter control) (``gym.make`` gives one env, ``gym.make_vec(..., num_envs=B)`` B at once)."""
BATCHED_ENV_IDS: tuple[str, ...] = tuple(v.env_id for v in BATCHED_ENV_VARIANTS)


def batched_env_id(scenario: str = "nosync", layout: str = "paper") -> str:
    """The batched id of `scenario` × `layout` (ValueError naming the valid pairs)."""
    for v in BATCHED_ENV_VARIANTS:
        if (v.scenario, v.layout) == (scenario, layout):
            return v.env_id
    pairs = ", ".join(f"{v.scenario}/{v.layout}" for v in BATCHED_ENV_VARIANTS)
    raise ValueError(f"no batched env for scenario {scenario!r} in layout {layout!r}; valid: {pairs}")


def env_id(scenario: str = "nosync", layout: str = "paper") -> str:
    """The registered id of `scenario` × `layout` (ValueError naming the valid ones)."""
    get_scenario(scenario)
    check_layout(layout)
    return next(v.env_id for v in ENV_VARIANTS if (v.scenario, v.layout) == (scenario, layout))


def env_ids(layout: str | None = None, scenarios: Sequence[str] = PAPER_SCENARIOS) -> tuple[str, ...]:
    """Ids of `scenarios` (default the paper's two) in `layout` (None: every layout)."""
    layouts = LAYOUTS if layout is None else (check_layout(layout),)
    return tuple(env_id(s, lay) for lay in layouts for s in scenarios)


def get_scenario(name: str) -> Scenario:
    """The scenario called `name`; ValueError listing the valid names otherwise."""
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; valid scenarios: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


def check_layout(layout: str) -> str:
    """Return `layout` if valid; ValueError listing the valid layouts otherwise."""
    if not isinstance(layout, str) or layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; valid layouts: {', '.join(LAYOUTS)}")
    return layout


def get_variant(env_id: str) -> EnvVariant:
    """The variant registered as `env_id` (a current or a v0 id); ValueError listing the valid
    ids otherwise."""
    for variant in ENV_VARIANTS + LEGACY_ENV_VARIANTS:
        if variant.env_id == env_id:
            return variant
    raise ValueError(f"unknown environment id {env_id!r}; valid ids: {', '.join(ENV_IDS)} "
                     f"(and the out-of-date {', '.join(LEGACY_ENV_IDS)})")


def pv_offsets_min(scenario: Scenario, pv_loads: Sequence[str]) -> np.ndarray:
    """Irradiance delay of each PV system under ``pv_timing="paper"`` (minutes, (n_pv,) int),
    from the load of each PV system (feeder table order)."""
    return scenario.pv_offsets(pv_loads)


def scenario_names(feeder: str | None = None, pv_timing: str | None = None) -> tuple[str, ...]:
    """Names of the scenarios (on `feeder`, of default `pv_timing`, when given): CLI choices."""
    return tuple(s.name for s in SCENARIOS.values()
                 if (feeder is None or s.feeder == feeder) and (pv_timing is None or s.pv_timing == pv_timing))


# --- checks of single kwargs (one rule each) ---------------------------------------------
def _choice(value: Any, valid: Sequence[str], what: str) -> str:
    if not isinstance(value, str) or value not in valid:
        raise ValueError(f"unknown {what} {value!r}; valid: {', '.join(valid)}")
    return value


def _int_or_none(value: Any, what: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{what} must be an int or None, got {value!r}")
    return int(value)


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


def check_reset_options(options: Mapping[str, Any] | None, ignored: Sequence[str] = ()) -> str | None:
    """The day `options` asks for (None if none); ValueError for unknown keys (other than
    `ignored`) or a bad day."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict or None, got {type(options).__name__}")
    unknown = sorted(map(str, set(options) - set(RESET_OPTIONS) - set(ignored)))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; valid keys: {', '.join(RESET_OPTIONS)}")
    day = options.get("day")
    if day is not None:
        parse_day(day)
    return day


def check_forecast(forecast: str | Mapping) -> dict | None:
    """None for ``"perfect"``; the NoisyForecast parameters for ``"noisy"`` (defaults) or a
    dict of them (``sigma_pv_fraction``, ``sigma_t_out_c``, ``rho``); ValueError otherwise."""
    if isinstance(forecast, str):
        if forecast == "perfect":
            return None
        if forecast == "noisy":
            return {}
    elif isinstance(forecast, Mapping):
        from gridhvac_env.exogenous.forecast import NoisyForecast

        unknown = sorted(set(forecast) - set(_NOISY_PARAMS))
        if unknown:
            raise ValueError(f"unknown noisy-forecast parameters {unknown}; valid: "
                             f"{', '.join(_NOISY_PARAMS)}")
        NoisyForecast(**forecast)                      # validates the values
        return dict(forecast)
    raise ValueError(f"unknown forecast {forecast!r}; valid: {', '.join(FORECASTS)} or a dict "
                     f"of {', '.join(_NOISY_PARAMS)}")


def check_episode_window(start_minute: int, episode_minutes: int | None) -> tuple[int, int]:
    """Validate the episode window (minutes of day); returns (start_minute, episode_minutes)."""
    if isinstance(start_minute, bool) or not isinstance(start_minute, (int, np.integer)):
        raise ValueError(f"start_minute must be an int, got {start_minute!r}")
    start_minute = int(start_minute)
    if not 0 <= start_minute < STEPS_PER_DAY:
        raise ValueError(f"start_minute must be in [0, {STEPS_PER_DAY - 1}], got {start_minute}")
    longest = STEPS_PER_DAY - start_minute
    if longest < MIN_EPISODE_MINUTES:
        raise ValueError(f"start_minute {start_minute} leaves fewer than {MIN_EPISODE_MINUTES} "
                         f"minutes before midnight")
    if episode_minutes is None:
        return start_minute, longest
    episode_minutes = _int_or_none(episode_minutes, "episode_minutes")
    if not MIN_EPISODE_MINUTES <= episode_minutes <= longest:
        raise ValueError(
            f"episode_minutes must be in [{MIN_EPISODE_MINUTES}, {longest}] for "
            f"start_minute={start_minute}, got {episode_minutes}"
        )
    return start_minute, episode_minutes


def check_regulator_delays(delays: Mapping[str, float] | None) -> tuple[tuple[str, float], ...] | None:
    """``regulator_delay_s`` as sorted (bank, seconds) pairs; ValueError unless a mapping of
    names to finite seconds >= 0 (bank names are checked by the feeder, which knows them)."""
    if delays is None:
        return None
    if not isinstance(delays, Mapping):
        raise ValueError(f"regulator_delay_s must be a dict of regulator bank -> seconds or None, "
                         f"got {delays!r}")
    out = []
    for bank, seconds in delays.items():
        if not isinstance(bank, str):
            raise ValueError(f"regulator_delay_s keys must be regulator bank names, got {bank!r}")
        if isinstance(seconds, bool) or not isinstance(seconds, (int, float, np.integer, np.floating)) \
                or not math.isfinite(seconds) or seconds < 0:
            raise ValueError(f"regulator_delay_s[{bank!r}] must be finite seconds >= 0, got {seconds!r}")
        out.append((bank, float(seconds)))
    return tuple(sorted(out))


@dataclass(frozen=True)
class DataOptions:
    """The data options of an episode, resolved (the scenario's defaults filled in)."""

    pv_resolution: str = "1min"
    load_sizing: str = "instances"
    regulator_delay_s: tuple[tuple[str, float], ...] | None = None
    """None: the feeder tables' delays."""
    pv_timing: str = "paper"
    pv_spread_max_min: int | None = None
    """Largest rooftop offset (minutes) under ``pv_timing="spread"``; None otherwise."""


@dataclass(frozen=True)
class EnvConfig:
    """Every keyword argument of both environment forms (``GridHVACEnv``,
    ``GridHVACParallelEnv``, ``gridhvac_env.parallel_env``), validated once here.

    See docs/env.md for the meaning of each; :meth:`from_kwargs` refuses unknown names with a
    ValueError listing these fields. Normalized on construction: ``day`` becomes a tuple of
    days (:attr:`days`), ``start_minute``/``episode_minutes`` ints (``episode_minutes`` to
    midnight when None), ``regulator_delay_s`` sorted (bank, seconds) pairs.
    """

    scenario: str = "nosync"
    layout: str = "paper"
    day: str | Sequence[str] | None = None
    home_seed: int | None = None
    reward: Any = DEFAULT_REWARD
    start_minute: int = 0
    episode_minutes: int | None = None
    render_mode: str | None = None
    forecast: str | Mapping = "perfect"
    home_model: str | None = None
    """None: the scenario's (``etp``); ``"ochre"`` needs the ``ochre`` extra (slow)."""
    pv_resolution: str = "1min"
    load_sizing: str = "instances"
    regulator_delay_s: Mapping[str, float] | None = None
    pv_timing: str | None = None
    """None: the scenario's (``paper`` for nosync/sync, ``spread`` for spread)."""
    pv_spread_max_min: int | None = None
    """None: :data:`DEFAULT_PV_SPREAD_MAX_MIN` under spread timing (refused otherwise)."""
    metrics_version: int = ENV_VERSION
    """The metric definitions reported (:data:`METRICS_VERSIONS`; the v0 ids set 0)."""
    inverter_control: str | None = None
    """None: the scenario's (``none`` but on the ``*_voltvar`` rows): the PV inverters' control,
    one of :data:`INVERTER_CONTROLS` (:mod:`gridhvac_env.grid.inverters`)."""

    def __post_init__(self) -> None:
        from gridhvac_env.rewards import resolve_reward

        set_ = object.__setattr__
        row = get_scenario(self.scenario)
        check_layout(self.layout)
        set_(self, "day", resolve_days(self.day))
        set_(self, "home_seed", _int_or_none(self.home_seed, "home_seed"))
        resolve_reward(self.reward)
        start, minutes = check_episode_window(self.start_minute, self.episode_minutes)
        set_(self, "start_minute", start)
        set_(self, "episode_minutes", minutes)
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {self.render_mode!r}; valid: "
                             f"{', '.join(RENDER_MODES)} or None")
        check_forecast(self.forecast)
        if (isinstance(self.metrics_version, bool) or not isinstance(self.metrics_version, (int, np.integer))
                or self.metrics_version not in METRICS_VERSIONS):
            raise ValueError(f"metrics_version must be one of {METRICS_VERSIONS}, got {self.metrics_version!r}")
        if isinstance(self.forecast, Mapping):
            set_(self, "forecast", dict(self.forecast))
        if self.home_model is not None:
            _choice(self.home_model, tuple(HOME_MODELS), "home_model")
        _choice(self.pv_resolution, tuple(PV_RESOLUTIONS), "pv_resolution")
        _choice(self.load_sizing, LOAD_SIZINGS, "load_sizing")
        set_(self, "regulator_delay_s", check_regulator_delays(self.regulator_delay_s))
        timing = row.pv_timing if self.pv_timing is None else _choice(self.pv_timing, PV_TIMINGS,
                                                                      "pv_timing")
        spread = _int_or_none(self.pv_spread_max_min, "pv_spread_max_min")
        if spread is not None and timing != "spread":
            raise ValueError(f"pv_spread_max_min applies only with pv_timing='spread' (this "
                             f"configuration's pv_timing is {timing!r})")
        if spread is not None and not 0 <= spread <= MAX_PV_SPREAD_MIN:
            raise ValueError(f"pv_spread_max_min must be in [0, {MAX_PV_SPREAD_MIN}] minutes, "
                             f"got {spread}")
        if self.inverter_control is not None:
            check_inverter_control(self.inverter_control)
            if self.inverter_control != "none" and self.metrics_version == 0:
                raise ValueError("inverter_control needs the v1 metrics (metrics_version=1)")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The valid keyword arguments, in order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_kwargs(cls, kwargs: Mapping[str, Any]) -> EnvConfig:
        """The configuration of `kwargs`; ValueError naming unknown keys and the valid ones."""
        if isinstance(kwargs, EnvConfig):
            return kwargs
        unknown = sorted(set(kwargs) - set(cls.field_names()))
        if unknown:
            raise ValueError(f"unknown keyword argument(s) {unknown} for the GridHVAC "
                             f"environments; valid: {', '.join(cls.field_names())}")
        return cls(**kwargs)

    @property
    def days(self) -> tuple[str, ...]:
        """The days a reset draws from (``day`` resolved)."""
        return self.day  # type: ignore[return-value]  # normalized in __post_init__

    @property
    def scenario_row(self) -> Scenario:
        return SCENARIOS[self.scenario]

    @property
    def home_seed_used(self) -> int:
        """The seed of the home population (the kwarg, else the scenario's)."""
        return self.scenario_row.home_seed if self.home_seed is None else self.home_seed

    @property
    def inverter_control_name(self) -> str:
        """The PV inverters' control of this configuration (the kwarg, else the scenario's)."""
        return self.inverter_control or self.scenario_row.inverter_control

    @property
    def home_model_name(self) -> str:
        """The home model of this configuration (the kwarg, else the scenario's)."""
        return self.home_model or self.scenario_row.home_model

    def data_options(self) -> DataOptions:
        """The data options with the scenario's defaults filled in."""
        timing = self.pv_timing or self.scenario_row.pv_timing
        spread = self.pv_spread_max_min
        if timing == "spread" and spread is None:
            spread = DEFAULT_PV_SPREAD_MAX_MIN
        return DataOptions(pv_resolution=self.pv_resolution, load_sizing=self.load_sizing,
                           regulator_delay_s=self.regulator_delay_s, pv_timing=timing,
                           pv_spread_max_min=int(spread) if spread is not None else None)

    def as_kwargs(self) -> dict[str, Any]:
        """The fields as a kwargs dict (``EnvConfig(**cfg.as_kwargs()) == cfg``)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if out["regulator_delay_s"] is not None:
            out["regulator_delay_s"] = dict(out["regulator_delay_s"])
        return out


def data_options_dict(options: DataOptions) -> dict[str, Any]:
    """`options` as a JSON-ready dict (delays as {bank: seconds} or None)."""
    out = asdict(options)
    if out["regulator_delay_s"] is not None:
        out["regulator_delay_s"] = dict(out["regulator_delay_s"])
    return out


def load_sizing_factors(feeder: str, layout: str, load_names: Sequence[str]) -> np.ndarray:
    """(n_loads,) weight factors of ``load_sizing="table_iv"`` for `layout`, in `load_names`
    order, from ``feeders/<feeder>/load_sizing_table_iv.csv``. ValueError naming the file for
    a missing load or column, or a factor that is not finite and > 0."""
    from gridhvac_env.paths import feeder_dir

    path = feeder_dir(feeder) / LOAD_SIZING_FILE
    if not path.is_file():
        raise ValueError(f"load_sizing='table_iv' needs {path}, which is missing")
    with path.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    need = {"layout", "load", "factor"}
    if not rows or not need <= set(rows[0]):
        raise ValueError(f"{path}: expected columns {sorted(need)}")
    factors: dict[str, float] = {}
    for row in rows:
        if row["layout"] != layout:
            continue
        try:
            value = float(row["factor"])
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{path}: factor of {row['load']} ({layout}) must be finite and > 0, "
                             f"got {row['factor']!r}")
        factors[row["load"]] = value
    missing = [name for name in load_names if name not in factors]
    if missing:
        raise ValueError(f"{path}: no {layout!r} factor for loads {missing}")
    return np.array([factors[name] for name in load_names])


def per_env_kwargs(num_envs: int, kwargs: Mapping[str, Any], days: Sequence[Any] | None = None,
                   home_seeds: Sequence[int | None] | None = None, *, unit: str = "env") -> list[dict[str, Any]]:
    """The kwargs of each of `num_envs` envs: `kwargs` for all, plus ``day=days[i]`` and
    ``home_seed=home_seeds[i]`` where given (one per env). ValueError for a bad count, a list
    of the wrong length, or a name given both for all and per env (`unit`: "env" or
    "sub-env", in the messages). The kwargs are not validated here."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
    out = [dict(kwargs) for _ in range(int(num_envs))]
    for name, values in (("day", days), ("home_seed", home_seeds)):
        if values is None:
            continue
        if isinstance(values, str) or not isinstance(values, Sequence) or len(values) != num_envs:
            raise ValueError(f"{name}s must be a list of one {name} per {unit} ({num_envs}), got {values!r}")
        if name in kwargs:
            raise ValueError(f"give {name} either for all {unit}s ({name}=...) or per {unit} ({name}s=[...]), "
                             "not both")
        for kw, value in zip(out, values):
            kw[name] = value
    return out
