"""HELICS co-simulation: the feeder and the homes as two federates in one-minute lockstep.

- :mod:`~gridhvac_env.cosim.messages`: the publication names, types and units (docs/helics.md);
- :mod:`~gridhvac_env.cosim.federates`: the feeder federate (the env's OpenDSS feeder) and the
  homes federate (the env's homes, day data and agent, its feeder replaced by
  :class:`~gridhvac_env.cosim.federates.RemoteFeeder`);
- :mod:`~gridhvac_env.cosim.run`: ``gridhvac helics run``: the broker and both federates as
  processes, their faults, the comparison with the in-process env.

Needs the ``helics`` extra; nothing here imports ``helics`` at import time.
"""
