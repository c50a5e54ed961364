"""A batched, differentiable IEEE 34 feeder in torch, validated against OpenDSS.

`BatchedFeeder` steps B feeders at once with OpenDSS's load models and RegControl semantics;
`extract_network` reads the network from OpenDSS once; `validate` compares with the OpenDSS
`Feeder`. See docs/torch_feeder.md.
"""

from gridhvac_env.extras import require

require("torch", "the torch feeder")

from gridhvac_env.torchfeeder.batched import BatchedFeeder, TorchFeederError  # noqa: E402
from gridhvac_env.torchfeeder.network import Network, extract_network  # noqa: E402
from gridhvac_env.torchfeeder.powerflow import PowerFlowError  # noqa: E402

__all__ = ["BatchedFeeder", "Network", "PowerFlowError", "TorchFeederError", "extract_network"]
