"""scripts/make_archetypes.py regenerates the shipped archetype table byte for byte."""

import runpy
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "make_archetypes.py"


def test_make_archetypes_check_passes():
    mod = runpy.run_path(str(SCRIPT))
    assert mod["main"](["--check"]) == 0


def test_rows_follow_rules():
    mod = runpy.run_path(str(SCRIPT))
    rows = mod["rows"]()
    assert len(rows) == 18 and [r[0] for r in rows] == list(range(18))
    cap = {r[1]: r[11] for r in rows}
    assert cap["single_14x56_energystar"] == 5.275     # 784 ft2 / 650 -> 1.2 ton, floored at 1.5 ton
