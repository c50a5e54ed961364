"""`gridhvac train dpc|ppo|ppo-batched`: the package's own training commands (delegates to the agents;
each agent module's arguments are read without importing torch)."""

from __future__ import annotations

import argparse
import importlib


def _delegate(module: str, func: str):
    def run(args: argparse.Namespace) -> int:
        return importlib.import_module(module).__dict__[func](args)

    return run


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a controller (DPC per archetype, PPO, or PPO on the batched env)",
                       description="Train a controller with the package's own pipeline.")
    tsub = p.add_subparsers(dest="what", metavar="WHAT", required=True)
    for name, module in (("dpc", "gridhvac_env.agents.dpc.train"), ("ppo", "gridhvac_env.agents.ppo"),
                         ("ppo-batched", "gridhvac_env.agents.ppo_batched"),
                         ("dpc-coord", "gridhvac_env.agents.dpc.coord_policy")):
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name and module.startswith(exc.name):
                continue
            raise
        q = tsub.add_parser(name, help=mod.TRAIN_HELP, description=mod.TRAIN_HELP)
        mod.add_train_arguments(q)
        q.set_defaults(func=_delegate(module, "train_from_args"))
