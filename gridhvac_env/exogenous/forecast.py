"""Forecasts of PV and outdoor temperature over the control horizon (perfect or noisy).

A forecast at minute t covers minutes t, t+1, ..., t+H-1 (H = HORIZON_STEPS): the same window
the observation vector holds. Lead 0 is the present minute and is always exact.

Noisy model (seeded): the error at lead k is ``sigma * sqrt(k / (H - 1)) * z_k``, where z is a
unit AR(1) sequence over the leads (correlation ``rho``), so errors grow with lead time like a
random walk and are smooth across the horizon. The ``*_windows`` methods draw the errors of
many windows at once (the environment's ``forecast="noisy"`` builds a whole day with them). PV errors are in kW relative to the rating
(``sigma_pv_fraction`` of rated kW); forecast PV is clipped to [0, rating].
"""

from __future__ import annotations

import numpy as np

from gridhvac_env.constants import HORIZON_STEPS


def perfect_forecast(series: np.ndarray, t: int, horizon: int = HORIZON_STEPS) -> np.ndarray:
    """series[t : t + horizon] (first axis is time); ValueError if it runs past the end."""
    series = np.asarray(series)
    if t < 0 or t + horizon > len(series):
        raise ValueError(f"forecast window [{t}, {t + horizon}) is outside the series of length {len(series)}")
    return series[t:t + horizon]


class NoisyForecast:
    """Seeded forecast errors that grow with lead time (see module docstring)."""

    def __init__(self, sigma_pv_fraction: float = 0.05, sigma_t_out_c: float = 0.5,
                 rho: float = 0.9, seed: int = 0, horizon: int = HORIZON_STEPS):
        if sigma_pv_fraction < 0 or sigma_t_out_c < 0 or not 0 <= rho < 1 or horizon < 2:
            raise ValueError("sigmas must be >= 0, rho in [0, 1), horizon >= 2")
        self.sigma_pv_fraction = sigma_pv_fraction
        self.sigma_t_out_c = sigma_t_out_c
        self.rho = rho
        self.horizon = horizon
        self.rng = np.random.default_rng(seed)
        self._scale = np.sqrt(np.arange(horizon) / (horizon - 1))

    def _errors(self, n_series: int) -> np.ndarray:
        z = self.rng.standard_normal((n_series, self.horizon))
        e = np.empty_like(z)
        e[:, 0] = z[:, 0]
        a = np.sqrt(1.0 - self.rho**2)
        for k in range(1, self.horizon):
            e[:, k] = self.rho * e[:, k - 1] + a * z[:, k]
        return e * self._scale

    def pv_kw_windows(self, truth_kw: np.ndarray, rating_kw: np.ndarray) -> np.ndarray:
        """Noisy PV forecasts of many windows at once: `truth_kw` (..., n_pv, horizon) (one
        window per leading index, leads last), `rating_kw` (n_pv,); clipped to [0, rating].
        Same error model as :meth:`pv_kw` (independent draws per window and system)."""
        truth = np.asarray(truth_kw, float)
        rating = np.asarray(rating_kw, float)[:, None]                       # (n_pv, 1)
        err = self._errors(int(np.prod(truth.shape[:-1]))).reshape(truth.shape)
        return np.clip(truth + err * self.sigma_pv_fraction * rating, 0.0, rating)

    def t_out_c_windows(self, truth_c: np.ndarray) -> np.ndarray:
        """Noisy outdoor-temperature forecasts of many windows: `truth_c` (..., horizon)."""
        truth = np.asarray(truth_c, float)
        err = self._errors(int(np.prod(truth.shape[:-1]))).reshape(truth.shape)
        return truth + self.sigma_t_out_c * err

    def pv_kw(self, truth_kw: np.ndarray, rating_kw: np.ndarray) -> np.ndarray:
        """Noisy PV forecast from the true window `truth_kw` (horizon, n_pv); clipped to [0, rating]."""
        truth = np.asarray(truth_kw, float)
        rating = np.asarray(rating_kw, float)
        err = self._errors(truth.shape[1]).T * self.sigma_pv_fraction * rating
        return np.clip(truth + err, 0.0, rating)

    def t_out_c(self, truth_c: np.ndarray) -> np.ndarray:
        """Noisy outdoor-temperature forecast from the true window `truth_c` (horizon,)."""
        truth = np.asarray(truth_c, float)
        return truth + self.sigma_t_out_c * self._errors(1)[0]
