"""The simulation: the minute's rules (:mod:`.minute`), written once for both cores."""
