"""The feeder: its tables and circuit (:mod:`.build`), the OpenDSS feeder (:mod:`.feeder`), PV
inverter controls (:mod:`.inverters`), a whole-day feeder run (:mod:`.day`) and the check
against the published results (:mod:`.validate`). The torch feeder is ``gridhvac_env.torchfeeder``."""
