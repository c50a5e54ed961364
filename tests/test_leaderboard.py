"""Leaderboard: evaluate -> verify round trip; every published field of an entry re-derived or
rejected naming the field; the JSON Schema shipped and current; lists of entries checked one by
one; verify never imports an entry's code unless asked; render lists oracles apart.
Runs the real suite code on shortened episodes (EPISODE_MINUTES)."""

from __future__ import annotations

import copy
import json
import sys

import jsonschema
import numpy as np
import pytest

from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.cli import main
from gridhvac_env.leaderboard import probe, suite
from gridhvac_env.leaderboard.evaluate import evaluate, write_entry
from gridhvac_env.leaderboard.render import entries_dir, render
from gridhvac_env.leaderboard.schema import (MAX_DEPTH, MAX_ENTRY_BYTES, EntryError, _nesting_depth, entry_schema,
                                             metrics_hash, schema_path, schema_text, validate_entry)
from gridhvac_env.leaderboard.score import cell_score
from gridhvac_env.leaderboard.verify import load_entry, static_check, verify_entry


class AlwaysOffAgent(BatchAgent):
    """A trivial submission: AC always off."""

    def act_array(self, observations):
        return np.zeros(len(observations), dtype=np.int64)


OFF = f"{__name__}:AlwaysOffAgent"


@pytest.fixture()
def short_suite(monkeypatch):
    """One env id, one day and one home seed per track, 20-minute episodes (the autonomy probe's
    too: its power is tested in test_leaderboard_probe.py)."""
    monkeypatch.setattr(suite, "EPISODE_MINUTES", 20)
    monkeypatch.setattr(probe, "PROBE_EPISODE_MINUTES", 20)
    monkeypatch.setattr(suite, "HOME_SEEDS", (0,))
    env_id = suite.SUITE["paper"].env_ids[0]
    monkeypatch.setitem(suite.SUITE, "paper", suite.Layout("paper", (env_id,), suite.SUITE_DAYS[:1]))


@pytest.fixture()
def entry_file(short_suite, tmp_path):
    entry = evaluate(OFF, name="always-off", layouts=("paper",), progress=False)
    return write_entry(entry, tmp_path / "always-off.json"), entry


def _write(tmp_path, entry, name="edited.json"):
    return write_entry(entry, tmp_path / name)


def _rehash(entry):
    entry["metrics_hash"] = metrics_hash(entry["results"])  # a careful forger rehashes
    return entry


# --- the round trip and the re-run ---------------------------------------------------------

def test_evaluate_then_verify_round_trip_passes(entry_file):
    path, entry = entry_file
    validate_entry(entry)
    row = entry["results"][0]
    for ref in ("deadband", "dithered"):
        assert entry["score"][ref]["paper"] == entry["score"][ref]["all"] == pytest.approx(
            cell_score(row["metrics"], row["reference_metrics"][ref]))
    assert entry["score"]["ranking"] == min(entry["score"][r]["all"] for r in ("deadband", "dithered"))
    assert entry["track"] == "autonomous" and entry["suite"]["references"] == ["deadband", "dithered"]
    assert entry["metrics_hash"] == metrics_hash(entry["results"])
    report = verify_entry(path, agent=OFF, progress=False)
    assert report.ok, report.problems
    assert report.cells_checked == 1 and report.agent == OFF


def test_deadband_scores_zero_against_itself(short_suite):
    entry = evaluate("deadband", layouts=("paper",), progress=False)
    assert entry["score"]["deadband"]["paper"] == 0.0


def test_tampered_metric_is_rejected_by_the_rerun_naming_it(entry_file, tmp_path, capsys):
    path, entry = entry_file
    bad = copy.deepcopy(entry)
    bad["results"][0]["metrics"]["hvac_energy_kwh"] += 1.0  # not in the score: only the re-run sees it
    tampered = _write(tmp_path, _rehash(bad))
    report = verify_entry(tampered, agent=OFF, progress=False)
    assert not report.ok and report.cells_checked == 1
    assert any("metrics.hvac_energy_kwh" in p for p in report.problems)
    assert main(["leaderboard", "verify", str(tampered), "--agent", OFF, "--quiet"]) == 1
    out = capsys.readouterr().out
    assert out.startswith(f"REJECTED {tampered}:") and "metrics.hvac_energy_kwh" in out


def test_edited_metrics_without_rehash_fail_the_hash():
    entry = {"results": [{"layout": "paper", "env_id": "x", "day": "07-15", "seed": 0,
                          "metrics": {"a": 1.0}, "reference_metrics": {"deadband": {"a": 1.0},
                                                                      "dithered": {"a": 1.0}}}]}
    h = metrics_hash(entry["results"])
    entry["results"][0]["metrics"]["a"] = np.nextafter(1.0, 2.0)
    assert metrics_hash(entry["results"]) != h
    entry["results"][0]["metrics"]["a"] = 1.0
    assert metrics_hash(entry["results"]) == h
    entry["results"][0]["reference_metrics"]["dithered"]["a"] = 2.0    # every reference is covered
    assert metrics_hash(entry["results"]) != h


# --- every published field: static checks name it, and nothing is re-run -------------------

def _bump_env_version(e):
    env_id = next(iter(e["suite"]["env_versions"]))
    e["suite"]["env_versions"][env_id] += 1
    return f"suite.env_versions.{env_id}"


@pytest.mark.parametrize("edit, field", [
    (lambda e: e["headline"]["paper"]["deadband"].update(taps_pct=-10.0), "headline.paper.deadband.taps_pct"),
    (lambda e: e["headline"]["paper"]["dithered"].update(comfort_hot_deg_h=9.0),
     "headline.paper.dithered.comfort_hot_deg_h"),
    (lambda e: e["score"]["deadband"].update(paper=e["score"]["deadband"]["paper"] + 1.0), "score.deadband.paper"),
    (lambda e: e["score"].update(ranking=e["score"]["ranking"] + 1.0), "score.ranking"),
    (lambda e: e.update(track="coordinated"), "autonomy_probe"),
    (lambda e: e.update(track="coordinated", autonomy_probe=None), "track"),
    (lambda e: e["score"].update(definition="higher is better"), "score.definition"),
    (lambda e: e["suite"].update(id="gridhvac-suite-v0"), "suite.id"),
    (lambda e: e["suite"].update(episode_minutes=10), "suite.episode_minutes"),
    (lambda e: e["suite"].update(seeds=[0, 1]), "suite.seeds"),
    (lambda e: e["suite"]["layouts"]["paper"].update(days=["07-26"]), "suite.layouts.paper.days"),
    (lambda e: e["suite"].update(references=["deadband"]), "suite.references"),
    (_bump_env_version, None),
    (lambda e: e.update(package_version="0.0.1"), "package_version"),
    (lambda e: e.update(created_utc="2999-01-01T00:00:00Z"), "created_utc"),
    (lambda e: e.update(wall_time_s=0.0) or e["results"][0].update(wall_time_s=5.0), "wall_time_s"),
    (lambda e: e["results"][0].update(day="07-26"), "results[0]"),
])
def test_edited_published_field_is_rejected_naming_it_without_a_rerun(entry_file, tmp_path, edit, field):
    _, entry = entry_file
    bad = copy.deepcopy(entry)
    bad["wall_time_s"] = max(bad["wall_time_s"], 1.0)  # so that only `edit` is wrong
    named = edit(bad)
    field = field or named
    path = _write(tmp_path, _rehash(bad))
    report = verify_entry(path, agent=OFF, progress=False)
    assert not report.ok and report.cells_checked == 0, report.problems
    assert report.problems[0].startswith(field), report.problems


def test_edited_wall_time_is_rejected_by_the_rerun(entry_file, tmp_path):
    _, entry = entry_file
    for where in ("total", "cell"):
        bad = copy.deepcopy(entry)
        if where == "total":
            bad["wall_time_s"] = 1e4
        else:
            bad["results"][0]["wall_time_s"] = 1e3
            bad["wall_time_s"] = 1e3 + 1.0
        report = verify_entry(_write(tmp_path, bad), agent=OFF, progress=False)
        field = "wall_time_s" if where == "total" else "results[0].wall_time_s"
        assert report.cells_checked == 1
        assert [p for p in report.problems if p.startswith(f"{field}:")], report.problems


# --- the schema ------------------------------------------------------------------------------

@pytest.mark.parametrize("edit, field", [
    (lambda e: e.pop("metrics_hash"), "metrics_hash"),
    (lambda e: e.update(schema_version=99), "schema_version"),
    (lambda e: e["results"][0]["metrics"].pop("vfi_mean"), "results[0].metrics.vfi_mean"),
    (lambda e: e["results"][0]["reference_metrics"]["dithered"].update(vfi_mean="low"),
     "results[0].reference_metrics.dithered.vfi_mean"),
    (lambda e: e["results"][0]["reference_metrics"].pop("dithered"), "results[0].reference_metrics.dithered"),
    (lambda e: e["results"][0].update(layout="moon"), "results[0].layout"),
    (lambda e: e.update(track="moon"), "track"),
    (lambda e: e["results"][0].update(env_id="GridHVAC-Moon-v0"), "results[0].env_id"),
    (lambda e: e["results"][0].update(day="13-45"), "results[0].day"),
    (lambda e: e.update(agent="nosuch"), "agent"),
    (lambda e: e.update(name="x | y"), "name"),
    (lambda e: e.update(blob="x" * 1000), "blob"),
    (lambda e: e["results"][0]["metrics"].update(extra=1.0), "results[0].metrics.extra"),
    (lambda e: e["headline"]["paper"]["deadband"].update(spin=1.0), "headline.paper.deadband.spin"),
    (lambda e: e["score"].update(moon=1.0), "score.moon"),
])
def test_malformed_entry_is_rejected_with_the_field_named(entry_file, tmp_path, edit, field, capsys):
    _, entry = entry_file
    bad = copy.deepcopy(entry)
    edit(bad)
    with pytest.raises(EntryError) as err:
        validate_entry(bad)
    assert err.value.field == field
    path = _write(tmp_path, bad, "bad.json")
    assert main(["leaderboard", "verify", str(path), "--agent", OFF, "--quiet"]) == 1
    out = capsys.readouterr().out
    assert f"REJECTED {path}: schema: {field}:" in out


def test_nan_is_not_a_number_and_names_the_field(entry_file, tmp_path):
    _, entry = entry_file
    text = json.dumps(entry).replace(f'"vfi_mean": {json.dumps(entry["results"][0]["metrics"]["vfi_mean"])}',
                                     '"vfi_mean": NaN', 1)
    path = tmp_path / "nan.json"
    path.write_text(text)
    with pytest.raises(EntryError) as err:
        validate_entry(load_entry(path))
    assert err.value.field == "results[0].metrics.vfi_mean"


@pytest.mark.parametrize("content, needle", [
    (b"\xff\xfe{\x00", "not UTF-8"),
    (b"{\"name\": ", "not valid JSON"),
    (b"{\"name\": \"a\", \"name\": \"b\"}", "appears twice"),
    (b" " * (MAX_ENTRY_BYTES + 1), "over the limit"),
])
def test_unreadable_files_are_rejected_before_the_schema(tmp_path, content, needle):
    path = tmp_path / "garbage.json"
    path.write_bytes(content)
    report = verify_entry(path, progress=False)
    assert not report.ok and report.stage == "file" and needle in report.problems[0]


def test_shipped_schema_is_the_generated_one():
    assert schema_path().read_text(encoding="utf-8") == schema_text(), \
        "leaderboard/schema.json is stale: run `gridhvac leaderboard schema --write`"
    assert main(["leaderboard", "schema", "--check"]) == 0


def test_plain_jsonschema_checks_entries_with_the_shipped_file(entry_file):
    shipped = json.loads(schema_path().read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator.check_schema(shipped)
    _, entry = entry_file
    jsonschema.validate(entry, shipped)  # any JSON Schema tool, no package code
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**entry, "blob": 1}, shipped)


def test_schema_follows_the_suite_constants(monkeypatch):
    monkeypatch.setattr(suite, "METRIC_KEYS", (*suite.METRIC_KEYS, "new_metric"))
    schema = entry_schema()
    assert "new_metric" in schema["$defs"]["metrics"]["required"]
    assert schema_text(schema) != schema_path().read_text(encoding="utf-8")


def test_shipped_entries_pass_the_static_checks():
    for path in sorted(entries_dir().glob("*.json")):
        assert static_check(load_entry(path)) == [], path.name


# --- lists of entries, trust -----------------------------------------------------------------

def test_verify_list_checks_every_entry_and_fails_if_any_does(entry_file, tmp_path, capsys):
    path, entry = entry_file
    b = _write(tmp_path, copy.deepcopy(entry), "b.json")
    garbage = tmp_path / "garbage.json"
    garbage.write_bytes(b"\x80\x81 not json")
    code = main(["leaderboard", "verify", str(path), str(garbage), str(b), "--agent", OFF, "--quiet"])
    out = capsys.readouterr()
    assert code == 1
    lines = out.out.splitlines()
    assert lines[0].startswith(f"OK {path}:") and lines[1].startswith(f"REJECTED {garbage}:")
    assert lines[2].startswith(f"OK {b}:")
    assert "Traceback" not in out.err and out.err.count("\n") == 1


def test_a_deeply_nested_entry_is_rejected_by_name_and_the_next_one_is_still_checked(entry_file, tmp_path,
                                                                                     capsys):
    path, entry = entry_file
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)                  # 200 KB of nested brackets
    b = _write(tmp_path, copy.deepcopy(entry), "b.json")
    code = main(["leaderboard", "verify", str(path), str(deep), str(b), "--agent", OFF, "--quiet"])
    out = capsys.readouterr()
    assert code == 1
    lines = out.out.splitlines()
    assert lines[1] == (f"REJECTED {deep}: (file): nested 100000 levels deep, over the limit of "
                        f"{MAX_DEPTH} (a valid entry is 5 deep)")
    assert lines[0].startswith(f"OK {path}:") and lines[2].startswith(f"OK {b}:") and len(lines) == 3
    assert "Traceback" not in out.err and out.err.count("\n") == 1
    # brackets inside strings are not nesting; a valid entry is within the limit
    assert _nesting_depth('{"a": "[[[[{{{{"}') == 1 and _nesting_depth(path.read_text()) == 5
    nested = tmp_path / "nested.json"
    nested.write_text('{"name": ' + "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1) + "}")
    report = verify_entry(nested, progress=False)
    assert report.stage == "file" and "over the limit" in report.problems[0]


def test_verify_missing_path_is_a_usage_error_after_the_others(entry_file, tmp_path, capsys):
    path, _ = entry_file
    missing = tmp_path / "missing.json"
    code = main(["leaderboard", "verify", str(missing), str(path), "--agent", OFF, "--quiet"])
    out = capsys.readouterr()
    assert code == 2
    assert out.out.splitlines()[0] == f"REJECTED {missing}: no such file"
    assert out.out.splitlines()[1].startswith(f"OK {path}:")
    assert out.err == f"gridhvac: error: No such entry file: {missing}\n"


def test_unknown_env_day_or_agent_with_a_recomputed_hash_is_rejected(entry_file, tmp_path, capsys):
    _, entry = entry_file
    paths = []
    for i, edit in enumerate((lambda e: e["results"][0].update(env_id="GridHVAC-Nope-v9"),
                              lambda e: e["results"][0].update(day="02-30"),
                              lambda e: e.update(agent="gridhvac_env.nope:Agent"))):
        bad = copy.deepcopy(entry)
        edit(bad)
        paths.append(str(_write(tmp_path, _rehash(bad), f"bad{i}.json")))
    assert main(["leaderboard", "verify", *paths, "--trust-entry-agent", "--quiet"]) == 1
    out = capsys.readouterr()
    assert [line.split(":")[0] for line in out.out.splitlines() if not line.startswith("  ")] == \
        [f"REJECTED {p}" for p in paths]
    assert "Traceback" not in out.err


def test_verify_does_not_import_the_entry_module_unless_asked(entry_file, tmp_path, monkeypatch, capsys):
    _, entry = entry_file
    module = "entry_code_not_to_import_a9f3"
    marker = tmp_path / "imported"
    (tmp_path / f"{module}.py").write_text(
        f"open({str(marker)!r}, 'w').write('x')\n"
        "from gridhvac_env.agents.base import BatchAgent\n"
        "import numpy as np\n"
        "class Off(BatchAgent):\n"
        "    def act_array(self, obs):\n"
        "        return np.zeros(len(obs), dtype=np.int64)\n")
    monkeypatch.chdir(tmp_path)
    bad = copy.deepcopy(entry)
    bad["agent"] = f"{module}:Off"
    path = _write(tmp_path, bad, "untrusted.json")
    report = verify_entry(path, progress=False)
    assert not report.ok and report.cells_checked == 0
    assert report.problems[0].startswith("agent: names code") and "--agent" in report.problems[0]
    assert not marker.exists() and module not in sys.modules
    capsys.readouterr()
    assert main(["leaderboard", "verify", str(path), "--quiet"]) == 1      # not verified: not OK
    out = capsys.readouterr()
    assert out.out.startswith(f"NOT RE-RUN {path}: every static check passes") and "REJECTED" not in out.out
    assert f"--agent {module}:Off" in out.out and "not re-run" in out.err and "rejected" not in out.err
    assert not marker.exists()
    with pytest.raises(SystemExit):                                  # the help says the same
        main(["leaderboard", "verify", "--help"])
    verify_help = " ".join(capsys.readouterr().out.split())
    assert "reported NOT RE-RUN" in verify_help and "1 if any is rejected or not re-run" in verify_help
    # a tampered entry naming code is still REJECTED (its static checks fail first)
    tampered = copy.deepcopy(bad)
    tampered["score"]["ranking"] += 1.0
    assert main(["leaderboard", "verify", str(_write(tmp_path, tampered, "tampered.json")), "--quiet"]) == 1
    assert capsys.readouterr().out.startswith("REJECTED")
    # asked explicitly: it runs, and the always-off metrics reproduce
    assert main(["leaderboard", "verify", str(path), "--trust-entry-agent", "--quiet"]) == 0
    assert marker.exists()
    capsys.readouterr()


def test_a_privileged_submission_is_refused(entry_file, tmp_path):
    _, entry = entry_file
    bad = copy.deepcopy(entry)
    bad["agent"] = "gridhvac_env.agents.mpc:MPCAgent"  # from_env: reads the simulator
    report = verify_entry(_write(tmp_path, bad), trust_entry_agent=True, progress=False)
    assert report.problems and "from_env" in report.problems[0] and report.cells_checked == 0


# --- render ------------------------------------------------------------------------------------

def test_render_ranks_each_track_lists_oracles_and_partial_entries_apart_and_refuses_edits(
        entry_file, tmp_path, monkeypatch):
    path, entry = entry_file
    folder = tmp_path / "entries"
    folder.mkdir()
    write_entry(entry, folder / "a.json")
    oracle = copy.deepcopy(entry)
    oracle["name"], oracle["agent"], oracle["track"] = "mpc-oracle", "mpc", "oracle"
    oracle["autonomy_probe"] = None                                # only autonomous entries record one
    write_entry(oracle, folder / "oracle.json")
    coordinated = copy.deepcopy(entry)
    coordinated["name"], coordinated["agent"], coordinated["track"] = "coord", "coordinator", "coordinated"
    coordinated["autonomy_probe"] = None
    write_entry(coordinated, folder / "coord.json")
    lying = copy.deepcopy(entry)
    lying["name"], lying["agent"] = "liar", "coordinator"           # coordinator declares coordinated
    write_entry(lying, folder / "liar.json")
    with pytest.raises(ValueError, match="liar.json: track"):
        render(out=tmp_path / "README.md", folder=folder)
    (folder / "liar.json").unlink()
    other = copy.deepcopy(entry)
    other["name"], other["score"]["ranking"] = "better", entry["score"]["ranking"] + 1.0
    write_entry(other, folder / "b.json")  # a hand-edited score must not pass render's checks
    with pytest.raises(ValueError, match="score.ranking"):
        render(out=tmp_path / "README.md", folder=folder)
    (folder / "b.json").unlink()
    # the entries cover the only layout of this suite: complete, so ranked (the probe of a
    # one-layout suite draws one cell)
    monkeypatch.delitem(suite.SUITE, "individual")
    entry["autonomy_probe"] = probe.draw_probe(entry["autonomy_probe"]["seed"]).record()
    write_entry(entry, folder / "a.json")
    text = render(out=tmp_path / "README.md", folder=folder).read_text()
    auto = text[text.index("## Track `autonomous`"):text.index("## Track `coordinated`")]
    coord = text[text.index("## Track `coordinated`"):text.index("## Reference: oracles")]
    oracles = text[text.index("## Reference: oracles"):text.index("## The suite")]
    assert "| 1 | always-off |" in auto and "mpc-oracle" not in auto and "coord" not in auto
    assert "| 1 | coord | `coordinator` |" in coord and "always-off" not in coord
    assert "| oracle | mpc-oracle | `mpc` |" in oracles
    ranking = f"{entry['score']['ranking']:+.2f}"
    assert f"| always-off | `{OFF}` | {ranking} |" in auto
    assert "lower of the entry's two scores" in text and "Partial entries" not in text
    assert "How to submit" in text and "schema.json" in text
    assert "Verifying a submission runs its code" in text and "--trust-entry-agent" in text
    # with a second layout in the suite, an entry of one layout is partial: listed, not ranked
    monkeypatch.setitem(suite.SUITE, "individual", suite.Layout("individual", (), ()))
    text = render(out=tmp_path / "README.md", folder=folder).read_text()
    assert "(no entry yet)" in text[text.index("## Track `autonomous`"):text.index("## Track `coordinated`")]
    partial = text[text.index("## Partial entries"):text.index("## The suite")]
    assert "| autonomous | always-off |" in partial and "| coordinated | coord |" in partial


def test_shipped_readme_is_what_render_writes(tmp_path):
    from gridhvac_env.paths import leaderboard_dir

    fresh = render(out=tmp_path / "README.md").read_text()
    assert (leaderboard_dir() / "README.md").read_text() == fresh, \
        "leaderboard/README.md is stale: run `gridhvac leaderboard render`"


def test_verify_and_evaluate_do_not_import_each_other():
    import ast
    import inspect

    from gridhvac_env.leaderboard import evaluate as ev
    from gridhvac_env.leaderboard import verify as ve

    def imported(module):
        tree = ast.parse(inspect.getsource(module))
        return {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}

    assert "gridhvac_env.leaderboard.verify" not in imported(ev)
    assert "gridhvac_env.leaderboard.evaluate" not in imported(ve)
    from gridhvac_env.leaderboard.suite import suite_block
    from gridhvac_env.leaderboard.tracks import check_track

    assert ev.suite_block is suite_block and ve.check_track is check_track      # old names still work
