"""GridHVAC: grid-interactive residential HVAC control on the IEEE 34-bus feeder (OpenDSS).

``import gridhvac_env`` registers the Gymnasium ids (``GridHVAC-NoSync-v0`` ...) and
exposes :func:`parallel_env` for the PettingZoo form.
"""

from __future__ import annotations

from gridhvac_env._version import __version__

__all__ = ["__version__"]
