"""The two federates of ``gridhvac helics run``, each built by the env's composition root.

Both processes build the same env (``gym.make(env_id, **kwargs)``, so
:func:`gridhvac_env.sim.compose.compose` builds every part from the same scenario row and seeds):

- the **feeder federate** keeps only the env's OpenDSS :class:`~gridhvac_env.grid.feeder.Feeder`; per
  exchange it reads each residential load's kW and each PV system's kW, runs ``reset`` or
  ``step`` (the feeder's own regulator timing), and publishes node voltages, load voltages,
  taps and capacitor states;
- the **homes federate** keeps the env's :class:`~gridhvac_env.sim.core.CoSimulation` (homes, day
  data, lockout, rewards, observations) and the agent; its feeder is replaced by
  :class:`RemoteFeeder`, which sends the core's feeder inputs to the feeder federate and returns
  its readings. The core's minute is unchanged: "homes act" (lockout, home step, kW per load)
  happens here, "feeder solves" there.

Values cross HELICS as IEEE doubles, so the federation computes what the in-process env does,
bit for bit. Each exchange prints ``tick <j>`` on stdout (the parent's heartbeat).

Run one as ``python -m gridhvac_env.cosim.federates {feeder|homes} CONFIG_JSON``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from gridhvac_env.cosim import messages as msg
from gridhvac_env.grid.feeder import FeederError

STATIC_FEEDER_FIELDS: tuple[str, ...] = (
    "name", "spec", "modified", "tables", "node_names", "bus_names", "node_bus_index",
    "source_held_buses", "customer_node_mask", "regulator_names", "regulator_elements",
    "regulator_banks", "capacitor_names", "regulator_delay_s")
"""The feeder's fixed description (data, no OpenDSS) that :class:`RemoteFeeder` keeps."""


def _helics():
    from gridhvac_env.extras import require

    require("helics", "the HELICS co-simulation")
    import helics

    return helics


def make_federate(h: Any, name: str, broker_port: int) -> Any:
    """A value federate `name` joining the broker on 127.0.0.1:`broker_port` (TCP core,
    loopback only), uninterruptible (granted exactly the times it requests)."""
    fi = h.helicsCreateFederateInfo()
    h.helicsFederateInfoSetCoreTypeFromString(fi, "tcp")
    h.helicsFederateInfoSetCoreInitString(
        fi, f"--federates=1 --local --broker_address=127.0.0.1 --brokerport={broker_port} "
            "--local_interface=127.0.0.1")
    h.helicsFederateInfoSetFlagOption(fi, h.HELICS_FLAG_UNINTERRUPTIBLE, True)
    h.helicsFederateInfoSetIntegerProperty(fi, h.HELICS_PROPERTY_INT_LOG_LEVEL, h.HELICS_LOG_LEVEL_ERROR)
    fed = h.helicsCreateValueFederate(name, fi)
    h.helicsFederateInfoFree(fi)
    return fed


def _pub(h: Any, fed: Any, key: str, kind: str, units: str = "") -> Any:
    return h.helicsFederateRegisterGlobalTypePublication(fed, key, kind, units)


def _sub(h: Any, fed: Any, key: str, units: str = "") -> Any:
    return h.helicsFederateRegisterSubscription(fed, key, units)


def _request(h: Any, fed: Any, t: float) -> float:
    """Request HELICS time `t` s; RuntimeError if another time is granted (a peer left)."""
    granted = h.helicsFederateRequestTime(fed, t)
    if granted != t:
        raise RuntimeError(f"HELICS granted time {granted} s instead of {t} s: the other federate left")
    return granted


def _finish(h: Any, fed: Any) -> None:
    h.helicsFederateDisconnect(fed)
    h.helicsFederateFree(fed)
    h.helicsCloseLibrary()


def build_env(config: dict[str, Any]) -> Any:
    """The env of `config` (``env_id``, ``make_kwargs``), as ``gridhvac simulate`` builds it."""
    from gridhvac_env.evaluation import make_env

    return make_env(config["env_id"], **config["make_kwargs"])


# -- the feeder federate --------------------------------------------------------------------

def run_feeder_federate(config: dict[str, Any]) -> None:
    """Serve the env's OpenDSS feeder to the homes federate until it sends ``stop``."""
    h = _helics()
    env = build_env(config)
    feeder = env.unwrapped.core.feeder
    t = feeder.tables
    fed = make_federate(h, "feeder", config["broker_port"])
    cmd_in = _sub(h, fed, msg.COMMAND)
    kw_in = [_sub(h, fed, msg.load_kw(n), "kW") for n in t.load_names]
    pv_in = [_sub(h, fed, msg.pv_kw(n), "kW") for n in t.pv_names]
    meta_out = _pub(h, fed, msg.META, "string")
    status_out = _pub(h, fed, msg.STATUS, "string")
    v_out = _pub(h, fed, msg.NODE_V_PU, "vector")
    tap_out = _pub(h, fed, msg.TAP_POSITIONS, "vector")
    cap_out = _pub(h, fed, msg.CAPACITOR_STATES, "vector")
    v_load_out = [_pub(h, fed, msg.load_v_pu(n), "double") for n in t.load_names]
    h.helicsFederateEnterInitializingMode(fed)
    h.helicsPublicationPublishString(meta_out, json.dumps(feeder_meta(feeder)))
    h.helicsFederateEnterExecutingMode(fed)
    res = np.zeros(len(t.load_names))                      # (n_loads,) kW
    pv = np.zeros(len(t.pv_names))                         # (n_pv,) kW
    j = 0
    while True:
        _request(h, fed, msg.EXCHANGE_S * j + msg.REPLY_OFFSET_S)
        kind, jj, *rest = h.helicsInputGetString(cmd_in).split()
        if int(jj) != j:
            raise RuntimeError(f"lockstep lost: exchange {j} received the homes' command for {jj}")
        if kind == "stop":
            break
        for i, s in enumerate(kw_in):
            res[i] = h.helicsInputGetDouble(s)
        for i, s in enumerate(pv_in):
            pv[i] = h.helicsInputGetDouble(s)
        try:
            if kind == "reset":
                feeder.reset(res, pv, start_minute=int(rest[0]))
            else:
                feeder.step(res, pv, validate=False)
            status = f"ok {j}"
        except FeederError as exc:
            status = f"error {j} {exc.cause}"
        h.helicsPublicationPublishVector(v_out, feeder._v_pu.tolist())  # noqa: SLF001
        h.helicsPublicationPublishVector(tap_out, feeder._taps.astype(np.float64).tolist())  # noqa: SLF001
        h.helicsPublicationPublishVector(cap_out, feeder._caps.astype(np.float64).tolist())  # noqa: SLF001
        for p, v in zip(v_load_out, feeder.load_voltages_pu().tolist()):
            h.helicsPublicationPublishDouble(p, v)
        h.helicsPublicationPublishString(status_out, status)
        print(f"tick {j}", flush=True)
        j += 1
    _finish(h, fed)
    env.close()


def feeder_meta(feeder: Any) -> dict[str, Any]:
    """The names both federates must agree on (published once as :data:`messages.META`)."""
    t = feeder.tables
    return {"feeder": feeder.name, "load_names": list(t.load_names), "pv_names": list(t.pv_names),
            "node_names": list(feeder.node_names), "regulator_names": list(feeder.regulator_names),
            "capacitor_names": list(feeder.capacitor_names)}


# -- the homes federate ---------------------------------------------------------------------

class RemoteFeeder:
    """The feeder as the core sees it (``reset``, ``step``, the readings), solved by the feeder
    federate: each call is one exchange of :mod:`~gridhvac_env.cosim.messages`.

    Keeps the local feeder's fixed description (:data:`STATIC_FEEDER_FIELDS`) and closes it;
    anything else of a local Feeder (losses, substation power) is not available.
    """

    def __init__(self, h: Any, fed: Any, local: Any) -> None:
        for name in STATIC_FEEDER_FIELDS:
            setattr(self, name, getattr(local, name))
        t = local.tables
        self._h, self._fed = h, fed
        self._cmd_out = _pub(h, fed, msg.COMMAND, "string")
        self._kw_out = [_pub(h, fed, msg.load_kw(n), "double", "kW") for n in t.load_names]
        self._pv_out = [_pub(h, fed, msg.pv_kw(n), "double", "kW") for n in t.pv_names]
        self._meta_in = _sub(h, fed, msg.META)
        self._status_in = _sub(h, fed, msg.STATUS)
        self._v_in = _sub(h, fed, msg.NODE_V_PU)
        self._tap_in = _sub(h, fed, msg.TAP_POSITIONS)
        self._cap_in = _sub(h, fed, msg.CAPACITOR_STATES)
        self._v_load_in = [_sub(h, fed, msg.load_v_pu(n)) for n in t.load_names]
        self._v_pu = np.zeros(len(self.node_names))                      # (n_nodes,) p.u.
        self._v_load_pu = np.zeros(len(t.load_names))                    # (n_loads,) p.u.
        self._taps = np.zeros(len(self.regulator_names), dtype=np.int64)  # (n_regs,)
        self._caps = np.zeros(len(self.capacitor_names), dtype=np.int64)  # (n_caps,)
        self._meta = feeder_meta(local)
        self.step_count = 0
        self._j = 0
        local.close()

    def start(self) -> None:
        """Enter executing mode (both federates) and check the feeder federate's names."""
        h, fed = self._h, self._fed
        h.helicsFederateEnterInitializingMode(fed)
        h.helicsFederateEnterExecutingMode(fed)
        theirs = json.loads(h.helicsInputGetString(self._meta_in) or "{}")
        if theirs != self._meta:
            diff = sorted(k for k in self._meta if theirs.get(k) != self._meta[k])
            raise RuntimeError(f"the feeder federate's feeder differs from the homes' in {diff}")

    def _exchange(self, kind: str, residential_kw: np.ndarray, pv_kw: np.ndarray, arg: str = "") -> None:
        h, j = self._h, self._j
        for p, x in zip(self._kw_out, residential_kw.tolist()):
            h.helicsPublicationPublishDouble(p, x)
        for p, x in zip(self._pv_out, np.asarray(pv_kw, dtype=np.float64).tolist()):
            h.helicsPublicationPublishDouble(p, x)
        h.helicsPublicationPublishString(self._cmd_out, f"{kind} {j} {arg}".strip())
        _request(h, self._fed, msg.EXCHANGE_S * (j + 1))
        self._j = j + 1
        print(f"tick {j}", flush=True)
        status = h.helicsInputGetString(self._status_in).split(" ", 2)
        if status[:2] != ["ok", str(j)]:
            if status[:2] == ["error", str(j)]:
                raise FeederError(status[2], self.step_count)
            raise RuntimeError(f"lockstep lost: exchange {j} got the feeder's status {status!r}")
        self._v_pu[:] = h.helicsInputGetVector(self._v_in)
        self._taps[:] = h.helicsInputGetVector(self._tap_in)
        self._caps[:] = h.helicsInputGetVector(self._cap_in)
        for i, s in enumerate(self._v_load_in):
            self._v_load_pu[i] = h.helicsInputGetDouble(s)

    def reset(self, residential_kw: np.ndarray | None = None, pv_kw: np.ndarray | None = None,
              *, start_minute: int = 0) -> None:
        """The feeder federate's ``Feeder.reset`` on these injections (kW)."""
        res = np.zeros(len(self._kw_out)) if residential_kw is None else np.asarray(residential_kw, np.float64)
        pv = np.zeros(len(self._pv_out)) if pv_kw is None else pv_kw
        self._exchange("reset", res, pv, str(int(start_minute)))
        self.step_count = int(start_minute)

    def step(self, residential_kw: np.ndarray, pv_kw: np.ndarray, *, validate: bool = True) -> None:
        """The feeder federate's ``Feeder.step`` (it validates nothing: the core's inputs)."""
        self._exchange("step", residential_kw, pv_kw)
        self.step_count += 1

    def stop(self) -> None:
        """Tell the feeder federate the run is over, then leave the federation."""
        self._h.helicsPublicationPublishString(self._cmd_out, f"stop {self._j}")
        _finish(self._h, self._fed)

    def voltages_pu(self) -> np.ndarray:
        """(n_nodes,) p.u., ``node_names`` order."""
        return self._v_pu.copy()

    def load_voltages_pu(self) -> np.ndarray:
        """(n_loads,) p.u. at each residential load."""
        return self._v_load_pu.copy()

    def tap_positions(self) -> np.ndarray:
        """(n_regs,) tap positions."""
        return self._taps.copy()

    def capacitor_states(self) -> np.ndarray:
        """(n_caps,) 1 = in service."""
        return self._caps.copy()

    def read_into(self, v_pu: np.ndarray, taps: np.ndarray, caps: np.ndarray | None = None) -> None:
        """As ``Feeder.read_into``."""
        np.copyto(v_pu, self._v_pu)
        np.copyto(taps, self._taps)
        if caps is not None:
            np.copyto(caps, self._caps)

    def close(self) -> None:
        """Nothing to release (the feeder federate owns the OpenDSS context)."""


def run_homes_federate(config: dict[str, Any]) -> None:
    """Run the episode of `config` with the feeder federate as the feeder; write
    ``metrics.json``, ``timeseries.csv`` and ``result.json`` into ``config["out"]``."""
    from gridhvac_env.agents.registry import make_agent
    from gridhvac_env.envs.episode import write_timeseries
    from gridhvac_env.evaluation import run_episode
    from gridhvac_env.evaluation.outputs import json_text

    h = _helics()
    env = build_env(config)
    core = env.unwrapped.core
    fed = make_federate(h, "homes", config["broker_port"])
    remote = RemoteFeeder(h, fed, core.feeder)
    core.feeder = remote
    remote.start()
    t0 = time.perf_counter()
    agent = make_agent(config["agent"], env)
    metrics, ret = run_episode(env, agent, seed=config["seed"], progress=False, agent_name=config["agent"])
    wall = time.perf_counter() - t0
    remote.stop()
    ts = env.unwrapped.timeseries(homes=config.get("timeseries_homes", "sample"))
    out = Path(config["out"])
    (out / "metrics.json").write_text(json_text(metrics))
    write_timeseries(ts, out / "timeseries.csv")
    (out / "result.json").write_text(json_text({
        "return": ret, "wall_time_s": wall, "day": core.day, "home_seed": core.home_seed,
        "start_minute": core.start_minute, "episode_minutes": core.episode_minutes,
        "n_agents": env.unwrapped.n_agents, "timeseries_attrs": ts.attrs}))
    env.close()


def main(argv: list[str]) -> int:
    """``federates.py {feeder|homes} CONFIG_JSON``."""
    role, config = argv[0], json.loads(argv[1])
    {"feeder": run_feeder_federate, "homes": run_homes_federate}[role](config)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
