"""`gridhvac dpc data|report` and `gridhvac train dpc` from the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gridhvac_env.cli import build_parser, main

from gridhvac_env.agents.dpc.dataset import DPCDataset


def test_help_explains_the_commands(capsys):
    parser = build_parser()
    for argv in (["dpc", "data", "--help"], ["dpc", "report", "--help"], ["train", "dpc", "--help"]):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(argv)
        assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "22-28" in out and "archetype" in out and "--seed" in out


@pytest.mark.slow
def test_dpc_data_writes_the_npz(tmp_path, capsys):
    assert main(["dpc", "data", "--archetypes", "5", "--seed", "1", "--out", str(tmp_path), "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["days_per_split"] == {"train": 28, "val": 8, "test": 4}
    assert summary["ac_off_days_per_archetype"] == 8
    ds = DPCDataset.load(tmp_path / "dpc_data.npz")
    assert ds.t_in_c.shape == (1, 40, 1440) and ds.seed == 1
    assert np.array_equal(ds.archetypes, [5])


def test_bad_archetype_is_a_clear_error(tmp_path, capsys):
    assert main(["dpc", "data", "--archetypes", "42", "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gridhvac: error: ") and "0..17" in err and err.count("\n") == 1


@pytest.mark.slow
def test_train_then_report_round_trip(tmp_path, capsys):
    assert main(["dpc", "data", "--archetypes", "2", "--out", str(tmp_path), "--no-progress"]) == 0
    capsys.readouterr()
    data = str(tmp_path / "dpc_data.npz")
    weights = str(tmp_path / "w")
    assert main(["train", "dpc", "--archetypes", "2", "--data", data, "--out", weights,
                 "--node-epochs", "2", "--policy-epochs", "1", "--no-progress"]) == 0
    trained = json.loads(capsys.readouterr().out)
    assert trained["archetypes"] == [2]
    card = json.loads((tmp_path / "w" / "archetype_02.json").read_text())
    assert card["epochs"]["node"]["epochs_run"] == 2 and card["run"]["seed"] == 0
    assert main(["dpc", "report", "--weights", weights, "--data", data, "--out", str(tmp_path / "fig"),
                 "--json", "--no-progress"]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("node_mae_c_mean", "node_mae_pct_mean", "node_mae_pct_by_archetype", "classifier_mean_distance",
                "dpc_comfort_violation_deg_h", "dpc_pv_tracking_per_day"):
        assert key in report
    assert report["node_mae_pct_mean"] == pytest.approx(card["test"]["node_mae_pct"], abs=1e-3)
    assert all((tmp_path / "fig" / name).is_file() for name in ("fig5_node_test_days.png", "fig6_classifier.png"))


def test_recorded_command_line_reproduces_the_options():
    import argparse

    from gridhvac_env.agents.dpc.train import add_train_arguments, command_line

    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    assert command_line(parser.parse_args([])) == "gridhvac train dpc"
    argv = ["--archetypes", "2", "5", "--seed", "3", "--node-epochs", "2", "--ghi"]
    line = command_line(parser.parse_args(argv))
    assert line == "gridhvac train dpc --archetypes 2 5 --seed 3 --node-epochs 2 --ghi"
    assert command_line(parser.parse_args(line.split()[3:])) == line
