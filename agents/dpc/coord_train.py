"""Training of ``dpc-coord``: the per-load policy in closed loop through the batched torch feeder.

The recipe is dpc-feeder's (:mod:`gridhvac_env.agents.dpc.feeder_train`: its config, cores,
window starts, window loss ``closed_loop_loss``, validation and selection score are reused),
with the coordinated policy (:mod:`gridhvac_env.agents.dpc.coord_policy`) in place of the
per-home one:

* the policy starts from a trained dpc-feeder policy: its layers are copied, the columns of the
  first layer that read the load's pooled embedding are zero, so the start acts as dpc-feeder;
* imitation (:mod:`~gridhvac_env.agents.dpc.coord_imitate`, optional): fitted to the
  coordinator's requests on training days, with DAgger rounds on the policy's own states;
* every training window: burn-in on the numpy policy, then one differentiable window (the env
  steps on the hard requests ``U < p``, a straight-through binary-concrete gradient, a torch
  shadow of the ETP homes carries it to the indoor temperatures and the loads' kW); the pooling
  runs over the rows of each feeder load of each sub-env (``core._flat_load``);
* loss per represented home = the paper's per-home DPC objective + W_HOT · hot-side excess, plus
  per feeder W_VFI · Σ_t mean_i |ΔV| + W_BAND · Σ_t Σ_r band excursion (dpc-feeder's weights);
* validation on fixed validation days of the training list and home seeds (the requests drawn
  as the agent draws them, the card's ``sampling``); the snapshot with the lowest dpc-feeder
  selection score (after imitation, then every ``val_every`` windows) is kept; the coordinator
  is validated on the same cells for the card and the learning curve.
"""

from __future__ import annotations

import copy
import datetime as dt
import hashlib
import json
import platform
import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gridhvac_env import observation as ob
from gridhvac_env.days import check_training_days
from gridhvac_env.grid.feeder import FeederError

from gridhvac_env.agents.dpc.coord_policy import (DEFAULT_IMITATE_ROUNDS, DEFAULT_IMITATE_STEPS, DEFAULT_SAMPLING,
                                                   EMBED_B, EMBED_W, N_EMBED, coord_probability, shipped_coord_dir,
                                                   systematic_w)
from gridhvac_env.agents.dpc.feeder_policy import (CARD_FILE, N_INPUTS, POLICY_FILE, clock_one_hot,
                                                    load_feeder_policy, policy_input, shipped_feeder_dir)
from gridhvac_env.agents.dpc.feeder_train import (DEADBAND_STYLE, TRAIN_HOME_SEED0, FeederTrainConfig, WindowActor,
                                                   WindowLoss, agent_actor, closed_loop_loss, config_dict, deadband_act,
                                                   layer_arrays, make_core, mlp_logit, plot_validation,
                                                   selection_score, validate)

DEFAULT_CPU_BUDGET_S = 1200.0
"""The shipped run's CPU budget (seconds of this process, 1 torch thread)."""
PEER_AGENT = "coordinator"
"""The rule controller of the track, validated on the same cells for the card and the curve."""
FINE_TUNE_LR = 5e-4
"""Adam step size: the start is a trained policy, so half dpc-feeder's."""
CURVE_FILE = "learning_curve.png"


class CoordPolicy(nn.Module):
    """Embedding N_INPUTS -> N_EMBED (ReLU), pooled per load; head [x, pool] -> hidden -> 1."""

    def __init__(self, feeder_arrays: dict[str, np.ndarray], seed: int):
        super().__init__()
        gen_state = torch.random.get_rng_state()
        torch.manual_seed(seed)
        self.embed = nn.Linear(N_INPUTS, N_EMBED, dtype=torch.float64)
        torch.random.set_rng_state(gen_state)
        n_layers = sum(1 for k in feeder_arrays if k.startswith("w"))
        sizes = [feeder_arrays[f"w{i}"].shape for i in range(n_layers)]
        layers = []
        with torch.no_grad():
            for i, (fan_in, fan_out) in enumerate(sizes):
                extra = N_EMBED if i == 0 else 0
                layer = nn.Linear(fan_in + extra, fan_out, dtype=torch.float64)
                layer.weight.zero_()
                layer.weight[:, :fan_in] = torch.as_tensor(feeder_arrays[f"w{i}"].T, dtype=torch.float64)
                layer.bias.copy_(torch.as_tensor(feeder_arrays[f"b{i}"], dtype=torch.float64))
                layers.append(layer)
        self.layers = nn.ModuleList(layers)

    def logit(self, x: torch.Tensor, group: torch.Tensor, weight: torch.Tensor, n_groups: int) -> torch.Tensor:
        """(rows,) logit of P(on) from `x` (rows, N_INPUTS), each row's load `group` and weight."""
        e = torch.relu(self.embed(x))
        total = torch.zeros((n_groups, e.shape[1]), dtype=e.dtype).index_add(0, group, e * weight[:, None])
        norm = torch.zeros(n_groups, dtype=e.dtype).index_add(0, group, weight).clamp_min(1e-12)
        return mlp_logit(self.layers, torch.cat([x, (total / norm[:, None])[group]], dim=1))

    def arrays(self) -> dict[str, np.ndarray]:
        """``embed_w, embed_b, w0, b0, ...`` float32 as :func:`coord_probability` reads them."""
        return {EMBED_W: self.embed.weight.detach().T.numpy().astype(np.float32).copy(),
                EMBED_B: self.embed.bias.detach().numpy().astype(np.float32).copy(), **layer_arrays(self.layers)}


def core_groups(core) -> tuple[np.ndarray, np.ndarray, int]:
    """(group (B n,), weight (B n,), n_groups) of a batched core: one group per load per sub-env."""
    return core._flat_load, np.tile(core.weight, core.batch_size), core.batch_size * core.n_loads


def draw_w(p: np.ndarray, obs: np.ndarray, group: np.ndarray, n_groups: int, uniform: np.ndarray,
           sampling: str, v_rng: np.random.Generator) -> np.ndarray:
    """W (rows,) of the agent's rule (coord_policy module docstring) for P(on) `p` (rows,) on
    observations `obs` (rows, OBS_DIM): `uniform` (rows,) itself when independent, else
    systematic over each load's strata with uniforms from `v_rng`."""
    if sampling == "independent":
        return uniform
    on, free = obs[:, ob.AC_ON] > 0.5, obs[:, ob.LOCKED] < 0.5
    q = np.where(free, np.where(on, 1.0 - p, p), 0.0)
    return systematic_w(q, on, group, v_rng.random((n_groups, 2)))


def coord_act(arrays: dict[str, np.ndarray], core, offsets: np.ndarray, uniform: np.ndarray, sampling: str,
              v_rng: np.random.Generator) -> np.ndarray:
    """Hard requests (B, n) of the numpy coordinated policy on the core's present observation."""
    obs = core.write_observation().reshape(-1, ob.OBS_DIM)
    x = policy_input(obs.astype(np.float64), clock_one_hot(core.minute, offsets))
    group, weight, n_groups = core_groups(core)
    p = coord_probability(arrays, x.astype(np.float32), group, weight, n_groups)
    w = draw_w(p, obs, group, n_groups, uniform, sampling, v_rng)
    return (w < p).reshape(core.batch_size, core.n_homes)


def policy_actor(arrays: dict[str, np.ndarray], sampling: str, seed: int):
    """The numpy policy as a validation actor (feeder_train.validate's signature); the load
    uniforms from a generator of `seed`, fresh for every actor."""
    v_rng = np.random.default_rng([seed, 7])
    return lambda core, offsets, uniform: coord_act(arrays, core, offsets, uniform, sampling, v_rng)


def coord_window_loss(policy: CoordPolicy, core, cfg: FeederTrainConfig, rng: np.random.Generator,
                      days: list[str], start: int, noise: torch.Generator, sampling: str = "independent"
                      ) -> WindowLoss:
    """dpc-feeder's :func:`~gridhvac_env.agents.dpc.feeder_train.closed_loop_loss` of the
    coordinated policy on `core`: the pooling runs over the rows of each feeder load of each
    sub-env, the uniforms W of the hard requests drawn by `sampling` (the agent's rule)."""
    group_np, weight_np, n_groups = core_groups(core)
    group, weight = torch.as_tensor(group_np), torch.as_tensor(weight_np, dtype=torch.float64)
    arrays = policy.arrays()
    draw = None if sampling == "independent" else (
        lambda p, obs, uniform: draw_w(p, obs, group_np, n_groups, uniform, sampling, rng))
    actor = WindowActor(act=lambda core, offsets, uniform: coord_act(arrays, core, offsets, uniform, sampling, rng),
                        logit=lambda x: policy.logit(x, group, weight, n_groups), draw=draw)
    return closed_loop_loss(actor, core, cfg, rng, days, start, noise=noise)


@dataclass
class CoordFit:
    """Best snapshot, its validation metrics, the learning curve and the run's counts."""

    arrays: dict[str, np.ndarray]
    best: dict
    deadband: dict[str, float]
    peer: dict[str, float]              # the coordinator on the same validation cells
    curve: list[dict] = field(default_factory=list)
    iterations: int = 0
    home_steps: int = 0
    skipped: list[dict] = field(default_factory=list)
    imitation: dict = field(default_factory=dict)
    cpu_s: float = 0.0
    wall_s: float = 0.0


def fit_coord_policy(cfg: FeederTrainConfig, feeder_arrays: dict[str, np.ndarray], seed: int, cpu_budget_s: float,
                     max_iterations: int | None = None, wall_budget_s: float | None = None,
                     progress: bool = True, sampling: str = "independent", imitate_steps: int = 0,
                     imitate_rounds: int = 0) -> CoordFit:
    """Train from `feeder_arrays` (a dpc-feeder policy), after `imitate_rounds` rounds of
    `imitate_steps` imitation steps of the coordinator (:mod:`~gridhvac_env.agents.dpc.coord_imitate`;
    0: none), until a budget or `max_iterations` is spent; the requests drawn by `sampling` in
    training and validation."""
    from gridhvac_env.agents.dpc.coord_imitate import WINDOW_MIN, imitate

    check_training_days(cfg.train_days + cfg.val_days)
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    rng = np.random.default_rng(seed)
    cores = [make_core(s, cfg.layout, [TRAIN_HOME_SEED0 + 100 * k + i for i in range(cfg.feeders_per_batch)])
             for k, s in enumerate(cfg.scenarios)]
    val_cores = [make_core(s, cfg.layout, [h for _ in cfg.val_days for h in cfg.val_home_seeds])
                 for s in cfg.scenarios]
    policy = CoordPolicy(feeder_arrays, seed)
    ref = validate(deadband_act, val_cores, cfg, seed)
    peer = validate(agent_actor(PEER_AGENT), val_cores, cfg, seed)
    if progress:
        print(f"  deadband {ref}\n  {PEER_AGENT} {peer}", file=sys.stderr, flush=True)
    home_steps, it, skipped, imitation = 0, 0, [], {}
    if imitate_steps > 0 and imitate_rounds > 0:
        init = validate(policy_actor(policy.arrays(), sampling, seed), val_cores, cfg, seed)
        imitation = imitate(policy, cores, cfg, rng, imitate_steps, imitate_rounds, sampling)
        imitation["init_validation"] = init
        home_steps = imitate_rounds * sum(WINDOW_MIN * c.batch_size * c.n_homes for c in cores)
        if progress:
            print(f"  init {init}\n  imitation {imitation['rounds']}", file=sys.stderr, flush=True)
    opt = torch.optim.Adam(policy.parameters(), lr=cfg.lr)
    noise = torch.Generator().manual_seed(seed + 1)

    def evaluate_now() -> dict:
        m = validate(policy_actor(policy.arrays(), sampling, seed), val_cores, cfg, seed)
        m.update(iteration=it, home_steps=home_steps, cpu_s=round(time.process_time() - t_cpu, 1),
                 score=selection_score(m, ref, cfg))
        if progress:
            print(f"  val {m}", file=sys.stderr, flush=True)
        return m

    def budget_left() -> bool:
        return (time.process_time() - t_cpu < cpu_budget_s and (max_iterations is None or it < max_iterations)
                and (wall_budget_s is None or time.perf_counter() - t_wall < wall_budget_s))

    curve = [evaluate_now()]
    best, best_arrays = curve[0], policy.arrays()
    while budget_left():
        core = cores[it % len(cores)]
        days = list(rng.choice(cfg.train_days, size=core.batch_size))
        start = int(rng.integers(*cfg.window_start_min))
        try:
            wl = coord_window_loss(policy, core, cfg, rng, days, start, noise, sampling)
        except (RuntimeError, FeederError) as exc:      # e.g. the torch RegControl's action queue full
            skipped.append({"iteration": it, "days": days, "start_minute": start, "error": str(exc)[:200]})
            it += 1
            continue
        opt.zero_grad(set_to_none=True)
        wl.total.backward()
        nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
        opt.step()
        it += 1
        home_steps += (cfg.burn_in_min + cfg.window_min) * core.batch_size * core.n_homes
        if progress:
            print(f"it {it} loss {float(wl.total):.2f} homes {float(wl.homes):.2f} vfi {float(wl.vfi):.4f} "
                  f"band {float(wl.band):.3f} cpu {time.process_time() - t_cpu:.0f}s", file=sys.stderr, flush=True)
        if it % cfg.val_every == 0 or not budget_left():
            m = evaluate_now()
            m.update(train_loss=float(wl.total), train_homes=float(wl.homes), train_vfi=float(wl.vfi),
                     train_band=float(wl.band))
            curve.append(m)
            if m["score"] < best["score"]:
                best, best_arrays = m, policy.arrays()
    return CoordFit(arrays=copy.deepcopy(best_arrays), best=best, deadband=ref, peer=peer, curve=curve, iterations=it,
                    home_steps=home_steps, skipped=skipped, imitation=imitation, cpu_s=time.process_time() - t_cpu,
                    wall_s=time.perf_counter() - t_wall)


def plot_curve(path: Path, curve: list[dict], ref: dict[str, float], peer: dict[str, float],
               start: dict[str, float] | None = None) -> None:
    """Validation VFI, taps and hot-side comfort against training home-steps (PNG), deadband and
    the coordinator dashed; `start`: the dpc-feeder start before imitation, at 0 home-steps."""
    plot_validation(path, curve, "dpc-coord", "tab:green", ("vfi_pu", "taps", "hot_deg_h"),
                    "training home-steps (imitation, then closed loop)",
                    "dpc-coord: validation (training-list days, torch feeder) while training",
                    (("deadband", ref, DEADBAND_STYLE), (PEER_AGENT, peer, {"color": "tab:purple", "ls": ":"})),
                    None if start is None else ("dpc-feeder (start)", start))


def write_readme(folder: Path, card: dict) -> None:
    """README.md of the weights folder, from the card."""
    run, best, ref, start = (card["run"], card["validation"]["best"], card["validation"]["deadband"],
                             card["validation"]["curve"][0])
    rel = lambda m, k: 100.0 * (m[k] / ref[k] - 1.0) if ref[k] else float("nan")  # noqa: E731
    row = lambda name, m: (f"| {name} | {m['vfi_pu']:.3e} ({rel(m, 'vfi_pu'):+.1f} %) | {m['taps']:.1f} "  # noqa: E731
                           f"({rel(m, 'taps'):+.1f} %) | {m['hot_deg_h']:.3f} |")
    lines = ["# `dpc-coord`: one learned controller per feeder load", "",
             "A DeepSets policy over the homes of each residential load (track `coordinated`), started from "
             f"the dpc-feeder policy `{card['init']['from']}` (sha256 {card['init']['sha256'][:12]}), "
             + (f"fitted to the coordinator's requests ({len(card['init']['imitation']['rounds'])} imitation "
                "rounds, DAgger after the first), " if card["init"].get("imitation") else "")
             + "then trained in closed loop through the batched torch feeder (see "
             "`agents/dpc/coord_policy.py`, `coord_imitate.py`, `coord_train.py`); requests drawn by "
             f"`{card['policy'].get('sampling', 'independent')}` sampling.", "",
             "Generated from `card.json` by `gridhvac train dpc-coord`.", "",
             f"* command: `{run['command']}`", f"* seed: {run['seed']}", f"* started (UTC): {run['started_utc']}",
             f"* CPU time: {run['cpu_s']:.0f} s, wall time {run['wall_s']:.0f} s, {run['threads']} torch thread(s)",
             f"* training: {card['training']['iterations']} iterations, {card['training']['home_steps']:,} home-steps",
             f"* selected snapshot: iteration {best['iteration']} ({best['home_steps']:,} home-steps)", "",
             "Validation (torch feeder, training-list days "
             f"{card['config']['val_days']}, home seeds {card['config']['val_home_seeds']}, minutes "
             f"{card['config']['val_window_min']} of day):", "",
             "| | VFI (p.u./min) | taps per feeder-window | hot °C·h per home-day |", "|---|---:|---:|---:|",
             f"| deadband | {ref['vfi_pu']:.3e} | {ref['taps']:.1f} | {ref['hot_deg_h']:.3f} |",
             row(PEER_AGENT, card["validation"][PEER_AGENT]),
             *([row("dpc-feeder (the start)", card["init"]["imitation"]["init_validation"])]
               if card["init"].get("imitation") else []),
             row("after imitation" if card["init"].get("imitation") else "start (= dpc-feeder)", start),
             row("dpc-coord (selected)", best), "",
             f"Learning curve: `{CURVE_FILE}`."]
    (folder / "README.md").write_text("\n".join(lines) + "\n")


def command_line(args) -> str:
    """The `gridhvac train dpc-coord ...` line that reproduces `args` (defaults omitted)."""
    parts = ["gridhvac", "train", "dpc-coord"]
    if args.seed != 0:
        parts += ["--seed", str(args.seed)]
    for flag, value in (("--out", args.out), ("--init-from", args.init_from), ("--cpu-budget-s", args.cpu_budget_s),
                        ("--wall-budget-s", args.wall_budget_s), ("--iterations", args.iterations),
                        ("--feeders", args.feeders), ("--val-every", args.val_every)):
        if value is not None:
            parts += [flag, str(value)]
    for flag, value, default in (("--imitate-steps", args.imitate_steps, DEFAULT_IMITATE_STEPS),
                                 ("--imitate-rounds", args.imitate_rounds, DEFAULT_IMITATE_ROUNDS)):
        if value != default:
            parts += [flag, str(value)]
    if args.sampling != DEFAULT_SAMPLING:
        parts += ["--sampling", args.sampling]
    if args.threads != 1:
        parts += ["--threads", str(args.threads)]
    return shlex.join(parts)


def train_coord(args) -> int:
    """`gridhvac train dpc-coord`: fit, write policy.npz, card.json, the curve and README.md; print a summary."""
    from gridhvac_env._version import __version__
    from gridhvac_env.evaluation.outputs import json_text

    budget = DEFAULT_CPU_BUDGET_S if args.cpu_budget_s is None else float(args.cpu_budget_s)
    wall = args.wall_budget_s
    for flag, value, ok in (("--cpu-budget-s", budget, budget > 0),
                            ("--wall-budget-s", wall, wall is None or wall > 0),
                            ("--iterations", args.iterations, args.iterations is None or args.iterations >= 0),
                            ("--feeders", args.feeders, args.feeders is None or args.feeders >= 1),
                            ("--val-every", args.val_every, args.val_every is None or args.val_every >= 1),
                            ("--threads", args.threads, args.threads >= 1),
                            ("--imitate-steps", args.imitate_steps, args.imitate_steps >= 0),
                            ("--imitate-rounds", args.imitate_rounds, args.imitate_rounds >= 0)):
        if not ok:
            raise ValueError(f"{flag} must be positive, got {value}")
    init_dir = shipped_feeder_dir() if args.init_from is None else Path(args.init_from)
    feeder_arrays, _ = load_feeder_policy(init_dir)
    torch.set_num_threads(args.threads)
    cfg = FeederTrainConfig(lr=FINE_TUNE_LR)
    if args.feeders is not None:
        cfg.feeders_per_batch = int(args.feeders)
    if args.val_every is not None:
        cfg.val_every = int(args.val_every)
    started = dt.datetime.now(dt.timezone.utc)
    fit = fit_coord_policy(cfg, feeder_arrays, args.seed, budget, args.iterations, args.wall_budget_s,
                           progress=not args.no_progress, sampling=args.sampling, imitate_steps=args.imitate_steps,
                           imitate_rounds=args.imitate_rounds)
    out = Path(args.out) if args.out is not None else shipped_coord_dir()
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / POLICY_FILE, **fit.arrays)
    init_file = init_dir / POLICY_FILE
    card = {"agent": "dpc-coord", "track": "coordinated",
            "policy": {"inputs": N_INPUTS, "embed": N_EMBED, "pool": "weighted mean over the load's homes",
                       "sampling": args.sampling,
                       "hidden": [int(v.shape[1]) for k, v in sorted(fit.arrays.items()) if k[0] == "w"][:-1],
                       "output": "sigmoid: P(AC on); U < p"},
            "init": {"from": ("agents/dpc/weights/feeder/policy.npz (shipped dpc-feeder)" if args.init_from is None
                              else str(init_file)),
                     "sha256": hashlib.sha256(init_file.read_bytes()).hexdigest(), "imitation": fit.imitation},
            "config": config_dict(cfg),
            "training": {"iterations": fit.iterations, "home_steps": fit.home_steps, "cpu_budget_s": budget,
                         "wall_budget_s": args.wall_budget_s, "max_iterations": args.iterations,
                         "skipped_windows": fit.skipped},
            "validation": {"best": fit.best, "deadband": fit.deadband, PEER_AGENT: fit.peer, "curve": fit.curve},
            "run": {"command": command_line(args), "seed": args.seed,
                    "started_utc": started.isoformat(timespec="seconds"), "cpu_s": round(fit.cpu_s, 1),
                    "wall_s": round(fit.wall_s, 1), "threads": args.threads, "package_version": __version__,
                    "torch_version": torch.__version__, "numpy_version": np.__version__,
                    "python": platform.python_version(), "machine": platform.machine()}}
    (out / CARD_FILE).write_text(json.dumps(card, indent=2, sort_keys=True) + "\n")
    plot_curve(out / CURVE_FILE, fit.curve, fit.deadband, fit.peer, fit.imitation.get("init_validation"))
    write_readme(out, card)
    print(json_text({"out": str(out), "iterations": fit.iterations, "home_steps": fit.home_steps,
                     "cpu_s": round(fit.cpu_s, 1), "wall_s": round(fit.wall_s, 1), "validation_best": fit.best,
                     "validation_deadband": fit.deadband, f"validation_{PEER_AGENT}": fit.peer}), end="")
    return 0
