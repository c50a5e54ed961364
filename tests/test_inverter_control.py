"""Smart-inverter PV (gridhvac_env.grid.inverters): IEEE 1547-2018 Category B volt-var and
volt-watt read back from OpenDSS on a one-bus circuit and on the IEEE 34 feeder, the
inverter-control scenario rows and ids, and their metrics and time series."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from dss import DSS

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.envs.episode import metrics_of_timeseries, timeseries_of
from gridhvac_env.grid.build import circuit_commands
from gridhvac_env.grid.feeder import Feeder
from gridhvac_env.grid.inverters import (CATEGORY_B_VOLT_VAR, CATEGORY_B_VOLT_WATT, PV_KVA_PER_KW, InverterCurve,
                                    invcontrol_commands, pvsystem_command)
from gridhvac_env.scenarios import BATCHED_ENV_IDS, ENV_IDS, EnvConfig

PMPP_KW = 100.0
KVA = PMPP_KW * PV_KVA_PER_KW
Q_TOL_PU = 5e-4     # of kVA: OpenDSS's iteration stops within VarChangeTolerance (1e-4)
P_TOL_PU = 5e-4     # of Pmpp


def _one_bus(mode: str, *, conn: str = "wye", irradiance: float = 0.8):
    """A stiff 12.47 kV source bus with one 100 kW / 110 kVA PVSystem under `mode`."""
    ctx = DSS.NewContext()
    ctx.AllowChangeDir = False
    ctx.AllowForms = False
    bus, phases, kv = ("b.1.2.3", 3, 12.47) if conn == "wye" else ("b.3.1", 1, 12.47)
    cmds = ["clear", "set DefaultBaseFrequency=60",
            "new circuit.one basekv=12.47 bus1=b pu=1.0 mvasc3=1e8 mvasc1=1e8",
            pvsystem_command("pv", bus, phases, conn, kv, PMPP_KW, 0.8)]
    cmds += invcontrol_commands(mode, ["pv"], line_to_line={"pv": (bus, kv)} if conn == "delta" else None)
    cmds += ["set voltagebases=[12.47]", "calcvoltagebases",
             "set mode=daily stepsize=1m number=1 controlmode=time", "set maxcontroliter=100"]
    ctx.Text.Commands(cmds)
    c = ctx.ActiveCircuit
    c.PVSystems.Name = "pv"
    c.PVSystems.Irradiance = irradiance
    return ctx


def _solve_at(ctx, v_source_pu: float) -> tuple[float, float, float]:
    """(bus V p.u. line to line over the nominal, kW delivered, kvar injected) after a solve."""
    c = ctx.ActiveCircuit
    c.Vsources.Name = "source"
    c.Vsources.pu = v_source_pu
    c.Solution.Solve()
    assert c.Solution.Converged
    c.SetActiveElement("pvsystem.pv")
    p, q = c.ActiveCktElement.TotalPowers[:2]
    return float(np.mean(c.AllBusVmagPu)), -p, -q


VOLTS = (0.90, 0.92, 0.95, 0.98, 1.00, 1.02, 1.05, 1.08, 1.10, 1.04, 0.96)   # points, between, back


def test_category_b_curves_are_the_standard_defaults():
    assert CATEGORY_B_VOLT_VAR.v_pu == (0.92, 0.98, 1.02, 1.08)
    assert CATEGORY_B_VOLT_VAR.y == (0.44, 0.0, 0.0, -0.44)
    assert CATEGORY_B_VOLT_WATT.v_pu == (1.06, 1.10) and CATEGORY_B_VOLT_WATT.y == (1.0, 0.2)
    assert CATEGORY_B_VOLT_VAR(0.95) == pytest.approx(0.22) and CATEGORY_B_VOLT_VAR(1.2) == -0.44
    assert CATEGORY_B_VOLT_WATT(1.08) == pytest.approx(0.6) and CATEGORY_B_VOLT_WATT(0.9) == 1.0


@pytest.mark.parametrize("conn", ["wye", "delta"])
def test_volt_var_q_lies_on_category_b_curve_one_bus(conn):
    ctx = _one_bus("volt-var", conn=conn)
    for v_set in VOLTS:
        v, p, q = _solve_at(ctx, v_set)
        assert v == pytest.approx(v_set, abs=1e-4)              # the stiff source holds the bus
        assert abs(q / KVA - CATEGORY_B_VOLT_VAR(v)) <= Q_TOL_PU, (conn, v, q)
        assert p == pytest.approx(0.8 * PMPP_KW, abs=1e-6)       # headroom: no curtailment at 0.8
    v, _, q = _solve_at(ctx, 0.92)
    assert q == pytest.approx(0.44 * KVA, abs=Q_TOL_PU * KVA)   # +48.4 kvar injected at V1
    v, _, q = _solve_at(ctx, 1.08)
    assert q == pytest.approx(-0.44 * KVA, abs=Q_TOL_PU * KVA)  # 48.4 kvar absorbed at V4


def test_volt_watt_limits_p_on_the_default_curve_one_bus():
    ctx = _one_bus("volt-watt", irradiance=0.8)
    for v_set in (1.00, 1.06, 1.07, 1.08, 1.09, 1.10, 1.12, 1.05, 1.00):
        v, p, q = _solve_at(ctx, v_set)
        expected = min(0.8, CATEGORY_B_VOLT_WATT(v)) * PMPP_KW
        assert abs(p - expected) <= P_TOL_PU * PMPP_KW, (v, p, expected)
        assert abs(q) < 1e-6                                   # volt-watt alone: unity pf


def test_volt_var_and_volt_watt_together_one_bus():
    ctx = _one_bus("volt-var+volt-watt", irradiance=0.8)
    v, p, q = _solve_at(ctx, 1.09)
    assert abs(p - CATEGORY_B_VOLT_WATT(v) * PMPP_KW) <= P_TOL_PU * PMPP_KW
    assert abs(q / KVA - CATEGORY_B_VOLT_VAR(v)) <= Q_TOL_PU


def test_bad_curves_and_modes_are_refused():
    with pytest.raises(ValueError, match="increase strictly"):
        InverterCurve((1.0, 0.9), (0.0, 0.1))
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        InverterCurve((0.9, 1.1), (2.0, 0.0))
    with pytest.raises(ValueError, match="unknown inverter_control 'droop'"):
        invcontrol_commands("droop", ["pv"])
    with pytest.raises(ValueError, match="unknown inverter_control"):
        EnvConfig(inverter_control="volt_var")


def test_none_builds_todays_circuit_and_smart_modes_build_pvsystems():
    assert circuit_commands("ieee34", inverter_control="none") == circuit_commands("ieee34")
    smart = circuit_commands("ieee34", inverter_control="volt-var")
    assert not any(c.startswith("new generator.PV_") for c in smart)
    assert sum(c.startswith("new pvsystem.") for c in smart) == 18
    # the three single-phase delta PV systems are monitored line to line
    assert sum("MonBus=" in c for c in smart) == 3


def test_feeder_inverters_sit_on_the_curve_minute_by_minute():
    f = Feeder("ieee34", inverter_control="volt-var")
    t = f.tables
    res, pv = 0.2 * t.max_load_kw, t.pv_kw_rated.copy()
    f.reset(res, pv, start_minute=720)
    node = {n: i for i, n in enumerate(f.node_names)}
    c = f._circuit  # noqa: SLF001 - the element's buses, read once for the check
    for k in range(8):
        f.step(res * (1.0 + 0.5 * (k % 2)), pv * (1.0 - 0.05 * k))
        q = f.pv_kvar()
        for j, name in enumerate(t.pv_names):
            c.SetActiveElement(f"pvsystem.{name}")
            bus, *nodes = c.ActiveCktElement.BusNames[0].lower().split(".")
            if c.ActiveDSSElement.Properties("conn").Val.lower().startswith("delta"):
                continue                        # line-to-line voltages: the one-bus delta test
            v = float(np.mean([f.voltages_pu()[node[f"{bus}.{n}"]] for n in nodes or ["1", "2", "3"]]))
            assert abs(q[j] / (PV_KVA_PER_KW * t.pv_kw_rated[j]) - CATEGORY_B_VOLT_VAR(v)) <= 2e-3, (k, name)
    losses, out_kw, kvar = f.step_history()
    assert losses.shape == (8,) and out_kw.shape == kvar.shape == (8, len(t.pv_names))
    assert np.array_equal(kvar[-1], f.pv_kvar()) and (losses > 0).all()


def test_inverter_ids_are_generated_and_not_batched():
    new = {"GridHVAC-NoSync-VoltVar-v1", "GridHVAC-Sync-VoltVar-v1",
           "GridHVAC-NoSync-VoltVar-Individual-v1", "GridHVAC-Sync-VoltVar-Individual-v1",
           "GridHVAC-IEEE123-NoSync-VoltVar-v1", "GridHVAC-IEEE123-Sync-VoltVar-Individual-v1"}
    assert new <= set(ENV_IDS)
    assert not any("VoltVar" in i for i in BATCHED_ENV_IDS)
    assert EnvConfig(scenario="nosync_voltvar").inverter_control_name == "volt-var"
    assert EnvConfig(scenario="nosync").inverter_control_name == "none"
    assert EnvConfig(scenario="nosync", inverter_control="volt-watt").inverter_control_name == "volt-watt"


INVERTER_KEYS = {"inverter_kvarh", "inverter_kvarh_absorbed", "pv_curtailed_kwh", "losses_kwh"}


def _episode(env_id: str, **kwargs):
    env = gym.make(env_id, start_minute=720, episode_minutes=6, **kwargs)
    env.reset(seed=0)
    n = env.unwrapped.n_agents
    for _ in range(6):
        *_, info = env.step(np.ones(n, dtype=np.int64))
    return env, info["metrics"]


def test_metrics_and_timeseries_carry_the_inverters_only_for_inverter_ids():
    env, metrics = _episode("GridHVAC-NoSync-VoltVar-v1")
    assert INVERTER_KEYS <= set(metrics)
    assert metrics["inverter_kvarh"] > 0 and metrics["losses_kwh"] > 0
    assert metrics["inverter_kvarh_absorbed"] <= metrics["inverter_kvarh"]
    frame = timeseries_of(env.unwrapped.core, homes="all")
    assert {c for c in frame.columns if c.startswith("inverter_kvar:")} == {
        f"inverter_kvar:{n}" for n in env.unwrapped.core.tables.pv_names}
    again = metrics_of_timeseries(frame)
    assert {k: again[k] for k in INVERTER_KEYS} == {k: metrics[k] for k in INVERTER_KEYS}
    hours = 1.0 / 60.0
    assert metrics["losses_kwh"] == pytest.approx(frame["losses_kw"].sum() * hours)
    env.close()
    plain, plain_metrics = _episode("GridHVAC-NoSync-v1")
    assert not INVERTER_KEYS & set(plain_metrics)
    assert not any(c.startswith(("inverter_kvar:", "pv_out_kw:")) or c == "losses_kw"
                   for c in timeseries_of(plain.unwrapped.core).columns)
    plain.close()


def test_volt_watt_curtailment_is_available_minus_delivered_pv():
    env, metrics = _episode("GridHVAC-NoSync-v1", inverter_control="volt-watt")
    frame = timeseries_of(env.unwrapped.core)
    out, avail = frame.filter(like="pv_out_kw:").to_numpy(), frame.filter(regex="^pv_kw:").to_numpy()
    assert (out <= avail + 1e-3).all()            # within the iteration tolerance
    assert metrics["pv_curtailed_kwh"] == pytest.approx(np.maximum(avail - out, 0).sum() / 60.0)
    assert metrics["inverter_kvarh"] < 1e-3                   # volt-watt alone: unity pf (to noise)
    env.close()


def _after_reset(f: Feeder) -> np.ndarray:
    t = f.tables
    f.reset(0.2 * t.max_load_kw, t.pv_kw_rated, start_minute=720)
    out = [f.voltages_pu(), f.tap_positions().astype(float)]
    for _ in range(4):
        f.step(0.3 * t.max_load_kw, 0.9 * t.pv_kw_rated)
        out += [f.voltages_pu(), f.pv_kvar(), f.pv_output_kw()]
    return np.concatenate(out)


def test_a_reset_under_volt_var_gives_what_a_fresh_feeder_gives_bit_for_bit():
    fresh = _after_reset(Feeder("ieee34", inverter_control="volt-var"))
    used = Feeder("ieee34", inverter_control="volt-var")
    t, rng = used.tables, np.random.default_rng(0)
    used.reset(0.5 * t.max_load_kw, 0.3 * t.pv_kw_rated, start_minute=600)
    for _ in range(6):                       # the InvControls move away from the fresh state
        used.step(t.max_load_kw * rng.uniform(0, 1, t.max_load_kw.shape),
                  t.pv_kw_rated * rng.uniform(0, 1, t.pv_kw_rated.shape))
    assert np.array_equal(_after_reset(used), fresh)


def test_a_failed_step_under_volt_var_leaves_the_feeder_as_a_clean_run():
    from gridhvac_env.grid.feeder import FeederError

    def run(fail_at: int | None) -> np.ndarray:
        f = Feeder("ieee34", inverter_control="volt-var")
        t = f.tables
        f.reset(0.2 * t.max_load_kw, t.pv_kw_rated, start_minute=720)
        out = []
        for k in range(4):
            if k == fail_at:
                with pytest.raises(FeederError):
                    f.step(np.full(len(t.load_names), 1e7), t.pv_kw_rated, validate=False)
            f.step((0.2 + 0.1 * k) * t.max_load_kw, (1.0 - 0.1 * k) * t.pv_kw_rated)
            out += [f.voltages_pu(), f.pv_kvar()]
        return np.concatenate(out + [np.concatenate(f.step_history()[1:], axis=None)])

    assert np.array_equal(run(2), run(None))


def test_the_batched_env_under_volt_var_matches_the_opendss_env_on_a_window():
    """B = 1, the deadband agent, 16:00 window: the torch feeder's inverters give the OpenDSS
    env's metrics (the inverter keys included) within 1e-4 p.u. / 1e-3 relative, same taps."""
    pytest.importorskip("torch", reason="needs the 'learn' extra")
    from test_batched_env import _run_pair, assert_metrics_match

    window = {"start_minute": 960, "episode_minutes": 20}
    batched = gym.make("GridHVAC-Batched-NoSync-v1", inverter_control="volt-var", dtype="float64", **window)
    reference = gym.make("GridHVAC-NoSync-VoltVar-v1", **window)
    _, rewards, m_b, m_r = _run_pair(batched, reference, seed=3)
    batched.close()
    reference.close()
    assert np.array_equal(rewards[:, 0], rewards[:, 1])
    assert m_r["inverter_kvarh"] > 1.0 and m_r["tap_changes_total"] > 0
    for key in INVERTER_KEYS:
        assert m_b.pop(key) == pytest.approx(m_r.pop(key), rel=1e-3, abs=1e-3), key
    assert_metrics_match(m_b, m_r)


def test_a_batched_env_runs_one_inverter_control():
    pytest.importorskip("torch", reason="needs the 'learn' extra")
    from gridhvac_env.envs.batched.core import compose_batched

    with pytest.raises(ValueError, match="share one inverter_control"):
        compose_batched([EnvConfig(scenario="nosync", inverter_control="volt-var"),
                         EnvConfig(scenario="nosync")])
