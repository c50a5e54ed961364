"""The headline grid challenge as data: its grid, its targets, and each agent's verdict.

The grid: both scenarios (no-sync, sync) × both layouts (``paper``, ``individual``) × the paired
cells (5 held-out days × 2 home seeds, reset seed 0). The targets (:data:`TARGETS`) hold in
every (scenario, layout) *group*, on the mean over its cells of the paired change against a
reference (``paired`` of compare.json), plus one target across scenarios
(:data:`SYNC_TAPS`) and the moonshot (:data:`MOONSHOT`). :func:`verdicts` applies them;
:func:`format_challenge` / :func:`challenge_markdown` print the table ``gridhvac compare
--challenge`` shows (and docs/results.md copies).

An agent *meets the challenge* when every target holds in every group and the sync target
holds in both layouts. The issue asks for one such shipped controller per leaderboard track
(``autonomous``, ``coordinated``): :func:`verdicts` lists who meets it, by track.

Beside the targets, every agent is set against its track's rule controller (:data:`PEERS`:
``slotted`` for ``autonomous``, ``coordinator`` for ``coordinated``) on the same cells: it
*beats* the peer on a metric in a group when the mean paired difference (agent − peer) is
below 0 with the upper end of its 95 % CI below 0 (:func:`peer_checks`, from ``per_cell``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from gridhvac_env.baselines.reference import PAPER_REFERENCE
from gridhvac_env.evaluation import BASE_AGENT, DITHERED_AGENT, env_id_for

SCENARIOS: tuple[str, ...] = ("nosync", "sync")
LAYOUTS: tuple[str, ...] = ("paper", "individual")


@dataclass(frozen=True)
class Target:
    """One target on one group: the mean paired change of `metric` against `reference`
    (``stat`` "pct": percent change, "diff": difference in the metric's unit) must be
    ``<= bound`` (``< bound`` if `strict`); with `ci_below_zero` the upper end of its 95 % CI
    must be below 0 too (the improvement is significant)."""

    name: str
    text: str
    metric: str
    reference: str
    stat: str
    bound: float
    strict: bool = False
    ci_below_zero: bool = False

    def check(self, stats: Mapping[str, Any] | None) -> dict[str, Any]:
        """``{"value", "ci95", "n", "met"}`` from the paired statistics of the metric (None:
        not run, not met)."""
        if not stats:
            return {"value": None, "ci95": None, "n": 0, "met": False}
        value, ci = (stats["mean_pct"], stats["ci95_pct"]) if self.stat == "pct" else (
            stats["mean_diff"], stats["ci95_diff"])
        value, ci = _num(value), _num(ci)
        met = value is not None and (value < self.bound if self.strict else value <= self.bound)
        if self.ci_below_zero:
            met = met and ci is not None and value + ci < 0.0
        return {"value": value, "ci95": ci, "n": int(stats["n"]), "met": bool(met)}


TARGETS: tuple[Target, ...] = (
    Target("vfi", "VFI <= -20 % vs deadband, CI excluding 0", "vfi_mean", BASE_AGENT, "pct", -20.0,
           ci_below_zero=True),
    Target("taps", "tap changes <= -14 % vs deadband, CI excluding 0", "tap_changes_total", BASE_AGENT,
           "pct", -14.0, ci_below_zero=True),
    Target("vfi_vs_dithered", "VFI below dithered's (paired mean < 0)", "vfi_mean", DITHERED_AGENT, "pct",
           0.0, strict=True),
    Target("taps_vs_dithered", "tap changes below dithered's (paired mean < 0)", "tap_changes_total",
           DITHERED_AGENT, "pct", 0.0, strict=True),
    Target("hot", "hot-side comfort <= deadband + 0.25 °C·h per home-day", "comfort_hot_deg_h", BASE_AGENT,
           "diff", 0.25),
    Target("net", "net energy <= +1 % vs deadband", "net_energy_kwh", BASE_AGENT, "pct", 1.0),
)
"""Targets every (scenario, layout) group must meet."""

SYNC_TAPS = Target("sync_taps", "in sync, a tap reduction vs deadband at least the no-sync one (per layout)",
                   "tap_changes_total", BASE_AGENT, "pct", 0.0)
"""Across scenarios: per layout, mean sync tap change <= mean no-sync tap change (the bound is
not used: the no-sync value is)."""

MOONSHOT: tuple[Target, ...] = (
    Target("moonshot_vfi", "VFI <= -40 % vs deadband (twice the paper's), CI excluding 0", "vfi_mean",
           BASE_AGENT, "pct", -40.0, ci_below_zero=True),
    TARGETS[4],
)
"""The moonshot: these in every group (the same comfort limit)."""

COLUMNS: tuple[tuple[str, str, str, str], ...] = (
    ("net %", "net_energy_kwh", "pct", "{:+.1f} ± {:.1f}"),
    ("VFI %", "vfi_mean", "pct", "{:+.1f} ± {:.1f}"),
    ("taps %", "tap_changes_total", "pct", "{:+.1f} ± {:.1f}"),
    ("hot °C·h", "comfort_hot_deg_h", "diff", "{:+.3f} ± {:.3f}"),
)
"""Columns of the table (label, metric, statistic, format), each vs every reference."""

NOT_APPLICABLE: dict[str, Any] = {"value": None, "ci95": None, "n": 0, "met": None}
"""The check of a target against the agent itself (``dithered`` vs ``dithered``): not applicable;
a reference never meets the challenge."""

PEERS: dict[str, str] = {"autonomous": "slotted", "coordinated": "coordinator"}
"""The rule controller each track's agents are set against (paired per cell)."""
PEER_METRICS: tuple[tuple[str, str], ...] = (("vfi", "vfi_mean"), ("taps", "tap_changes_total"))
"""(name, metric) of the peer comparison."""

PAPER_KEYS: dict[str, str] = {"net_energy_kwh": "net_energy_pct", "vfi_mean": "vfi_pct",
                              "tap_changes_total": "taps_pct"}


def _num(x: Any) -> float | None:
    return None if x is None or x != x else float(x)


def group_env_ids(scenarios: Sequence[str] = SCENARIOS, layouts: Sequence[str] = LAYOUTS) -> dict[str, str]:
    """``{"<scenario>/<layout>": env id}`` of the challenge's groups (from the scenario table)."""
    return {f"{s}/{lay}": env_id_for(s, lay) for lay in layouts for s in scenarios}


def _stats(paired: Mapping[str, Any], ref: str, env_id: str, agent: str, metric: str) -> Mapping | None:
    return paired.get(ref, {}).get(env_id, {}).get(agent, {}).get(metric)


def peer_checks(per_cell: Mapping[str, Any], agent: str, peer: str, groups: Mapping[str, str]) -> dict[str, Any]:
    """`agent` against `peer` on the cells both ran (compare.json's ``per_cell``): ``{"peer",
    "groups": {group: {name: {"mean_diff", "ci95_diff", "mean_pct", "ci95_pct", "n", "beats"}}},
    "beats": {name: every group beaten}}`` over :data:`PEER_METRICS`; a group either did not
    run is None there and beats nothing."""
    from gridhvac_env.evaluation import paired_stats

    out: dict[str, Any] = {}
    for group, env_id in groups.items():
        runs = per_cell.get(env_id, {})
        mine, theirs = runs.get(agent), runs.get(peer)
        if not mine or not theirs or set(mine) != set(theirs):
            out[group] = None
            continue
        labels = sorted(theirs)
        stats = paired_stats([mine[c] for c in labels], [theirs[c] for c in labels],
                             [metric for _, metric in PEER_METRICS])
        out[group] = {}
        for name, metric in PEER_METRICS:
            s = {k: _num(v) if k != "n" else int(v) for k, v in stats[metric].items()}
            d, ci = s["mean_diff"], s["ci95_diff"]
            out[group][name] = s | {"beats": d is not None and ci is not None and d < 0.0 and d + ci < 0.0}
    beats = {name: bool(out) and all(g is not None and g[name]["beats"] for g in out.values())
             for name, _ in PEER_METRICS}
    return {"peer": peer, "groups": out, "beats": beats}


def verdicts(paired: Mapping[str, Any], agents: Sequence[str], tracks: Mapping[str, str],
             groups: Mapping[str, str] | None = None, scenarios: Sequence[str] = SCENARIOS,
             per_cell: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The challenge's verdicts from compare.json's ``paired`` block (``{reference: {env_id:
    {agent: {metric: stats}}}}``) for `agents` (the deadband base case is left out: it is the
    yardstick); `tracks` gives each agent's track. Returns ``{"targets": definitions,
    "groups": {group: env id}, "tracks": {agent: track}, "agents": {agent: {"track", "groups": {group: {target: check}},
    "sync_taps": {layout: {"sync", "nosync", "met"}}, "meets", "moonshot", "missed"}},
    "met_by_track": {track: [agents]}}``; a group that did not run meets nothing. `scenarios`: the
    no-sync and the sync scenario of the groups (another feeder's pair, e.g. IEEE 123's), whose
    tap changes the sync target compares; `groups` defaults to theirs in both layouts. With
    `per_cell` (compare.json's), each agent other than the references and its track's peer
    (:data:`PEERS`, when it ran) also gets ``"vs_peer"``: :func:`peer_checks` (else None)."""
    groups = dict(groups or group_env_ids(scenarios))
    layouts = list(dict.fromkeys(g.split("/")[1] for g in groups))
    out: dict[str, Any] = {}
    for agent in agents:
        if agent == BASE_AGENT:
            continue
        per_group, missed = {}, []
        for group, env_id in groups.items():
            per_group[group] = {t.name: (NOT_APPLICABLE if t.reference == agent else
                                         t.check(_stats(paired, t.reference, env_id, agent, t.metric)))
                                for t in (*TARGETS, MOONSHOT[0])}
            missed += [(t.name, group) for t in TARGETS if per_group[group][t.name]["met"] is False]
        sync = {}
        for lay in layouts:
            ns, sy = (per_group.get(f"{s}/{lay}", {}).get("taps", {}).get("value") for s in scenarios)
            ok = ns is not None and sy is not None and sy <= ns
            sync[lay] = {"sync": sy, "nosync": ns, "met": bool(ok)}
            if not ok:
                missed.append((SYNC_TAPS.name, lay))
        applicable = agent not in {t.reference for t in TARGETS}
        moon = applicable and all(per_group[g][t.name]["met"] for g in groups for t in MOONSHOT)
        peer = PEERS.get(tracks.get(agent, ""))
        vs_peer = (peer_checks(per_cell, agent, peer, groups) if per_cell is not None and applicable
                   and peer is not None and peer != agent and peer in agents else None)
        out[agent] = {"track": tracks.get(agent), "groups": per_group, "sync_taps": sync,
                      "meets": applicable and not missed, "moonshot": bool(moon),
                      "missed": [f"{name} ({where})" for name, where in missed], "vs_peer": vs_peer}
    met_by_track: dict[str, list[str]] = {}
    for agent, v in out.items():
        if v["meets"]:
            met_by_track.setdefault(v["track"], []).append(agent)
    return {"targets": [asdict(t) for t in (*TARGETS, SYNC_TAPS, *MOONSHOT[:1])], "groups": groups,
            "tracks": {a: tracks.get(a) for a in agents}, "agents": out, "met_by_track": met_by_track}


# -- the printed table --------------------------------------------------------------------------

def _cell(paired: Mapping[str, Any], ref: str, env_id: str, agent: str, metric: str, stat: str,
          fmt: str) -> str:
    if agent == ref:
        return "ref"
    s = _stats(paired, ref, env_id, agent, metric)
    if not s:
        return "n/a"
    value, ci = (s["mean_pct"], s["ci95_pct"]) if stat == "pct" else (s["mean_diff"], s["ci95_diff"])
    value, ci = _num(value), _num(ci)
    if value is None:
        return "n/a"
    if ci is None:
        return fmt.split(" ±")[0].format(value)
    return fmt.format(value, ci)


def _group_missed(v: Mapping[str, Any], group: str) -> str:
    miss = [t.name for t in TARGETS if v["groups"][group][t.name]["met"] is False]
    return ", ".join(miss) if miss else "all met"


def _rows(result: Mapping[str, Any]) -> list[tuple[str, str, list[tuple[str, str, list[str], str]]]]:
    """Per group: (group, env id, rows (agent, track, cells, group verdict))."""
    ch, paired = result["challenge"], result["paired"]
    refs = [r for r in (BASE_AGENT, DITHERED_AGENT) if r in paired]
    out = []
    for group, env_id in ch["groups"].items():
        rows = []
        for agent in result["config"]["agents"]:
            cells = [_cell(paired, ref, env_id, agent, metric, stat, fmt)
                     for ref in refs for _, metric, stat, fmt in COLUMNS]
            v = ch["agents"].get(agent)
            verdict = "reference" if v is None else _group_missed(v, group)
            rows.append((agent, ch["tracks"].get(agent, ""), cells, verdict))
        scenario, layout = group.split("/")
        paper = PAPER_REFERENCE.get(scenario)
        if paper and layout == "paper":
            cells = [(f"{paper[PAPER_KEYS[metric]]:+.0f}" if ref == BASE_AGENT and metric in PAPER_KEYS else "")
                     for ref in refs for _, metric, _, _ in COLUMNS]
            rows.append(("paper's DPC", "(published)", cells, ""))
        out.append((group, env_id, rows))
    return out


def _refs(result: Mapping[str, Any]) -> list[str]:
    return [r for r in (BASE_AGENT, DITHERED_AGENT) if r in result["paired"]]


def _headers(result: Mapping[str, Any]) -> list[str]:
    return [f"{label} vs {ref}" for ref in _refs(result) for label, *_ in COLUMNS]


def _misses_text(missed: Sequence[str], n_groups: int) -> str:
    """``"vfi (all 4 groups), taps (nosync/paper)"``: the misses grouped by target."""
    by: dict[str, list[str]] = {}
    for item in missed:
        name, _, where = item.partition(" (")
        by.setdefault(name, []).append(where.rstrip(")"))
    parts = []
    for name, where in by.items():
        every = (len(where) == n_groups and "/" in where[0]) or (name == SYNC_TAPS.name and len(where) == len(LAYOUTS))
        parts.append(f"{name} ({'everywhere' if every else ', '.join(where)})")
    return ", ".join(parts)


def _met_text(v: Mapping[str, Any], groups: Sequence[str]) -> str:
    """``"met: vfi, taps, hot (every group); net (nosync/paper)"``: the targets met, by where."""
    by: dict[str, list[str]] = {}
    for t in TARGETS:
        where = [g for g in groups if v["groups"][g][t.name]["met"]]
        if where:
            by.setdefault("every group" if len(where) == len(groups) else ", ".join(where), []).append(t.name)
    return "met: " + ("; ".join(f"{', '.join(names)} ({where})" for where, names in by.items()) or "none")


def _peer_text(vs: Mapping[str, Any]) -> str:
    """``"vs coordinator (paired per cell): VFI beaten in 4/4 groups, taps in 2/4"``."""
    parts = []
    for name, _ in PEER_METRICS:
        runs = [g for g in vs["groups"].values() if g is not None]
        n_beat = sum(g[name]["beats"] for g in runs)
        parts.append(f"{name} beaten in {n_beat}/{len(vs['groups'])} groups")
    head = "BEATS" if all(vs["beats"].values()) else "does not beat"
    return f"{head} {vs['peer']} (paired per cell, mean difference < 0 with 95 % CI < 0): " + ", ".join(parts)


def peer_lines(result: Mapping[str, Any]) -> list[str]:
    """Per agent with a peer comparison and group: its paired VFI and tap changes against the
    peer (percent, ± 95 % CI) and whether each is beaten."""
    lines = []
    for agent, v in result["challenge"]["agents"].items():
        vs = v.get("vs_peer")
        if not vs:
            continue
        for group, g in vs["groups"].items():
            if g is None:
                lines.append(f"{agent} vs {vs['peer']} in {group}: not run")
                continue
            cells = [f"{name} {_pm(g[name]['mean_pct'], g[name]['ci95_pct'])} % "
                     f"({'beaten' if g[name]['beats'] else 'not beaten'})" for name, _ in PEER_METRICS]
            lines.append(f"{agent} vs {vs['peer']} in {group}: " + ", ".join(cells))
    return lines


def _pm(x: float | None, ci: float | None) -> str:
    return "n/a" if x is None else (f"{x:+.1f}" if ci is None else f"{x:+.1f} ± {ci:.1f}")


def verdict_lines(result: Mapping[str, Any]) -> list[str]:
    """One line per agent: whether it meets the challenge, which targets it misses where, its
    sync vs no-sync tap change, which targets it meets, whether it beats its track's peer; then,
    per track, who meets it."""
    ch = result["challenge"]
    lines = []
    for agent, v in ch["agents"].items():
        sync = "; ".join(f"{lay} {_pct(s['sync'])} sync vs {_pct(s['nosync'])} no-sync"
                         for lay, s in v["sync_taps"].items())
        moon = ("moonshot level (VFI <= -40 % with CI < 0 and hot met, every group): "
                + ("reached" if v["moonshot"] else "not reached"))
        if v["meets"]:
            head = f"MEETS the challenge (every target, every group); {moon}"
        elif agent in {t.reference for t in TARGETS}:
            head = ("a reference (cannot meet the challenge); misses " + _misses_text(v["missed"], len(ch["groups"]))
                    if v["missed"] else "a reference (cannot meet the challenge)")
        else:
            head = "misses " + _misses_text(v["missed"], len(ch["groups"])) + f"; {moon}"
        extra = "" if agent in {t.reference for t in TARGETS} else f"; {_met_text(v, list(ch['groups']))}"
        if v.get("vs_peer"):
            extra += f"; {_peer_text(v['vs_peer'])}"
        lines.append(f"{agent} ({v['track']}): {head} [taps: {sync}]{extra}")
    for track in ("autonomous", "coordinated"):
        met = ch["met_by_track"].get(track, [])
        lines.append(f"track {track}: " + (f"challenge met by {', '.join(met)}" if met else "no agent meets the challenge"))
    return lines


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{x:+.1f} %"


def format_challenge(result: Mapping[str, Any]) -> str:
    """The challenge table as plain text (per group one block), then the verdicts."""
    refs = _refs(result)
    n = result["config"]["cells_per_env"]
    lines = [f"\n== The challenge: paired change over {n} cell(s) per group "
             f"({len(result['config']['days'])} day(s) x {len(result['config']['home_seeds'])} home seed(s)), "
             "mean ± 95 % CI (t over cells); 'ref' = the reference itself =="]
    w, span = 15, 15 * len(COLUMNS)
    for group, env_id, rows in _rows(result):
        lines.append(f"\n-- {group} ({env_id}) --")
        lines.append(f"{'':<29}" + "".join(f"{'vs ' + ref:^{span}}" for ref in refs))
        lines.append(f"{'agent':<16}{'track':<13}" + "".join(f"{label:>{w}}" for _ in refs for label, *_ in COLUMNS)
                     + "  targets missed")
        for agent, track, cells, verdict in rows:
            lines.append(f"{agent:<16}{track:<13}" + "".join(f"{c:>{w}}" for c in cells) + f"  {verdict}")
    lines.append("\ntargets per group: " + "; ".join(f"{t.name}: {t.text}" for t in TARGETS))
    lines.append(f"across scenarios: {SYNC_TAPS.name}: {SYNC_TAPS.text}; moonshot: {MOONSHOT[0].text}, hot as above")
    lines += [""] + verdict_lines(result)
    peers = peer_lines(result)
    if peers:
        lines += ["", "against the track's rule controller (VFI, taps: paired % change ± 95 % CI):"] + peers
    return "\n".join(lines)


def challenge_markdown(result: Mapping[str, Any]) -> str:
    """The same table as Markdown (one table, a row per group and agent), then the verdicts."""
    heads = _headers(result)
    out = ["| scenario | layout | agent | track | " + " | ".join(heads) + " | targets missed |",
           "|---|---|---|---|" + "---:|" * len(heads) + "---|"]
    for group, _env_id, rows in _rows(result):
        scenario, layout = group.split("/")
        for agent, track, cells, verdict in rows:
            out.append(f"| {scenario} | {layout} | {agent} | {track} | " + " | ".join(
                c.replace("-", "−") for c in cells) + f" | {verdict} |")
    out.append("")
    out += [f"* {line}" for line in verdict_lines(result)]
    peers = [(agent, v["vs_peer"]) for agent, v in result["challenge"]["agents"].items() if v.get("vs_peer")]
    if peers:
        out += ["", "Against the track's rule controller (paired per cell; beaten = mean difference < 0 with "
                "95 % CI < 0):", "", "| agent | peer | scenario | layout | VFI % | beaten | taps % | beaten |",
                "|---|---|---|---|---:|---|---:|---|"]
        for agent, vs in peers:
            for group, g in vs["groups"].items():
                scenario, layout = group.split("/")
                cells = ["n/a | n/a | n/a | n/a"] if g is None else [" | ".join(
                    (_pm(g[n]["mean_pct"], g[n]["ci95_pct"]).replace("-", "−"), "yes" if g[n]["beats"] else "no"))
                    for n, _ in PEER_METRICS]
                out.append(f"| {agent} | {vs['peer']} | {scenario} | {layout} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"
