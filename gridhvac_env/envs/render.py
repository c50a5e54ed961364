"""``render_mode="rgb_array"``: a cheap numpy frame (no matplotlib) of the current minute.

Top half: one bar per feeder node, height = voltage on a 0.90-1.10 p.u. scale, green inside
the ANSI range (grey lines at 0.95 and 1.05 p.u.), red outside. Bottom half: one bar per
home (sub-sampled to the frame width), height = indoor temperature on a 15-35 °C scale, blue
while its AC runs, orange while off.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gridhvac_env.constants import ANSI_HIGH_PU, ANSI_LOW_PU

if TYPE_CHECKING:
    from gridhvac_env.sim.core import CoSimulation

FRAME_HEIGHT = 240
FRAME_WIDTH = 480
V_SCALE_PU = (0.90, 1.10)
T_SCALE_C = (15.0, 35.0)
_GREEN, _RED = np.array([40, 160, 60], np.uint8), np.array([210, 40, 40], np.uint8)
_BLUE, _ORANGE = np.array([40, 90, 200], np.uint8), np.array([230, 140, 30], np.uint8)
_GREY = np.array([120, 120, 120], np.uint8)


def _bars(fraction: np.ndarray, colors: np.ndarray, height: int, width: int) -> np.ndarray:
    """(height, width, 3) uint8 bar chart of `fraction` (k,) in [0, 1] with colors (k, 3)."""
    k = len(fraction)
    item = np.arange(width) * k // width
    bar_h = np.round(np.clip(fraction, 0.0, 1.0)[item] * height)
    filled = np.arange(height)[:, None] >= (height - bar_h)[None, :]
    img = np.full((height, width, 3), 255, np.uint8)
    img[filled] = np.broadcast_to(colors[item][None, :, :], (height, width, 3))[filled]
    return img


def _hline(img: np.ndarray, fraction: float) -> None:
    row = int(round((1.0 - fraction) * (img.shape[0] - 1)))
    img[row, :] = _GREY


def render_frame(core: CoSimulation) -> np.ndarray:
    """(FRAME_HEIGHT, FRAME_WIDTH, 3) uint8 frame of the current feeder and homes."""
    half = FRAME_HEIGHT // 2
    lo, hi = V_SCALE_PU
    v = core.feeder.voltages_pu()
    inside = (v >= ANSI_LOW_PU) & (v <= ANSI_HIGH_PU)
    top = _bars((v - lo) / (hi - lo), np.where(inside[:, None], _GREEN, _RED), half, FRAME_WIDTH)
    _hline(top, (ANSI_LOW_PU - lo) / (hi - lo))
    _hline(top, (ANSI_HIGH_PU - lo) / (hi - lo))
    tlo, thi = T_SCALE_C
    temps = (core.t_air_c - tlo) / (thi - tlo)
    bottom = _bars(temps, np.where(core.ac_on[:, None], _BLUE, _ORANGE), half, FRAME_WIDTH)
    frame = np.concatenate([top, bottom], axis=0)
    frame[half - 1, :] = 0
    return frame
