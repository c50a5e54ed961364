"""Shipped DPC weights: one NPZ of plain float32 arrays and one JSON card per archetype.

``weights/archetype_07.npz`` holds the three networks of archetype 7 (``node_w0 ...``,
``classifier_w0 ...``, ``policy_w0 ...``, weights as (fan_in, fan_out)), its temperature
normalization (``t_low_c``, ``t_high_c``) and whether the NODE takes GHI (``use_ghi``).
``archetype_07.json`` is its card (seed, epochs, wall time, validation/test errors, package
version, command line). No pickles: loading never executes code.

A DPC variant that trains its own policy (:mod:`.variants`) keeps it in
``weights/<variant>/policy_07.npz`` (policy arrays only, with the normalization and the sha256
of the NODE and classifier it was trained through) + ``policy_07.json`` (card); every variant
folder has a ``variant.json`` (what the run did, or that the variant runs the default policy).
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gridhvac_env.paths import agents_dir

from gridhvac_env.agents.dpc.spec import CLASSIFIER_HIDDEN, NODE_HIDDEN, POLICY_HIDDEN, POLICY_INPUTS

BLOCKS: tuple[str, str, str] = ("node", "classifier", "policy")
WEIGHTS_FORMAT = 1


def shipped_weights_dir() -> Path:
    """Folder of the weights shipped with the package."""
    return agents_dir() / "dpc" / "weights"


def weights_path(folder: str | Path, archetype: int) -> Path:
    """NPZ path of `archetype` in `folder`."""
    return Path(folder) / f"archetype_{int(archetype):02d}.npz"


def card_path(folder: str | Path, archetype: int) -> Path:
    """JSON card path of `archetype` in `folder`."""
    return Path(folder) / f"archetype_{int(archetype):02d}.json"


def expected_shapes(use_ghi: bool, policy_inputs: int = POLICY_INPUTS) -> dict[str, tuple[int, ...]]:
    """Array name -> shape of a complete archetype file (Table II sizes; a variant's policy may
    read `policy_inputs` inputs)."""
    sizes = {"node": (3 + int(use_ghi), *NODE_HIDDEN, 1),
             "classifier": (1, *CLASSIFIER_HIDDEN, 1),
             "policy": (policy_inputs, *POLICY_HIDDEN, 1)}
    out: dict[str, tuple[int, ...]] = {}
    for block, s in sizes.items():
        for i, (fi, fo) in enumerate(zip(s[:-1], s[1:])):
            out[f"{block}_w{i}"] = (fi, fo)
            out[f"{block}_b{i}"] = (fo,)
    return out


@dataclass(frozen=True)
class ArchetypeWeights:
    """The trained DPC of one archetype."""

    archetype: int
    node: dict[str, np.ndarray]        # w0, b0, w1, b1, w2, b2
    classifier: dict[str, np.ndarray]
    policy: dict[str, np.ndarray]
    t_low_c: float                     # °C mapped to 0 by the model normalization
    t_high_c: float                    # °C mapped to 1
    use_ghi: bool                      # NODE has GHI as an extra input

    def save(self, folder: str | Path, card: dict) -> tuple[Path, Path]:
        """Write the NPZ and the JSON card; returns both paths."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        arrays = {f"{b}_{k}": np.asarray(v, dtype=np.float32)
                  for b in BLOCKS for k, v in getattr(self, b).items()}
        arrays.update(t_low_c=np.float64(self.t_low_c), t_high_c=np.float64(self.t_high_c),
                      use_ghi=np.bool_(self.use_ghi), archetype=np.int64(self.archetype),
                      weights_format=np.int64(WEIGHTS_FORMAT))
        npz = weights_path(folder, self.archetype)
        np.savez(npz, **arrays)
        js = card_path(folder, self.archetype)
        js.write_text(json.dumps(card, indent=2, sort_keys=True) + "\n")
        return npz, js


def load_archetype(archetype: int, folder: str | Path | None = None) -> ArchetypeWeights:
    """Read archetype `archetype` (shipped weights by default); ValueError naming the file if
    it is missing, not a readable NPZ, lacks an array, has a wrong shape, or holds a
    non-finite value (NaN weights would make those homes silently never cool)."""
    folder = shipped_weights_dir() if folder is None else Path(folder)
    path = weights_path(folder, archetype)
    if not path.is_file():
        raise ValueError(f"no DPC weights for archetype {archetype} in {folder} "
                         "(train them with `gridhvac train dpc --archetypes ...`)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{path}: not a readable DPC weights file ({type(exc).__name__}: {exc}); "
                         "reinstall the package or retrain with `gridhvac train dpc`") from None
    return _weights_from_arrays(arrays, path)


def _weights_from_arrays(z: dict[str, np.ndarray], path: Path,
                         policy_inputs: int = POLICY_INPUTS) -> ArchetypeWeights:
    """Check the arrays of one NPZ (names, shapes, finiteness) and build the weights."""
    scalars = ("use_ghi", "archetype", "t_low_c", "t_high_c")
    missing = [k for k in scalars if k not in z]
    if missing:
        raise ValueError(f"{path}: arrays missing: {missing}")
    if "weights_format" in z and int(z["weights_format"]) != WEIGHTS_FORMAT:
        raise ValueError(f"{path}: weights format {int(z['weights_format'])}, this package reads "
                         f"{WEIGHTS_FORMAT}")
    use_ghi = bool(z["use_ghi"])
    want = expected_shapes(use_ghi, policy_inputs)
    bad = {k: (z[k].shape if k in z else None) for k, s in want.items()
           if k not in z or z[k].shape != s}
    if bad:
        raise ValueError(f"{path}: arrays missing or of the wrong shape: {bad}")
    not_finite = [k for k in [*want, "t_low_c", "t_high_c"]
                  if not np.all(np.isfinite(z[k].astype(np.float64)))]
    if not_finite:
        raise ValueError(f"{path}: non-finite values (NaN or inf) in {not_finite}")
    t_low, t_high = float(z["t_low_c"]), float(z["t_high_c"])
    if not t_low < t_high:
        raise ValueError(f"{path}: t_low_c {t_low} must be below t_high_c {t_high}")
    blocks = {b: {k.split("_", 1)[1]: z[k].astype(np.float32) for k in want if k.startswith(b + "_")}
              for b in BLOCKS}
    return ArchetypeWeights(archetype=int(z["archetype"]), t_low_c=t_low, t_high_c=t_high,
                            use_ghi=use_ghi, **blocks)


def load_card(archetype: int, folder: str | Path | None = None) -> dict:
    """The JSON card of `archetype` (shipped by default)."""
    folder = shipped_weights_dir() if folder is None else Path(folder)
    path = card_path(folder, archetype)
    if not path.is_file():
        raise ValueError(f"no DPC card for archetype {archetype} in {folder}")
    try:
        card = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable DPC card ({exc})") from None
    if not isinstance(card, dict):
        raise ValueError(f"{path}: a DPC card must be a JSON object, got {type(card).__name__}")
    return card


def write_weights_readme(folder: str | Path | None = None) -> Path:
    """Write ``README.md`` in `folder` summarizing the cards found there (run, seed, time, errors)."""
    folder = shipped_weights_dir() if folder is None else Path(folder)
    cards = [json.loads(p.read_text()) for p in sorted(folder.glob("archetype_*.json"))]
    if not cards:
        raise ValueError(f"no DPC cards in {folder}")
    runs = {json.dumps(c["run"], sort_keys=True) for c in cards}
    lines = ["# Shipped DPC weights", "",
             "One `archetype_XX.npz` (float32 arrays: NODE, classifier, policy, normalization) and one",
             "`archetype_XX.json` card per building archetype, written by the command below. This file is",
             "generated from the cards (`gridhvac_env.agents.dpc.store.write_weights_readme`).", ""]
    for r in sorted(runs):
        run = json.loads(r)
        lines += [f"* command: `{run['command']}`", f"* seed: {run['seed']}",
                  f"* started (UTC): {run['started_utc']}",
                  f"* wall time, all {len(run['archetypes_in_run'])} archetypes together: "
                  f"{run['wall_s_total']:.0f} s ({run['wall_s_total'] / 60:.1f} min; data {run['wall_s_data']:.0f} s), "
                  f"{run['threads']} torch thread(s) on the project's 2-core machine",
                  f"* versions: gridhvac-env {run['package_version']}, torch {run['torch_version']}, "
                  f"numpy {run['numpy_version']}, Python {run['python']}", ""]
    lines += ["| archetype | NODE 30-min MAE (°C) | MAE (%) | MAE at 30 min (°C) | classifier distance | "
              "NODE / policy best epoch |", "|---|---|---|---|---|---|"]
    for c in cards:
        t, e = c["test"], c["epochs"]
        lines.append(f"| {c['archetype']} {c['archetype_name']} | {t['node_mae_c']:.3f} | {t['node_mae_pct']:.2f} | "
                     f"{t['node_mae_c_at_30min']:.3f} | {t['classifier_mean_distance']:.4f} | "
                     f"{e['node']['best_epoch']} / {e['policy']['best_epoch']} |")
    mae_c = sum(c["test"]["node_mae_c"] for c in cards) / len(cards)
    mae_p = sum(c["test"]["node_mae_pct"] for c in cards) / len(cards)
    lines += ["", f"Mean over {len(cards)} archetypes: {mae_c:.3f} °C, {mae_p:.2f} % "
              "(% = 100 · MAE / mean |T_in|; held-out test days, a rollout from every minute).", ""]
    path = folder / "README.md"
    path.write_text("\n".join(lines))
    return path


# -- variants ---------------------------------------------------------------------------------
VARIANT_CARD = "variant.json"


def variant_weights_dir(variant: str) -> Path:
    """Folder of a variant's shipped policy and cards (``weights/<variant>``)."""
    return shipped_weights_dir() / variant


def policy_path(folder: str | Path, archetype: int) -> Path:
    """NPZ path of a variant policy of `archetype` in `folder`."""
    return Path(folder) / f"policy_{int(archetype):02d}.npz"


def policy_card_path(folder: str | Path, archetype: int) -> Path:
    """JSON card path of a variant policy of `archetype` in `folder`."""
    return Path(folder) / f"policy_{int(archetype):02d}.json"


def base_sha256(w: ArchetypeWeights) -> str:
    """sha256 of the NODE and classifier arrays and the normalization of `w` (what a variant
    policy was trained through)."""
    h = hashlib.sha256()
    for block in ("node", "classifier"):
        for k in sorted(getattr(w, block)):
            h.update(f"{block}_{k}".encode())
            h.update(np.ascontiguousarray(getattr(w, block)[k], dtype=np.float32).tobytes())
    h.update(np.array([w.t_low_c, w.t_high_c, float(w.use_ghi)], dtype=np.float64).tobytes())
    return h.hexdigest()


def save_variant_policy(folder: str | Path, variant: str, w: ArchetypeWeights, card: dict) -> tuple[Path, Path]:
    """Write the policy of `w` (trained through w's NODE and classifier) and its card."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arrays = {f"policy_{k}": np.asarray(v, dtype=np.float32) for k, v in w.policy.items()}
    arrays.update(t_low_c=np.float64(w.t_low_c), t_high_c=np.float64(w.t_high_c),
                  archetype=np.int64(w.archetype), weights_format=np.int64(WEIGHTS_FORMAT),
                  variant=np.array(variant), base_sha256=np.array(base_sha256(w)))
    npz = policy_path(folder, w.archetype)
    np.savez(npz, **arrays)
    js = policy_card_path(folder, w.archetype)
    js.write_text(json.dumps(card, indent=2, sort_keys=True) + "\n")
    return npz, js


def load_variant_archetype(variant: str, policy_inputs: int, archetype: int, folder: str | Path | None = None,
                           base_folder: str | Path | None = None) -> ArchetypeWeights:
    """The NODE and classifier of `base_folder` (shipped default by default) with the policy of
    `variant` from `folder` (default ``weights/<variant>``). ValueError naming the file if the
    policy is missing, unreadable, of the wrong shape or non-finite, trained for another
    variant, or trained through other NODE/classifier arrays than the base's."""
    base = load_archetype(archetype, base_folder)
    folder = variant_weights_dir(variant) if folder is None else Path(folder)
    path = policy_path(folder, archetype)
    retrain = f"retrain with `gridhvac train dpc --variant {variant}`"
    if not path.is_file():
        raise ValueError(f"no DPC {variant!r} policy for archetype {archetype} in {folder} ({retrain})")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{path}: not a readable DPC policy file ({type(exc).__name__}: {exc}); {retrain}") from None
    missing = [k for k in ("variant", "base_sha256", "t_low_c", "t_high_c", "archetype") if k not in arrays]
    if missing:
        raise ValueError(f"{path}: arrays missing: {missing}")
    if str(arrays["variant"]) != variant:
        raise ValueError(f"{path}: a policy of variant {str(arrays['variant'])!r}, not {variant!r}")
    if int(arrays["archetype"]) != int(archetype):
        raise ValueError(f"{path}: holds archetype {int(arrays['archetype'])}, not {archetype}")
    if str(arrays["base_sha256"]) != base_sha256(base):
        raise ValueError(f"{path}: trained through other NODE/classifier weights than those of "
                         f"{base_folder or shipped_weights_dir()} (sha256 differs); {retrain}")
    merged = {f"{b}_{k}": v for b in ("node", "classifier") for k, v in getattr(base, b).items()}
    merged.update({k: v for k, v in arrays.items() if k.startswith("policy_")})
    merged.update(use_ghi=np.bool_(base.use_ghi), archetype=arrays["archetype"],
                  t_low_c=arrays["t_low_c"], t_high_c=arrays["t_high_c"])
    if "weights_format" in arrays:
        merged["weights_format"] = arrays["weights_format"]
    return _weights_from_arrays(merged, path, policy_inputs)


def write_variant_readme(folder: str | Path) -> Path:
    """Write ``README.md`` in a variant folder from its ``variant.json`` and policy cards."""
    folder = Path(folder)
    meta_path = folder / VARIANT_CARD
    if not meta_path.is_file():
        raise ValueError(f"no {VARIANT_CARD} in {folder}")
    meta = json.loads(meta_path.read_text())
    run = meta["run"]
    lines = [f"# DPC variant `{meta['variant']}` (agent `{meta['agent']}`)", "", meta["summary"], "",
             "Generated from the cards (`gridhvac_env.agents.dpc.store.write_variant_readme`).", "",
             f"* command: `{run['command']}`", f"* seed: {run['seed']}",
             f"* started (UTC): {run['started_utc']}",
             f"* wall time: {run['wall_s_total']:.0f} s ({run['wall_s_total'] / 60:.1f} min; data "
             f"{run['wall_s_data']:.0f} s), {run['threads']} torch thread(s) on the project's shared 2-core machine",
             f"* versions: gridhvac-env {run['package_version']}, torch {run['torch_version']}, "
             f"numpy {run['numpy_version']}, Python {run['python']}",
             f"* policy: {meta['policy']}", ""]
    cards = [json.loads(p.read_text()) for p in sorted(folder.glob("policy_*.json"))]
    if cards:
        keys = list(cards[0]["test"])
        lines += ["| archetype | policy best epoch | " + " | ".join(keys) + " |",
                  "|---|---|" + "---|" * len(keys)]
        for c in cards:
            lines.append(f"| {c['archetype']} {c['archetype_name']} | {c['epochs']['policy']['best_epoch']} | "
                         + " | ".join(f"{c['test'][k]:.4g}" for k in keys) + " |")
        lines.append("")
    path = folder / "README.md"
    path.write_text("\n".join(lines))
    return path
