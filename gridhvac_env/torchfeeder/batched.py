"""`BatchedFeeder`: B independent copies of a feeder stepped one minute at a time in torch.

The torch counterpart of :class:`gridhvac_env.grid.feeder.Feeder` (same inputs, readings and order:
``tables.load_names`` kW, ``tables.pv_names`` kW, ``node_names``, ``regulator_names``), with a
leading batch axis. Each `step` runs OpenDSS's daily-mode, ``ControlMode=TIME`` control loop
for all B feeders: solve, sample every regulator, run the regulator actions due at this
minute; a feeder whose actions ran solves again (only those feeders), until none ran. `reset`
settles the regulators from neutral as ``Feeder.reset`` does (``ControlMode=STATIC``).

`solve_voltages` is the differentiable, control-free entry: voltages for given injections,
minutes and taps (each row an independent power flow), with autograd to the kW inputs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from gridhvac_env.constants import STEP_MINUTES, STEPS_PER_DAY
from gridhvac_env.grid.feeder import DEFAULT_MAX_CONTROL_ITER, INVERTER_MAX_CONTROL_ITER, RESET_MAX_CONTROL_ITER
from gridhvac_env.torchfeeder import powerflow as pf
from gridhvac_env.torchfeeder import regcontrol as rc
from gridhvac_env.torchfeeder.inverters import InverterState, inverter_model
from gridhvac_env.torchfeeder.loads import injection_maps, pair_currents
from gridhvac_env.torchfeeder.network import MINUTES_PER_DAY, Network, extract_network

DEFAULT_TOL_PU = 1e-6
DEFAULT_MAX_ITERATIONS = 100
SOLVERS: tuple[str, ...] = ("chord", "anderson")
"""The power-flow iterations (``powerflow.solve``): chord (fixed-Jacobian Newton, the default)
or the plain fixed point with Anderson acceleration (phase 1)."""
CHORD_REFRESH_STEPS = 15
"""`step` rebuilds the chord preconditioner at least this often (minutes) ..."""
CHORD_REFRESH_ITERATIONS = 6
"""... and after a step whose first solve needed more iterations than this."""
WOODBURY_CACHE_SIZE = 4096
"""Tap vectors whose Woodbury matrix `BatchedFeeder` keeps (emptied when full)."""


class WoodburyCache:
    """``powerflow.woodbury`` per tap vector, memoized: the B feeders of a batch mostly share a
    few hundred tap vectors, and a tap vector's matrix never changes. Keys are the tap vectors
    as integers (sorted tensor, `torch.searchsorted`), each pointing at its matrix's row of a
    preallocated store (a new matrix is written once, never moved); no Python loop over feeders."""

    def __init__(self, ops: pf.Operators, size: int = WOODBURY_CACHE_SIZE):
        self.ops, self.size = ops, int(size)
        n_taps = ops.yprim_by_tap.shape[1]
        nr = ops.yprim_by_tap.shape[0]
        dev = ops.a_x.device
        self._radix = torch.tensor([n_taps] * nr, dtype=torch.int64, device=dev).cumprod(0) // n_taps
        self._keys = torch.empty(0, dtype=torch.int64, device=dev)        # sorted
        self._slots = torch.empty(0, dtype=torch.int64, device=dev)       # store row of each key
        self._values = torch.empty(self.size, 2 * ops.np_, 2 * ops.np_, dtype=ops.a_x.dtype, device=dev)

    def __call__(self, taps: torch.Tensor) -> torch.Tensor:
        """(N, 2nP, 2nP) as ``powerflow.woodbury(ops, taps)`` for taps (N, R)."""
        keys = ((taps - self.ops.tap_min) * self._radix).sum(1)                        # (N,)
        n = len(self._keys)
        if n:
            pos = torch.searchsorted(self._keys, keys).clamp_(max=n - 1)
            hit = self._keys[pos] == keys
            if bool(hit.all()):
                return self._values[self._slots[pos]]
            miss = torch.nonzero(~hit).flatten()
        else:
            miss = torch.arange(len(keys), device=keys.device)
        uniq, inverse = torch.unique(keys[miss], return_inverse=True)
        if n + len(uniq) > self.size:            # full: start over from this call's vectors
            n, miss = 0, torch.arange(len(keys), device=keys.device)
            uniq, inverse = torch.unique(keys, return_inverse=True)
            if len(uniq) > self.size:
                self._keys, self._slots = self._keys[:0], self._slots[:0]
                return pf.woodbury(self.ops, taps)
        first = torch.zeros_like(uniq).scatter_(0, inverse, miss)                      # a row of each key
        self._values[n:n + len(uniq)] = pf.woodbury(self.ops, taps[first])
        # merge the new keys (sorted) into the sorted ones: each goes to its place among the old
        # keys plus the count of new keys before it
        at = torch.searchsorted(self._keys[:n], uniq) + torch.arange(len(uniq), device=keys.device)
        old = torch.ones(n + len(uniq), dtype=torch.bool, device=keys.device)
        old[at] = False
        keys_all, slots = torch.empty_like(old, dtype=torch.int64), torch.empty_like(old, dtype=torch.int64)
        keys_all[at], keys_all[old] = uniq, self._keys[:n]
        slots[at], slots[old] = torch.arange(n, n + len(uniq), device=keys.device), self._slots[:n]
        self._keys, self._slots = keys_all, slots
        return self._values[self._slots[torch.searchsorted(self._keys, keys)]]


def _tensor(values, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """`values` as a tensor (kept if already one, so that autograd flows; arrays are copied)."""
    if isinstance(values, torch.Tensor):
        return values.to(dtype=dtype, device=device)
    return torch.tensor(np.asarray(values), dtype=dtype, device=device)


def with_regulator_delays(net: Network, delay_s: Mapping[str, float]) -> Network:
    """`net` with the RegControl time delay of every regulator of the given banks replaced
    (keys: the bank names of regulators.csv; ValueError on an unknown bank or a delay < 0). A
    0 s delay is OpenDSS's: the first tap change is due at the sample's own time, so it runs in
    the control iteration that found the voltage out of band."""
    banks = [name.split(".")[0] for name in net.regulator_names]
    unknown = sorted(set(delay_s) - set(banks))
    if unknown:
        raise ValueError(f"unknown regulator banks {unknown}; valid: {sorted(set(banks))}")
    bad = {k: v for k, v in delay_s.items() if not (np.isfinite(float(v)) and float(v) >= 0)}
    if bad:
        raise ValueError(f"regulator delays must be finite and >= 0 s, got {bad}")
    delays = np.array([float(delay_s.get(b, d)) for b, d in zip(banks, net.regulators.delay_s)])
    return dataclasses.replace(net, regulators=dataclasses.replace(net.regulators, delay_s=delays))


class TorchFeederError(RuntimeError):
    """The torch feeder failed at a step (power flow or control loop); the state is unchanged."""

    def __init__(self, cause: str, step: int | None = None):
        self.cause, self.step = cause, step
        where = f" at step {step} (minute {step * STEP_MINUTES})" if step is not None else ""
        super().__init__(f"torch feeder failed{where}: {cause}")


@dataclass
class _Readings:
    v_pu: torch.Tensor | None = None          # (B, n)
    power: torch.Tensor | None = None         # (B, 2) kW, kvar delivered by the source
    losses_kw: torch.Tensor | None = None     # (B,)


class BatchedFeeder:
    """B copies of feeder `name` (``"ieee34"``) in torch; see the module docstring.

    Arguments: `batch_size` B; `dtype` float64 (validated against OpenDSS) or float32;
    `device`; `tol_pu` the power-flow tolerance (max |dV| between iterations, p.u.);
    `max_iterations` per solution; `max_control_iter` per step (OpenDSS's MaxControlIterations;
    default as the OpenDSS `Feeder`'s: more under an inverter control);
    `network` a prebuilt `extract_network` result (else read from a `Feeder(name)`); `compile`
    runs the power-flow iteration through ``torch.compile`` (faster steps after a one-off
    compilation; the results agree with the eager ones to rounding); `regulator_delay_s` maps
    regulator bank names (regulators.csv `bank`) to the RegControl time delay (s), as the OpenDSS `Feeder`'s
    option of that name (None: the tables' delays); `solver` one of `SOLVERS` (the chord
    preconditioner is rebuilt from the batch's mean state at reset, every `CHORD_REFRESH_STEPS`
    steps and after a slow solve); `inverter_control` one of ``inverters.INVERTER_CONTROLS``:
    ``none`` (unity power factor) or the PV inverters on their curves, settled within each
    control loop as OpenDSS's InvControl (:mod:`gridhvac_env.torchfeeder.inverters`).
    """

    def __init__(self, name: str = "ieee34", batch_size: int = 1, *, dtype: torch.dtype = torch.float64,
                 device: torch.device | str = "cpu", tol_pu: float = DEFAULT_TOL_PU,
                 max_iterations: int = DEFAULT_MAX_ITERATIONS, max_control_iter: int | None = None,
                 network: Network | None = None, compile: bool = False,
                 regulator_delay_s: Mapping[str, float] | None = None, solver: str = "chord",
                 inverter_control: str = "none"):
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; valid: {', '.join(SOLVERS)}")
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if max_control_iter is None:
            max_control_iter = DEFAULT_MAX_CONTROL_ITER if inverter_control == "none" else INVERTER_MAX_CONTROL_ITER
        if dtype not in (torch.float64, torch.float32):
            raise ValueError(f"dtype must be torch.float64 or torch.float32, got {dtype}")
        if not tol_pu > 0 or max_iterations < 1 or max_control_iter < 1:
            raise ValueError("tol_pu must be > 0, max_iterations and max_control_iter >= 1")
        net = network if network is not None else extract_network(name)
        if regulator_delay_s is not None:
            net = with_regulator_delays(net, regulator_delay_s)
        self.network = net
        self.name, self.batch_size = net.name, int(batch_size)
        self.dtype, self.device = dtype, torch.device(device)
        self.cdtype = torch.complex128 if dtype == torch.float64 else torch.complex64
        self.tol_pu, self.max_iterations, self.max_control_iter = float(tol_pu), int(max_iterations), int(max_control_iter)
        self.solver = solver
        self.compiled = bool(compile)
        self._chord: torch.Tensor | None = None     # the chord preconditioner in use (solver "chord")
        self._chord_age = 0
        self._last_iterations = 0
        self.node_names: tuple[str, ...] = net.node_names
        self.regulator_elements: tuple[str, ...] = net.regulators.names
        """OpenDSS RegControl names, `regulator_names` order."""
        self.tables = net.tables
        self.regulator_names: tuple[str, ...] = net.regulator_names
        self.capacitor_names: tuple[str, ...] = net.capacitor_names
        self.customer_node_mask: np.ndarray = net.customer_node_mask
        self.source_held_buses: tuple[str, ...] = net.source_held_buses
        self.ops = pf.operators(net, dtype, self.device)
        # torch.compile fuses one iteration into a few kernels (the first call compiles: tens of
        # seconds on CPU; dynamic batch size, so sub-batches reuse it).
        self._kernels = pf.compiled_kernels() if compile else pf.EAGER
        self.params = rc.RegParams.from_regulators(net.regulators, self.device)
        self._woodbury = WoodburyCache(self.ops)
        self._build_injection_maps()
        self.inverters = inverter_model(net, inverter_control, self._c_pv)
        """The PV inverters' model (None: unity power factor)."""
        self.inverter_control: str = inverter_control
        self.reset()

    # --- construction -------------------------------------------------------------------------
    def _build_injection_maps(self) -> None:
        """y_slot = res_kw @ c_res + pv_kw @ c_pv + c_fixed[minute] ([re | im], (B, 2 ns))."""
        net = self.network
        c_res, c_pv, c_fixed = injection_maps(net, self.ops.layout, self.ops.base_x[:self.ops.nb].numpy())
        two = lambda a: torch.as_tensor(np.ascontiguousarray(  # noqa: E731  ([re | im] halves)
            np.concatenate([a.real, a.imag], axis=-1)), dtype=self.dtype, device=self.device)
        self._c_res, self._c_pv, self._c_fixed = two(c_res), two(c_pv), two(c_fixed)
        self._reg_index = torch.arange(len(net.regulators.names), device=self.device)
        self._load_w = torch.as_tensor(net.load_node_weights, dtype=self.dtype, device=self.device)

    # --- inputs ---------------------------------------------------------------------------------
    def _kw(self, values, n: int, what: str, default: float | None = None) -> torch.Tensor:
        if values is None:
            if default is None:
                raise ValueError(f"{what} is required")
            return torch.full((self.batch_size, n), default, dtype=self.dtype, device=self.device)
        if isinstance(values, np.ndarray) and not values.flags.writeable:
            values = np.array(values)          # torch refuses to wrap read-only memory
        arr = torch.as_tensor(values, dtype=self.dtype, device=self.device)
        if arr.shape == (n,):
            arr = arr.expand(self.batch_size, n)
        if arr.shape != (self.batch_size, n):
            raise ValueError(f"{what} must have shape ({self.batch_size}, {n}) or ({n},), got {tuple(arr.shape)}")
        if n and not (bool(torch.isfinite(arr).all()) and bool((arr >= 0).all())):
            raise ValueError(f"{what} must be finite and >= 0 kW")
        return arr

    def y_nom(self, residential_kw: torch.Tensor, pv_kw: torch.Tensor, minute: torch.Tensor) -> torch.Tensor:
        """(B, 2 ns) [re | im] ``direction * conj(S) / vbase**2`` of every load slot (differentiable
        in the kW inputs (B, n_res), (B, n_pv); `minute` (B,) int, minute of the day)."""
        out = self._c_fixed[minute % MINUTES_PER_DAY]
        if self._c_res.shape[0]:
            out = torch.addmm(out, residential_kw, self._c_res)
        if self._c_pv.shape[0]:
            out = torch.addmm(out, pv_kw, self._c_pv)
        return out

    # --- the control loop -------------------------------------------------------------------------
    def _taps_now(self, s: rc.RegState) -> torch.Tensor:
        return s.taps(self.params)

    def _v_ctrl(self, x: torch.Tensor, taps: torch.Tensor) -> torch.Tensor:
        y_reg = self.ops.yprim_by_tap[self._reg_index, taps - self.ops.tap_min]          # (B, R, 2, 2)
        vp = self.ops.vp(x)                                                            # (B, 2R)
        return rc.control_voltage(self.params, vp[:, 0::2], vp[:, 1::2], y_reg)

    def _solve_rows(self, rows: torch.Tensor | None, v: torch.Tensor, j: torch.Tensor, m: torch.Tensor,
                    y_nom: torch.Tensor, step: int | None) -> tuple[torch.Tensor, torch.Tensor]:
        """(v, j) with the feeders `rows` (None = all) solved (warm start from v); new tensors."""
        try:
            if rows is None:
                v, j, self._last_iterations = pf.solve(self.ops, y_nom, m, v, tol_pu=self.tol_pu,
                                                       max_iter=self.max_iterations, kernels=self._kernels,
                                                       chord=self._chord)
                return v, j
            v_new, j_new, _ = pf.solve(self.ops, y_nom[rows], m[rows], v[rows], tol_pu=self.tol_pu,
                                       max_iter=self.max_iterations, kernels=self._kernels, chord=self._chord)
        except pf.PowerFlowError as exc:
            raise TorchFeederError(str(exc), step) from exc
        return v.index_copy(0, rows, v_new), j.index_copy(0, rows, j_new)

    def _control_loop(self, minute: torch.Tensor, y_nom: torch.Tensor, s: rc.RegState, v, j, m, taps,
                      static: bool, max_iter: int, step: int | None, inv: InverterState | None = None):
        """OpenDSS's SolveSnap: solve / sample / act until no feeder ran an action. Returns new
        (v, j, m, taps); `s` (and `inv`, whose output replaces the PV of `y_nom`) are updated. A
        feeder whose actions moved no tap and no inverter is not solved again (its voltages are
        those OpenDSS's repeated solve converges to); it is sampled again. The inverters step at
        every iteration; in STATIC mode their zero-delay actions come first, so a feeder's
        regulators act only in an iteration where its inverters did not move."""
        now_s = minute.to(torch.float64) * 60.0
        rows: torch.Tensor | None = None
        active = torch.ones(self.batch_size, dtype=torch.bool, device=self.device)
        changed = torch.zeros_like(active)
        for it in range(max_iter):
            if rows is None or rows.numel():
                y_nom = y_nom if inv is None else inv.y_nom()
                v, j = self._solve_rows(rows, v, j, m, y_nom, step)
            rc.sample(s, self.params, self._v_ctrl(v, taps), now_s, active)
            if inv is not None:
                changed = inv.control_step(pf.node_voltages_real(self.ops, j, m), active, first=it == 0)
            ran = (rc.do_nearest_actions(s, self.params, active & ~changed) if static
                   else rc.do_actions(s, self.params, now_s, active))
            new_taps = s.taps(self.params)
            moved = (new_taps != taps).any(dim=1)
            if bool(moved.any()):
                idx = torch.nonzero(moved).flatten()
                m = m.index_copy(0, idx, self._woodbury(new_taps[idx]))
                taps = new_taps
            if not bool((ran | changed).any()):
                return v, j, m, taps
            active = ran | changed
            rows = torch.nonzero((ran & moved) | changed).flatten()
        raise TorchFeederError(f"max control iterations ({max_iter}) exceeded", step)

    def _inverter_state(self, res: torch.Tensor, pv: torch.Tensor, minute: torch.Tensor,
                        fresh: bool) -> InverterState | None:
        """The inverters at the start of a control loop (None without): `fresh` as a rebuilt
        circuit, else carried from the last step (a copy: the loop replaces its tensors)."""
        if self.inverters is None:
            return None
        y_rest = self.y_nom(res, torch.zeros_like(pv), minute)
        if fresh:
            return InverterState.fresh(self.inverters, pv, y_rest)
        return self._inv.next_step(pv, y_rest)

    # --- public API ---------------------------------------------------------------------------------
    @property
    def minute(self) -> int:
        """Minutes since midnight of the next step."""
        return self.step_count * STEP_MINUTES

    def reset(self, residential_kw=None, pv_kw=None, *, start_minute: int = 0) -> None:
        """Back to `start_minute`: taps to neutral, STATIC settling solve, then TIME mode
        (as ``Feeder.reset``); the next `step` solves `start_minute`. kW (B, n) or (n,)."""
        if not 0 <= int(start_minute) < STEPS_PER_DAY * STEP_MINUTES or int(start_minute) % STEP_MINUTES:
            raise ValueError(f"start_minute must be a multiple of {STEP_MINUTES} in [0, 1440), got {start_minute}")
        res = self._kw(residential_kw, self.network.n_res, "residential_kw", default=0.0)
        pv = self._kw(pv_kw, self.network.n_pv, "pv_kw", default=0.0)
        minute = torch.full((self.batch_size,), int(start_minute), dtype=torch.long, device=self.device)
        s = rc.RegState.neutral(self.batch_size, self.params)
        taps = s.taps(self.params)
        m = self._woodbury(taps)
        v = pf.no_load_state(self.ops, m)
        j = torch.zeros(self.batch_size, 2 * self.ops.nb, dtype=self.dtype, device=self.device)
        with torch.no_grad():
            y_nom = self.y_nom(res, pv, minute)
            inv = self._inverter_state(res, pv, minute, fresh=True)
            self._chord = pf.chord_matrix(self.ops, y_nom, v, m) if self.solver == "chord" else None
            self._chord_age = 0
            v, j, m, taps = self._control_loop(minute, y_nom, s, v, j, m, taps, static=True,
                                               max_iter=RESET_MAX_CONTROL_ITER if inv is None else self.max_control_iter,
                                               step=None, inv=inv)
        s.clear_queue()                                   # TIME mode from here on
        self._reg, self._v, self._j, self._m, self._taps = s, v, j, m, taps
        self._inv = inv
        self._y_nom = y_nom if inv is None else inv.y_nom()
        self.step_count = int(start_minute) // STEP_MINUTES
        self._offset: torch.Tensor | None = None      # (B,) minutes each row is ahead of `minute` (rows_from)
        self._pv_set = pv
        self._read = _Readings()

    def step(self, residential_kw, pv_kw) -> None:
        """Solve the next minute for all feeders: residential kW (B, n_res) and PV kW (B, n_pv)
        (or unbatched (n,), the same for every feeder). A failure raises `TorchFeederError`
        and leaves the feeders as they were."""
        res = self._kw(residential_kw, self.network.n_res, "residential_kw")
        pv = self._kw(pv_kw, self.network.n_pv, "pv_kw")
        minute = torch.full((self.batch_size,), self.step_count * STEP_MINUTES, dtype=torch.long,
                            device=self.device)
        if self._offset is not None:
            minute = minute + self._offset
        s = self._reg.clone()                        # the rest is replaced, never written in place
        chord_before = (self._chord, self._chord_age, self._last_iterations)
        with torch.no_grad():
            y_nom = self.y_nom(res, pv, minute)
            inv = self._inverter_state(res, pv, minute, fresh=False)
            if self.solver == "chord" and (self._chord is None or self._chord_age >= CHORD_REFRESH_STEPS
                                           or self._last_iterations > CHORD_REFRESH_ITERATIONS):
                self._chord, self._chord_age = pf.chord_matrix(self.ops, y_nom, self._v, self._m), 0
            try:
                v, j, m, taps = self._control_loop(minute, y_nom, s, self._v, self._j, self._m, self._taps,
                                                   static=False, max_iter=self.max_control_iter, step=self.step_count,
                                                   inv=inv)
            except TorchFeederError:
                self._chord, self._chord_age, self._last_iterations = chord_before
                raise
        self._chord_age += 1
        self._reg, self._v, self._j, self._m, self._taps = s, v, j, m, taps
        self._inv, self._y_nom = inv, (y_nom if inv is None else inv.y_nom())
        self.step_count += 1
        self._pv_set = pv
        self._read = _Readings()

    def resized(self, batch_size: int) -> BatchedFeeder:
        """A new BatchedFeeder of `batch_size` feeders with this one's network and settings (reset)."""
        return BatchedFeeder(batch_size=batch_size, dtype=self.dtype, device=self.device, tol_pu=self.tol_pu,
                             max_iterations=self.max_iterations, max_control_iter=self.max_control_iter,
                             network=self.network, compile=self.compiled, solver=self.solver,
                             inverter_control=self.inverter_control)

    def rows_from(self, rows: slice, src: BatchedFeeder) -> None:
        """Feeders `rows` take the whole state of `src` (a BatchedFeeder of as many feeders, this
        one's network and settings: e.g. just reset), its minute included: each row then steps at
        its own minute of the day. Unity power factor only (ValueError under an inverter control).
        The chord preconditioner is rebuilt at the next step."""
        b = len(range(*rows.indices(self.batch_size)))
        if src.batch_size != b or src.network is not self.network or src.dtype != self.dtype:
            raise ValueError(f"rows {rows} need a BatchedFeeder of {b} feeders on this network and dtype, "
                             f"got {src.batch_size} feeders")
        if self.inverters is not None:
            raise ValueError("rows_from needs inverter_control 'none' (the inverters' state is not copied)")

        def put(mine: torch.Tensor, theirs: torch.Tensor) -> torch.Tensor:
            out = mine.clone()
            out[rows] = theirs
            return out

        self._reg = rc.RegState(**{f.name: put(getattr(self._reg, f.name), getattr(src._reg, f.name))
                                   for f in dataclasses.fields(rc.RegState)})
        self._v, self._j, self._m, self._taps = (put(a, b) for a, b in ((self._v, src._v), (self._j, src._j),
                                                                        (self._m, src._m), (self._taps, src._taps)))
        self._y_nom, self._pv_set = put(self._y_nom, src._y_nom), put(self._pv_set, src._pv_set)
        offset = torch.zeros(self.batch_size, dtype=torch.long, device=self.device) if self._offset is None \
            else self._offset.clone()
        offset[rows] = (src.step_count - self.step_count) * STEP_MINUTES + \
            (0 if src._offset is None else src._offset)
        self._offset = offset
        self._chord = None
        self._read = _Readings()

    def voltages_pu(self) -> torch.Tensor:
        """(B, n_nodes) line-to-neutral voltage magnitude of every node (p.u.), `node_names` order."""
        if self._read.v_pu is None:
            with torch.no_grad():
                self._read.v_pu = pf.magnitude_pu(pf.node_voltages_real(self.ops, self._j, self._m))
        return self._read.v_pu

    def load_voltages_pu(self) -> torch.Tensor:
        """(B, n_res) voltage at each residential load: mean p.u. magnitude over its nodes."""
        return self.voltages_pu() @ self._load_w.T

    def pv_output_kw(self) -> torch.Tensor:
        """(B, n_pv) kW each PV system delivered at the last step (under an inverter control
        after volt-watt and the kVA limit; else the kW set)."""
        if self._inv is None:
            return self._pv_set.clone()
        return self._inv.delivered_kw()

    def pv_kvar(self) -> torch.Tensor:
        """(B, n_pv) kvar each PV inverter injected at the last step (absorbed: negative; zeros
        at unity power factor): the inverter's setpoint, which is what it delivers while its
        phases are above the PVSystem's vminpu (below, OpenDSS's model is a constant impedance)."""
        if self._inv is None:
            return torch.zeros_like(self._pv_set)
        return self._inv.q_kvar.clone()

    def tap_positions(self) -> torch.Tensor:
        """(B, R) regulator tap positions (int64), `regulator_names` order."""
        return self._taps.clone()

    def capacitor_states(self) -> torch.Tensor:
        """(B, n_caps) 1 = bank in service: the banks are fixed (no CapControl is modelled)."""
        return torch.ones(self.batch_size, len(self.capacitor_names), dtype=torch.long, device=self.device)

    def substation_power(self) -> torch.Tensor:
        """(B, 2) kW, kvar delivered by the source into the feeder at the last step."""
        if self._read.power is None:
            with torch.no_grad():
                net = self.network
                src = torch.as_tensor(net.source_nodes, device=self.device)
                base = torch.as_tensor(net.node_vbase_v[net.source_nodes], dtype=torch.float64, device=self.device)
                vs = pf.node_voltages(self.ops, self._j, self._m)[:, src].to(torch.complex128) * base   # V
                i_out = (torch.as_tensor(net.i_src[net.source_nodes], dtype=torch.complex128, device=self.device)
                         - vs @ torch.as_tensor(net.y_source.T, dtype=torch.complex128, device=self.device))
                s = (vs * i_out.conj()).sum(dim=1) / 1000.0
                self._read.power = torch.stack([s.real, s.imag], dim=1).to(self.dtype)
        return self._read.power

    def losses_kw(self) -> torch.Tensor:
        """(B,) active losses of the network at the last step: source power minus the power
        the loads draw plus what the PV delivers (kW; the source's own impedance excluded)."""
        if self._read.losses_kw is None:
            with torch.no_grad():
                vb = self.ops.vb(self._v)                                   # p.u. [re | im]
                i = pair_currents(self.ops.branches, self._y_nom, vb, self.ops.nb)   # A
                base = self.ops.base_x[:self.ops.nb].to(self.dtype).repeat(2)
                absorbed = (vb * base * i).sum(dim=1) / 1000.0        # Re(v conj(i)) = vr ir + vi ii
                self._read.losses_kw = self.substation_power()[:, 0] - absorbed
        return self._read.losses_kw

    def set_taps(self, taps) -> None:
        """Put every regulator at `taps` (B, R) or (R,) (as OpenDSS's TapNumber setter; the
        control state is cleared). The next `step` solves with these taps before sampling."""
        t = torch.as_tensor(taps, dtype=torch.long, device=self.device)
        t = t.expand(self.batch_size, -1) if t.dim() == 1 else t
        if t.shape != self._taps.shape:
            raise ValueError(f"taps must have shape {tuple(self._taps.shape)}, got {tuple(t.shape)}")
        s = rc.RegState.neutral(self.batch_size, self.params)
        s.set_taps(t, self.params)
        self._reg, self._taps = s, s.taps(self.params)
        self._m = self._woodbury(self._taps)

    # --- differentiable, control-free ---------------------------------------------------------------
    def solve_voltages(self, residential_kw: torch.Tensor, pv_kw: torch.Tensor, minute, taps,
                       *, v0: torch.Tensor | None = None) -> torch.Tensor:
        """(N, n_nodes) complex node voltages (p.u.) of N independent power flows: kW (N, n_res),
        (N, n_pv), `minute` int or (N,), `taps` (N, R) or (R,). Differentiable in the kW inputs
        (autograd through the unrolled iteration). N need not equal `batch_size`. Under an
        inverter control the PV sits on its curves: solved to the fixed point from 0 kvar."""
        res, pv = _tensor(residential_kw, self.dtype, self.device), _tensor(pv_kw, self.dtype, self.device)
        n = res.shape[0]
        minute = torch.as_tensor(minute, dtype=torch.long, device=self.device).expand(n)
        t = torch.as_tensor(taps, dtype=torch.long, device=self.device)
        t = t.expand(n, -1) if t.dim() == 1 else t
        m = pf.woodbury(self.ops, t)
        y_nom = self.y_nom(res, pv, minute)
        if v0 is None:
            v0 = pf.no_load_state(self.ops, m)
        chord = pf.chord_matrix(self.ops, y_nom.detach(), v0.detach(), m) if self.solver == "chord" else None
        inv = None if self.inverters is None else InverterState.fresh(
            self.inverters, pv, self.y_nom(res, torch.zeros_like(pv), minute))
        x = v0
        for _ in range(1 if inv is None else self.max_control_iter):
            x, c, _ = pf.solve(self.ops, y_nom if inv is None else inv.y_nom(), m, x, tol_pu=self.tol_pu,
                               max_iter=self.max_iterations, chord=chord)
            if inv is None or not bool(inv.settle_step(pf.node_voltages_real(self.ops, c, m)).any()):
                return pf.node_voltages(self.ops, c, m)
        raise TorchFeederError(f"the inverters did not settle in {self.max_control_iter} iterations")


class FeederRows:
    """Feeders `rows` of a shared BatchedFeeder, read and reset as a BatchedFeeder of their own
    (``BatchedCoSimulation``'s feeder): `reset` resets `own` (a BatchedFeeder of as many feeders
    with the shared one's network and settings, stepped never) and copies it into the rows
    (``BatchedFeeder.rows_from``); the readings are the rows' of the shared feeder. The shared
    feeder steps all its rows at once (``envs.batched.core.step_together``), never a view alone."""

    def __init__(self, shared: BatchedFeeder, rows: slice, own: BatchedFeeder):
        self.shared, self.rows, self.own = shared, rows, own
        shared.rows_from(rows, own)
        self.batch_size, self.dtype, self.device = own.batch_size, own.dtype, own.device
        self.network, self.tables, self.name = own.network, own.tables, own.name
        self.inverters, self.inverter_control = None, own.inverter_control
        self.node_names, self.regulator_names, self.capacitor_names = own.node_names, own.regulator_names, \
            own.capacitor_names

    def reset(self, residential_kw=None, pv_kw=None, *, start_minute: int = 0) -> None:
        """``BatchedFeeder.reset`` of these rows (the others keep their state)."""
        self.own.reset(residential_kw, pv_kw, start_minute=start_minute)
        self.shared.rows_from(self.rows, self.own)

    def step(self, residential_kw, pv_kw) -> None:
        raise RuntimeError("feeder rows step with the whole shared feeder (envs.batched.core.step_together)")

    def voltages_pu(self) -> torch.Tensor:
        return self.shared.voltages_pu()[self.rows]

    def load_voltages_pu(self) -> torch.Tensor:
        return self.voltages_pu() @ self.shared._load_w.T

    def tap_positions(self) -> torch.Tensor:
        return self.shared._taps[self.rows].clone()

    def capacitor_states(self) -> torch.Tensor:
        return self.own.capacitor_states()
