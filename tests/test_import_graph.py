"""Imports point down the layers of the package (docs/design.md, "Layers"): the facades
(``gridhvac_env/envs/gym.py``, ``envs/parallel.py``, ``envs/vector.py``, ``envs/batched/env.py``)
call the core (``gridhvac_env/sim/core.py``, ``envs/batched/core.py``), which calls the physics
(``gridhvac_env/grid/``, ``homes/``, ``exogenous/``, ``torchfeeder/``), never back; the env never
imports agents, agents never import the core, physics never imports the scenario table, and
only the composition root (``gridhvac_env/sim/compose.py``) builds parts from names.

Every ``import`` / ``from ... import`` of the package's modules is read with ``ast`` (module
level and inside functions alike: a lazy import is still a dependency), except those under
``if TYPE_CHECKING:`` (annotations only, never run). The design's top-level folders
(``agents/``, ``feeders/``, ``baselines/``, ``leaderboard/``) are scanned under their installed
names ``gridhvac_env.<folder>`` (pyproject.toml's package-dir)."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# installed name -> source folder (pyproject.toml package-dir)
ROOTS = {"gridhvac_env": REPO / "gridhvac_env", "gridhvac_env.agents": REPO / "agents",
         "gridhvac_env.feeders": REPO / "feeders", "gridhvac_env.baselines": REPO / "baselines",
         "gridhvac_env.leaderboard": REPO / "leaderboard"}

_P = "gridhvac_env."
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", tuple(_P + m for m in ("_version", "constants", "types", "paths", "extras", "provenance",
                                    "seeding", "data"))),
    ("definitions", tuple(_P + m for m in ("days", "observation", "rewards", "metrics", "metrics_v0"))),
    ("physics", tuple(_P + m for m in ("grid", "feeders", "homes", "ochre", "exogenous", "torchfeeder"))),
    ("scenarios", (_P + "scenarios",)),
    ("core", tuple(_P + m for m in ("sim", "envs", "envs._base", "envs.episode", "envs.oracle", "envs.render",
                                    "envs.batched.core", "envs.batched.inverters"))),
    ("facades", tuple(_P + m for m in ("envs.gym", "envs.parallel", "envs.vector", "envs.registration",
                                       "envs.batched", "envs.batched.env"))),
    ("agents", (_P + "agents",)),
    ("harness", tuple(_P + m for m in ("evaluation", "benchmarks", "cosim", "torchfeeder.validate",
                                       "baselines", "leaderboard"))),
    ("cli", (_P + "cli",)),
)
"""Bottom to top; a module may import its own layer and those below. A module belongs to the
layer of its longest matching prefix (``envs.batched.core`` is core, ``envs.batched.env`` a facade;
``envs/__init__.py`` is a docstring, in the core layer)."""
EXCEPTIONS: dict[tuple[str, str], str] = {
    ("gridhvac_env.agents.dpc.train", "gridhvac_env.evaluation.outputs"): "json_text: the card's JSON",
    ("gridhvac_env.agents.ppo", "gridhvac_env.evaluation.outputs"): "to_jsonable: the card's JSON",
    ("gridhvac_env.agents.dpc.coord_train", "gridhvac_env.evaluation.outputs"): "json_text: the card's JSON",
}
"""Upward imports that are tools' helpers, not dependencies of the layer (each says why)."""

ENV = (_P + "sim", _P + "exogenous.daysource", _P + "envs", _P + "scenarios")
"""The env and what it is made of (the evaluation harness above it runs agents: not here)."""
AGENTS = (_P + "agents",)
CORE = (_P + "sim", _P + "envs._base", _P + "envs.episode", _P + "envs.oracle", _P + "envs.render")
"""The simulator's internals. An agent's trainer may build an env through its public facade
(envs.gym / envs.parallel / envs.batched, as SB3 does); an agent never reads the core."""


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


def _type_checking_only(tree: ast.AST) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:``."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            out |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return out


def imports_of(name: str) -> set[str]:
    """The package modules `name` imports at run time (absolute names; relative imports resolved;
    ``from gridhvac_env import x`` counts as ``gridhvac_env.x``, not the package root)."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    typing_only = _type_checking_only(tree)
    package = name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            subs = {f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in MODULES}
            found |= subs
            if not subs or mod != "gridhvac_env":
                found.add(mod)
    return {m for m in found if m.startswith("gridhvac_env")}


def _within(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def layer_of(module: str) -> int | None:
    """Index in LAYERS of `module` (longest matching prefix), None for the package root."""
    best, best_len = None, -1
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best_len:
                best, best_len = i, len(p)
    return best


def _violations(sources: tuple[str, ...], forbidden: tuple[str, ...]) -> list[tuple[str, str]]:
    return sorted((m, dep) for m in MODULES if _within(m, sources)
                  for dep in imports_of(m) if _within(dep, forbidden))


def test_the_scan_sees_the_package():
    assert {"gridhvac_env.sim.core", "gridhvac_env.sim.minute", "gridhvac_env.grid.feeder",
            "gridhvac_env.homes.thermostat", "gridhvac_env.exogenous.daysource", "gridhvac_env.envs._base",
            "gridhvac_env.agents.mpc", "gridhvac_env.agents.dpc.data", "gridhvac_env.feeders.ieee34"} <= set(MODULES)
    assert "gridhvac_env.types" in imports_of("gridhvac_env.agents.base")
    assert "gridhvac_env.sim.core" in imports_of("gridhvac_env.sim.compose")
    assert "gridhvac_env.sim.minute" in imports_of("gridhvac_env.envs.batched.core")


def test_every_module_has_a_layer():
    assert [m for m in MODULES if m != "gridhvac_env" and layer_of(m) is None] == []


def test_imports_point_down_the_layers():
    """Facades -> core -> physics -> definitions -> base, never back (LAYERS)."""
    up = sorted((m, dep, LAYERS[layer_of(m)][0], LAYERS[layer_of(dep)][0]) for m in MODULES
                if m != "gridhvac_env" for dep in imports_of(m)
                if dep in MODULES and dep != "gridhvac_env" and layer_of(dep) > layer_of(m)
                and (m, dep) not in EXCEPTIONS)
    assert up == []


def test_the_exceptions_are_still_imports():
    assert [pair for pair in EXCEPTIONS if pair[1] not in imports_of(pair[0])] == []


def test_env_never_imports_agents():
    assert _violations(ENV, AGENTS) == []


def test_agents_never_import_the_core():
    assert _violations(AGENTS, CORE) == []


def test_physics_never_imports_scenarios_the_core_or_agents():
    physics = tuple(m for m in MODULES if m != "gridhvac_env" and layer_of(m) <= 2)   # base .. physics
    assert "gridhvac_env.torchfeeder.powerflow" in physics and "gridhvac_env.torchfeeder.validate" not in physics
    assert [(m, d) for m in physics for d in imports_of(m)
            if _within(d, (_P + "scenarios", *CORE, *AGENTS))] == []


def test_the_cores_build_no_part_from_a_name():
    """The cores receive their parts: no feeder lookup, no home-model or day-source factory."""
    for core in ("gridhvac_env.sim.core", "gridhvac_env.envs.batched.core"):
        deps = imports_of(core)
        assert "gridhvac_env.feeders" not in deps
        assert not any(d.startswith("gridhvac_env.ochre") for d in deps)
        assert not any(d.startswith("gridhvac_env.grid.build") for d in deps)
    assert "gridhvac_env.sim.compose" not in imports_of("gridhvac_env.sim.core")
    src = MODULES["gridhvac_env.sim.core"].read_text(encoding="utf-8")
    assert "Feeder(" not in src and "make_population(" not in src and "EtpHomes(" not in src
    batched = MODULES["gridhvac_env.envs.batched.core"].read_text(encoding="utf-8")
    assert "Feeder(" not in batched.replace("BatchedFeeder(", "") and "make_population(" not in batched


def test_the_composition_root_is_the_one_place_that_builds_a_feeder_from_a_row():
    users = sorted(m for m in MODULES if "gridhvac_env.feeders" in imports_of(m)
                   and _within(m, ("gridhvac_env.sim", "gridhvac_env.envs")))
    assert users == ["gridhvac_env.sim.compose"]


def test_the_docstring_cites_files_that_exist():
    import re

    cited = re.findall(r"``([\w/.]+(?:\.py|/))``", __doc__)
    assert len(cited) >= 8
    missing = [c for c in cited if not ((REPO / c).exists() or (REPO / "gridhvac_env" / c).exists())]
    assert missing == []
    assert (REPO / "docs" / "design.md").is_file()
