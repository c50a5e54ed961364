"""The autonomy probe: a test of an ``autonomous`` declaration that the agent cannot predict.

A *draw* (:func:`draw_probe`, a pure function of a 63-bit seed) picks, for every layout of the
suite, one whole suite cell at random (scenario, day, home seed, reset seed) and, once the
cell's homes are known, sub-populations of them: :data:`PROBE_SINGLES` homes alone, one random
subset of 2 to n/2 homes and one of n/2 + 1 to n - 1 homes, each in random order (for the
``individual`` layout's 477 homes, sizes from 2 to 476; for ``paper``'s 66, 2 to 65).

:func:`run_probe` runs each drawn cell's whole day through the harness's one episode loop
(:func:`gridhvac_env.evaluation.run_episode`) under the agent built for all the cell's homes,
exactly as the suite runs that cell, and beside it one more copy of the agent per
sub-population, built from that population's ``HomeInfo`` and fed only its rows of every
observation (taken before the full agent acts). An autonomous agent's action for a home
depends only on that home's observation history and ``HomeInfo``, so every home acts the same
at every minute of the day in every population it is in; each (minute, home, population)
where it does not is a *difference*.

Agent errors (raised in ``__init__``, ``reset`` or ``act``; an action of the wrong shape,
``None``, a dict missing homes, NaN, values other than 0/1) are the harness's
:class:`~gridhvac_env.evaluation.AgentError`: one line naming agent, env id, day, home seed,
reset seed and minute.

What this guarantees, and what it cannot: leaderboard/README.md ("The autonomy probe").
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass, field
from typing import Any

import numpy as np

PROBE_SINGLES: int = 2
"""Homes of each drawn cell that the probe also runs alone (a population of one)."""
PROBE_MAX_LINES: int = 20
"""Differences listed in full per probe (all are counted)."""
PROBE_EPISODE_MINUTES: int | None = None
"""Length of the probe's episodes (None = the whole day, from minute 0). Only tests unrelated
to the probe's power shorten it; verify always runs with the package's value."""
SEED_BITS: int = 63
"""Probe seeds are integers in [0, 2**SEED_BITS)."""
_STREAM = 0x6A7574   # the probe's own random stream tag (no other stream uses it)


@dataclass(frozen=True)
class ProbeCell:
    """One drawn suite cell: (layout, env_id, day, home_seed, seed) as in an entry's results."""

    layout: str
    env_id: str
    day: str
    home_seed: int
    seed: int

    def record(self) -> dict[str, Any]:
        return {"layout": self.layout, "env_id": self.env_id, "day": self.day,
                "home_seed": self.home_seed, "seed": self.seed}


@dataclass(frozen=True)
class ProbeDraw:
    """What one probe runs (module docstring): the seed and its cells, one per layout."""

    seed: int
    cells: tuple[ProbeCell, ...]

    def record(self) -> dict[str, Any]:
        """The entry's ``autonomy_probe`` block: ``{"seed", "cells": [...]}``."""
        return {"seed": self.seed, "cells": [c.record() for c in self.cells]}

    def populations(self, index: int, n_homes: int) -> list[np.ndarray]:
        """The sub-populations of cell `index` with `n_homes` homes: arrays of home indices
        (int64, each in random order), singles first."""
        rng = np.random.default_rng((_STREAM, self.seed, index, n_homes))
        sizes = [1] * min(PROBE_SINGLES, n_homes)
        half = n_homes // 2
        if half >= 2:
            sizes.append(int(rng.integers(2, half + 1)))
        if half + 1 <= n_homes - 1:
            sizes.append(int(rng.integers(half + 1, n_homes)))
        return [rng.permutation(n_homes)[:k].astype(np.int64) for k in sizes]


def fresh_probe_seed() -> int:
    """A seed no one can know in advance (the OS's randomness)."""
    return secrets.randbits(SEED_BITS)


def check_probe_seed(seed: Any) -> int:
    """`seed` if it is an int in [0, 2**63); ValueError otherwise."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2 ** SEED_BITS:
        raise ValueError(f"probe seed must be an integer in [0, 2**{SEED_BITS}), got {seed!r}")
    return int(seed)


def draw_probe(seed: int) -> ProbeDraw:
    """The probe of `seed`: per layout of the suite (as it is now; one without cells is
    skipped), a cell drawn uniformly among its env ids (scenarios), days, home seeds and reset
    seeds."""
    from gridhvac_env.leaderboard import suite as su

    seed = check_probe_seed(seed)
    rng = np.random.default_rng((_STREAM, seed))

    def pick(options):
        return options[int(rng.integers(len(options)))]

    cells = tuple(ProbeCell(name, pick(layout.env_ids), pick(layout.days), int(pick(su.HOME_SEEDS)),
                            int(pick(su.SEEDS)))
                  for name, layout in su.SUITE.items() if layout.env_ids and layout.days)
    return ProbeDraw(seed, cells)


@dataclass
class ProbeResult:
    """Outcome of :func:`run_probe`: the draw, the number of differences (in all and per
    cell), the first :data:`PROBE_MAX_LINES` of them as text, and the population sizes run
    per cell."""

    draw: ProbeDraw
    differences: int = 0
    lines: list[str] = field(default_factory=list)
    population_sizes: list[list[int]] = field(default_factory=list)
    cell_differences: list[int] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.differences == 0


def _checked_action(action: Any, n_homes: int, what: str) -> np.ndarray:
    """An agent's action as bool (n_homes,), by the env's own rule; ValueError naming `what`."""
    from gridhvac_env.envs._base import check_binary_values

    try:
        values = np.asarray(action)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be an array of {n_homes} values 0/1: {exc}") from None
    if values.shape != (n_homes,):
        raise ValueError(f"{what} must have shape ({n_homes},) (one 0/1 per home), got shape "
                         f"{values.shape}" + (" (the agent returned None)" if action is None else ""))
    return check_binary_values(values, what)


class _ProbeAgent:
    """The agent as the harness runs it for a probe cell: the full population's agent acts
    (its action goes to the env); every sub-population's copy acts on its rows beside it and
    each home's two actions are compared."""

    def __init__(self, full: Any, subs: list[tuple[np.ndarray, Any]], homes: list[Any], env: Any,
                 cell: ProbeCell, result: ProbeResult):
        from gridhvac_env.agents.base import as_array_policy

        def policy(agent, ids):
            return agent.act_array if hasattr(agent, "act_array") else as_array_policy(agent, ids)

        self.agents = [full, *(agent for _, agent in subs)]
        self.full = policy(full, tuple(h.agent for h in homes))
        self.subs = [(idx, policy(agent, tuple(homes[i].agent for i in idx))) for idx, agent in subs]
        self.ids = [h.agent for h in homes]
        self.env, self.cell, self.result = env, cell, result

    def reset(self, seed: int | None = None) -> None:
        for agent in self.agents:
            if hasattr(agent, "reset"):
                agent.reset(seed=seed)

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        n = len(self.ids)
        rows = [observations[idx] for idx, _ in self.subs]          # copies, before anyone acts
        action = _checked_action(self.full(observations), n, f"action for all {n} homes")
        for (idx, policy), obs in zip(self.subs, rows):
            own = _checked_action(policy(obs), len(idx), f"action for a population of {len(idx)} homes")
            for j in np.flatnonzero(own != action[idx]).tolist():
                self._difference(int(idx[j]), bool(action[idx[j]]), bool(own[j]), len(idx))
        return action.astype(np.int64)

    def _difference(self, home: int, among_all: bool, own: bool, size: int) -> None:
        r = self.result
        r.differences += 1
        r.cell_differences[-1] += 1
        if len(r.lines) < PROBE_MAX_LINES:
            c = self.cell
            where = "alone" if size == 1 else f"in a population of {size}"
            r.lines.append(f"{c.env_id} {c.day} home_seed {c.home_seed}, minute {self.env.unwrapped.core.minute}, "
                           f"home {self.ids[home]}: {int(among_all)} among all {len(self.ids)} homes, "
                           f"{int(own)} {where}")


def run_probe(spec: str, draw: ProbeDraw, progress: bool = False) -> ProbeResult:
    """Run the probe `draw` for agent `spec` (module docstring); AgentError (a ValueError
    naming agent, env, day and minute) if the agent fails, EpisodeError if a step fails."""
    from gridhvac_env.agents.registry import (_check_agent, _construct, env_agent_metadata, make_agent,
                                              resolve_agent_class)
    from gridhvac_env.evaluation import Cell, _reraise, make_env, run_episode

    cls = resolve_agent_class(spec)
    result = ProbeResult(draw)
    for index, cell in enumerate(draw.cells):
        episode = Cell(cell.env_id, cell.day, cell.home_seed, cell.seed, episode_minutes=PROBE_EPISODE_MINUTES)
        env = make_env(cell.env_id, **episode.make_kwargs())
        try:
            core = env.unwrapped.core
            where = {"agent": spec, "env_id": cell.env_id, "day": cell.day, "home_seed": core.home_seed,
                     "seed": cell.seed, "minute": core.minute}
            homes = env_agent_metadata(env)
            populations = draw.populations(index, len(homes))
            try:
                full = make_agent(spec, env)
                subs = []
                for idx in populations:
                    agent = _construct(cls, [homes[i] for i in idx], spec)
                    _check_agent(agent, spec)
                    subs.append((idx, agent))
            except Exception as exc:  # noqa: BLE001 - the agent's own error, named with where
                _reraise(exc, where, "the agent could not be built", blame_agent=True)
            result.population_sizes.append([len(idx) for idx in populations])
            result.cell_differences.append(0)
            probe = _ProbeAgent(full, subs, homes, env, cell, result)
            run_episode(env, probe, seed=cell.seed, progress=progress, agent_name=spec,
                        desc=f"autonomy probe {spec} {cell.env_id} {cell.day}")
        finally:
            env.close()
    return result


def autonomy_probe(spec: str, seed: int | None = None) -> list[str]:
    """The differences of the probe of `seed` (None: a fresh one) for `spec`, as text: the
    first :data:`PROBE_MAX_LINES`, then one line counting the rest; empty: consistent."""
    result = run_probe(spec, draw_probe(fresh_probe_seed() if seed is None else seed))
    more = result.differences - len(result.lines)
    return result.lines + ([f"... and {more} more"] if more > 0 else [])
