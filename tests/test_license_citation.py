"""LICENSE and CITATION.cff say what pyproject.toml says (licence, version) and name the paper."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _cff_value(text: str, key: str) -> str:
    """A top-level scalar of CITATION.cff (the file is plain YAML; no YAML parser needed)."""
    match = re.search(rf"^{key}:\s*\"?([^\"\n]+)\"?\s*$", text, flags=re.MULTILINE)
    assert match, f"CITATION.cff has no top-level {key!r}"
    return match.group(1).strip()


def test_license_and_citation_agree_with_pyproject():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"]["text"] == "BSD-3-Clause"
    license_text = (ROOT / "LICENSE").read_text()
    assert license_text.startswith("BSD 3-Clause License\n")
    assert "GridHVAC developers" in license_text and "Neither the name of the copyright holder" in license_text
    cff = (ROOT / "CITATION.cff").read_text()
    assert _cff_value(cff, "cff-version") == "1.2.0"
    assert _cff_value(cff, "license") == project["license"]["text"]
    assert _cff_value(cff, "version") == project["version"]
    assert "Differential Predictive Control of Residential Building HVACs" in cff
    assert "family-names: Salter" in cff and "family-names: Ishchenko" in cff
