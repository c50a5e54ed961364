"""The `gridhvac` command line a new user meets: one-line errors with exit code 2 (traceback
only on request), --help that never repeats a default, and an agent module written in the
current directory running through simulate, leaderboard evaluate and verify."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import uuid

import pytest

from _extras import requires_learn

from gridhvac_env.cli import build_parser, main
from gridhvac_env.leaderboard import suite

FAST = ["--start-minute", "700", "--episode-minutes", "3", "--no-progress", "--no-plots"]

# Run the CLI the way the console script does: the current directory NOT on sys.path
# (`python -I` adds neither it nor the script's folder).
CLI = [sys.executable, "-I", "-c", "import sys; from gridhvac_env.cli import main; sys.exit(main(sys.argv[1:]))"]


def _one_line_error(err: str, *needles: str) -> None:
    assert err.startswith("gridhvac: error: ") and err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)


@pytest.mark.parametrize("argv, needle", [
    (["simulate", "--agent", "dcp", *FAST], "unknown agent 'dcp'"),
    (["simulate", "--day", "13-45", *FAST], "unknown day '13-45'"),
    (["simulate", "--day", "7-15", *FAST], "unknown day '7-15'"),
    (["simulate", "--reward", "foo", *FAST], "unknown reward 'foo'"),
    (["simulate", "--episode-minutes", "1", "--no-progress", "--no-plots"], "episode_minutes"),
    (["simulate", "--seed", "x"], "argument --seed"),
    pytest.param(["train", "ppo", "--timesteps", "-5"], "--timesteps", marks=requires_learn),
    (["leaderboard", "verify", "missing.json", "--quiet"], "missing.json"),
    (["leaderboard", "evaluate", "dcp"], "unknown agent 'dcp'"),
    (["leaderboard", "render", "--entries", "no/such/folder", "--out", "x.md"], "no/such/folder"),
    (["nosuchcommand"], "invalid choice"),
])
def test_user_error_is_one_line_with_exit_2(argv, needle, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    if argv[0] == "simulate":
        argv = [*argv, "--out", str(tmp_path / "out")]
    code = main(argv)
    out = capsys.readouterr()
    assert code == 2, out
    _one_line_error(out.err, needle)


def test_train_ppo_error_leaves_no_output_folder(tmp_path, capsys):
    assert main(["train", "ppo", "--timesteps", "-5", "--out", str(tmp_path / "ppo")]) == 2
    assert not (tmp_path / "ppo").exists()
    capsys.readouterr()


def test_failed_simulate_leaves_no_output_folder(tmp_path, capsys):
    assert main(["simulate", "--day", "13-45", *FAST, "--out", str(tmp_path / "out")]) == 2
    capsys.readouterr()
    assert not (tmp_path / "out").exists()


def test_error_through_the_console_script_path(tmp_path):
    run = subprocess.run([*CLI, "simulate", "--day", "13-45", *FAST, "--out", "out"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2
    _one_line_error(run.stderr, "unknown day '13-45'")


def test_debug_flag_and_env_variable_show_the_traceback(tmp_path, monkeypatch, capsys):
    argv = ["simulate", "--agent", "dcp", *FAST, "--out", str(tmp_path / "o")]
    with pytest.raises(ValueError, match="unknown agent 'dcp'"):
        main([*argv, "--debug"])
    monkeypatch.setenv("GRIDHVAC_DEBUG", "1")
    with pytest.raises(ValueError, match="unknown agent 'dcp'"):
        main(argv)
    capsys.readouterr()


def test_argument_types_reject_bad_values_at_parse_time(capsys):
    from gridhvac_env.cli._common import agent_arg, day_arg, positive_int, reward_arg

    assert day_arg("07-15") == "07-15" and positive_int("3") == 3
    with pytest.raises(argparse.ArgumentTypeError, match="did you mean '07-15'"):
        day_arg("7-15")
    with pytest.raises(argparse.ArgumentTypeError, match="unknown day '13-45'"):
        day_arg("13-45")
    for bad in ("0", "-5", "x"):
        with pytest.raises(argparse.ArgumentTypeError):
            positive_int(bad)
    with pytest.raises(argparse.ArgumentTypeError, match="unknown agent 'dcp'"):
        agent_arg("dcp")
    assert agent_arg("my_mod:MyAgent") == "my_mod:MyAgent"
    with pytest.raises(argparse.ArgumentTypeError, match="unknown reward"):
        reward_arg("foo")


def _parsers(parser, prog="gridhvac"):
    yield prog, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield from _parsers(child, f"{prog} {name}")


def test_help_never_repeats_a_default():
    checked = 0
    for prog, parser in _parsers(build_parser()):
        text = parser.format_help()
        assert "(default: None)" not in text and "(default: False)" not in text, prog
        for action in parser._actions:
            if action.help and action.option_strings:
                shown = parser._get_formatter()._expand_help(action)
                assert len(re.findall(r"default", shown, re.I)) <= 1, (prog, action.dest, shown)
                checked += 1
    assert checked > 50


# --- an agent module written next to the user -------------------------------------------

PLAIN_AGENT = '''\
class PreCool:
    """Cool every home: the README's protocol only, no constructor argument."""

    def reset(self, seed=None):
        pass

    def act(self, observations):
        return {agent: 1 for agent in observations}
'''


@pytest.fixture()
def local_module(tmp_path, monkeypatch):
    name = f"precool_plain_{uuid.uuid4().hex[:8]}"
    (tmp_path / f"{name}.py").write_text(PLAIN_AGENT)
    monkeypatch.chdir(tmp_path)
    assert str(tmp_path) not in sys.path
    yield f"{name}:PreCool"
    sys.modules.pop(name, None)


def test_module_in_the_current_directory_runs_through_simulate(local_module, tmp_path):
    run = subprocess.run([*CLI, "simulate", "--agent", local_module, *FAST, "--out", "out"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["steps"] == 3 and metrics["hvac_energy_kwh"] > 0
    assert str(tmp_path) not in sys.path


def test_module_in_the_current_directory_runs_through_evaluate_and_verify(local_module, tmp_path,
                                                                          monkeypatch, capsys):
    monkeypatch.setattr(suite, "EPISODE_MINUTES", 5)
    monkeypatch.setattr(suite, "HOME_SEEDS", (0,))
    env_id = suite.SUITE["paper"].env_ids[0]
    monkeypatch.setitem(suite.SUITE, "paper", suite.Layout("paper", (env_id,), suite.SUITE_DAYS[:1]))
    assert main(["leaderboard", "evaluate", local_module, "--name", "precool", "--layout", "paper",
                 "--out", "entry.json", "--quiet"]) == 0
    assert json.loads((tmp_path / "entry.json").read_text())["agent"] == local_module
    assert main(["leaderboard", "verify", "entry.json", "--agent", local_module, "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "OK entry.json: 1 cells re-run" in out
    assert str(tmp_path) not in sys.path
