"""OCHRE (NREL's Object-oriented Controllable High-resolution Residential Energy model) as a
second home backend: the fidelity check of the ETP homes (optional ``ochre`` extra).

* :mod:`._compat` — loading OCHRE, the install hint, the adapters for numpy 2 / pandas 3;
* :mod:`.weather` — the env's Golden TMY3 day written as an OCHRE weather file;
* :mod:`.homes` — :class:`OchreHomes`, OCHRE's shipped HPXML dwellings stepped minute by
  minute with the AC switched from outside (``initial_state`` / ``precompute_day`` / ``step``).

Importing this package never imports OCHRE; the classes do when they are used.
"""

from gridhvac_env.ochre._compat import INSTALL_HINT, TESTED_OCHRE_VERSION, ochre_available, require_ochre
from gridhvac_env.ochre.homes import SHIPPED_HOMES, OchreHome, OchreHomes, home_names

__all__ = ["INSTALL_HINT", "TESTED_OCHRE_VERSION", "SHIPPED_HOMES", "OchreHome", "OchreHomes",
           "home_names", "ochre_available", "require_ochre"]
