"""Corrupt shipped data files are refused at load with one error naming the file and what is
wrong. Every test corrupts a COPY (a tmp folder, or the data folder monkeypatched to one),
never the shipped file."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from gridhvac_env import homes
from gridhvac_env.exogenous import weather
from gridhvac_env.agents.dpc.store import load_archetype, load_card, shipped_weights_dir, weights_path
from gridhvac_env.paths import package_data_dir


def _one_error(exc_info, path, *needles):
    text = str(exc_info.value)
    assert str(path) in text and "\n" not in text, text
    for needle in needles:
        assert needle in text, (needle, text)


# --- DPC weights ---------------------------------------------------------------------------

@pytest.fixture()
def weights_copy(tmp_path):
    for suffix in ("npz", "json"):
        shutil.copy(shipped_weights_dir() / f"archetype_00.{suffix}", tmp_path)
    return tmp_path


def _rewrite_npz(path, **changes):
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    for key, value in changes.items():
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    np.savez(path, **arrays)


@pytest.mark.parametrize("corrupt, needle", [
    (lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]), "not a readable DPC weights file"),
    (lambda p: p.write_bytes(b"\x00garbage" * 100), "not a readable DPC weights file"),
    (lambda p: p.write_bytes(b""), "not a readable DPC weights file"),
    (lambda p: p.write_bytes(b"\x93NUMPY" + b"\x01" * 40), "not a readable DPC weights file"),
])
def test_truncated_or_garbage_weights_name_the_file(weights_copy, corrupt, needle):
    path = weights_path(weights_copy, 0)
    corrupt(path)
    with pytest.raises(ValueError) as err:
        load_archetype(0, weights_copy)
    _one_error(err, path, needle)


def test_nan_in_policy_weights_is_refused_at_load(weights_copy):
    path = weights_path(weights_copy, 0)
    with np.load(path) as z:
        w = np.array(z["policy_w0"])
    w[3, 2] = np.nan
    _rewrite_npz(path, policy_w0=w)
    with pytest.raises(ValueError) as err:
        load_archetype(0, weights_copy)
    _one_error(err, path, "non-finite", "policy_w0")


@pytest.mark.parametrize("changes, needle", [
    ({"t_low_c": np.float64(np.nan)}, "t_low_c"),
    ({"t_high_c": np.float64(np.inf)}, "t_high_c"),
    ({"t_low_c": np.float64(40.0)}, "must be below t_high_c"),
    ({"classifier_b1": None}, "classifier_b1"),
    ({"use_ghi": None}, "use_ghi"),
    ({"node_w0": np.zeros((2, 2), np.float32)}, "wrong shape"),
])
def test_bad_normalization_or_missing_arrays_are_refused(weights_copy, changes, needle):
    path = weights_path(weights_copy, 0)
    _rewrite_npz(path, **changes)
    with pytest.raises(ValueError) as err:
        load_archetype(0, weights_copy)
    _one_error(err, path, needle)


def test_the_dpc_agent_refuses_nan_weights_when_built(weights_copy):
    from gridhvac_env.agents.base import HomeInfo
    from gridhvac_env.agents.dpc.agent import DPCAgent

    path = weights_path(weights_copy, 0)
    _rewrite_npz(path, t_low_c=np.float64(np.nan))
    with pytest.raises(ValueError, match="t_low_c"):
        DPCAgent([HomeInfo("s890_00", "S890", "890", 0, 1.0)], weights_dir=weights_copy)


def test_garbage_card_names_the_file(weights_copy):
    card = weights_copy / "archetype_00.json"
    card.write_text("{not json")
    with pytest.raises(ValueError) as err:
        load_card(0, weights_copy)
    _one_error(err, card, "not a readable DPC card")


def test_shipped_weights_load_clean():
    for a in range(homes.N_ARCHETYPES):
        w = load_archetype(a)
        assert all(np.isfinite(v).all() for b in (w.node, w.classifier, w.policy) for v in b.values())


# --- cloud model ---------------------------------------------------------------------------

def _cloud_copy(tmp_path, edit):
    raw = json.loads((package_data_dir() / weather.CLOUD_MODEL_FILE).read_text())
    path = tmp_path / "cloud_model.json"
    text = edit(raw)
    path.write_text(text if isinstance(text, str) else json.dumps(raw))
    return path


@pytest.mark.parametrize("edit, needle", [
    (lambda raw: '{"params": {"kc_sun": 1.0,', "not a readable cloud-model JSON file"),
    (lambda raw: raw["params"].pop("kc_shade"), "missing ['kc_shade']"),
    (lambda raw: raw["params"].update(kc_typo=1.0), "unknown ['kc_typo']"),
    (lambda raw: raw["params"].update(kc_sun="bright"), "params.kc_sun must be a finite number"),
    (lambda raw: json.dumps(raw).replace('"edge_smoothing": 0.7', '"edge_smoothing": NaN'),
     "params.edge_smoothing must be a finite number"),
    (lambda raw: raw["params"].update(switch_timescale_min=0.2), "out of range: switch_timescale_min"),
    (lambda raw: raw.pop("params"), "'params' object"),
])
def test_corrupt_cloud_model_names_the_file(tmp_path, edit, needle):
    path = _cloud_copy(tmp_path, edit)
    with pytest.raises(ValueError) as err:
        weather.load_cloud_model(str(path))
    _one_error(err, path, needle)


# --- the TMY3 weather extract and the archetype table (data folder monkeypatched) ----------

@pytest.fixture()
def data_copy(tmp_path, monkeypatch):
    """A copy of the package data folder, used by weather and homes while the test runs."""
    folder = tmp_path / "data"
    shutil.copytree(package_data_dir(), folder)
    monkeypatch.setattr(weather, "package_data_dir", lambda: folder)
    monkeypatch.setattr(homes, "package_data_dir", lambda: folder)
    for cached in (weather.load_tmy3_summer, homes.load_archetypes):
        cached.cache_clear()
    yield folder
    for cached in (weather.load_tmy3_summer, homes.load_archetypes):
        cached.cache_clear()  # the next user reads the shipped files again


def _edit_csv(path, edit):
    lines = path.read_text().splitlines(keepends=True)
    comments = [ln for ln in lines if ln.startswith("#")]
    rows = [ln for ln in lines if not ln.startswith("#")]
    path.write_text("".join(comments + edit(rows)))


def _set_cell(rows, row, column, value):
    header = rows[0].rstrip("\n").split(",")
    cells = rows[row].rstrip("\n").split(",")
    cells[header.index(column)] = value
    rows[row] = ",".join(cells) + "\n"
    return rows


@pytest.mark.parametrize("edit, needle", [
    (lambda rows: rows[: 1 + 24 * 47], "1128 hourly rows, expected 1536"),   # cut to whole days
    (lambda rows: rows[:1], "0 hourly rows"),
    (lambda rows: rows[:1] + rows[1:100] + rows[101:], "data row 100 is (month, day, hour)"),
    (lambda rows: _set_cell(rows, 500, "temp_air_c", "nan"), "non-finite temp_air_c in data row 500"),
    (lambda rows: _set_cell(rows, 7, "ghi_w_m2", "x"), "non-finite ghi_w_m2 in data row 7"),
    (lambda rows: [r.replace("relative_humidity_pct", "rh") for r in rows], "missing column(s) ['relative_humidity_pct']"),
])
def test_corrupt_weather_file_names_the_file(data_copy, edit, needle):
    path = data_copy / weather.TMY3_FILE
    _edit_csv(path, edit)
    with pytest.raises(ValueError) as err:
        weather.day_weather("08-31")
    _one_error(err, path, needle)


@pytest.mark.parametrize("edit, needle", [
    (lambda rows: _set_cell(rows, 4, "u_o_w_m2k", "nan"), "column 'u_o_w_m2k'"),
    (lambda rows: _set_cell(rows, 2, "ac_cop", "-1"), "column 'ac_cop'"),
    (lambda rows: [",".join(c for i, c in enumerate(r.rstrip("\n").split(",")) if i != 3) + "\n" for r in rows],
     "missing column(s) ['floor_area_m2']"),
    (lambda rows: rows[:10], "expected archetypes 0..17"),
    (lambda rows: _set_cell(rows, 1, "width", "triple"), "column 'width'"),
])
def test_corrupt_archetype_table_names_the_file(data_copy, edit, needle):
    path = data_copy / homes.ARCHETYPES_FILE
    _edit_csv(path, edit)
    with pytest.raises(ValueError) as err:
        homes.archetype_params(np.arange(homes.N_ARCHETYPES))
    _one_error(err, path, needle)


def test_untouched_copy_loads_like_the_shipped_files(data_copy):
    assert len(weather.load_tmy3_summer()) == 1536
    assert len(homes.load_archetypes()) == homes.N_ARCHETYPES
