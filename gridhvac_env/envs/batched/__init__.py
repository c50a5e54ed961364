"""The batched env: B GridHVAC sub-envs on B torch feeders, all in arrays.

:class:`BatchedGridHVACVectorEnv` (``gym.make_vec("GridHVAC-Batched-NoSync-v1", num_envs=B)``)
and :class:`BatchedGridHVACEnv` (``gym.make``: one sub-env); the array core is
:class:`~gridhvac_env.envs.batched.core.BatchedCoSimulation`. docs/torch_feeder.md.
"""

from gridhvac_env.extras import require

require("torch", "the batched env (the torch feeder)")

from gridhvac_env.envs.batched.env import (BatchedGridHVACEnv, BatchedGridHVACVectorEnv,  # noqa: E402
                                           share_feeders, step_tensors_together)

__all__ = ["BatchedGridHVACEnv", "BatchedGridHVACVectorEnv", "share_feeders", "step_tensors_together"]
