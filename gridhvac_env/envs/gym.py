"""The Gymnasium form: one centrally controlled env over all homes, and the GridHVAC-* ids."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from gridhvac_env.envs._base import GridHVACBase, check_binary_values, config_signature
from gridhvac_env.observation import OBS_DIM
from gridhvac_env.scenarios import check_reset_options

_MAX_REDUCE = np.maximum.reduce
_COUNT_NONZERO = np.count_nonzero
_FAST_ACTION_VIEW: dict[np.dtype, np.dtype | None] = {
    **{np.dtype(f"int{b}"): np.dtype(f"uint{b}") for b in (8, 16, 32, 64)},
    **{np.dtype(f"uint{b}"): np.dtype(f"uint{b}") for b in (8, 16, 32, 64)},
    np.dtype(bool): None,
}
"""Native integer dtypes -> the unsigned view of the fast path (signed -1 becomes huge); bool:
no check. Other dtypes and byte orders are not keys (checked by value)."""


class GridHVACEnv(GridHVACBase, gymnasium.Env):
    """Residential air conditioners on a distribution feeder (the paper's IEEE 34-bus, or IEEE
    123), all homes controlled at once.

    ## Description
    Every minute each simulated home's AC is switched on or off; the homes' thermal state
    advances (the home model's step; default the exact ETP step), their load (HVAC + base load, times the number of homes an
    instance represents) and the rooftop PV are set on the feeder's residential loads, and
    OpenDSS solves the feeder with its regulators and capacitors under their own controls
    (Salter et al., Sections III-IV). One episode is one day (1440 one-minute steps).

    ## Action Space
    ``MultiBinary(n_agents)``: row ``i`` is home ``possible_agents[i]``; 0 = AC off, 1 = on
    for the next minute. The compressor lockout may override a request (``info["overridden"]``).
    Values must be 0 or 1 (bool, int or float of any byte order, checked by value); anything
    else (-1, 2, 0.5, NaN, ...) raises ``ValueError`` and simulates nothing.

    ## Observation Space
    ``Box(0, 1, (n_agents, 155), float32)``; row ``i`` is home ``possible_agents[i]``:

    | index   | field          | unit (raw)                    | normalization            |
    |---------|----------------|-------------------------------|--------------------------|
    | 0       | t_in           | indoor air temperature, °C    | (x - 0) / (50 - 0)       |
    | 1-30    | comfort_low    | lower comfort bound, °C       | as t_in                  |
    | 31-60   | comfort_high   | upper comfort bound, °C       | as t_in                  |
    | 61-90   | t_out          | outdoor temperature t..t+29   | as t_in                  |
    | 91-120  | pv_fraction    | load's PV / rated kW, t..t+29 | as is (0..1)             |
    |         |                | (spread timing: own rooftop)  |                          |
    | 121-150 | pv_signal      | 1 if PV >= 80 % of day's peak | as is (0/1)              |
    | 151     | time_of_day    | minute of day                 | minute / 1440            |
    | 152     | ac_on          | AC state now                  | 0/1                      |
    | 153     | locked         | compressor lockout active     | 0/1                      |
    | 154     | v_bus          | home's load voltage, p.u.     | (v - 0.9) / (1.1 - 0.9)  |

    Forecasts are perfect (the scenario's own future) unless ``forecast="noisy"``: then the
    t_out and PV windows (pv_fraction, and pv_signal from it) carry seeded errors growing
    with lead time (``gridhvac_env/exogenous/forecast.py``), lead 0 exact. Values are clipped to [0, 1]
    (``gridhvac_env/observation.py`` is the single definition).

    ## Rewards
    The mean over homes of the per-home reward; default ``"linear_comfort"``: minus the
    paper's objective for the minute with the load's PV fraction and a linear comfort term
    (W1·u + W2·(Δpv − Δu)² + 10·comfort violation in °C); ``"dpc_objective"`` is minus what
    DPC optimizes (binary PV signal, squared comfort); see ``gridhvac_env/rewards.py``
    (``"linear_comfort_pv_signal"``, ``"grid"`` or any callable).

    ## Starting State
    Indoor air uniformly inside each home's comfort band (mass at the same temperature),
    every AC off, no lockout pending, drawn from the reset seed. The feeder starts from a
    static solve at the start minute.

    ## Episode End
    Never terminated; truncated after ``episode_minutes`` steps (default: to midnight).
    ``info["metrics"]`` on the last step holds the episode metrics (also ``metrics()``).

    ## Arguments
    Keyword only, the fields of :class:`gridhvac_env.scenarios.EnvConfig` (unknown names raise
    ``ValueError`` listing these): ``scenario`` (a row of the scenario table: "nosync" | "sync" |
    "spread" on IEEE 34, "ieee123_nosync" | "ieee123_sync"), ``layout``
    ("paper" | "individual"), ``day`` ("MM-DD", "training", "evaluation", a list of days drawn
    per reset, or None = the default day; ``reset(options={"day": ...})`` overrides it once),
    ``home_seed`` (population seed, None = the scenario's), ``reward``, ``start_minute`` and
    ``episode_minutes`` (shorten an episode, e.g. for tests), ``render_mode`` (None |
    "rgb_array"), ``forecast`` ("perfect" (default) | "noisy" | a dict of ``NoisyForecast``
    parameters ``sigma_pv_fraction``, ``sigma_t_out_c``, ``rho``; the noise is drawn from the
    reset seed), ``home_model`` (None = the row's "etp" | "ochre": OCHRE dwellings, extra
    ``ochre``, slow; docs/extending.md), and the data options ``pv_resolution`` ("1min" | "5min-hold" |
    "5min-linear"), ``load_sizing`` ("instances" | "table_iv"), ``regulator_delay_s`` (dict
    bank -> first-tap delay in s, e.g. ``{"RG11": 60}``), ``pv_timing`` (None = the
    scenario's | "paper" | "spread") and ``pv_spread_max_min`` (spread only, default 6);
    see docs/env.md.

    ## Version History
    * v1, later: the IEEE 123 ids (``GridHVAC-IEEE123-*-v1``, two scenario rows) and the
      ``home_model`` option; the IEEE 34 ids unchanged bit for bit (tests/test_golden_ieee34.py).
    * v1: customer-node violations exclude the substation bus (800); the data options;
      ``GridHVAC-Spread-v1``; actions checked by value; failed resets leave nothing half-done.
    * v0: initial release; still made, with v0's metrics (:mod:`gridhvac_env.metrics_v0`)
      and Gymnasium's out-of-date warning naming v1.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, **kwargs: Any) -> None:
        self._init_base(kwargs)
        n = self.core.n_homes
        self.possible_agents: list[str] = list(self.core.population.names)
        self.n_agents = n
        self.action_space = spaces.MultiBinary(n)
        self._action_shape = (n,)
        self.observation_space = spaces.Box(0.0, 1.0, (n, OBS_DIM), dtype=np.float32)

    __init__.__signature__ = config_signature()  # type: ignore[attr-defined]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        day = check_reset_options(options)          # before anything changes
        super().reset(seed=seed)
        day = self._choose_day(self.np_random, day)
        self.core.reset(self.np_random, day)
        return self.core.obs.copy(), self._info()

    def step(self, action):
        c = self.core
        if c.record is None or c.steps_done >= c.episode_minutes:
            self._check_can_step()                       # raises, naming why
        c.step(self._check_action(action))
        truncated = c.steps_done >= c.episode_minutes    # == c.done
        info = self._info()
        if truncated:
            info["metrics"] = self.metrics()
        return c.obs.copy(), c.reward_mean, False, truncated, info

    def _check_action(self, action: Any) -> np.ndarray:
        if type(action) is np.ndarray and action.shape == self._action_shape:
            # fast path, native integer (0/1 checked on the unsigned view) and bool arrays
            view = _FAST_ACTION_VIEW.get(action.dtype, action)
            if view is None:
                return action
            if view is not action:
                unsigned = action.view(view)
                if _MAX_REDUCE(unsigned) <= 1:
                    return unsigned.astype(bool)
        # every other dtype and byte order: checked by value
        try:
            values = np.asarray(action)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be an array of {self.n_agents} values 0/1: {exc}") from exc
        if values.shape != (self.n_agents,):
            raise ValueError(f"action must have shape ({self.n_agents},) (one 0/1 per home), "
                             f"got shape {values.shape}")
        return check_binary_values(values, "action")

    def _info(self) -> dict[str, Any]:
        c = self.core
        overridden = c.overridden
        return {
            "day": c.day,
            "minute": c.minute,
            "step": c.steps_done,
            "comfort_violation_c": c.comfort_violation_c,   # fresh arrays every step
            "overridden": overridden,
            "n_overridden": int(_COUNT_NONZERO(overridden)),
        }



class ResetSafeEnvChecker(gymnasium.wrappers.PassiveEnvChecker):
    """Gymnasium's passive env checker, except that a first ``reset`` that raises is checked
    again at the next reset.

    Gymnasium 1.4's checker marks the reset as checked *before* calling the env, so after a
    failed first reset (a bad day, a FeederError) its first ``step`` compares against a reset
    result that never came and raises ``TypeError: cannot unpack non-iterable NoneType``
    for good. The GridHVAC ids are registered with this wrapper in place of the default one
    (``disable_env_checker=True`` plus this as an additional wrapper), so that a failed reset
    followed by a good one works through ``gym.make``.
    """

    spec = gymnasium.Wrapper.spec     # record this wrapper in env.spec (re-made by gym.make)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        first = not self.checked_reset
        try:
            return super().reset(seed=seed, options=options)
        except BaseException:
            if first:
                self.checked_reset = False
            raise
