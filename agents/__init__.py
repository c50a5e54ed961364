"""Controllers behind one interface (installed as ``gridhvac_env.agents``).

See :mod:`gridhvac_env.agents.base` for the protocol.
"""

from gridhvac_env.agents.base import Agent, BatchAgent, HomeInfo, as_array_policy

__all__ = ["Agent", "BatchAgent", "HomeInfo", "as_array_policy"]
