"""The composition root: a scenario row and its options become a :class:`CoSimulation`, and B
rows (differing in day and home seed) a :class:`BatchedCoSimulation`.

:func:`compose` and :func:`compose_batched` are the one place that turns names into parts
(docs/extending.md):

1. the feeder: ``feeders.feeder_spec(row.feeder)`` -> its built network
   (:func:`~gridhvac_env.grid.build.build_circuit`) -> :class:`~gridhvac_env.grid.feeder.Feeder`
   (its own OpenDSS context; ``regulator_delay_s`` and ``inverter_control`` applied:
   :func:`make_feeder`); batched, that Feeder's network read once into a
   :class:`~gridhvac_env.torchfeeder.BatchedFeeder` of B feeders;
2. the population of homes on the feeder's residential loads (``layout``, home seed), its
   weights re-sized under ``load_sizing="table_iv"``;
3. the home model: :data:`scenarios.HOME_MODELS` ``[home_model](population)``;
4. the day source: :data:`scenarios.DAY_SOURCES` ``[row.day_source]`` (PV timing from the row);
5. ``CoSimulation(feeder, population, homes, days, config)`` (batched:
   ``BatchedCoSimulation(feeders, reference, populations, homes, days, configs)``).

On the env's path nothing below this module builds a part from a name (a ``Feeder`` or a
``BatchedFeeder`` made from a feeder name, as the tools and tests make them, looks it up
through :func:`gridhvac_env.grid.build.as_spec`).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from gridhvac_env.exogenous.daysource import home_pv_offsets
from gridhvac_env.feeders import feeder_spec
from gridhvac_env.grid.build import build_circuit
from gridhvac_env.grid.feeder import Feeder
from gridhvac_env.homes import HomePopulation, make_population
from gridhvac_env.scenarios import DAY_SOURCES, HOME_MODELS, EnvConfig, load_sizing_factors
from gridhvac_env.sim.core import CoSimulation
from gridhvac_env.types import DaySource, HomeModel

if TYPE_CHECKING:       # the batched parts need torch: imported where they are built
    import torch

    from gridhvac_env.envs.batched.core import BatchedCoSimulation

__all__ = ["compose", "compose_batched", "make_day_source", "make_feeder", "make_home_model",
           "make_population_of", "resolve_part"]


def resolve_part(table: Mapping[str, str], name: str, what: str) -> type:
    """The class ``"module:Class"`` registered as `name` in `table` (ValueError naming the valid ones)."""
    if name not in table:
        raise ValueError(f"unknown {what} {name!r}; valid: {', '.join(table)}")
    module, _, cls = table[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def make_feeder(config: EnvConfig, *, inverter_control: str | None = None) -> Feeder:
    """The OpenDSS feeder of `config`'s row, with its regulator delays and inverter control
    (`inverter_control`: instead of the config's)."""
    delays = config.data_options().regulator_delay_s
    mode = config.inverter_control_name if inverter_control is None else inverter_control
    return Feeder(build_circuit(feeder_spec(config.scenario_row.feeder), inverter_control=mode),
                  regulator_delay_s=None if delays is None else dict(delays))


def make_population_of(config: EnvConfig, feeder: Feeder) -> HomePopulation:
    """The homes of `config`'s layout and home seed on `feeder`'s residential loads."""
    t = feeder.tables
    population = make_population(config.layout, t.load_names, t.n_models, t.scaling, config.home_seed_used)
    if config.load_sizing == "table_iv":   # each load's homes re-weighted (factor per load)
        factors = load_sizing_factors(feeder.name, config.layout, t.load_names)
        population = replace(population, weight=population.weight * factors[population.load_index])
    return population


def make_home_model(name: str, population: HomePopulation) -> HomeModel:
    """The :data:`HOME_MODELS` backend `name` for `population`."""
    return resolve_part(HOME_MODELS, name, "home_model")(population)


def make_day_source(config: EnvConfig, feeder: Feeder, population: HomePopulation) -> DaySource:
    """The row's day source for `population` on `feeder`, with the row's PV timing and seeds."""
    row, options = config.scenario_row, config.data_options()
    home_seed = config.home_seed_used
    t = feeder.tables
    kwargs: dict[str, Any] = {"weather_seed": row.weather_seed, "home_seed": home_seed,
                              "pv_timing": options.pv_timing, "pv_resolution": options.pv_resolution}
    if options.pv_timing == "spread":
        offsets = home_pv_offsets(home_seed, population.n, options.pv_spread_max_min)
        offsets.flags.writeable = False
        kwargs["home_pv_offset_min"] = offsets
    else:
        kwargs["pv_offsets_min"] = row.pv_offsets([t.load_names[i] for i in t.pv_load_index])
    # the data are deterministic in these (and the day): environments of a process share them
    kwargs["cache_key"] = (row.day_source, feeder.name, row.weather_seed, config.layout, home_seed,
                           tuple(kwargs.get("pv_offsets_min", ())), options)
    return resolve_part(DAY_SOURCES, row.day_source, "day_source")(t, population, **kwargs)


def compose(config: EnvConfig | Mapping[str, Any] | None = None, **kwargs: Any) -> CoSimulation:
    """The co-simulation of `config` (an EnvConfig, or its fields as a mapping / keywords)."""
    if config is None:
        config = EnvConfig.from_kwargs(kwargs)
    elif kwargs:
        raise ValueError("give either a configuration or keyword arguments, not both")
    else:
        config = EnvConfig.from_kwargs(config)
    home_cls = resolve_part(HOME_MODELS, config.home_model_name, "home_model")
    if hasattr(home_cls, "require"):       # an optional extra: a clear error before anything is built
        home_cls.require()
    feeder = make_feeder(config)
    population = make_population_of(config, feeder)
    homes = make_home_model(config.home_model_name, population)
    days = make_day_source(config, feeder, population)
    return CoSimulation(feeder, population, homes, days, config)


_NETWORKS: dict[str, Any] = {}
"""``extract_network`` per feeder name, read once per process (the network is immutable; the
regulator delays are applied by the BatchedFeeder)."""


def compose_batched(configs: Sequence[EnvConfig], *, dtype: torch.dtype | None = None,
                    device: torch.device | str = "cpu", record: bool = True, compile: bool = False,
                    network: Any = None) -> BatchedCoSimulation:
    """The parts of B sub-envs (one scenario row; `configs` differ only in day and home seed)
    and their :class:`~gridhvac_env.envs.batched.core.BatchedCoSimulation`. The feeder is the
    row's, read from OpenDSS once into a :class:`~gridhvac_env.torchfeeder.BatchedFeeder` of B
    feeders (`network`: a prebuilt ``extract_network`` result of it, to share one; `dtype`
    default float32)."""
    import torch

    from gridhvac_env.envs.batched.core import BatchedCoSimulation
    from gridhvac_env.torchfeeder import BatchedFeeder, extract_network

    c0 = configs[0]
    modes = sorted({c.inverter_control_name for c in configs})
    if len(modes) > 1:
        raise ValueError(f"the sub-envs of a batched env share one inverter_control, got {modes}")
    delays = c0.data_options().regulator_delay_s
    delays = None if delays is None else dict(delays)
    reference = make_feeder(c0)
    if network is None:
        if reference.name not in _NETWORKS:
            _NETWORKS[reference.name] = extract_network(reference)
        network = _NETWORKS[reference.name]
    feeder = BatchedFeeder(network=network, batch_size=len(configs),
                           dtype=torch.float32 if dtype is None else dtype, device=device, compile=compile,
                           regulator_delay_s=delays, inverter_control=modes[0])
    pops: dict[Any, HomePopulation] = {}
    per_env = []
    for config in configs:
        seed = config.home_seed_used
        if seed not in pops:
            pops[seed] = make_population_of(config, reference)
        per_env.append(pops[seed])
    homes, days = {}, {}
    for pop in pops.values():
        config = next(c for c, p in zip(configs, per_env) if p is pop)
        homes[id(pop)] = make_home_model(config.home_model_name, pop)
        days[id(pop)] = make_day_source(config, reference, pop)
    return BatchedCoSimulation(feeder, reference, per_env, homes, days, configs, record=record)
