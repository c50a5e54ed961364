"""Write ``constraints.txt``: the exact versions of every package installed beside GridHVAC.

Run it in the venv the shipped results were made in (``pip install -e ".[test]"``), then
commit the file: ``python scripts/lock_versions.py``. CI and the README's test command install
with ``-c constraints.txt``, so they resolve these versions. Local version labels are dropped
(``torch==2.13.0``, not ``2.13.0+cpu``), so the lock fits torch's CPU and CUDA builds alike.
"""

from __future__ import annotations

import importlib.metadata as md
import platform
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parent.parent / "constraints.txt"
SKIP = {"gridhvac-env", "pip", "setuptools", "wheel"}


def _norm(name: str) -> str:
    return name.lower().replace("_", "-").replace(".", "-")


def lock_lines() -> list[str]:
    """``name==version`` of every installed distribution but the project and pip's own."""
    seen: dict[str, str] = {}
    for dist in md.distributions():
        name = _norm(dist.metadata["Name"] or "")
        if name and name not in SKIP:
            seen[name] = dist.version.split("+")[0]
    return [f"{name}=={version}" for name, version in sorted(seen.items())]


def main() -> int:
    header = [
        "# The versions GridHVAC's shipped results and fixtures were made with.",
        f"# Written by: python scripts/lock_versions.py (Python {platform.python_version()}, "
        f"{platform.machine()}); install with: pip install -e \".[test]\" -c constraints.txt",
    ]
    OUT.write_text("\n".join(header + lock_lines()) + "\n", encoding="utf-8")
    print(f"wrote {OUT} ({len(lock_lines())} packages)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
