"""The one check of a run folder that is resumed or extended: it must hold a run with the same settings.

Every resumable command (``data``, ``explore``, ``adapt``, ``sweep``) keeps the settings of its run beside
its output; a rerun that asks for other settings would mix two runs' results, so it is refused with one
line that names each differing setting, its stored and its requested value, and the fix.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from .errors import InputError

_SHOWN = 4
"""Differing settings whose values the message spells out (all are named)."""
_WIDTH = 40
"""Characters of one value in the message before it is cut."""


def check_same_settings(stored: Mapping | None, requested: Mapping, where: str | Path, what: str,
                        fix: str) -> None:
    """Refuse, with an InputError, a folder ``where`` that holds ``what`` (e.g. "a run") with other settings.

    ``stored`` is what the folder's settings file holds (None when it cannot be read), ``requested`` what
    this call asks for; both are compared as JSON would store them, nested mappings key by key
    (``config.parts``). ``fix`` ends the message, e.g. "resume with the same settings, or choose another
    --out".
    """
    if stored is None:
        raise InputError(f"{where} holds {what} whose settings cannot be read: {fix}")
    old, new = _flat(stored), _flat(json.loads(json.dumps(requested)))
    differ = sorted(k for k in old.keys() | new.keys() if old.get(k, _MISSING) != new.get(k, _MISSING))
    if not differ:
        return
    shown = sorted(differ, key=lambda k: (k not in old or k not in new, k))[:_SHOWN]  # changed values first
    more = f", and {len(differ) - _SHOWN} more" if len(differ) > _SHOWN else ""
    was = ", ".join(f"{k}={_show(old.get(k, _MISSING))}" for k in shown)
    now = ", ".join(f"{k}={_show(new.get(k, _MISSING))}" for k in shown)
    raise InputError(f"{where} holds {what} with other settings ({', '.join(differ)}): stored {was}; "
                     f"requested {now}{more}. Fix: {fix}")


class _Missing:
    def __repr__(self) -> str:
        return "(absent)"


_MISSING = _Missing()


def _flat(settings: Mapping, prefix: str = "") -> dict:
    out: dict = {}
    for k, v in settings.items():
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _show(value: object) -> str:
    text = repr(value) if value is _MISSING else json.dumps(value)
    return text if len(text) <= _WIDTH else text[: _WIDTH - 3] + "..."
