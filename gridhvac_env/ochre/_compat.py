"""Loading OCHRE (the optional ``ochre`` extra) and the two adapters it needs on numpy 2 / pandas 3.

``ochre-nrel`` 0.9.2 declares ``numpy~=1.26``, ``pandas<3`` and ``pint==0.23``. Installed with
its pins it would downgrade this project's stack (measured: pip then resolves numpy 1.26.4 with
pyarrow 26, which refuses numpy 1.x, and the shipped PPO weights, pickled under numpy 2, no
longer load). So the extra installs OCHRE's run-time imports at numpy-2 versions and OCHRE goes
in without its pins (``INSTALL_HINT``). Measured on ochre-nrel 0.9.2, numpy 2.4, pandas 3.1,
pint 0.25, two places of OCHRE then need help; both are fixed here without touching its code:

* pint >= 0.24 renamed the unit ``inch_H2O_39F`` (inch of water at 39.2 °F = 4 °C) that OCHRE's
  infiltration model uses: we define it as an alias of pint's ``inch_H2O_4C`` (same value,
  249.08194 Pa, checked against pint 0.23).
* pandas 3 keeps OCHRE's appliance-event times in microseconds, where ``pd.Timestamp.max``
  (the "no more events" marker OCHRE writes) does not fit: :func:`fix_event_times` casts each
  event-based load's time columns to nanoseconds once the dwelling is built.
"""

from __future__ import annotations

from types import ModuleType

TESTED_OCHRE_VERSION = "0.9.2"
INSTALL_HINT = "pip install 'gridhvac-env[ochre]' && pip install --no-deps 'ochre-nrel==0.9.2'"
_PINT_ALIAS = "inch_H2O_39F = inch_H2O_4C"


def ochre_available() -> bool:
    """True if OCHRE and its run-time imports can be loaded."""
    try:
        require_ochre()
    except ValueError:
        return False
    return True


def require_ochre() -> ModuleType:
    """The imported ``ochre`` package, adapted to this stack; ValueError naming the extra if absent."""
    try:
        import ochre  # noqa: PLC0415 - optional extra
        from ochre.utils import units  # noqa: PLC0415
    except ImportError as exc:
        raise ValueError(f"the OCHRE home backend needs the 'ochre' extra ({exc.name or exc} "
                         f"is missing): {INSTALL_HINT}") from exc
    try:
        units.ureg.parse_units("inch_H2O_39F")
    except Exception:  # noqa: BLE001 - pint raises UndefinedUnitError (a pint-specific type)
        units.ureg.define(_PINT_ALIAS)
    return ochre


def fix_event_times(dwelling) -> None:
    """Store the event start/end times of every event-based load of `dwelling` in nanoseconds."""
    for equipment in dwelling.equipment.values():
        events = getattr(equipment, "all_events", None)
        if events is None:
            continue
        for col in ("start_time", "end_time"):
            if col in events and hasattr(events[col], "dt"):
                events[col] = events[col].dt.as_unit("ns")
