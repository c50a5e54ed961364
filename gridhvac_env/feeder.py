"""The OpenDSS bridge of GridHVAC: arrays in, arrays out (owned by the feeder area).

`Feeder` holds one IEEE 34-bus circuit in its own OpenDSS context (``DSS.NewContext()``), so many
feeders can live in one process. Each `step` sets the residential kW of the 14 Table IV loads and
the kW of the 18 PV systems in bulk (DSS C-API batch setters on pre-resolved element pointers),
solves one 1-minute time step in daily mode with ``ControlMode=TIME`` and caches the readings
(node voltages, regulator taps, substation power, losses) read in bulk. No text command and no
name lookup happens per step. OpenDSS errors raise `FeederError` naming the cause and the step;
a failed step leaves the feeder as it was before the step (time, injections, cached readings).
"""

from __future__ import annotations

import math

import numpy as np
from dss import DSS as _DSS_PRIME
from dss import DSSException

from gridhvac_env.constants import STEP_MINUTES, STEPS_PER_DAY
from gridhvac_env.feeder_build import (
    FeederTables,
    circuit_commands,
    load_feeder_tables,
    read_network,
)

__all__ = ["Feeder", "FeederError", "FeederTables", "load_feeder_tables"]

SOURCE_BUS = "sourcebus"
TAP_STEP_PU = 0.00625          # 5/8 % per regulator step
DEFAULT_MAX_CONTROL_ITER = 100
DEFAULT_MAX_ITERATIONS = 30          # power-flow iterations per solution
RESET_MAX_CONTROL_ITER = 100         # the STATIC settling solve of reset() may need many
_MAX_REDUCE = np.maximum.reduce
_INF_BITS = np.float64(np.inf).view(np.uint64)   # 0x7FF0000000000000


class FeederError(RuntimeError):
    """OpenDSS failed (non-convergence, max control iterations, ...) at a given step."""

    def __init__(self, cause: str, step: int | None = None):
        self.cause = cause
        self.step = step
        where = f" at step {step} (minute {step * STEP_MINUTES})" if step is not None else ""
        super().__init__(f"OpenDSS failed{where}: {cause}")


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
        # Two staging buffers used in turn: `values` holds what OpenDSS has now, `previous`
        # what it had before the last set (restored after a failed step), without a copy.
        self._buffers = (np.zeros(self.n), np.zeros(self.n))                 # (n,) each
        self._buffers_c = tuple(self._ffi.from_buffer("double[]", b) for b in self._buffers)
        self._current = 0
        self._int_out, self._int_dims = self._ffi.new("int32_t**"), self._ffi.new("int32_t[4]")

    @property
    def values(self) -> np.ndarray:
        """(n,) values of the last set (the property's present value in OpenDSS)."""
        return self._buffers[self._current]

    @property
    def previous(self) -> np.ndarray:
        """(n,) values before the last set."""
        return self._buffers[1 - self._current]

    def set(self, values: np.ndarray) -> None:
        """Set the property of every element from `values` (copied into a staging buffer)."""
        i = 1 - self._current
        np.copyto(self._buffers[i], values)
        self._lib.Batch_Float64Array(self.ptr, self.n, self.prop_index, 0, self._buffers_c[i], 0)
        self._current = i

    def get_int(self, prop_index: int, out: np.ndarray | None = None) -> np.ndarray:
        """(n,) int64 value of an integer property of every element (written into `out` if
        given, else a new array). The C-API result buffer is kept between calls (the
        C-API reuses it while its capacity, dims[1], suffices) and freed by `dispose`."""
        ptr, dims = self._int_out, self._int_dims
        self._lib.Batch_GetInt32(ptr, dims, self.ptr, self.n, prop_index)
        raw = np.frombuffer(self._ffi.buffer(ptr[0], dims[0] * 4), dtype=np.int32)
        if out is None:
            res = raw.astype(np.int64)
        else:
            res = out
            np.copyto(out, raw)
        return res

    def dispose(self) -> None:
        if self.ptr is not None:
            self._lib.Batch_Dispose(self.ptr)
            self.ptr = None
        if self._int_out is not None:
            if self._int_out[0] != self._ffi.NULL:
                self._lib.DSS_Dispose_PInteger(self._int_out)
            self._int_out = None


class Feeder:
    """One IEEE 34-bus feeder in its own OpenDSS context, stepped one minute at a time.

    Arguments: `name` of the feeder tables (``"ieee34"``); `modified` builds the paper's feeder
    (Table IV residential loads and PV) instead of the unmodified IEEE one (which has no residential
    loads or PV: `step` then takes arrays of length 0); `max_control_iter` bounds OpenDSS control
    iterations per step (TIME mode needs 2 when a tap moves), `max_iterations` the power-flow
    iterations per solution; exceeding either raises `FeederError`. Input order: ``tables.load_names`` (kW per residential load, pf 0.9) and
    ``tables.pv_names`` (kW per PV system, unity pf).
    """

    def __init__(self, name: str = "ieee34", *, modified: bool = True,
                 max_control_iter: int = DEFAULT_MAX_CONTROL_ITER, max_iterations: int = DEFAULT_MAX_ITERATIONS):
        self.name, self.modified = name, modified
        self.tables: FeederTables = load_feeder_tables(name)
        self._dss = _DSS_PRIME.NewContext()
        self._dss.AllowForms = False
        self._dss.AllowChangeDir = False  # OpenDSS would move the process to its first cwd
        self._dss.Text.Commands(circuit_commands(name, modified=modified))
        self._circuit = self._dss.ActiveCircuit
        self._solution = self._circuit.Solution
        if max_control_iter < 1 or max_iterations < 1:
            raise ValueError("max_control_iter and max_iterations must be >= 1")
        self._max_control_iter = int(max_control_iter)
        self._solution.MaxIterations = int(max_iterations)
        self._lib = self._dss._api_util.lib  # noqa: SLF001
        self._ffi = self._dss._api_util.ffi  # noqa: SLF001
        self._gr_ptr, self._gr_cnt = self._dss._api_util.gr_float64_pointers  # noqa: SLF001

        self.node_names: tuple[str, ...] = tuple(n.lower() for n in self._circuit.AllNodeNames)
        self.bus_names: tuple[str, ...] = tuple(dict.fromkeys(n.split(".")[0] for n in self.node_names))
        self.node_bus_index = np.array([self.bus_names.index(n.split(".")[0]) for n in self.node_names])
        net = read_network(name)
        # Customer nodes exclude the source bus and the substation's low-voltage bus, which the
        # (nearly ideal) substation holds at the source's set point (IEEE 34: bus 800 at 1.05 pu):
        # no customer sees those voltages, and counting them as violations is an artifact.
        self.source_held_buses: tuple[str, ...] = (SOURCE_BUS, str(net.circuit["substation"]["bus_low"]).lower())
        self.customer_node_mask = np.array([n.split(".")[0] not in self.source_held_buses
                                            for n in self.node_names])

        regs = net.regulators
        self.regulator_names: tuple[str, ...] = tuple(
            f"{b}.{'ABC'[int(n) - 1]}" for b, n in zip(regs["bank"], regs["node"]))
        self._regulator_elements = tuple(f"c{r}".lower() for r in regs["regulator"])
        self.regulator_elements: tuple[str, ...] = self._regulator_elements
        """OpenDSS RegControl element names, `regulator_names` order."""
        self.capacitor_names: tuple[str, ...] = tuple(net.capacitors["capacitor"])

        n_load = len(self.tables.load_names) if modified else 0
        n_pv = len(self.tables.pv_names) if modified else 0
        self._loads = _Batch(self._dss, "Load", self.tables.load_names[:n_load], "kW")
        self._pvs = _Batch(self._dss, "Generator", self.tables.pv_names[:n_pv], "kW")
        self._regs = _Batch(self._dss, "RegControl", self._regulator_elements, "TapNum")
        self._load_node_weights = self._load_node_matrix(n_load)          # (14, n_nodes)

        self._v_pu = np.zeros(len(self.node_names))                        # (n_nodes,)
        self._taps = np.zeros(len(self.regulator_names), dtype=np.int64)   # (6,)
        self._caps = np.zeros(len(self.capacitor_names), dtype=np.int64)
        self._power = (0.0, 0.0)
        self._losses_kw = 0.0
        self.step_count = 0
        self.reset()

    # --- construction helpers ---------------------------------------------------------------
    def _load_node_matrix(self, n_load: int) -> np.ndarray:
        """Averaging weights: load voltage = mean p.u. magnitude of the nodes the load touches."""
        w = np.zeros((n_load, len(self.node_names)))
        for i, load in enumerate(self.tables.load_names[:n_load]):
            self._circuit.Loads.Name = load
            bus, *nodes = self._circuit.ActiveCktElement.BusNames[0].lower().split(".")
            nodes = nodes or ["1", "2", "3"]
            for nd in nodes:
                w[i, self.node_names.index(f"{bus}.{nd}")] = 1.0 / len(nodes)
        return w

    def _read_state(self) -> None:
        """Bulk reads after a solve, straight through the context's C-API "GR" result buffer
        (what ``Circuit.AllBusVmagPu``, ``TotalPower`` and ``Losses`` read, without their
        per-call array wrapping); DSS errors are raised once at the end, as those would."""
        lib, ptr, cnt = self._lib, self._gr_ptr, self._gr_cnt
        lib.Circuit_Get_AllBusVmagPu_GR()
        np.copyto(self._v_pu, np.frombuffer(self._ffi.buffer(ptr[0], cnt[0] * 8), np.float64))
        self._regs.get_int(self._regs.prop_index, out=self._taps)   # in place (copied out)
        lib.Circuit_Get_TotalPower_GR()           # kW, kvar flowing *into* the source: negative
        self._power = (-ptr[0][0], -ptr[0][1])
        lib.Circuit_Get_Losses_GR()               # W, var
        self._losses_kw = ptr[0][0] / 1000.0
        self._circuit._check_for_error()  # noqa: SLF001 - raises DSSException like the properties

    # --- public API ---------------------------------------------------------------------------
    @property
    def minute(self) -> int:
        """Minutes since midnight of the next step."""
        return self.step_count * STEP_MINUTES

    def reset(self, residential_kw: np.ndarray | None = None, pv_kw: np.ndarray | None = None,
              *, start_minute: int = 0) -> None:
        """Back to `start_minute` (default 0): taps to neutral, STATIC solve, then TIME mode.

        The settling solve is a daily-mode solution at `start_minute` with ``ControlMode=STATIC``
        (regulators move as far as needed), so the non-residential loads sit at their default-shape
        value of that minute. Optional `residential_kw` (14,) and `pv_kw` (18,) are the injections
        the regulators settle on (default zeros). The next `step` then solves `start_minute`.
        """
        if not 0 <= int(start_minute) < STEPS_PER_DAY * STEP_MINUTES or int(start_minute) % STEP_MINUTES:
            raise ValueError(f"start_minute must be a multiple of {STEP_MINUTES} in [0, 1440), got {start_minute}")
        res = self._check(residential_kw, self._loads.n, "residential_kw", default=0.0)
        pv = self._check(pv_kw, self._pvs.n, "pv_kw", default=0.0)
        self._loads.set(res)
        self._pvs.set(pv)
        sol = self._solution
        start_step = int(start_minute) // STEP_MINUTES
        self._set_taps(np.zeros(len(self._regulator_elements), dtype=np.int64))  # identical resets
        self._dss.Text.Command = f"set mode=daily stepsize={STEP_MINUTES}m number=1 controlmode=static"
        self._circuit.CtrlQueue.ClearQueue()
        sol.MaxControlIterations = RESET_MAX_CONTROL_ITER
        self._set_clock(start_step)
        self._solve(step=None)
        sol.MaxControlIterations = self._max_control_iter
        self._time_mode()
        self._set_clock(start_step)
        self.step_count = start_step
        self._read_state()
        self._caps = self._read_capacitors()

    def step(self, residential_kw: np.ndarray, pv_kw: np.ndarray, *, validate: bool = True) -> None:
        """Solve the next 1-minute step with residential kW (14,) and PV kW (18,) (both >= 0).

        ``validate=False`` skips the input checks (shape, finite, >= 0) for callers that
        guarantee them (the environment validates its day's inputs once); invalid input then
        reaches OpenDSS (a wrong shape still fails in the copy)."""
        if validate:
            res = self._check(residential_kw, self._loads.n, "residential_kw")
            pv = self._check(pv_kw, self._pvs.n, "pv_kw")
        else:
            res, pv = residential_kw, pv_kw
        self._loads.set(res)
        self._pvs.set(pv)
        try:
            self._solve(self.step_count)
        except FeederError:
            self._recover(self._loads.previous.copy(), self._pvs.previous.copy())
            raise
        self.step_count += 1
        self._read_state()

    def voltages_pu(self) -> np.ndarray:
        """(n_nodes,) line-to-neutral voltage magnitude of every node (p.u.), `node_names` order."""
        return self._v_pu.copy()

    def load_voltages_pu(self) -> np.ndarray:
        """(14,) voltage at each residential load: mean p.u. magnitude over the load's nodes."""
        return self._load_node_weights @ self._v_pu

    def tap_positions(self) -> np.ndarray:
        """(6,) regulator tap positions (steps of 0.625 %, -16..16), `regulator_names` order."""
        return self._taps.copy()

    def capacitor_states(self) -> np.ndarray:
        """(n_caps,) 1 = bank in service, 0 = out (the IEEE caps are fixed: always 1)."""
        return self._caps.copy()

    def read_into(self, v_pu: np.ndarray, taps: np.ndarray, caps: np.ndarray) -> None:
        """Copy `voltages_pu()`, `tap_positions()` and `capacitor_states()` into the given
        arrays (shapes (n_nodes,), (6,), (n_caps,)), e.g. rows of a preallocated record,
        without making new arrays."""
        np.copyto(v_pu, self._v_pu)
        np.copyto(taps, self._taps)
        np.copyto(caps, self._caps)

    def substation_power(self) -> tuple[float, float]:
        """(p_kw, q_kvar) delivered by the source into the feeder at the last solved step."""
        return self._power

    def losses_kw(self) -> float:
        """Total active losses of the circuit at the last solved step (kW)."""
        return self._losses_kw

    def close(self) -> None:
        """Release the C-API batches (the context itself is freed with the object)."""
        for b in (self._loads, self._pvs, self._regs):
            b.dispose()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    # --- internals ------------------------------------------------------------------------------
    @staticmethod
    def _check(values, n: int, what: str, default: float | None = None) -> np.ndarray:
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
        return arr

    def _time_mode(self) -> None:
        """Daily solution mode, one step of STEP_MINUTES per Solve, controls in TIME mode."""
        self._dss.Text.Command = f"set mode=daily stepsize={STEP_MINUTES}m number=1 controlmode=time"
        self._circuit.CtrlQueue.ClearQueue()

    def _set_taps(self, taps: np.ndarray) -> None:
        regs = self._circuit.RegControls
        for i, tap in enumerate(taps):        # not on the per-step path (reset / failure only)
            regs.idx = i + 1
            regs.TapNumber = int(tap)

    def _recover(self, prev_res: np.ndarray, prev_pv: np.ndarray) -> None:
        """After a failed step: clear OpenDSS's abort state, restore injections, taps and clock.

        Pending control actions are dropped; the regulators re-sample at the next step.
        """
        self._time_mode()                     # re-setting the mode clears OpenDSS's abort flag
        self._loads.set(prev_res)
        self._pvs.set(prev_pv)
        self._set_taps(self._taps)
        self._set_clock(self.step_count)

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
        if not self._solution.Converged:
            raise FeederError("power flow did not converge", step)

