"""`gridhvac leaderboard render --html OUT/`: the leaderboard as a static site.

``OUT/index.html`` holds one ranked table per track (the same ranking as the README:
:func:`gridhvac_env.leaderboard.render.split_entries`), each row the entry's ranking score and
its per-layout scores against both references with their 95 % CI half-widths, then the oracles
and the partial entries apart; ``OUT/entries/<slug>.html`` is one page per entry: its fields,
its scores and headline changes with CIs, every cell's metrics beside the deadband reference's,
and, when a ``gridhvac compare --challenge`` result is given, the agent's challenge verdict.
The pages are plain HTML with inline CSS: no script, no server, no asset outside ``OUT``
(the challenge figure, when given, is ``OUT/challenge.png``).

Every table is machine-readable: ``<table data-track=TRACK>`` and ``<tr data-entry=NAME>``.
"""

from __future__ import annotations

import html
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from gridhvac_env.agents.base import TRACKS
from gridhvac_env.evaluation import DITHERED_AGENT
from gridhvac_env.leaderboard.suite import BASELINE_AGENT, SUITE, SUITE_ID

REFERENCES: tuple[str, ...] = (BASELINE_AGENT, DITHERED_AGENT)
"""The references every entry is scored against, in the tables' column order."""

CELL_METRICS: tuple[tuple[str, str, str], ...] = (
    ("net_energy_kwh", "net energy kWh", "{:.1f}"),
    ("vfi_mean", "VFI", "{:.4g}"),
    ("tap_changes_total", "tap changes", "{:.0f}"),
    ("violations.count", "voltage violations", "{:.0f}"),
    ("comfort_hot_deg_h", "hot °C·h/home", "{:.3f}"),
    ("comfort_cold_deg_h", "cold °C·h/home", "{:.3f}"),
)
"""(metric key, column label, format) of the per-cell table of an entry page."""

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:1.5rem auto;max-width:92rem;
padding:0 1rem;color:#1b1f24;line-height:1.4}
h1{font-size:1.6rem}h2{font-size:1.25rem;margin-top:2rem}
.wrap{overflow-x:auto}table{border-collapse:collapse;margin:.5rem 0 1rem;font-size:.85rem}
th,td{border:1px solid #d0d7de;padding:.25rem .45rem;text-align:right;white-space:nowrap}
th{background:#f3f5f7;white-space:normal;vertical-align:bottom;max-width:9rem}td.t,th.t{text-align:left}
tbody tr:nth-child(even){background:#fafbfc}
.note{color:#57606a;font-size:.88rem;max-width:60rem}
.met{color:#116329;font-weight:600}.missed{color:#a40e26;font-weight:600}
code{background:#f3f5f7;padding:0 .2rem}img{max-width:100%}
"""


def slug(name: str) -> str:
    """File-name form of an entry name (letters, digits, ``.``, ``_``, ``-``)."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


def _slugs(entries: Sequence[Mapping[str, Any]]) -> dict[int, str]:
    """{id(entry): unique slug} (``-2``, ``-3`` ... where two names give the same slug)."""
    seen: dict[str, int] = {}
    out = {}
    for e in entries:
        base = slug(e["name"])
        seen[base] = seen.get(base, 0) + 1
        out[id(e)] = base if seen[base] == 1 else f"{base}-{seen[base]}"
    return out


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _num(x: float | None, spec: str = "+.1f") -> str:
    return "n/a" if x is None else format(x, spec)


def _pm(x: float | None, ci: float | None, spec: str = "+.1f") -> str:
    """``"x ± ci"`` (the 95 % CI half-width), ``"x"`` where there is none."""
    if x is None:
        return "n/a"
    return f"{x:{spec}}" + ("" if ci is None else f" ± {ci:.1f}")


def _page(title: str, body: str) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{_e(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n{body}</body>\n</html>\n")


def _score_cells(e: Mapping[str, Any]) -> list[str]:
    """Per reference and layout: the score ± its 95 % CI half-width."""
    out = []
    for ref in REFERENCES:
        for layout in SUITE:
            h = e["headline"].get(layout, {}).get(ref)
            out.append("n/a" if h is None else _pm(h.get("score"), h.get("score_ci95")))
    return out


def _change_cells(e: Mapping[str, Any]) -> list[str]:
    """Per layout, vs deadband: VFI %, taps %, net energy % (± CI)."""
    out = []
    for key in ("vfi_pct", "taps_pct", "net_energy_pct"):
        parts = []
        for layout in SUITE:
            h = e["headline"].get(layout, {}).get(BASELINE_AGENT)
            parts.append("n/a" if h is None else _pm(h.get(key), h.get(f"{key}_ci95")))
        out.append(" / ".join(parts))
    return out


def _table_head(first: str) -> str:
    layouts = " / ".join(SUITE)
    score_heads = "".join(f"<th>score vs {ref}, {layout}</th>" for ref in REFERENCES for layout in SUITE)
    return (f"<thead><tr><th>{_e(first)}</th><th class=\"t\">entry</th><th class=\"t\">agent</th>"
            f"<th>ranking score</th>{score_heads}<th>VFI % vs {BASELINE_AGENT} ({layouts})</th>"
            f"<th>taps % vs {BASELINE_AGENT} ({layouts})</th><th>net energy % vs {BASELINE_AGENT} "
            f"({layouts})</th><th>eval wall s</th></tr></thead>\n")


def _table(track: str, first: str, rows: Sequence[tuple[str, Mapping[str, Any]]], slugs: Mapping[int, str]) -> str:
    if not rows:
        return f"<p data-track=\"{_e(track)}\">(no entry yet)</p>\n"
    body = []
    for label, e in rows:
        cells = [_num(e["score"]["ranking"], "+.2f"), *_score_cells(e), *_change_cells(e),
                 f"{e['wall_time_s']:.0f}"]
        body.append(f"<tr data-entry=\"{_e(e['name'])}\"><td>{_e(label)}</td>"
                    f"<td class=\"t\"><a href=\"entries/{_e(slugs[id(e)])}.html\">{_e(e['name'])}</a></td>"
                    f"<td class=\"t\"><code>{_e(e['agent'])}</code></td>"
                    + "".join(f"<td>{_e(c)}</td>" for c in cells) + "</tr>")
    return (f"<div class=\"wrap\"><table data-track=\"{_e(track)}\">\n{_table_head(first)}<tbody>\n"
            + "\n".join(body) + "\n</tbody></table></div>\n")


def _run_text(result: Mapping[str, Any]) -> str:
    """Which ``compare --challenge`` run: feeder, days, home seeds, episode window."""
    c = result.get("config", {})
    window = ("" if c.get("episode_minutes") is None else
              f", minutes {c.get('start_minute', 0)}-{c.get('start_minute', 0) + c['episode_minutes']} only")
    return (f"<code>gridhvac compare --challenge</code> on feeder {_e(c.get('feeder', 'ieee34'))}, "
            f"days {_e(', '.join(c.get('days', [])))}, home seeds {_e(', '.join(map(str, c.get('home_seeds', []))))}"
            f"{_e(window)}")


def _verdict_html(result: Mapping[str, Any] | None, agent: str) -> str:
    """The entry's agent's challenge verdict (empty if no challenge result names it)."""
    v = (result or {}).get("challenge", {}).get("agents", {}).get(agent)
    if v is None:
        return ""
    if v["meets"]:
        text = "<span class=\"met\">meets the challenge</span>" + (" (and the moonshot)" if v["moonshot"] else "")
    else:
        missed = ", ".join(_e(m) for m in v["missed"]) or "(not applicable: a reference)"
        text = f"<span class=\"missed\">misses the challenge</span>: {missed}"
    return (f"<h2>Challenge verdict</h2>\n<p id=\"challenge-verdict\" data-meets=\"{str(bool(v['meets'])).lower()}\">"
            f"{text}</p>\n<p class=\"note\">From {_run_text(result)}.</p>\n")


def index_html(ranked: Mapping[str, list], oracles: list, partial: list, slugs: Mapping[int, str],
               result: Mapping[str, Any] | None = None, figure: str | None = None) -> str:
    """The text of ``index.html``."""
    titles = {"autonomous": "each home decides from its own observation",
              "coordinated": "one controller per feeder load sees all its homes"}
    parts = [f"<h1>GridHVAC leaderboard</h1>\n<p class=\"note\">Suite <code>{_e(SUITE_ID)}</code>. "
             "Generated by <code>gridhvac leaderboard render --html</code> from the entries that pass "
             "<code>gridhvac leaderboard verify</code>'s static checks. Ranking score: the lower of the "
             f"entry's scores over all its cells against <code>{BASELINE_AGENT}</code> and against "
             f"<code>{DITHERED_AGENT}</code> (higher is better; a reference scores 0 against itself). "
             "± is the 95 % confidence half-width over the layout's cells; changes are mean paired % "
             f"changes against <code>{BASELINE_AGENT}</code> (negative is better).</p>\n"]
    for track in TRACKS:
        parts.append(f"<h2 id=\"track-{_e(track)}\">Track <code>{_e(track)}</code>: "
                     f"{_e(titles.get(track, ''))}</h2>\n")
        parts.append(_table(track, "rank", [(str(i), e) for i, e in enumerate(ranked[track], 1)], slugs))
    if oracles:
        parts.append("<h2 id=\"oracles\">Reference: oracles (not ranked)</h2>\n<p class=\"note\">An oracle "
                     "reads the simulator (true home models, perfect forecasts): not a deployable "
                     "controller.</p>\n")
        parts.append(_table("oracle", "oracle", [("oracle", e) for e in oracles], slugs))
    if partial:
        parts.append("<h2 id=\"partial\">Partial entries (not ranked)</h2>\n<p class=\"note\">These "
                     "entries miss a layout of the suite.</p>\n")
        parts.append(_table("partial", "track", [(e["track"], e) for e in partial], slugs))
    if result is not None:
        met = result["challenge"].get("met_by_track", {})
        lines = "".join(f"<li>track <code>{_e(t)}</code>: {_e(', '.join(met.get(t, [])) or 'none')}</li>"
                        for t in TRACKS)
        parts.append(f"<h2 id=\"challenge\">The grid challenge</h2>\n<p class=\"note\">From {_run_text(result)}."
                     "</p>\n<p>Controllers that meet it:</p>\n"
                     f"<ul>{lines}</ul>\n")
        if figure:
            parts.append(f"<img src=\"{_e(figure)}\" alt=\"challenge figure: each agent's paired changes "
                         "per scenario and layout against the targets\">\n")
    return _page("GridHVAC leaderboard", "".join(parts))


def entry_html(e: Mapping[str, Any], result: Mapping[str, Any] | None = None) -> str:
    """The text of one entry's page."""
    probe = e.get("autonomy_probe")
    fields = [("agent", f"<code>{_e(e['agent'])}</code>"), ("track", _e(e["track"])),
              ("ranking score", _num(e["score"]["ranking"], "+.2f")),
              ("package version", _e(e["package_version"])), ("created (UTC)", _e(e["created_utc"])),
              ("evaluation wall time", f"{e['wall_time_s']:.0f} s"), ("layouts", _e(", ".join(e["suite"]["layouts"]))),
              ("autonomy probe seed", "n/a" if probe is None else _e(probe["seed"])),
              ("metrics hash", f"<code>{_e(e['metrics_hash'])}</code>")]
    parts = [f"<p><a href=\"../index.html\">← leaderboard</a></p>\n<h1>Entry {_e(e['name'])}</h1>\n"
             "<table id=\"fields\"><tbody>\n"
             + "\n".join(f"<tr><th class=\"t\">{k}</th><td class=\"t\">{v}</td></tr>" for k, v in fields)
             + "\n</tbody></table>\n", _verdict_html(result, e["agent"])]
    heads = ("score", "VFI %", "taps %", "net energy %", "hot °C·h/home (ref)")
    rows = []
    for layout in e["headline"]:
        for ref in REFERENCES:
            h = e["headline"][layout].get(ref)
            if h is None:
                continue
            hot = f"{h['comfort_hot_deg_h']:.3f} ({h['ref_comfort_hot_deg_h']:.3f})"
            vals = [_pm(h.get("score"), h.get("score_ci95")), _pm(h.get("vfi_pct"), h.get("vfi_pct_ci95")),
                    _pm(h.get("taps_pct"), h.get("taps_pct_ci95")),
                    _pm(h.get("net_energy_pct"), h.get("net_energy_pct_ci95")), hot]
            rows.append(f"<tr><td class=\"t\">{_e(layout)}</td><td class=\"t\">{_e(ref)}</td><td>{h['n_cells']}</td>"
                        + "".join(f"<td>{_e(v)}</td>" for v in vals) + "</tr>")
    parts.append("<h2>Scores and headline changes (mean over cells ± 95 % CI)</h2>\n<table id=\"headline\">"
                 "<thead><tr><th class=\"t\">layout</th><th class=\"t\">vs reference</th><th>cells</th>"
                 + "".join(f"<th>{h}</th>" for h in heads) + "</tr></thead>\n<tbody>\n"
                 + "\n".join(rows) + "\n</tbody></table>\n")
    metric_heads = "".join(f"<th>{label}</th><th>{label} ({BASELINE_AGENT})</th>" for _, label, _ in CELL_METRICS)
    cells = []
    for r in e["results"]:
        ref = r["reference_metrics"].get(BASELINE_AGENT, {})
        vals = []
        for key, _, fmt in CELL_METRICS:
            for m in (r["metrics"], ref):
                vals.append("n/a" if m.get(key) is None else fmt.format(m[key]))
        cells.append(f"<tr><td class=\"t\">{_e(r['layout'])}</td><td class=\"t\">{_e(r['env_id'])}</td>"
                     f"<td>{_e(r['day'])}</td><td>{r['home_seed']}</td><td>{r['seed']}</td>"
                     + "".join(f"<td>{_e(v)}</td>" for v in vals) + f"<td>{r['wall_time_s']:.1f}</td></tr>")
    parts.append(f"<h2>Cells ({len(e['results'])})</h2>\n<div class=\"wrap\"><table id=\"cells\"><thead><tr><th class=\"t\">layout</th>"
                 "<th class=\"t\">env id</th><th>day</th><th>home seed</th><th>reset seed</th>"
                 f"{metric_heads}<th>agent wall s</th></tr></thead>\n<tbody>\n" + "\n".join(cells)
                 + "\n</tbody></table></div>\n")
    return _page(f"GridHVAC leaderboard: {e['name']}", "".join(parts))


def write_site(entries: list[dict[str, Any]], out: Path, challenge_result: Mapping[str, Any] | None = None) -> list[str]:
    """Write ``index.html`` and ``entries/<slug>.html`` into the existing folder `out` (and
    ``challenge.png`` when `challenge_result`, a ``compare --challenge`` compare.json, is
    given); returns the written paths relative to `out`."""
    from gridhvac_env.leaderboard.render import split_entries

    ranked, oracles, partial = split_entries(entries)
    slugs = _slugs(entries)
    written = []
    figure = None
    if challenge_result is not None:
        from gridhvac_env.baselines.figures import save_challenge_figure

        paths = save_challenge_figure(challenge_result, out)
        figure = Path(paths[0]).name if paths else None
        written += [Path(p).name for p in paths]
    (out / "index.html").write_text(index_html(ranked, oracles, partial, slugs, challenge_result, figure), encoding="utf-8")
    written.append("index.html")
    (out / "entries").mkdir(exist_ok=True)
    for e in entries:
        name = f"entries/{slugs[id(e)]}.html"
        (out / name).write_text(entry_html(e, challenge_result), encoding="utf-8")
        written.append(name)
    return written
