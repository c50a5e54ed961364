"""PNG figures of the DPC report (matplotlib, Agg backend; nothing is shown on screen)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from gridhvac_env.agents.dpc.models import StackedMLP  # noqa: E402


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def node_prediction(path: Path, predicted_c: np.ndarray, actual_c: np.ndarray, archetype: int,
                    horizon: int) -> Path:
    """Fig. 5 style: back-to-back 30-minute NODE rollouts vs the simulated indoor temperature."""
    fig, ax = plt.subplots(figsize=(10, 3.6))
    minutes = np.arange(actual_c.size)
    ax.plot(minutes, actual_c, color="tab:purple", lw=1.2, label="actual (home simulator)")
    ax.plot(minutes, predicted_c, color="tab:blue", lw=0.9, label=f"NODE, restarted every {horizon} min")
    ax.set_xlabel("minute of the concatenated test days (windows of 30 min)")
    ax.set_ylabel("indoor temperature (°C)")
    ax.set_title(f"Thermal NODE on the held-out test days, archetype {archetype}")
    ax.legend(loc="upper left")
    return _save(fig, path)


def node_error_bars(path: Path, archetypes: list[int], mae_pct: np.ndarray, target_pct: float) -> Path:
    """NODE 30-minute MAE (%) per archetype against the paper's 2.7 % mean."""
    fig, ax = plt.subplots(figsize=(8, 3.4))
    ax.bar([str(a) for a in archetypes], mae_pct, color="tab:blue")
    ax.axhline(target_pct, color="tab:red", ls="--", label=f"paper's mean ({target_pct} %)")
    ax.axhline(float(np.mean(mae_pct)), color="k", ls=":", label=f"our mean ({np.mean(mae_pct):.2f} %)")
    ax.set_xlabel("archetype")
    ax.set_ylabel("30-min MAE (% of mean T_in)")
    ax.legend()
    return _save(fig, path)


def classifier_vs_label(path: Path, classifier: StackedMLP, archetype: int, n: int = 200, seed: int = 0) -> Path:
    """Fig. 6 style: classifier output (HVAC mode) vs the rounding label on random inputs."""
    gen = torch.Generator().manual_seed(seed)
    x = torch.rand(1, n, 1, generator=gen)
    model = StackedMLP.from_arrays([classifier.arrays(0)], classifier.hidden, classifier.output)
    with torch.no_grad():
        y = model(x)[0, :, 0].numpy()
    xs = x[0, :, 0].numpy()
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(np.round(xs), color="tab:purple", marker="o", ms=3, lw=0, label="label round(x)")
    ax.plot(y, color="tab:blue", marker=".", ms=4, lw=0.6, label="classifier output")
    ax.set_xlabel("sample (random policy output x in [0, 1])")
    ax.set_ylabel("HVAC mode (off 0, on 1)")
    ax.set_title(f"Rounding classifier, archetype {archetype}")
    ax.legend(loc="center right")
    return _save(fig, path)


def closed_loop_day(path: Path, traces: dict) -> Path:
    """One test day on the home simulator: DPC vs deadband (T_in, band, AC, PV signal)."""
    fig, axes = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    hours = np.arange(traces["dpc"]["t_air_c"].size) / 60.0
    for name, color in (("deadband", "tab:gray"), ("dpc", "tab:orange")):
        tr = traces[name]
        axes[0].plot(hours, tr["t_air_c"], color=color, lw=1, label=name)
        axes[1].plot(hours, tr["ac_on"] + (0.02 if name == "dpc" else 0.0), color=color, lw=0.8, label=f"AC {name}")
    tr = traces["dpc"]
    axes[0].plot(hours, tr["low_c"], "k--", lw=0.7, label="comfort band")
    axes[0].plot(hours, tr["high_c"], "k--", lw=0.7)
    axes[1].fill_between(hours, 0, tr["pv_signal"], color="gold", alpha=0.4, label="PV signal")
    axes[0].set_ylabel("indoor (°C)")
    axes[1].set_ylabel("on / signal")
    axes[1].set_xlabel("hour of day")
    axes[0].set_title(f"Closed loop on the home simulator: archetype {tr['archetype']}, day {tr['day']}")
    axes[0].legend(loc="upper left", fontsize=8)
    axes[1].legend(loc="upper left", fontsize=8)
    return _save(fig, path)
