"""A stand-in for an external building simulator in the homes federate's place (docs/helics.md).

A plain HELICS value federate that knows nothing of GridHVAC but the message names
(:mod:`gridhvac_env.cosim.messages`): each minute it publishes a kW value per residential load
(here a made-up daily profile, ``P_BASE_KW`` x (1 + 0.5 sin), where a real tool would put its
homes' power) and zero PV, reads the feeder federate's voltages and taps, and finally writes
``OUT/external.json`` (min / max customer-load voltage, tap changes) and ``OUT/node_v_pu.npy``
((exchanges, n_nodes) p.u., row 0 = the reset).

Run it with the feeder federate and a broker by :func:`gridhvac_env.cosim.run.run_federation`
(``homes_argv=[sys.executable, "examples/helics_external_homes.py"]``), as
tests/test_helics.py does; it receives the run's config JSON (``broker_port``, ``out``,
``minutes``, ``start_minute``) as its last argument.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import helics as h
import numpy as np

from gridhvac_env.cosim import messages as msg

P_BASE_KW = 30.0
"""Mean kW of every load in this made-up profile."""


def load_profile_kw(n_loads: int, minute: int) -> np.ndarray:
    """(n_loads,) kW at `minute` of day: P_BASE_KW x (1 + 0.5 sin), phase by load."""
    phase = 2 * math.pi * minute / 1440.0
    return P_BASE_KW * (1.0 + 0.5 * np.sin(phase + np.arange(n_loads)))


def main(config: dict) -> None:
    fi = h.helicsCreateFederateInfo()
    h.helicsFederateInfoSetCoreTypeFromString(fi, "tcp")
    h.helicsFederateInfoSetCoreInitString(
        fi, f"--federates=1 --broker_address=127.0.0.1 --brokerport={config['broker_port']} "
            "--local_interface=127.0.0.1")
    h.helicsFederateInfoSetFlagOption(fi, h.HELICS_FLAG_UNINTERRUPTIBLE, True)
    fed = h.helicsCreateValueFederate("homes", fi)
    # every input and output is registered before initializing mode: HELICS derives the time
    # dependencies from them (one registered later is not waited for). So the names are known
    # ahead (here from the config) and checked against the feeder federate's META.
    loads, pvs = config["load_names"], config["pv_names"]
    meta_in = h.helicsFederateRegisterSubscription(fed, msg.META, "")
    cmd = h.helicsFederateRegisterGlobalTypePublication(fed, msg.COMMAND, "string", "")
    kw = [h.helicsFederateRegisterGlobalTypePublication(fed, msg.load_kw(n), "double", "kW") for n in loads]
    pv = [h.helicsFederateRegisterGlobalTypePublication(fed, msg.pv_kw(n), "double", "kW") for n in pvs]
    status = h.helicsFederateRegisterSubscription(fed, msg.STATUS, "")
    node_v = h.helicsFederateRegisterSubscription(fed, msg.NODE_V_PU, "")
    taps_in = h.helicsFederateRegisterSubscription(fed, msg.TAP_POSITIONS, "")
    v_load = [h.helicsFederateRegisterSubscription(fed, msg.load_v_pu(n), "") for n in loads]
    h.helicsFederateEnterInitializingMode(fed)
    h.helicsFederateEnterExecutingMode(fed)
    meta = json.loads(h.helicsInputGetString(meta_in))
    assert meta["load_names"] == loads and meta["pv_names"] == pvs, "another feeder"

    m0, minutes = int(config["start_minute"]), int(config["minutes"])
    rows, taps, v_loads = [], [], []
    for j in range(minutes + 1):                       # j = 0: the reset
        minute = m0 + max(j - 1, 0)
        for p, x in zip(kw, load_profile_kw(len(loads), minute).tolist()):
            h.helicsPublicationPublishDouble(p, x)
        for p in pv:
            h.helicsPublicationPublishDouble(p, 0.0)
        h.helicsPublicationPublishString(cmd, f"reset 0 {m0}" if j == 0 else f"step {j}")
        h.helicsFederateRequestTime(fed, msg.EXCHANGE_S * (j + 1))
        print(f"tick {j}", flush=True)                  # the run's heartbeat
        if h.helicsInputGetString(status).split()[:2] != ["ok", str(j)]:
            raise RuntimeError(f"feeder status {h.helicsInputGetString(status)!r} at exchange {j}")
        rows.append(h.helicsInputGetVector(node_v))
        taps.append(h.helicsInputGetVector(taps_in))
        v_loads.append([h.helicsInputGetDouble(s) for s in v_load])
    h.helicsPublicationPublishString(cmd, f"stop {minutes + 1}")
    h.helicsFederateDisconnect(fed)
    h.helicsFederateFree(fed)
    h.helicsCloseLibrary()

    out = Path(config["out"])
    np.save(out / "node_v_pu.npy", np.asarray(rows))
    t = np.asarray(taps)
    vl = np.asarray(v_loads)
    (out / "external.json").write_text(json.dumps({
        "exchanges": minutes + 1, "load_v_min_pu": float(vl.min()), "load_v_max_pu": float(vl.max()),
        "tap_changes_total": int(np.abs(np.diff(t, axis=0)).sum())}, indent=2))


if __name__ == "__main__":
    main(json.loads(sys.argv[-1]))
