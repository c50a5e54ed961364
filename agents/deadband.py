"""The deadband thermostat as an agent, from observations only (the paper's base case).

It decodes the indoor temperature, the current comfort bounds and the AC state from the
observation vector (:mod:`gridhvac_env.observation`) and applies the same rule as every
home's own thermostat, :func:`gridhvac_env.thermostat.deadband_request`: cool when the air
reaches the upper bound, stop at the lower bound, otherwise keep the current state. The
compressor lockout is enforced by the environment, not here.
"""

from __future__ import annotations

import numpy as np

from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.observation import AC_ON, COMFORT_HIGH, COMFORT_LOW, OBS_DIM, T_IN
from gridhvac_env.observation import denormalize_temperature
from gridhvac_env.thermostat import deadband_request


class DeadbandAgent(BatchAgent):
    """Deadband thermostat over all homes; stateless and deterministic."""

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """Actions (n_agents,) int64 in {0, 1} from observations (n_agents, 155) float32."""
        obs = np.asarray(observations)
        if obs.ndim != 2 or obs.shape[1] != OBS_DIM:
            raise ValueError(f"observations must have shape (n_agents, {OBS_DIM}), got {obs.shape}")
        obs = obs.astype(np.float64)
        t_in_c = denormalize_temperature(obs[:, T_IN])
        low_c = denormalize_temperature(obs[:, COMFORT_LOW.start])
        high_c = denormalize_temperature(obs[:, COMFORT_HIGH.start])
        ac_on = obs[:, AC_ON] >= 0.5
        return np.asarray(deadband_request(t_in_c, low_c, high_c, ac_on), dtype=np.int64)
