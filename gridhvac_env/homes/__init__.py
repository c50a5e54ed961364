"""Home thermal physics (two-node ETP + single-speed AC) and the home population.

Owns:

* :class:`HomeParams` — per-home physical parameters as arrays (n_homes,), SI units;
* the 18 manufactured-home archetypes (``data/manufactured_home_archetypes.csv``, sources in
  its header and docs/homes.md) and :func:`make_population` for the ``paper`` and
  ``individual`` layouts;
* :class:`EtpHomes` — the ETP homes as the co-simulation's
  :class:`~gridhvac_env.types.HomeModel` (through :class:`ThermalDay`, the day's precomputed
  step), with the optional :class:`~gridhvac_env.types.AffineHomes` capability;
* :class:`HomeThermalModel` — the GridLAB-D ``house_e`` equivalent-thermal-parameter model,
  two nodes (indoor air, building mass)::

      C_a dT_a/dt = UA (T_out - T_a) + H_m (T_m - T_a) + Q_a
      C_m dT_m/dt = H_m (T_a - T_m) + Q_m
      Q_a = (1 - f_is) Q_int + (1 - f_ss) Q_sol + Q_hvac,   Q_m = f_is Q_int + f_ss Q_sol

  discretized exactly for a zero-order-hold step (closed-form 2x2 matrix exponential),
  precomputed per home; one call advances every home.
* the AC: GridLAB-D ``house_e`` default performance curves (outdoor dry-bulb T in °F),
  capacity = rated x (1.48924533 - 0.00514995 T), COP = rated / (-0.01363961 + 0.01066989 T),
  both 1 at 95 °F; sensible heat removed = capacity x sensible fraction; electrical power =
  capacity / COP + blower; blower heat goes to the air.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np
import pandas as pd

from gridhvac_env.constants import LAYOUTS, STEP_MINUTES
from gridhvac_env.paths import package_data_dir
from gridhvac_env.seeding import Stream, stream_rng
from gridhvac_env.types import DayData, HomeState

ARCHETYPES_FILE = "manufactured_home_archetypes.csv"
N_ARCHETYPES = 18

# GridLAB-D house_e structure constants (residential/house_e.cpp defaults), in SI.
AIR_VOLUMETRIC_HEAT_J_M3K = 1.0 * 1006.0
"""rho c_p of air at Golden's altitude (1829 m, rho ~ 1.0 kg/m³), J/(m³ K)."""
AIR_CAPACITANCE_MULTIPLIER = 3.0
"""GridLAB-D: air thermal mass = 3 x the air's heat capacity (furnishings in contact)."""
INTERIOR_SURFACE_H_W_M2K = 1.46 * 5.678263
"""GridLAB-D interior surface heat-transfer coefficient 1.46 Btu/(h ft² °F), W/(m² K)."""
INTERIOR_EXTERIOR_WALL_RATIO = 1.5
"""GridLAB-D: interior wall area / exterior wall area."""
MASS_INTERNAL_GAIN_FRACTION = 0.5
MASS_SOLAR_GAIN_FRACTION = 0.5
"""GridLAB-D defaults: share of internal / solar gains that lands on the mass node."""
WINDOW_EXTERIOR_TRANSMISSION = 0.6
"""GridLAB-D window exterior transmission coefficient (shading, frames, screens)."""
VERTICAL_TO_HORIZONTAL_IRRADIANCE = 0.4
"""Mean irradiance on the four vertical facades per unit GHI (summer, 40° N): our simplification
of house_e's per-orientation incident solar."""
CAPACITY_CURVE = (1.48924533, -0.00514995)
EIR_CURVE = (-0.01363961, 0.01066989)
"""GridLAB-D house_e cooling capacity and EIR multipliers, linear in outdoor °F."""


@dataclass(frozen=True)
class HomeParams:
    """Physical parameters of n homes; every field is an array (n,)."""

    floor_area_m2: np.ndarray
    ua_w_k: np.ndarray                 # envelope + infiltration conductance
    air_capacitance_j_k: np.ndarray
    mass_capacitance_j_k: np.ndarray
    air_mass_conductance_w_k: np.ndarray
    solar_aperture_m2: np.ndarray      # solar gain W = aperture x GHI (W/m²)
    ac_capacity_w: np.ndarray          # rated total cooling capacity at 95 °F (thermal W)
    ac_cop: np.ndarray                 # rated COP at 95 °F
    ac_sensible_fraction: np.ndarray
    fan_w: np.ndarray                  # blower power (electrical W, all to the air)

    def __post_init__(self) -> None:
        n = len(self.floor_area_m2)
        for f in fields(self):
            arr = np.asarray(getattr(self, f.name), dtype=np.float64)
            if arr.shape != (n,):
                raise ValueError(f"HomeParams.{f.name}: shape {arr.shape}, expected ({n},)")
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ValueError(f"HomeParams.{f.name}: values must be finite and >= 0")
            object.__setattr__(self, f.name, arr)
        for name in ("ua_w_k", "air_capacitance_j_k", "mass_capacitance_j_k",
                     "air_mass_conductance_w_k", "ac_cop"):
            if np.any(getattr(self, name) <= 0):
                raise ValueError(f"HomeParams.{name}: values must be > 0")

    @property
    def n(self) -> int:
        """Number of homes."""
        return len(self.floor_area_m2)

    def take(self, index: np.ndarray) -> HomeParams:
        """The homes at `index`, in that order."""
        return HomeParams(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def scaled(self, factors: dict[str, np.ndarray]) -> HomeParams:
        """Copy with some fields multiplied elementwise by `factors[name]`."""
        return HomeParams(**{f.name: getattr(self, f.name) * factors.get(f.name, 1.0) for f in fields(self)})

    @property
    def ac_rated_kw(self) -> np.ndarray:
        """Electrical AC power at 95 °F outdoor, blower included (kW), (n,)."""
        return (self.ac_capacity_w / self.ac_cop + self.fan_w) / 1000.0


ARCHETYPE_NUMERIC_COLUMNS: tuple[str, ...] = (
    "floor_area_m2", "wall_height_m", "envelope_area_m2", "u_o_w_m2k", "ach_natural",
    "window_area_m2", "shgc", "mass_kj_per_k_m2", "ac_capacity_kw", "ac_cop", "fan_kw",
    "ac_sensible_fraction",
)
"""Numeric columns of the archetype table (finite, >= 0); ``archetype``, ``name`` and
``width`` (single / double) are required too."""


@lru_cache(maxsize=1)
def load_archetypes() -> pd.DataFrame:
    """The 18-row archetype table (units in column names); ValueError naming the file if a
    column is missing, a value is not a finite number >= 0, or the rows are not 0..17."""
    path = package_data_dir() / ARCHETYPES_FILE
    try:
        table = pd.read_csv(path, comment="#")
    except (UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise ValueError(f"{path}: not a readable CSV ({exc})") from None
    required = ("archetype", "name", "width", *ARCHETYPE_NUMERIC_COLUMNS)
    missing = [c for c in required if c not in table.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}")
    index = pd.to_numeric(table["archetype"], errors="coerce")
    if len(table) != N_ARCHETYPES or list(index) != list(range(N_ARCHETYPES)):
        raise ValueError(f"{path}: expected archetypes 0..{N_ARCHETYPES - 1}, one per row")
    for col in ARCHETYPE_NUMERIC_COLUMNS:
        values = pd.to_numeric(table[col], errors="coerce").to_numpy(float)
        bad = np.flatnonzero(~np.isfinite(values) | (values < 0))
        if bad.size:
            raise ValueError(f"{path}: column {col!r} must hold finite numbers >= 0; archetype(s) "
                             f"{bad.tolist()} hold {table[col].iloc[bad].tolist()}")
        table[col] = values
    widths = sorted(set(table["width"]) - {"single", "double"})
    if widths:
        raise ValueError(f"{path}: column 'width' must be 'single' or 'double', got {widths}")
    return table


def is_double_wide(archetype: np.ndarray) -> np.ndarray:
    """(n,) bool: the archetype is a double-wide home (the one definition, from the table)."""
    return load_archetypes()["width"].to_numpy()[np.asarray(archetype, dtype=int)] == "double"


def archetype_params(archetype: np.ndarray) -> HomeParams:
    """Nominal HomeParams for each archetype index in `archetype` (n,) (0..17)."""
    idx = np.asarray(archetype, dtype=int)
    if idx.size and (idx.min() < 0 or idx.max() >= N_ARCHETYPES):
        raise ValueError(f"archetype indices must be in 0..{N_ARCHETYPES - 1}")
    t = load_archetypes().iloc[idx]
    area = t["floor_area_m2"].to_numpy(float)
    height = t["wall_height_m"].to_numpy(float)
    volume = area * height
    ext_wall = t["envelope_area_m2"].to_numpy(float) - 2.0 * area
    infiltration = AIR_VOLUMETRIC_HEAT_J_M3K * t["ach_natural"].to_numpy(float) * volume / 3600.0
    return HomeParams(
        floor_area_m2=area,
        ua_w_k=t["u_o_w_m2k"].to_numpy(float) * t["envelope_area_m2"].to_numpy(float) + infiltration,
        air_capacitance_j_k=AIR_CAPACITANCE_MULTIPLIER * AIR_VOLUMETRIC_HEAT_J_M3K * volume,
        mass_capacitance_j_k=1000.0 * t["mass_kj_per_k_m2"].to_numpy(float) * area,
        # house_e: h x (net exterior wall + interior walls + ceiling), one story
        air_mass_conductance_w_k=INTERIOR_SURFACE_H_W_M2K * (
            ext_wall - t["window_area_m2"].to_numpy(float) + INTERIOR_EXTERIOR_WALL_RATIO * ext_wall + area),
        solar_aperture_m2=(t["window_area_m2"].to_numpy(float) * t["shgc"].to_numpy(float)
                           * WINDOW_EXTERIOR_TRANSMISSION * VERTICAL_TO_HORIZONTAL_IRRADIANCE),
        ac_capacity_w=1000.0 * t["ac_capacity_kw"].to_numpy(float),
        ac_cop=t["ac_cop"].to_numpy(float),
        ac_sensible_fraction=t["ac_sensible_fraction"].to_numpy(float),
        fan_w=1000.0 * t["fan_kw"].to_numpy(float),
    )


def _f(t_c: np.ndarray | float) -> np.ndarray:
    return np.asarray(t_c, dtype=np.float64) * 1.8 + 32.0


def capacity_multiplier(t_out_c: np.ndarray | float) -> np.ndarray:
    """Cooling capacity / rated capacity at outdoor `t_out_c` (GridLAB-D curve; 1 at 35 °C)."""
    return CAPACITY_CURVE[0] + CAPACITY_CURVE[1] * _f(t_out_c)


def eir_multiplier(t_out_c: np.ndarray | float) -> np.ndarray:
    """Energy input ratio / rated EIR at outdoor `t_out_c` (GridLAB-D curve; 1 at 35 °C)."""
    return EIR_CURVE[0] + EIR_CURVE[1] * _f(t_out_c)


def _expm_2x2(m: np.ndarray, dt: float) -> np.ndarray:
    """exp(M dt) for a batch (n,2,2) of matrices with real distinct eigenvalues (closed form)."""
    tr = m[:, 0, 0] + m[:, 1, 1]
    det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
    disc = np.sqrt(tr * tr / 4.0 - det)
    l1, l2 = tr / 2.0 + disc, tr / 2.0 - disc
    e1, e2 = np.exp(l1 * dt), np.exp(l2 * dt)
    c0 = (l1 * e2 - l2 * e1) / (l1 - l2)
    c1 = (e1 - e2) / (l1 - l2)
    return c0[:, None, None] * np.eye(2) + c1[:, None, None] * m


class HomeThermalModel:
    """Exact zero-order-hold discretization of the two-node ETP model for n homes.

    Over one step the inputs (outdoor temperature, irradiance, gains, AC state) are held
    constant, so ``x' = A x + B u`` with ``A = exp(M dt)`` and ``B = M^-1 (A - I) B_c`` is the
    exact solution of the ODE. ``A`` and ``B`` are computed once here.
    """

    def __init__(self, params: HomeParams, step_minutes: float = 1):
        if not step_minutes > 0:
            raise ValueError(f"step_minutes must be > 0, got {step_minutes}")
        self.params = params
        self.step_minutes = step_minutes
        p = params
        dt = 60.0 * step_minutes
        ca, cm, ua, hm = p.air_capacitance_j_k, p.mass_capacitance_j_k, p.ua_w_k, p.air_mass_conductance_w_k
        m = np.empty((p.n, 2, 2))
        m[:, 0, 0] = -(ua + hm) / ca
        m[:, 0, 1] = hm / ca
        m[:, 1, 0] = hm / cm
        m[:, 1, 1] = -hm / cm
        self.continuous_matrix = m                       # (n,2,2) 1/s
        a = _expm_2x2(m, dt)
        self.a = a                                       # (n,2,2)
        det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
        minv = np.stack([np.stack([m[:, 1, 1], -m[:, 0, 1]], -1),
                         np.stack([-m[:, 1, 0], m[:, 0, 0]], -1)], 1) / det[:, None, None]
        g = np.einsum("nij,njk->nik", minv, a - np.eye(2))   # M^-1 (A - I), (n,2,2) s
        # Continuous input matrix for u = (T_out, Q_air, Q_mass): columns (UA/Ca, 0), (1/Ca, 0), (0, 1/Cm)
        self.b_out = g[:, :, 0] * (ua / ca)[:, None]      # (n,2) per °C outdoor
        self.b_air = g[:, :, 0] / ca[:, None]             # (n,2) per W into the air node
        self.b_mass = g[:, :, 1] / cm[:, None]            # (n,2) per W into the mass node
        # contiguous copies for the per-step path
        self._a00, self._a01 = a[:, 0, 0].copy(), a[:, 0, 1].copy()
        self._a10, self._a11 = a[:, 1, 0].copy(), a[:, 1, 1].copy()
        self._bo0, self._bo1 = self.b_out[:, 0].copy(), self.b_out[:, 1].copy()
        self._ba0, self._ba1 = self.b_air[:, 0].copy(), self.b_air[:, 1].copy()
        self._bm0, self._bm1 = self.b_mass[:, 0].copy(), self.b_mass[:, 1].copy()
        self._cap_sens_w = p.ac_capacity_w * p.ac_sensible_fraction
        self._elec_rated_w = p.ac_capacity_w / p.ac_cop
        self._solar = p.solar_aperture_m2

    @property
    def n(self) -> int:
        """Number of homes."""
        return self.params.n

    # -- AC ---------------------------------------------------------------------------
    def cooling_capacity_w(self, t_out_c: np.ndarray | float) -> np.ndarray:
        """Total cooling capacity (thermal W) at outdoor `t_out_c`, (n,)."""
        return self.params.ac_capacity_w * capacity_multiplier(t_out_c)

    def sensible_cooling_w(self, ac_on: np.ndarray, t_out_c: np.ndarray | float) -> np.ndarray:
        """Sensible heat removed from the air by the coil (W >= 0), (n,)."""
        return np.asarray(ac_on, dtype=np.float64) * self._cap_sens_w * capacity_multiplier(t_out_c)

    def hvac_power_kw(self, ac_on: np.ndarray, t_out_c: np.ndarray | float) -> np.ndarray:
        """Electrical AC power (compressor + blower, kW), (n,)."""
        cap = capacity_multiplier(t_out_c)
        w = self._elec_rated_w * cap * eir_multiplier(t_out_c) + self.params.fan_w
        return np.asarray(ac_on, dtype=np.float64) * w / 1000.0

    # -- dynamics ---------------------------------------------------------------------
    def _offsets(self, on: np.ndarray, t_out_c, ghi_w_m2, internal_w) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cap = CAPACITY_CURVE[0] + CAPACITY_CURVE[1] * (np.asarray(t_out_c, dtype=np.float64) * 1.8 + 32.0)
        q_hvac = on * (self.params.fan_w - self._cap_sens_w * cap)
        q_sol = self._solar * ghi_w_m2
        q_air = (1.0 - MASS_INTERNAL_GAIN_FRACTION) * internal_w + (1.0 - MASS_SOLAR_GAIN_FRACTION) * q_sol + q_hvac
        q_mass = MASS_INTERNAL_GAIN_FRACTION * internal_w + MASS_SOLAR_GAIN_FRACTION * q_sol
        c0 = self._bo0 * t_out_c + self._ba0 * q_air + self._bm0 * q_mass
        c1 = self._bo1 * t_out_c + self._ba1 * q_air + self._bm1 * q_mass
        return c0, c1, cap

    def step(
        self,
        t_air_c: np.ndarray,
        t_mass_c: np.ndarray,
        ac_on: np.ndarray,
        t_out_c: np.ndarray | float,
        ghi_w_m2: np.ndarray | float,
        internal_w: np.ndarray | float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance every home one step.

        Args: air and mass temperatures (°C, (n,)), AC on/off (n,) bool/0-1, outdoor
        temperature (°C), global horizontal irradiance (W/m²), internal sensible gains (W);
        scalars broadcast. Returns (t_air_c, t_mass_c, hvac_kw), each (n,); hvac_kw is the
        electrical AC power during the step.
        """
        on = np.asarray(ac_on, dtype=np.float64)
        c0, c1, cap = self._offsets(on, t_out_c, ghi_w_m2, internal_w)
        new_air = self._a00 * t_air_c + self._a01 * t_mass_c + c0
        new_mass = self._a10 * t_air_c + self._a11 * t_mass_c + c1
        eir = EIR_CURVE[0] + EIR_CURVE[1] * (np.asarray(t_out_c, dtype=np.float64) * 1.8 + 32.0)
        hvac_kw = on * (self._elec_rated_w * cap * eir + self.params.fan_w) * 1e-3
        return new_air, new_mass, hvac_kw

    def affine_step(
        self,
        ac_on: np.ndarray,
        t_out_c: np.ndarray | float,
        ghi_w_m2: np.ndarray | float,
        internal_w: np.ndarray | float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The step as an affine map of the state x = (t_air_c, t_mass_c): x' = A x + c.

        Returns A (n,2,2) and c (n,2) for the given inputs, the same numbers :meth:`step` uses.
        """
        on = np.broadcast_to(np.asarray(ac_on, dtype=np.float64), (self.n,))
        c0, c1, _ = self._offsets(on, t_out_c, ghi_w_m2, internal_w)
        c = np.stack(np.broadcast_arrays(c0, c1, subok=False), axis=-1).reshape(self.n, 2)
        return self.a.copy(), c

    def steady_state_c(self, t_out_c: float, ghi_w_m2: float, internal_w: np.ndarray | float,
                       ac_on: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Equilibrium (t_air_c, t_mass_c) under constant inputs (°C), (n,) each."""
        on = np.broadcast_to(np.asarray(ac_on, dtype=np.float64), (self.n,))
        c0, c1, _ = self._offsets(on, t_out_c, ghi_w_m2, internal_w)
        c = np.stack(np.broadcast_arrays(c0, c1), -1).reshape(self.n, 2)
        x = np.linalg.solve(np.eye(2) - self.a, c[..., None])[..., 0]
        return x[:, 0], x[:, 1]


# --- population ---------------------------------------------------------------------------

SETPOINT_MEAN_C = 24.0
SETPOINT_SD_C = 1.0
SETPOINT_RANGE_C = (21.5, 27.0)
DEADBAND_RANGE_C = (1.0, 2.0)
"""Randomized cooling setpoints (normal, clipped) and full deadband widths (uniform), after the
spread of thermostat setpoints observed by Cetin & Novoselac (2019) that the paper cites."""
PARAM_SPREAD_SD = {
    "ua_w_k": 0.10, "air_capacitance_j_k": 0.10, "mass_capacitance_j_k": 0.15,
    "air_mass_conductance_w_k": 0.10, "solar_aperture_m2": 0.15,
    "ac_capacity_w": 0.05, "ac_cop": 0.05, "fan_w": 0.10,
}
"""Log-normal s.d. of each parameter around its archetype in the `individual` layout."""


@dataclass(frozen=True)
class HomePopulation:
    """The simulated homes of a feeder, in agent order."""

    names: tuple[str, ...]         # (n,) agent ids "s890_07"
    load_index: np.ndarray         # (n,) int into FeederTables.load_names
    weight: np.ndarray             # (n,) homes represented
    archetype: np.ndarray          # (n,) int 0..17
    params: HomeParams             # arrays (n,)
    setpoint_c: np.ndarray         # (n,) cooling setpoint
    deadband_c: np.ndarray         # (n,) full deadband width

    @property
    def n(self) -> int:
        """Number of simulated homes."""
        return len(self.names)

    @property
    def comfort_low_c(self) -> np.ndarray:
        """Lower comfort bound = setpoint - deadband / 2 (°C), (n,)."""
        return self.setpoint_c - self.deadband_c / 2.0

    @property
    def comfort_high_c(self) -> np.ndarray:
        """Upper comfort bound = setpoint + deadband / 2 (°C), (n,)."""
        return self.setpoint_c + self.deadband_c / 2.0


def make_population(
    layout: str,
    load_names: tuple[str, ...] | list[str],
    n_models: np.ndarray,
    scaling: np.ndarray,
    seed: int = 0,
) -> HomePopulation:
    """Homes for the feeder's residential loads.

    ``paper``: ``n_models[i]`` building-model instances on load i, each the nominal
    archetype, weight ``scaling[i]`` (Table IV). ``individual``: every represented home on its
    own (``n_models[i] * scaling[i]`` on load i), the same archetype mix, parameters sampled
    log-normally around the archetype (``PARAM_SPREAD_SD``), weight 1. Archetypes per load are
    drawn without replacement (seeded); setpoints and deadbands are randomized per home.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; known layouts: {', '.join(LAYOUTS)}")
    n_models = np.asarray(n_models, dtype=int)
    scaling = np.asarray(scaling, dtype=int)
    if not (len(load_names) == len(n_models) == len(scaling)):
        raise ValueError("load_names, n_models and scaling must have the same length")
    if np.any(n_models < 1) or np.any(n_models > N_ARCHETYPES) or np.any(scaling < 1):
        raise ValueError(f"n_models must be in 1..{N_ARCHETYPES} and scaling >= 1")
    root = np.random.SeedSequence(seed)
    arch_rng, param_rng, sp_rng = (np.random.default_rng(s) for s in root.spawn(3))
    model_arch = [arch_rng.choice(N_ARCHETYPES, size=k, replace=False) for k in n_models]
    names, load_index, archetype, weight = [], [], [], []
    for i, (load, arch) in enumerate(zip(load_names, model_arch)):
        per_model = 1 if layout == "paper" else int(scaling[i])
        homes = np.repeat(arch, per_model)
        names += [f"{load.lower()}_{j:02d}" for j in range(len(homes))]
        load_index += [i] * len(homes)
        archetype += list(homes)
        weight += [float(scaling[i]) if layout == "paper" else 1.0] * len(homes)
    archetype_arr = np.asarray(archetype, dtype=int)
    params = archetype_params(archetype_arr)
    if layout == "individual":
        params = params.scaled({k: np.exp(sd * param_rng.standard_normal(params.n))
                                for k, sd in PARAM_SPREAD_SD.items()})
    n = params.n
    setpoint = np.clip(SETPOINT_MEAN_C + SETPOINT_SD_C * sp_rng.standard_normal(n), *SETPOINT_RANGE_C)
    deadband = sp_rng.uniform(*DEADBAND_RANGE_C, size=n)
    return HomePopulation(
        names=tuple(names),
        load_index=np.asarray(load_index, dtype=int),
        weight=np.asarray(weight),
        archetype=archetype_arr,
        params=params,
        setpoint_c=setpoint,
        deadband_c=deadband,
    )


def initial_state(population: HomePopulation, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start of day: (t_air_c, t_mass_c, ac_on) with air uniform in the comfort band, mass
    equal to air and the AC off (seeded)."""
    rng = stream_rng(seed, Stream.INITIAL_STATE)
    t_air = rng.uniform(population.comfort_low_c, population.comfort_high_c)
    return t_air, t_air.copy(), np.zeros(population.n, dtype=bool)


# --- the ETP homes as the co-simulation's HomeModel ------------------------------------------

@dataclass(frozen=True)
class ThermalDay:
    """The thermal step of every home for every minute of a day, precomputed from
    :meth:`HomeThermalModel.step` (affine in the state, ``x' = A x + c(u)``): per minute and
    home the offsets ``c`` for AC off and on and the HVAC power when on. Selecting with the
    applied AC state reproduces ``HomeThermalModel.step`` bit for bit (tested).

    ``sel_off`` / ``sel_on`` stack, per minute, the rows the step selects with the applied
    AC state in one ``np.where``: air offset, mass offset, the home's weighted load
    ``(hvac + base load) * weight`` (kW sent to the feeder) and its HVAC kW. The load row is
    the same arithmetic as computing it after the selection (``hvac * on`` is exactly
    ``hvac`` or ``0.0``), so the feeder sees the same kW bit for bit."""

    c_off: np.ndarray         # (T + H, 2, n) °C, rows (air, mass), AC off
    c_on: np.ndarray          # (T + H, 2, n) °C, AC on
    hvac_on_kw: np.ndarray    # (T + H, n) kW electrical while on
    sel_off: np.ndarray       # (T + H, 4, n) rows (air offset, mass offset, weighted kW, hvac kW)
    sel_on: np.ndarray        # (T + H, 4, n) the same with the AC on

    @classmethod
    def build(cls, thermal: HomeThermalModel, data: DayData,
              weight: np.ndarray | None = None) -> ThermalDay:
        n = thermal.n
        zero = np.zeros(n)
        w = np.ones(n) if weight is None else np.asarray(weight, dtype=np.float64)
        t_out, ghi = data.t_out_c[:, None], data.ghi_w_m2[:, None]
        air_off, mass_off, hvac_off = thermal.step(zero, zero, np.zeros(n), t_out, ghi,
                                                   data.internal_w)
        air_on, mass_on, hvac_on = thermal.step(zero, zero, np.ones(n), t_out, ghi, data.internal_w)
        hvac_off = hvac_on * np.zeros(n, dtype=bool)             # as the step: hvac_on * applied
        sel_off = np.stack([air_off, mass_off, (hvac_off + data.baseload_kw) * w, hvac_off], axis=1)
        sel_on = np.stack([air_on, mass_on, (hvac_on + data.baseload_kw) * w, hvac_on], axis=1)
        # What the step sends to the feeder unchecked (Feeder.step(validate=False)) is
        # validated here once for the day: sums of finite kW >= 0, and the PV kW.
        for what, kw in (("home load", sel_off[:, 2]), ("home load", sel_on[:, 2]),
                         ("PV", data.pv_kw)):
            if kw.size and not (kw.min() >= 0.0 and np.isfinite(kw).all()):
                raise ValueError(f"{what} of day {data.day} must be finite and >= 0 kW")
        return cls(np.stack([air_off, mass_off], axis=1), np.stack([air_on, mass_on], axis=1),
                   hvac_on, sel_off, sel_on)


class EtpHomes:
    """The population's homes as two-node ETP models (:class:`HomeThermalModel`), the
    co-simulation's default :class:`~gridhvac_env.types.HomeModel`.

    State ``(t_air_c, t_mass_c)``, (n,) each. :meth:`precompute_day` builds the day's
    :class:`ThermalDay`; :meth:`step` is one ``np.where`` selection and the affine update
    ``x' = A x + c(u)`` (the same products and sums in the same order as
    :meth:`HomeThermalModel.step`, bit for bit; tested). ``step`` never changes the model, so
    a failed feeder step can be retried (``retry_safe``). Also :meth:`affine_step` (the
    :class:`~gridhvac_env.types.AffineHomes` capability the MPC oracle plans on).
    """

    retry_safe = True
    state_names = ("t_air_c", "t_mass_c")

    def __init__(self, population: HomePopulation, step_minutes: float = STEP_MINUTES):
        self.population = population
        self.thermal = HomeThermalModel(population.params, step_minutes)
        self.n_homes = population.n
        a = self.thermal.a
        self._a_col0 = np.ascontiguousarray(a[:, :, 0].T)              # (2, n): a00, a10
        self._a_col1 = np.ascontiguousarray(a[:, :, 1].T)              # (2, n): a01, a11

    @property
    def n(self) -> int:
        """Number of homes."""
        return self.n_homes

    def precompute_day(self, data: DayData, weight: np.ndarray) -> ThermalDay:
        """The day's :class:`ThermalDay` (ValueError for non-finite or negative kW)."""
        return ThermalDay.build(self.thermal, data, weight)

    def initial_state(self, day: ThermalDay, seed: int, start_minute: int = 0) -> tuple[HomeState, np.ndarray]:
        """:func:`initial_state` of the population, whatever the start minute: ((t_air_c,
        t_mass_c), ac_on)."""
        t_air, t_mass, ac_on = initial_state(self.population, seed=seed)
        return (t_air, t_mass), np.ascontiguousarray(ac_on, dtype=bool)

    def step(self, day: ThermalDay, state: HomeState, applied_on: np.ndarray,
             minute: int) -> tuple[HomeState, np.ndarray, np.ndarray]:
        """(proposed (t_air_c, t_mass_c), hvac_kw (n,), feeder kW (n,)) of minute `minute`."""
        # == HomeThermalModel.step(t_air, t_mass, applied, t_out[m], ghi[m], internal[m]):
        # (air, mass) = A (air, mass) + c(applied); one selection gives c, the weighted
        # feeder load and the HVAC kW
        sel = np.where(applied_on, day.sel_on[minute], day.sel_off[minute])       # (4, n)
        new = self._a_col0 * state[0]
        new += self._a_col1 * state[1]
        new += sel[:2]
        return (new[0], new[1]), sel[3], sel[2]

    def affine_step(self, ac_on, t_out_c, ghi_w_m2, internal_w) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`HomeThermalModel.affine_step`: (A (n, 2, 2), c (n, 2))."""
        return self.thermal.affine_step(ac_on, t_out_c, ghi_w_m2, internal_w)
