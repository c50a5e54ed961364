"""Feeder tables are checked at load time: one error naming the file, the column and the row."""

from __future__ import annotations

import dataclasses
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from gridhvac_env.feeders import feeder_spec
from gridhvac_env.grid.build import FeederTableError, circuit_commands, load_feeder_tables, read_network
from gridhvac_env.grid.feeder import Feeder


@pytest.fixture()
def spec_copy(tmp_path):
    """The IEEE 34 spec on a private copy of its tables (so they can be corrupted)."""
    src = feeder_spec("ieee34")
    folder = tmp_path / "ieee34"
    shutil.copytree(src.folder, folder, ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    return dataclasses.replace(src, folder=folder)


def _edit(path: Path, row_key: str, column: str, value: str) -> int:
    """Set `column` of the data row whose first field is `row_key`; returns its line number."""
    lines = path.read_text().splitlines()
    header_i = next(i for i, t in enumerate(lines) if t and not t.startswith("#"))
    cols = lines[header_i].split(",")
    for i in range(header_i + 1, len(lines)):
        fields = lines[i].split(",")
        if fields[0] == row_key:
            fields[cols.index(column)] = value
            lines[i] = ",".join(fields)
            path.write_text("\n".join(lines) + "\n")
            return i + 1
    raise KeyError(row_key)


def _drop_column(path: Path, column: str) -> None:
    lines = path.read_text().splitlines()
    header_i = next(i for i, t in enumerate(lines) if t and not t.startswith("#"))
    j = lines[header_i].split(",").index(column)
    for i in range(header_i, len(lines)):
        fields = lines[i].split(",")
        del fields[j]
        lines[i] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("file,row,column,value,loader", [
    ("residential_loads.csv", "S844", "residential_fraction", "NaN", load_feeder_tables),
    ("residential_loads.csv", "S890", "max_load_kw", "inf", load_feeder_tables),
    ("residential_loads.csv", "S860", "scaling", "2.5", load_feeder_tables),
    ("residential_loads.csv", "S860", "residential_fraction", "1.5", load_feeder_tables),
    ("regulators.csv", "REG1A", "vreg_v", "NaN", read_network),
    ("regulators.csv", "REG2B", "published_tap", "x", read_network),
    ("loads.csv", "S860", "kw", "NaN", read_network),
    ("loads.csv", "S860", "conn", "star", read_network),
    ("lines.csv", "L1", "length_ft", "NaN", read_network),
    ("pv_systems.csv", "PV_S844_2", "load", "", load_feeder_tables),
    ("line_configurations.csv", "300", "r_ohm_per_mile", "nan", read_network),
])
def test_a_bad_value_names_the_file_column_and_row(spec_copy, file, row, column, value, loader):
    line = _edit(spec_copy.folder / file, row, column, value)
    with pytest.raises(FeederTableError) as info:
        loader(spec_copy)
    msg = str(info.value)
    assert file in msg and repr(column) in msg and repr(row) in msg and f"line {line}" in msg
    assert len(msg.splitlines()) == 1


def test_a_missing_column_is_named(spec_copy):
    _drop_column(spec_copy.folder / "residential_loads.csv", "scaling")
    with pytest.raises(FeederTableError, match=r"residential_loads\.csv: missing required column\(s\) \['scaling'\]"):
        load_feeder_tables(spec_copy)


def test_the_feeder_refuses_corrupt_tables_before_opendss(spec_copy):
    _edit(spec_copy.folder / "regulators.csv", "REG1A", "vreg_v", "NaN")
    with pytest.raises(FeederTableError, match="vreg_v"):
        Feeder(spec_copy)
    with pytest.raises(ValueError):          # a ValueError: the CLI shows it as one line
        circuit_commands(spec_copy)


@pytest.mark.parametrize("edit,match", [
    (lambda t: t.replace("pu = 1.05", "pu = nan"), r"\[source\] pu must be a finite number > 0"),
    (lambda t: t.replace("[solution]", "[solutions]"), r"missing section \[solution\]"),
    (lambda t: t.replace("base_kv = 69.0", "base_kv = 69.0\nbase_kv = 1"), "not valid TOML"),
])
def test_circuit_toml_is_checked(spec_copy, edit, match):
    path = spec_copy.folder / "circuit.toml"
    path.write_text(edit(path.read_text()))
    with pytest.raises(FeederTableError, match=match):
        read_network(spec_copy)


def test_unknown_references_between_tables_are_named(spec_copy):
    _edit(spec_copy.folder / "pv_systems.csv", "PV_S860", "load", "S999")
    with pytest.raises(FeederTableError, match=r"pv_systems\.csv: names loads not in residential_loads\.csv: \['S999'\]"):
        load_feeder_tables(spec_copy)


def test_a_truncated_or_missing_table_is_named(spec_copy):
    path = spec_copy.folder / "loads.csv"
    text = path.read_text()
    path.write_text(text[: len(text) // 2].rsplit("\n", 1)[0] + "\nS999,999")   # cut mid-table
    with pytest.raises(FeederTableError, match=r"loads\.csv"):
        read_network(spec_copy)
    path.unlink()
    with pytest.raises(FeederTableError, match=r"loads\.csv: feeder table not found"):
        read_network(spec_copy)


def test_shipped_tables_of_every_feeder_load_cleanly():
    from gridhvac_env.feeders import feeder_names

    assert set(feeder_names()) >= {"ieee34", "ieee123"}
    for name in feeder_names():
        t = load_feeder_tables(name)
        net = read_network(name)
        assert np.isfinite(t.max_load_kw).all() and len(net.lines) > 0
        assert re.fullmatch(r"[a-z0-9]+", name)
