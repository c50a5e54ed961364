"""Imports point down (docs/design.md, the paragraph "Imports point down"): the env never imports
agents, agents never import the core, physics never imports scenarios, and only the composition root builds parts from names.

Every ``import`` / ``from ... import`` of the package's modules is read with ``ast`` (module
level and inside functions alike: a lazy import is still a dependency)."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# installed name -> source folder (pyproject.toml package-dir)
ROOTS = {"gridhvac_env": REPO / "gridhvac_env", "gridhvac_env.agents": REPO / "agents",
         "gridhvac_env.feeders": REPO / "feeders", "gridhvac_env.baselines": REPO / "baselines",
         "gridhvac_env.leaderboard": REPO / "leaderboard"}

PHYSICS = ("gridhvac_env.constants", "gridhvac_env.types", "gridhvac_env.homes", "gridhvac_env.homes.day",
           "gridhvac_env.homes.thermostat", "gridhvac_env.exogenous.weather", "gridhvac_env.exogenous.pv", "gridhvac_env.exogenous.baseload",
           "gridhvac_env.days", "gridhvac_env.exogenous.forecast", "gridhvac_env.observation", "gridhvac_env.metrics",
           "gridhvac_env.rewards", "gridhvac_env.grid.feeder", "gridhvac_env.grid.build",
           "gridhvac_env.feeders", "gridhvac_env.ochre")
"""Physics, data and the feeder bridge: below the scenario table and the core."""
ENV = ("gridhvac_env.sim.core", "gridhvac_env.sim.compose", "gridhvac_env.exogenous.daysource", "gridhvac_env.envs",
       "gridhvac_env.scenarios")
"""The env and what it is made of (the evaluation harness above it runs agents: not here)."""
AGENTS = ("gridhvac_env.agents",)
CORE = ("gridhvac_env.sim.core", "gridhvac_env.sim.compose", "gridhvac_env.exogenous.daysource", "gridhvac_env.envs._base",
        "gridhvac_env.envs.episode", "gridhvac_env.envs.oracle", "gridhvac_env.envs.render")
"""The simulator's internals. An agent's trainer may build an env through its public facade
(envs.gym / envs.parallel, as SB3 does); an agent never reads the core (README.md, "Writing an agent")."""


def _module_names() -> dict[str, Path]:
    out = {}
    for root, folder in ROOTS.items():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            name = ".".join([root, *parts])
            if root == "gridhvac_env" and parts and parts[0] in ("agents", "feeders", "baselines", "leaderboard"):
                continue
            out[name] = path
    return out


MODULES = _module_names()


def imports_of(name: str) -> set[str]:
    """The package modules `name` imports (absolute names; relative imports resolved)."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    package = name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            found.add(mod)
            found |= {f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in MODULES}
    return {m for m in found if m.startswith("gridhvac_env")}


def _within(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def _violations(sources: tuple[str, ...], forbidden: tuple[str, ...]) -> list[tuple[str, str]]:
    return sorted((m, dep) for m in MODULES if _within(m, sources)
                  for dep in imports_of(m) if _within(dep, forbidden))


def test_the_scan_sees_the_package():
    assert {"gridhvac_env.sim.core", "gridhvac_env.envs._base", "gridhvac_env.agents.mpc",
            "gridhvac_env.agents.dpc.data", "gridhvac_env.feeders.ieee34"} <= set(MODULES)
    assert "gridhvac_env.types" in imports_of("gridhvac_env.agents.base")
    assert "gridhvac_env.sim.core" in imports_of("gridhvac_env.sim.compose")


def test_env_never_imports_agents():
    assert _violations(ENV, AGENTS) == []


def test_agents_never_import_the_core():
    assert _violations(AGENTS, CORE) == []


def test_physics_never_imports_scenarios_the_core_or_agents():
    assert _violations(PHYSICS, ("gridhvac_env.scenarios", *CORE, *AGENTS)) == []


def test_the_core_builds_no_part_from_a_name():
    """The core receives its parts: no feeder lookup, no home-model or day-source factory."""
    deps = imports_of("gridhvac_env.sim.core")
    assert "gridhvac_env.feeders" not in deps and "gridhvac_env.sim.compose" not in deps
    assert not any(d.startswith("gridhvac_env.ochre") for d in deps)
    src = MODULES["gridhvac_env.sim.core"].read_text(encoding="utf-8")
    assert "Feeder(" not in src and "make_population(" not in src and "EtpHomes(" not in src
