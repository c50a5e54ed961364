"""What the homes and the feeder are driven by: weather (:mod:`.weather`), PV (:mod:`.pv`), base
load (:mod:`.baseload`), noisy forecasts (:mod:`.forecast`) and the day source that assembles a
day of them (:mod:`.daysource`)."""
