"""Regenerate gridhvac_env/data/manufactured_home_archetypes.csv (18 manufactured-home archetypes).

6 floor plans x 3 efficiency levels; every value follows from the rules in the CSV header
(kept verbatim below as HEADER). Sources of the ranges:

* HUD Manufactured Home Construction and Safety Standards, 24 CFR 3280.506 (Uo-value Zone 3
  limit 0.079 Btu/(h ft2 F), which includes Colorado);
* GridLAB-D residential house_e defaults (thermal mass 2 Btu/(F ft2), latent_load_fraction 0.3);
* ANSI/RESNET 301 default blower power 0.58 W/cfm (PSC motors);
* floor plans, ACH, glazing, EER and ft2/ton sizing: typical published values, our choice.

Rounding (as in the shipped table): floor and envelope areas from the exact ft2 values, then to
0.1 m2; window area = fraction x rounded floor area, to 0.1 m2; AC tons = ft2 / (ft2 per ton)
rounded to the nearest 0.5 ton, at least 1.5 ton; kW = tons x 12000 Btu/h, to 0.001 kW.

Usage, from the repository root::

    python scripts/make_archetypes.py [--check]

``--check`` writes nothing and exits 1 if the regenerated text differs from the shipped file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "gridhvac_env" / "data" / "manufactured_home_archetypes.csv"

FT = 0.3048                  # m per ft
W_PER_BTUH = 0.29307107      # W per Btu/h
W_M2K_PER_BTU = 5.678263     # W/(m2 K) per Btu/(h ft2 F)

# (width class, width ft, length ft, wall height ft)
PLANS = [("single", 14, 56, 7.5), ("single", 14, 70, 7.5), ("single", 16, 76, 7.5),
         ("double", 24, 48, 8.0), ("double", 28, 56, 8.0), ("double", 32, 68, 8.0)]
# name, Uo Btu/(h ft2 F), ACH, window fraction, SHGC, mass kJ/(K m2), ft2/ton, EER, W/cfm
LEVELS = [("hud1994", 0.079, 0.6, 0.12, 0.65, 30.0, 500, 8.9, 0.50),
          ("improved", 0.068, 0.45, 0.13, 0.45, 35.0, 550, 11.0, 0.45),
          ("energystar", 0.058, 0.35, 0.14, 0.30, 40.0, 650, 12.5, 0.30)]
CFM_PER_TON = 400.0
SENSIBLE_FRACTION = 0.9
EER_PER_COP = 3.412

HEADER = """\
# 18 building-model archetypes of US manufactured homes (GridHVAC), one row each; SI units in column names.
# Made for GridHVAC from published ranges (no copied data):
# - sizes: common single-wide (14x56, 14x70, 16x76 ft) and double-wide (24x48, 28x56, 32x68 ft) floor plans; wall height 7.5 / 8 ft.
# - u_o_w_m2k: overall envelope coefficient Uo (walls+ceiling+floor+windows, per envelope area, no infiltration),
#   at or below the HUD code limit for Uo-value Zone 3 (which includes Colorado), 24 CFR 3280.506: 0.079 Btu/(h ft2 F) = 0.4486 W/(m2 K);
#   three efficiency levels: HUD minimum (0.079), improved (0.068), ENERGY STAR-like (0.058).
# - ach_natural: natural infiltration, air changes per hour (0.6 / 0.45 / 0.35 by level; typical values, our choice).
# - window_area_m2: 12-14 % of floor area; shgc: clear double 0.65 / low-e 0.45 / spectrally selective 0.30.
# - mass_kj_per_k_m2: interior thermal mass per floor area (kJ/(K m2)); GridLAB-D house_e default is 2 Btu/(F ft2) = 40.9 kJ/(K m2); light manufactured homes 30-40.
# - ac_capacity_kw: rated total cooling capacity at 95 F outdoor (kW thermal), sized by rule of thumb 500/550/650 ft2 per ton, >= 1.5 ton.
# - ac_cop: rated COP at 95 F = EER/3.412 (EER 8.9 / 11.0 / 12.5, i.e. about SEER 10 / 13 / 15).
# - fan_kw: blower power at 400 cfm/ton and 0.50 / 0.45 / 0.30 W/cfm (PSC vs ECM motors; ANSI/RESNET 301 default 0.58 W/cfm for PSC).
# - ac_sensible_fraction: sensible share of the cooling capacity (0.9: dry Colorado climate; GridLAB-D default latent_load_fraction 0.3 -> 0.77 for humid climates).
"""
COLUMNS = ["archetype", "name", "width", "floor_area_m2", "wall_height_m", "envelope_area_m2",
           "u_o_w_m2k", "ach_natural", "window_area_m2", "shgc", "mass_kj_per_k_m2",
           "ac_capacity_kw", "ac_cop", "fan_kw", "ac_sensible_fraction"]


def rows() -> list[list]:
    """The 18 rows, level-major (3 levels x 6 plans)."""
    out = []
    for level, uo, ach, win_frac, shgc, mass, ft2_per_ton, eer, w_per_cfm in LEVELS:
        for width, w_ft, l_ft, h_ft in PLANS:
            floor_ft2 = w_ft * l_ft
            envelope_ft2 = 2 * floor_ft2 + 2 * (w_ft + l_ft) * h_ft    # floor + ceiling + walls
            floor_m2 = round(floor_ft2 * FT**2, 1)
            tons = max(1.5, round(2 * floor_ft2 / ft2_per_ton) / 2)
            out.append([len(out), f"{width}_{w_ft}x{l_ft}_{level}", width, floor_m2,
                        round(h_ft * FT, 3), round(envelope_ft2 * FT**2, 1),
                        round(uo * W_M2K_PER_BTU, 4), ach, round(win_frac * floor_m2, 1), shgc,
                        mass, round(tons * 12000 * W_PER_BTUH / 1000, 3),
                        round(eer / EER_PER_COP, 3),
                        round(tons * CFM_PER_TON * w_per_cfm / 1000, 3), SENSIBLE_FRACTION])
    return out


def render() -> str:
    """Full CSV text: header comments, column names, rows (floats as Python repr)."""
    lines = [",".join(COLUMNS)] + [",".join(str(v) for v in r) for r in rows()]
    return HEADER + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the shipped file differs")
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        same = OUT.read_bytes() == text.encode("ascii")
        print(f"{OUT.relative_to(REPO)}: {'up to date' if same else 'DIFFERS from regenerated text'}")
        return 0 if same else 1
    OUT.write_bytes(text.encode("ascii"))
    print(f"wrote {OUT.relative_to(REPO)} ({len(rows())} archetypes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
