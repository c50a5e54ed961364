"""The simulation: the minute's rules (:mod:`.minute`), the OpenDSS co-simulation core
(:mod:`.core`) and the composition root (:mod:`.compose`) that builds it and the batched core."""
