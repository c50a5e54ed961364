"""OCHRE as a home model (needs the 'ochre' extra; skipped without it)."""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env.ochre import INSTALL_HINT, ochre_available

pytestmark = pytest.mark.skipif(not ochre_available(), reason=f"OCHRE not installed ({INSTALL_HINT})")

HOME = "beopt_example"
DAY = "07-12"


@pytest.fixture(scope="module")
def model():
    from gridhvac_env.ochre import OchreHomes
    from gridhvac_env.ochre.homes import select_homes

    m = OchreHomes(select_homes([HOME]), warmup_low_c=23.0, warmup_high_c=25.0)
    m.precompute_day(DAY, seed=0)
    m.initial_state(0)
    return m


def _hour(m, on_minutes: set[int], minutes: int = 60):
    t0, _ = m.initial_state(0)
    temps, kws, t_out = [t0[0]], [], []
    for k in range(minutes):
        t, kw = m.step(np.array([k in on_minutes]), k)
        temps.append(t[0])
        kws.append(kw[0])
        t_out.append(m.last.t_out_c[0])
    return np.array(temps), np.array(kws), np.array(t_out)


def test_ac_on_cools_and_draws_power_off_draws_none(model):
    temps, kws, _ = _hour(model, set(range(0, 30)))
    assert temps[30] < temps[0] - 0.5                 # 30 minutes of a 6-ton heat pump cool the air
    assert temps[60] > temps[30]                       # off again: the house warms back
    assert np.all(kws[:30] > 1.0) and np.all(kws[30:] < 0.1)


def test_restart_from_the_same_seed_is_bit_for_bit(model):
    a = _hour(model, {1, 2, 3, 10, 11, 12, 13, 14, 40})
    b = _hour(model, {1, 2, 3, 10, 11, 12, 13, 14, 40})
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_save_and_restore_mid_day_repeats_the_same_minutes(model):
    model.initial_state(0)
    for k in range(10):
        model.step(np.array([k < 5]), k)
    state = model.save_state()
    first = [model.step(np.array([k % 7 < 3]), k) for k in range(10, 25)]
    model.restore_state(state)
    again = [model.step(np.array([k % 7 < 3]), k) for k in range(10, 25)]
    for (t1, kw1), (t2, kw2) in zip(first, again):
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(kw1, kw2)


def test_ochre_sees_the_env_weather(model):
    _, _, t_out = _hour(model, set(), minutes=30)
    np.testing.assert_array_equal(t_out, model.weather.t_out_c[:30])


def test_steps_must_come_in_order_and_with_one_state_per_home(model):
    model.initial_state(0)
    with pytest.raises(ValueError, match="in order"):
        model.step(np.array([False]), 5)
    with pytest.raises(ValueError, match="shape"):
        model.step(np.array([False, True]), 0)


def test_rated_ac_and_quiet_stdout(model, capsys):
    model.initial_state(0)
    model.step(np.array([True]), 0)
    rated = model.rated()[0]
    assert rated["ac_capacity_w"] > 10_000 and 2.0 < rated["ac_cop"] < 8.0 and rated["volume_m3"] > 100
    assert capsys.readouterr().out == ""              # OCHRE's prints go to model.log


def test_initial_state_needs_a_day_first():
    from gridhvac_env.ochre import OchreHomes

    with pytest.raises(ValueError, match="precompute_day"):
        OchreHomes().initial_state(0)
    with pytest.raises(ValueError, match="below"):
        OchreHomes(warmup_low_c=25.0, warmup_high_c=24.0)


@pytest.mark.slow
def test_a_fresh_build_with_the_same_seed_gives_the_same_day_bit_for_bit():
    from gridhvac_env.ochre import OchreHomes
    from gridhvac_env.ochre.homes import select_homes

    runs = []
    for _ in range(2):
        m = OchreHomes(select_homes(["bldg0112631_up00"]))
        m.precompute_day("07-13", seed=4)
        t0, _ = m.initial_state(4)
        runs.append(np.array([t0[0]] + [m.step(np.array([k % 30 < 12]), k)[0][0] for k in range(120)]))
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.slow
def test_cli_validate_one_home_prints_the_table_and_the_fit_beats_the_prior(tmp_path, capsys):
    import json

    from gridhvac_env.cli import main

    argv = ["homes", "validate", "--backend", "ochre", "--homes", "bldg0112631_up00", "--fit-days", "07-12",
            "--days", "07-15", "--json", "--out", str(tmp_path)]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    (home,) = result["homes"]
    assert {"name", "t_air_mae_c", "hvac_energy_ratio", "cycles_per_h_etp", "cycles_per_h_ochre"} <= set(home)
    assert home["fit"]["rmse_c"] < home["fit"]["prior_rmse_c"] / 3
    assert 0.0 < home["t_air_mae_c"] < 3.0 and 0.2 < home["hvac_energy_ratio"] < 5.0
    assert (tmp_path / "homes_validate_ochre.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_ochre_dpc_dataset_has_the_protocol_shape_and_is_seeded():
    from gridhvac_env.agents.dpc.ochre_data import generate_ochre_dataset
    from gridhvac_env.ochre.homes import select_homes

    homes = select_homes([HOME])
    a = generate_ochre_dataset(homes, ("07-11", "07-12", "07-13"), seed=1, progress=False)
    b = generate_ochre_dataset(homes, ("07-11", "07-12", "07-13"), seed=1, progress=False)
    assert a.t_in_c.shape == (1, 3, 1440) and sorted(a.split[0]) == [0, 1, 2]
    np.testing.assert_array_equal(a.t_in_c, b.t_in_c)
    np.testing.assert_array_equal(a.ac_on, b.ac_on)
    assert np.all(a.ac_on[~a.ac_available] == 0)


@pytest.mark.slow
def test_two_processes_with_the_same_hash_seed_give_the_same_numbers():
    import os
    import subprocess
    import sys

    code = ("import numpy as np; from gridhvac_env.ochre import OchreHomes; "
            "from gridhvac_env.ochre.homes import select_homes; "
            "m = OchreHomes(select_homes(['beopt_example'])); m.precompute_day('07-13', seed=4); "
            "t0, _ = m.initial_state(4); "
            "print(repr([float(m.step(np.array([k % 30 < 12]), k)[0][0]) for k in range(60)]))")
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    outs = [subprocess.run([sys.executable, "-W", "ignore", "-c", code], env=env, capture_output=True, text=True,
                           check=True).stdout for _ in range(2)]
    assert outs[0] == outs[1] and outs[0].startswith("[")
