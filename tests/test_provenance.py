"""Results record the library versions that made them, and verify names those that differ."""

from __future__ import annotations

import json

from gridhvac_env.leaderboard.schema import validate_entry
from gridhvac_env.leaderboard.verify import versions_note
from gridhvac_env.provenance import library_versions, version_differences


def test_library_versions_name_the_libraries_a_number_depends_on():
    v = library_versions()
    assert {"python", "gridhvac-env", "numpy", "scipy", "pandas", "pvlib", "dss-python", "gymnasium"} <= set(v)
    assert all(isinstance(x, str) and x for x in v.values())


def test_version_differences_and_verify_note_name_each_changed_library():
    now = library_versions()
    old = {**now, "numpy": "1.0.0", "gone": "3"}
    assert version_differences(old, now) == {"gone": ["3", None], "numpy": ["1.0.0", now["numpy"]]}
    assert version_differences(now, now) == {}
    note = versions_note({**now, "numpy": "1.0.0"})
    assert note.startswith("versions differ") and f"numpy 1.0.0 -> {now['numpy']}" in note
    assert versions_note(None) == "versions: the entry records no library versions to compare with"
    assert versions_note(now) == "versions: the same library versions as the entry's"


def test_an_entry_may_carry_its_versions_and_the_schema_checks_their_form():
    from pathlib import Path

    import pytest

    from gridhvac_env.leaderboard.schema import EntryError

    entry = json.loads((Path(__file__).parents[1] / "leaderboard" / "entries" / "deadband.json").read_text())
    validate_entry({**entry, "versions": library_versions()})
    with pytest.raises(EntryError):
        validate_entry({**entry, "versions": {"numpy": 2}})
