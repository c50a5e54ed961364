"""The deadband thermostat as an agent, from observations only (the paper's base case).

It decodes the indoor temperature, the current comfort bounds and the AC state from the
observation vector (:mod:`gridhvac_env.observation`) and applies the same rule as every
home's own thermostat, :func:`gridhvac_env.homes.thermostat.deadband_request`: cool when the air
reaches the upper bound, stop at the lower bound, otherwise keep the current state. The
compressor lockout is enforced by the environment, not here.
"""

from __future__ import annotations

import numpy as np

from gridhvac_env.agents.base import BatchAgent, thermostat_view
from gridhvac_env.homes.thermostat import deadband_request


class DeadbandAgent(BatchAgent):
    """Deadband thermostat over all homes; stateless and deterministic."""

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """Actions (n_agents,) int64 in {0, 1} from observations (n_agents, 155) float32."""
        _, t_in_c, low_c, high_c, ac_on = thermostat_view(observations)
        return np.asarray(deadband_request(t_in_c, low_c, high_c, ac_on), dtype=np.int64)
