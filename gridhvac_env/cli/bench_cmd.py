"""`gridhvac bench feeder|homes|env|dpc|batched|vec|train`: speed benchmarks, printed as JSON."""

from __future__ import annotations

import argparse
import importlib

from gridhvac_env.cli._common import print_json

_BENCHES = {
    "feeder": "Feeder API step vs a bare dss-python loop on the same day",
    "homes": "thermal + AC + thermostat home-steps per second (470 and 5000 homes)",
    "env": "a simulated day per layout, and one env step vs the bare OpenDSS step",
    "dpc": "batched DPC decision for all homes vs one MILP MPC decision (HiGHS)",
    "batched": "env-steps/s of the batched env (B torch feeders) at B = 1, 64, 1024 vs the OpenDSS env, same run",
    "vec": "env-steps/s of 1, 2 and 4 envs in parallel processes, memory per env process",
    "train": "training home-steps/s of the batched PPO trainer vs SB3 PPO on the OpenDSS env, same run",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="speed benchmarks (JSON)",
                       description="Speed benchmarks; each prints one JSON object.")
    bsub = p.add_subparsers(dest="bench", metavar="NAME", required=True)
    for name, text in _BENCHES.items():
        module = f"gridhvac_env.benchmarks.{name}"
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name == module:
                continue
            raise
        q = bsub.add_parser(name, help=text, description=text)
        q.add_argument("--json", action="store_true", help="print JSON (the only output format)")
        mod.add_arguments(q)
        q.set_defaults(func=lambda a, m=mod: print_json(m.run(a)) or 0)
