"""The OpenDSS bridge of GridHVAC: arrays in, arrays out (owned by the feeder area).

`Feeder` holds one feeder (any `FeederSpec`: IEEE 34, IEEE 123, ...) in its own OpenDSS context
(``DSS.NewContext()``), so many feeders can live in one process. Each `step` sets the kW of the
residential loads and of the PV systems in bulk (DSS C-API batch setters on pre-resolved element
pointers), solves one 1-minute time step in daily mode with ``ControlMode=TIME`` and caches the
readings (node voltages, regulator taps, substation power, losses; under an inverter control
also every PV inverter's kW and kvar, kept per step with the losses) read in bulk. No text command
and no name lookup happens per step. OpenDSS errors, and solutions with a node voltage outside
the physical range `V_PHYSICAL_PU` ([0.65, 1.35] p.u.), raise `FeederError` naming the cause
and the step; a failed step leaves the feeder exactly as it was before the step (OpenDSS re-run from the last reset
with the recorded injections), and a failed reset leaves it refusing to step until a reset
succeeds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from dss import DSS as _DSS_PRIME
from dss import DSSException

_DSS_PRIME.AllowChangeDir = False  # else the first NewContext() moves the process to the cwd of this import

from gridhvac_env.constants import STEP_MINUTES, STEPS_PER_DAY
from gridhvac_env.grid.build import (
    FeederCircuit,
    FeederTableError,
    FeederTables,
    build_circuit,
    load_feeder_tables,
)
from gridhvac_env.grid.inverters import check_inverter_control
from gridhvac_env.types import FeederSpec

__all__ = ["Feeder", "FeederError", "FeederTableError", "FeederTables", "ImplausibleSolution",
           "load_feeder_tables"]

TAP_STEP_PU = 0.00625          # 5/8 % per regulator step
DEFAULT_MAX_CONTROL_ITER = 100
DEFAULT_MAX_ITERATIONS = 30          # power-flow iterations per solution
RESET_MAX_CONTROL_ITER = 100         # the STATIC settling solve of reset() may need many
INVERTER_MAX_CONTROL_ITER = 1000
"""Control iterations per solution (step and reset) under an inverter control: each tap move
restarts the InvControls' iteration onto their curves (measured on IEEE 34 at noon: up to 89 in
the reset's settling solve, where the 100 of unity pf is too tight)."""
INJECTION_LIMIT_FACTOR = 10.0        # step(validate=True) refuses kW above this x the rating
V_PHYSICAL_PU = (0.65, 1.35)
"""A solved node voltage outside this range (p.u.) is not a state the feeder can be in: the
injections are not physical (a load it cannot carry, or absurd PV). Basis, measured with the
shipped tables and any on/off action (2026-12-22, design day 07-15, deadband / every AC on /
every AC off / all on then all off and the reverse, the paper and Individual layouts, both
feeders, default and one-day regulator delays): the lowest is 0.7216 (IEEE 34, Sync, every AC
on from a 10:00 reset with the regulators held by a one-day delay; 0.7665 on a fresh feeder at
every load's Table IV max load, neutral taps; 0.7964 with the default delays), the highest
1.2239 (IEEE 34, every AC on until noon, then all off: the raised taps meet the midday PV for
the minute before the regulators answer). The upper bound stays above what any tap setting
can give (no load and full PV at neutral taps: 1.0757; two banks in series at full +10 %
boost: about 1.30). The band lies well outside ANSI C84.1 range B (0.917-1.058 service) and
refuses a 2x overload of the IEEE 34 loads at neutral taps (0.6227 p.u.) and a 3x one (0.533),
which [0.5, 1.5] accepted."""
_MAX_REDUCE = np.maximum.reduce
_INF_BITS = np.float64(np.inf).view(np.uint64)   # 0x7FF0000000000000
# As unsigned integers, non-negative doubles order like their values: v - bits(lo) wraps
# around below the lower bound, so one subtraction and one max test the band (NaN lies above it).
_V_LO_BITS = np.float64(V_PHYSICAL_PU[0]).view(np.uint64)
_V_SPAN_BITS = np.float64(V_PHYSICAL_PU[1]).view(np.uint64) - _V_LO_BITS


class FeederError(RuntimeError):
    """OpenDSS failed (non-convergence, max control iterations, ...) at a given step."""

    def __init__(self, cause: str, step: int | None = None):
        self.cause = cause
        self.step = step
        where = f" at step {step} (minute {step * STEP_MINUTES})" if step is not None else ""
        super().__init__(f"OpenDSS failed{where}: {cause}")


class ImplausibleSolution(FeederError):
    """OpenDSS "converged" on node voltages outside `V_PHYSICAL_PU` (absurd injections)."""


class _Batch:
    """A DSS C-API batch of elements of one class, in a fixed order, with one float property."""

    def __init__(self, ctx, class_name: str, element_names: tuple[str, ...], prop: str):
        api = ctx._api_util  # noqa: SLF001 - dss-python exposes the C-API only through it
        self._lib, self._ffi = api.lib, api.ffi
        circuit = ctx.ActiveCircuit
        circuit.SetActiveClass(class_name)
        all_names = [n.lower() for n in circuit.ActiveClass.AllNames]
        missing = [n for n in element_names if n.lower() not in all_names]
        if missing:
            raise ValueError(f"{class_name} elements not in the circuit: {missing}")
        index = np.array([all_names.index(n.lower()) + 1 for n in element_names], dtype=np.int32)
        class_id = list(ctx.Classes).index(class_name) + 1
        ptr, dims = self._ffi.new("void***"), self._ffi.new("int32_t[4]")
        self._lib.Batch_CreateByIndex(ptr, dims, class_id, self._ffi.from_buffer("int32_t[]", index), len(index))
        self.ptr, self.n = ptr[0], int(dims[0])
        if self.n != len(element_names):
            raise ValueError(f"could not batch {class_name} elements {element_names}")
        circuit.ActiveClass.Name = element_names[0] if element_names else ""
        props = [p.lower() for p in circuit.ActiveCktElement.AllPropertyNames] if element_names else []
        self.prop_index = props.index(prop.lower()) + 1 if element_names else 0
        self._buffer = np.zeros(self.n)                                     # (n,) staging
        self._buffer_c = self._ffi.from_buffer("double[]", self._buffer)
        self._int_out, self._int_dims = self._ffi.new("int32_t**"), self._ffi.new("int32_t[4]")
        self._int_seen, self._int_view = None, None      # the C-API int buffer as an array

    def set(self, values: np.ndarray) -> None:
        """Set the property of every element from `values` (copied into a staging buffer)."""
        np.copyto(self._buffer, values)
        self._lib.Batch_Float64Array(self.ptr, self.n, self.prop_index, 0, self._buffer_c, 0)

    def set_from(self, values_c) -> None:
        """Set the property of every element from `values_c`, a cffi ``double *`` to n values
        that the caller keeps alive (no copy)."""
        self._lib.Batch_Float64Array(self.ptr, self.n, self.prop_index, 0, values_c, 0)

    def get_int(self, prop_index: int, out: np.ndarray | None = None) -> np.ndarray:
        """(n,) int64 value of an integer property of every element (written into `out` if
        given, else a new array). The C-API result buffer is kept between calls (the
        C-API reuses it while its capacity, dims[1], suffices), and so is its array view
        while the buffer stays where it is; freed by `dispose`."""
        ptr, dims = self._int_out, self._int_dims
        self._lib.Batch_GetInt32(ptr, dims, self.ptr, self.n, prop_index)
        if ptr[0] != self._int_seen or dims[0] != self.n:      # moved (or first call): new view
            self._int_seen = ptr[0]
            self._int_view = np.frombuffer(self._ffi.buffer(ptr[0], dims[0] * 4), dtype=np.int32)
        if out is None:
            return self._int_view.astype(np.int64)
        np.copyto(out, self._int_view)
        return out

    def dispose(self) -> None:
        if self.ptr is not None:
            self._lib.Batch_Dispose(self.ptr)
            self.ptr = None
        if self._int_out is not None:
            self._int_seen, self._int_view = None, None
            if self._int_out[0] != self._ffi.NULL:
                self._lib.DSS_Dispose_PInteger(self._int_out)
            self._int_out = None


class Feeder:
    """One feeder in its own OpenDSS context, stepped one minute at a time.

    Arguments: `feeder`, the built network it loads (a
    :class:`~gridhvac_env.grid.build.FeederCircuit`, as :func:`gridhvac_env.sim.compose.make_feeder`
    passes), or a feeder name (``"ieee34"``, ``"ieee123"``; see
    ``gridhvac_env.feeders.feeder_names()``) or a `FeederSpec`, built by
    :func:`~gridhvac_env.grid.build.build_circuit` with `modified` (default True: the feeder
    with its residential loads and PV, else the unmodified IEEE one, whose `step` takes arrays of
    length 0) and `inverter_control` (default ``"none"``); a FeederCircuit carries both.
    `max_control_iter` bounds OpenDSS control iterations per step (TIME mode needs 2
    when a tap moves), `max_iterations` the power-flow iterations per solution; exceeding either
    raises `FeederError` (default: `DEFAULT_MAX_CONTROL_ITER`, or `INVERTER_MAX_CONTROL_ITER`
    under an inverter control, which also bounds its reset). `regulator_delay_s` ``{bank:
    seconds}`` overrides the first-tap delay of the named regulator banks (keys:
    ``regulator_banks``; default: the tables' ``delay_s``).
    `inverter_control` (:data:`gridhvac_env.grid.inverters.INVERTER_CONTROLS`): ``"none"`` builds the
    PV as unity-pf OpenDSS Generators whose kW is set each step; any other mode as PVSystems
    (Pmpp = the kW rating) under an InvControl, whose irradiance is set each step to kW /
    rating, so the same `pv_kw` input means the same available kW.
    Input order: ``tables.load_names`` (kW per residential load, pf 0.9) and ``tables.pv_names``
    (kW per PV system available from the sun; unity pf under ``"none"``).
    """

    def __init__(self, feeder: FeederCircuit | str | FeederSpec = "ieee34", *, modified: bool | None = None,
                 max_control_iter: int | None = None, max_iterations: int = DEFAULT_MAX_ITERATIONS,
                 regulator_delay_s: Mapping[str, float] | None = None, inverter_control: str | None = None):
        if isinstance(feeder, FeederCircuit):
            for what, given, built in (("modified", modified, feeder.modified),
                                       ("inverter_control", inverter_control, feeder.inverter_control)):
                if given is not None and given != built:
                    raise ValueError(f"{what}={given!r} differs from the built circuit's {built!r}")
            circuit = feeder
        else:
            circuit = build_circuit(feeder, modified=True if modified is None else modified,
                                    inverter_control="none" if inverter_control is None else inverter_control)
        modified, inverter_control = circuit.modified, circuit.inverter_control
        self.inverter_control: str = check_inverter_control(inverter_control)
        smart = inverter_control != "none"
        if max_control_iter is None:
            max_control_iter = INVERTER_MAX_CONTROL_ITER if smart else DEFAULT_MAX_CONTROL_ITER
        if max_control_iter < 1 or max_iterations < 1:
            raise ValueError("max_control_iter and max_iterations must be >= 1")
        self.spec: FeederSpec = circuit.spec
        self.name, self.modified = self.spec.name, modified
        self.tables: FeederTables = circuit.tables
        net = circuit.network
        self.regulator_banks: tuple[str, ...] = tuple(self.spec.regulator_banks)
        self.regulator_delay_s: dict[str, float] = self._check_delays(regulator_delay_s, net)
        """First-tap delay of every regulator bank in effect (s)."""
        self._max_control_iter, self._max_iterations = int(max_control_iter), int(max_iterations)

        self._dss = _DSS_PRIME.NewContext()
        self._dss.AllowForms = False
        self._dss.AllowChangeDir = False  # OpenDSS would move the process to its first cwd
        self._commands = list(circuit.commands)
        self._dss.Text.Commands(self._commands)
        self._circuit = self._dss.ActiveCircuit
        self._solution = self._circuit.Solution
        self._solution.MaxIterations = self._max_iterations
        self._lib = self._dss._api_util.lib  # noqa: SLF001
        self._ffi = self._dss._api_util.ffi  # noqa: SLF001
        self._gr_ptr, self._gr_cnt = self._dss._api_util.gr_float64_pointers  # noqa: SLF001
        self._converged = self._lib.Solution_Get_Converged

        self.node_names: tuple[str, ...] = tuple(n.lower() for n in self._circuit.AllNodeNames)
        self.bus_names: tuple[str, ...] = tuple(dict.fromkeys(n.split(".")[0] for n in self.node_names))
        self.node_bus_index = np.array([self.bus_names.index(n.split(".")[0]) for n in self.node_names])
        # Customer nodes exclude the buses the (nearly ideal) source holds at its set point (IEEE 34:
        # the 69 kV source bus and bus 800 at 1.05 pu) and model-only buses (open switch ends): no customer sees
        # those voltages, and counting them as violations is an artifact.
        self.source_held_buses: tuple[str, ...] = self.spec.source_held_buses
        self.customer_node_mask = np.array([self.spec.is_customer_node(n) for n in self.node_names])

        self.regulator_names: tuple[str, ...] = self.spec.regulator_names
        self._regulator_elements = tuple(self.spec.regulator_aliases.values())
        self.regulator_elements: tuple[str, ...] = self._regulator_elements
        """OpenDSS RegControl element names, `regulator_names` order."""
        self.capacitor_names: tuple[str, ...] = tuple(net.capacitors["capacitor"])
        self._delay_overrides = dict(regulator_delay_s or {})
        self._apply_delays(self._delay_overrides)

        n_load = len(self.tables.load_names) if modified else 0
        n_pv = len(self.tables.pv_names) if modified else 0
        self._loads = _Batch(self._dss, "Load", self.tables.load_names[:n_load], "kW")
        smart = inverter_control != "none" and n_pv > 0
        if smart and not (self.tables.pv_kw_rated > 0).all():
            raise ValueError(f"inverter_control={inverter_control!r} needs every PV system's kW rating > 0")
        self._pvs = (_Batch(self._dss, "PVSystem", self.tables.pv_names, "irradiance") if smart else
                     _Batch(self._dss, "Generator", self.tables.pv_names[:n_pv], "kW"))
        self._pv_per_kw = 1.0 / self.tables.pv_kw_rated if smart else None   # (n_pv,) irradiance per kW
        self._pq_out, self._pq_dims = (self._ffi.new("double**"), self._ffi.new("int32_t[4]")) if smart else (None, None)
        self._regs = _Batch(self._dss, "RegControl", self._regulator_elements, "TapNum")
        self._batch_args = (n_load, n_pv, smart)
        self._fresh = True                # the circuit as built: no solution since
        self._load_node_weights = self._load_node_matrix(n_load)          # (n_loads, n_nodes)
        self._res_limit_kw = INJECTION_LIMIT_FACTOR * self.tables.max_load_kw[:n_load]   # (n_loads,)
        self._pv_limit_kw = INJECTION_LIMIT_FACTOR * self.tables.pv_kw_rated[:n_pv]      # (n_pv,)

        self._v_pu = np.zeros(len(self.node_names))                        # (n_nodes,)
        self._v_u64 = self._v_pu.view(np.uint64)                            # (n_nodes,) same memory
        self._v_lo_bits = np.full(len(self.node_names), _V_LO_BITS)         # (n_nodes,) bits(lo)
        self._v_bits = np.zeros(len(self.node_names), dtype=np.uint64)     # (n_nodes,) range test
        self._taps = np.zeros(len(self.regulator_names), dtype=np.int64)   # (n_regs,)
        self._caps = np.zeros(len(self.capacitor_names), dtype=np.int64)
        self._power = (0.0, 0.0)
        self._losses_kw = 0.0
        # What the last reset settled on and every step since (rows), to re-run after a failure.
        # The rows are also what OpenDSS is set from (C pointers to them, `_history_pointers`).
        self._hist_res = np.zeros((STEPS_PER_DAY, n_load))                # (rows, n_loads)
        self._hist_pv = np.zeros((STEPS_PER_DAY, n_pv))                   # (rows, n_pv) kW or irradiance
        # What each solved step gave (rows as above): losses, and the inverters' kW and kvar.
        self._hist_losses_kw = np.zeros(STEPS_PER_DAY)                     # (rows,)
        self._hist_pv_out_kw = np.zeros((STEPS_PER_DAY, n_pv))            # (rows, n_pv)
        self._hist_pv_kvar = np.zeros((STEPS_PER_DAY, n_pv))              # (rows, n_pv) + = injected
        self._pv_out_kw, self._pv_kvar = np.zeros(n_pv), np.zeros(n_pv)   # (n_pv,) last solve
        self._history_pointers()
        self._gr_seen, self._gr_view = None, None    # the GR buffer as an array, while it stays
        self._reset_inputs = (np.zeros(n_load), np.zeros(n_pv))
        self._start_step = 0
        self._needs_reset = True
        self.step_count = 0
        self.reset()

    # --- construction helpers ---------------------------------------------------------------
    def _check_delays(self, delays: Mapping[str, float] | None, net) -> dict[str, float]:
        """Effective {bank: first-tap delay (s)}; ValueError on an unknown bank or a bad value."""
        regs = net.regulators
        out = {b: float(d) for b, d in zip(regs["bank"][::-1], regs["delay_s"][::-1])}   # first row wins
        out = {b: out[b] for b in self.regulator_banks}
        if delays is None:
            return out
        if not isinstance(delays, Mapping):
            raise ValueError(f"regulator_delay_s must be a mapping {{bank: seconds}}, got {delays!r}")
        unknown = sorted(set(delays) - set(self.regulator_banks), key=str)
        if unknown:
            raise ValueError(f"regulator_delay_s names unknown regulator bank(s) {unknown}; "
                             f"valid: {', '.join(self.regulator_banks)}")
        for bank, d in delays.items():
            try:
                d = float(d)
            except (TypeError, ValueError):
                d = math.nan
            if not (math.isfinite(d) and d >= 0.0):
                raise ValueError(f"regulator_delay_s[{bank!r}] must be a finite number of seconds >= 0, "
                                 f"got {delays[bank]!r}")
            out[bank] = d
        return out

    def _apply_delays(self, delays: Mapping[str, float]) -> None:
        """RegControl Delay of the given banks through the DSS API (construction only)."""
        rc = self._circuit.RegControls
        for bank in delays:
            for element in self.spec.regulator_banks[bank]:
                rc.Name = element
                rc.Delay = self.regulator_delay_s[bank]

    def _load_node_matrix(self, n_load: int) -> np.ndarray:
        """Averaging weights: load voltage = mean p.u. magnitude of the nodes the load touches."""
        w = np.zeros((n_load, len(self.node_names)))
        index = {n: i for i, n in enumerate(self.node_names)}
        for i, load in enumerate(self.tables.load_names[:n_load]):
            self._circuit.Loads.Name = load
            bus, *nodes = self._circuit.ActiveCktElement.BusNames[0].lower().split(".")
            nodes = nodes or ["1", "2", "3"]
            for nd in nodes:
                w[i, index[f"{bus}.{nd}"]] = 1.0 / len(nodes)
        return w

    def _read_state(self) -> None:
        """Bulk reads after a solve, straight through the context's C-API "GR" result buffer
        (what ``Circuit.AllBusVmagPu``, ``TotalPower`` and ``Losses`` read, without their
        per-call array wrapping); DSS errors are raised once at the end, as those would."""
        lib, ptr, cnt = self._lib, self._gr_ptr, self._gr_cnt
        lib.Circuit_Get_AllBusVmagPu_GR()
        if ptr[0] != self._gr_seen or cnt[0] != self._v_pu.shape[0]:   # moved: a new view
            self._gr_seen = ptr[0]
            self._gr_view = np.frombuffer(self._ffi.buffer(ptr[0], cnt[0] * 8), np.float64)
        np.copyto(self._v_pu, self._gr_view)
        self._regs.get_int(self._regs.prop_index, out=self._taps)   # in place (copied out)
        lib.Circuit_Get_TotalPower_GR()           # kW, kvar flowing *into* the source: negative
        self._power = (-ptr[0][0], -ptr[0][1])
        lib.Circuit_Get_Losses_GR()               # W, var
        self._losses_kw = ptr[0][0] / 1000.0
        if self._pq_out is not None:
            self._read_inverters()
        self._circuit._check_for_error()  # noqa: SLF001 - raises DSSException like the properties

    def _read_inverters(self) -> None:
        """Each PVSystem's kW and kvar delivered (one batch read of the elements' total
        powers, which OpenDSS gives as absorbed: the signs are turned)."""
        out, dims = self._pq_out, self._pq_dims
        self._lib.Alt_CEBatch_Get_TotalPowers(out, dims, self._pvs.ptr, self._pvs.n)
        n = self._pvs.n
        pq = np.frombuffer(self._ffi.buffer(out[0], 2 * n * 8), np.float64)   # (P0, Q0, P1, Q1, ...)
        np.negative(pq[0::2], out=self._pv_out_kw)
        np.negative(pq[1::2], out=self._pv_kvar)

    def _check_voltage_range(self, step: int | None) -> None:
        """ImplausibleSolution if a node voltage is outside `V_PHYSICAL_PU` (or NaN); the test
        is one subtraction and one reduction on the bit patterns (see `_V_LO_BITS`)."""
        np.subtract(self._v_u64, self._v_lo_bits, out=self._v_bits)
        if _MAX_REDUCE(self._v_bits) <= _V_SPAN_BITS:
            return
        v = self._v_pu
        bad = np.flatnonzero(~((v >= V_PHYSICAL_PU[0]) & (v <= V_PHYSICAL_PU[1])))
        worst = bad[np.argmax(np.nan_to_num(np.abs(v[bad] - 1.0), nan=np.inf))]
        raise ImplausibleSolution(
            f"{len(bad)} node voltage(s) outside the physical range [{V_PHYSICAL_PU[0]}, {V_PHYSICAL_PU[1]}] "
            f"p.u. (e.g. {self.node_names[worst]} at {v[worst]:.4g} p.u.): the injections are not physical",
            step)

    # --- public API ---------------------------------------------------------------------------
    @property
    def minute(self) -> int:
        """Minutes since midnight of the next step."""
        return self.step_count * STEP_MINUTES

    @property
    def needs_reset(self) -> bool:
        """True after a failed `reset` (and before a successful one): `step` refuses."""
        return self._needs_reset

    def reset(self, residential_kw: np.ndarray | None = None, pv_kw: np.ndarray | None = None,
              *, start_minute: int = 0) -> None:
        """Back to `start_minute` (default 0): taps to neutral, STATIC solve, then TIME mode.

        The settling solve is a daily-mode solution at `start_minute` with ``ControlMode=STATIC``
        (regulators move as far as needed), so the non-residential loads sit at their default-shape
        value of that minute. Optional `residential_kw` (n_loads,) and `pv_kw` (n_pv,) are the
        injections the regulators settle on (default zeros). The next `step` then solves
        `start_minute`. Bad input: ValueError, nothing changed. If OpenDSS fails, the solution
        mode and iteration limits are restored anyway (TIME mode, the per-step limits), the
        error is raised as `FeederError`, and `step` refuses until a reset succeeds; that next
        good reset gives what a fresh feeder gives, bit for bit.
        """
        if not 0 <= int(start_minute) < STEPS_PER_DAY * STEP_MINUTES or int(start_minute) % STEP_MINUTES:
            raise ValueError(f"start_minute must be a multiple of {STEP_MINUTES} in [0, 1440), got {start_minute}")
        res = self._check(residential_kw, self._loads.n, "residential_kw", self._res_limit_kw,
                          self.tables.load_names, default=0.0).copy()
        pv = self._check(pv_kw, self._pvs.n, "pv_kw", self._pv_limit_kw, self.tables.pv_names, default=0.0).copy()
        start_step = int(start_minute) // STEP_MINUTES
        self._needs_reset = True                  # until this reset has succeeded
        try:
            self._rebuild_if_inverters()
            self._settle(res, pv, start_step)
            self.step_count = start_step
            self._read_state()
            self._check_voltage_range(None)
            self._caps = self._read_capacitors()
        except FeederError as exc:
            raise type(exc)(f"{exc.cause} (during reset to minute {start_minute})") from exc
        except DSSException as exc:
            raise FeederError(f"{exc} (during reset to minute {start_minute})") from exc
        self._reset_inputs, self._start_step = (res, pv), start_step
        self._needs_reset = False

    def step(self, residential_kw: np.ndarray, pv_kw: np.ndarray, *, validate: bool = True) -> None:
        """Solve the next 1-minute step with residential kW (n_loads,) and PV kW (n_pv,).

        ``validate=True`` checks shape, finite, >= 0 and at most `INJECTION_LIMIT_FACTOR` x the
        rating (``tables.max_load_kw``, ``tables.pv_kw_rated``): ValueError, nothing changed.
        ``validate=False`` skips these checks for callers that guarantee them (the environment
        validates its day's inputs once); invalid input then reaches OpenDSS (a wrong shape
        still fails in the copy). Either way a solution outside `V_PHYSICAL_PU` raises
        `ImplausibleSolution`; any `FeederError` leaves the feeder as before the step.
        """
        if self._needs_reset:
            raise FeederError("the last reset() failed: call reset() before step()", self.step_count)
        if validate:
            res = self._check(residential_kw, self._loads.n, "residential_kw", self._res_limit_kw,
                              self.tables.load_names)
            pv = self._check(pv_kw, self._pvs.n, "pv_kw", self._pv_limit_kw, self.tables.pv_names)
        else:
            res, pv = residential_kw, pv_kw
        k = self.step_count
        i = k - self._start_step
        if i >= self._hist_res.shape[0]:
            self._grow_history()
        # recorded first (for a retry), and OpenDSS is set from the recorded rows
        np.copyto(self._hist_res[i], res)
        if self._pv_per_kw is None:
            np.copyto(self._hist_pv[i], pv)
        else:                                         # PVSystems: irradiance = kW / rating
            np.multiply(pv, self._pv_per_kw, out=self._hist_pv[i])
        self._loads.set_from(self._hist_res_c + i * self._loads.n)
        self._pvs.set_from(self._hist_pv_c + i * self._pvs.n)
        try:
            self._solve(k)
            self._read_state()
            np.subtract(self._v_u64, self._v_lo_bits, out=self._v_bits)   # = _check_voltage_range
            if _MAX_REDUCE(self._v_bits) > _V_SPAN_BITS:                  # (inlined: per step)
                self._check_voltage_range(k)
        except FeederError as exc:
            self._restore(exc)
            raise
        except DSSException as exc:
            err = FeederError(str(exc), k)
            self._restore(err)
            raise err from exc
        self._hist_losses_kw[i] = self._losses_kw
        if self._pq_out is not None:
            np.copyto(self._hist_pv_out_kw[i], self._pv_out_kw)
            np.copyto(self._hist_pv_kvar[i], self._pv_kvar)
        self.step_count = k + 1

    def voltages_pu(self) -> np.ndarray:
        """(n_nodes,) line-to-neutral voltage magnitude of every node (p.u.), `node_names` order."""
        return self._v_pu.copy()

    def load_voltages_pu(self) -> np.ndarray:
        """(n_loads,) voltage at each residential load: mean p.u. magnitude over the load's nodes."""
        return self._load_node_weights @ self._v_pu

    def tap_positions(self) -> np.ndarray:
        """(n_regs,) regulator tap positions (steps of 0.625 %, -16..16), `regulator_names` order."""
        return self._taps.copy()

    def capacitor_states(self) -> np.ndarray:
        """(n_caps,) 1 = bank in service, 0 = out (the IEEE caps are fixed: always 1)."""
        return self._caps.copy()

    def read_into(self, v_pu: np.ndarray, taps: np.ndarray, caps: np.ndarray | None = None) -> None:
        """Copy `voltages_pu()`, `tap_positions()` and (if `caps` is given)
        `capacitor_states()` into the given arrays (shapes (n_nodes,), (n_regs,), (n_caps,)),
        e.g. rows of a preallocated record, without making new arrays. The capacitor states
        are read at `reset` only (fixed over an episode)."""
        np.copyto(v_pu, self._v_pu)
        np.copyto(taps, self._taps)
        if caps is not None:
            np.copyto(caps, self._caps)

    def substation_power(self) -> tuple[float, float]:
        """(p_kw, q_kvar) delivered by the source into the feeder at the last solved step."""
        return self._power

    def losses_kw(self) -> float:
        """Total active losses of the circuit at the last solved step (kW)."""
        return self._losses_kw

    def pv_output_kw(self) -> np.ndarray:
        """(n_pv,) kW each PV system delivered at the last solved step: under an inverter
        control what the PVSystem gave (after volt-watt and the kVA limit), else the kW set."""
        if self._pq_out is not None:
            return self._pv_out_kw.copy()
        i = self.step_count - self._start_step - 1
        return self._hist_pv[i].copy() if i >= 0 else self._reset_inputs[1].copy()

    def pv_kvar(self) -> np.ndarray:
        """(n_pv,) kvar each PV inverter injected at the last solved step (absorbed: negative;
        zeros under ``inverter_control="none"``)."""
        return self._pv_kvar.copy()

    def step_history(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Of every step since the last reset: losses (steps,) kW, PV output (steps, n_pv) kW
        and inverter kvar (steps, n_pv), injected positive (under ``"none"``: the kW set and
        zeros). Copies."""
        n = self.step_count - self._start_step
        pv_kw = self._hist_pv_out_kw[:n] if self._pq_out is not None else self._hist_pv[:n]
        return self._hist_losses_kw[:n].copy(), pv_kw.copy(), self._hist_pv_kvar[:n].copy()

    def close(self) -> None:
        """Release the C-API batches (the context itself is freed with the object)."""
        for b in (self._loads, self._pvs, self._regs):
            b.dispose()
        if self._pq_out is not None and self._pq_out[0] != self._ffi.NULL:
            self._lib.DSS_Dispose_PDouble(self._pq_out)
        self._pq_out = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    # --- internals ------------------------------------------------------------------------------
    @staticmethod
    def _check(values, n: int, what: str, limit: np.ndarray, names, default: float | None = None) -> np.ndarray:
        if values is None:
            if default is None:
                raise ValueError(f"{what} is required")
            return np.full(n, default)
        arr = np.asarray(values, dtype=np.float64)
        if arr.shape != (n,):
            raise ValueError(f"{what} must have shape ({n},), got {arr.shape}")
        # Fast path, one reduction: as unsigned integers, the bit patterns of the finite
        # non-negative doubles (except -0.0) are exactly those below that of +inf; NaN, inf
        # and anything with the sign bit set are above. Otherwise the exact rule decides.
        if n and not _MAX_REDUCE(arr.view(np.uint64)) < _INF_BITS:
            if not (arr.min() >= 0.0 and math.isfinite(arr.sum())):  # NaN fails the first test
                raise ValueError(f"{what} must be finite and >= 0 kW, got {arr}")
        if n and not (arr <= limit).all():
            i = int(np.argmax(arr > limit))
            raise ValueError(f"{what}: {names[i]} = {arr[i]:.6g} kW is above {INJECTION_LIMIT_FACTOR:g} x its "
                             f"rating ({limit[i] / INJECTION_LIMIT_FACTOR:.6g} kW): not a physical injection")
        return arr

    def _settle(self, res: np.ndarray, pv: np.ndarray, start_step: int) -> None:
        """Set `res`, `pv`, taps to neutral, STATIC daily solve at `start_step`; TIME mode, the
        per-step iteration limits and the clock are restored whatever happens."""
        self._loads.set(res)
        self._pvs.set(pv if self._pv_per_kw is None else pv * self._pv_per_kw)
        sol = self._solution
        self._set_taps(np.zeros(len(self._regulator_elements), dtype=np.int64))  # identical resets
        try:
            self._dss.Text.Command = f"set mode=daily stepsize={STEP_MINUTES}m number=1 controlmode=static"
            self._circuit.CtrlQueue.ClearQueue()
            sol.MaxControlIterations = (RESET_MAX_CONTROL_ITER if self._pv_per_kw is None
                                        else INVERTER_MAX_CONTROL_ITER)
            sol.MaxIterations = self._max_iterations
            self._set_clock(start_step)
            self._solve(step=None)
        finally:
            sol.MaxControlIterations = self._max_control_iter
            sol.MaxIterations = self._max_iterations
            self._time_mode()                 # re-setting the mode also clears OpenDSS's abort flag
            self._set_clock(start_step)

    def _restore(self, error: FeederError) -> None:
        """After a failed step: the state before it, exactly. OpenDSS keeps control state that
        the API cannot set back (the control queue, the regulators' armed timers), so the
        episode is re-run from its reset with the recorded injections: the same operations,
        hence the same state bit for bit (cost: one solve per step since the reset, on failure
        only). If even that fails, the feeder needs a reset (noted on `error`)."""
        n = self.step_count - self._start_step
        try:
            self._rebuild_if_inverters()
            self._settle(*self._reset_inputs, self._start_step)
            self._read_state()
            for i in range(n):
                self._loads.set(self._hist_res[i])
                self._pvs.set(self._hist_pv[i])
                self._solve(self._start_step + i)
                self._read_state()
        except (FeederError, DSSException) as exc:
            self._needs_reset = True
            error.add_note(f"the feeder could not be restored ({exc}): call reset() before step()")

    def _rebuild_if_inverters(self) -> None:
        """Under an inverter control, the circuit anew in this context before a settling solve
        (not the first after construction): OpenDSS's InvControl keeps state between solutions
        (its last kvar and voltages) that no API or ``reset`` command sets back, and a reset
        must give what a fresh feeder gives, bit for bit (about 0.1 s, once per reset)."""
        if self._pv_per_kw is None:
            return
        if self._fresh:
            self._fresh = False
            return
        for b in (self._loads, self._pvs, self._regs):
            b.dispose()
        self._dss.Text.Commands(self._commands)
        self._circuit = self._dss.ActiveCircuit
        self._solution = self._circuit.Solution
        self._solution.MaxIterations = self._max_iterations
        self._apply_delays(self._delay_overrides)
        n_load, n_pv, _ = self._batch_args
        self._loads = _Batch(self._dss, "Load", self.tables.load_names[:n_load], "kW")
        self._pvs = _Batch(self._dss, "PVSystem", self.tables.pv_names, "irradiance")
        self._regs = _Batch(self._dss, "RegControl", self._regulator_elements, "TapNum")

    def _grow_history(self) -> None:
        self._hist_res = np.concatenate([self._hist_res, np.zeros_like(self._hist_res)])
        self._hist_pv = np.concatenate([self._hist_pv, np.zeros_like(self._hist_pv)])
        self._hist_losses_kw = np.concatenate([self._hist_losses_kw, np.zeros_like(self._hist_losses_kw)])
        self._hist_pv_out_kw = np.concatenate([self._hist_pv_out_kw, np.zeros_like(self._hist_pv_out_kw)])
        self._hist_pv_kvar = np.concatenate([self._hist_pv_kvar, np.zeros_like(self._hist_pv_kvar)])
        self._history_pointers()

    def _history_pointers(self) -> None:
        """C ``double *`` to the history arrays (row i starts at + i * n); the arrays are kept."""
        ffi = self._ffi
        self._hist_buffers = tuple(ffi.from_buffer("double[]", h) for h in (self._hist_res, self._hist_pv))
        self._hist_res_c, self._hist_pv_c = (ffi.cast("double *", b) for b in self._hist_buffers)

    def _time_mode(self) -> None:
        """Daily solution mode, one step of STEP_MINUTES per Solve, controls in TIME mode."""
        self._dss.Text.Command = f"set mode=daily stepsize={STEP_MINUTES}m number=1 controlmode=time"
        self._circuit.CtrlQueue.ClearQueue()

    def _set_taps(self, taps: np.ndarray) -> None:
        regs = self._circuit.RegControls
        for element, tap in zip(self._regulator_elements, taps):   # reset / failure only
            regs.Name = element
            regs.TapNumber = int(tap)

    def _set_clock(self, step: int) -> None:
        """Place OpenDSS time so that the next Solve (which first adds one step) lands on `step`."""
        seconds = (step - 1) * STEP_MINUTES * 60
        self._solution.Hour = int(seconds // 3600)
        self._solution.Seconds = float(seconds % 3600)

    def _read_capacitors(self) -> np.ndarray:
        caps = self._circuit.Capacitors
        out = np.zeros(len(self.capacitor_names), dtype=np.int64)
        for i, name in enumerate(self.capacitor_names):
            caps.Name = name
            out[i] = int(np.all(np.asarray(caps.States) > 0))
        return out

    def _solve(self, step: int | None) -> None:
        try:
            self._solution.Solve()
        except DSSException as exc:
            raise FeederError(str(exc), step) from exc
        if not self._converged():     # Solution.Converged without its wrapper (errors: Solve's)
            raise FeederError("power flow did not converge", step)
