"""Output options checked before any work: a bad place is a one-line error (exit 2), not a traceback at the end.

Every command's ``--out``, ``--json``, ``--render``, ``--plot`` and ``--binvox`` is checked when the
arguments are parsed: the nearest existing folder above the path must be a folder and writable, a
file output must not be an existing folder, and a picture must have a suffix we can write. Missing
folders are created at write time (:func:`..output.atomic_output`).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..errors import InputError

OUTPUT_OPTIONS = ("out", "json", "render", "plot", "binvox")
"""Namespace attributes that name outputs."""
FILE_OUTPUTS = ("json", "render", "plot", "binvox")
"""Those that are always files (``--out`` is a file or a folder, by command)."""
PICTURE_SUFFIXES = {"render": (".png", ".gif"), "plot": (".png",)}


def check_output(path: Path, option: str) -> None:
    """One output path; InputError naming the option, the path and the fix."""
    flag = f"--{option}"
    if option in FILE_OUTPUTS and path.is_dir():
        raise InputError(f"{flag} {path} is a folder: give a file name")
    ok = PICTURE_SUFFIXES.get(option)
    if ok and path.suffix.lower() not in ok:
        raise InputError(f"{flag} {path}: the picture must end in {' or '.join(ok)}")
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"{flag} {path}: {parent} is a file, not a folder: choose another place")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise InputError(f"{flag} {path}: {parent} is not writable: choose another place")
            break


def check_outputs(args: argparse.Namespace) -> None:
    """Check every output option the command was given (module docstring)."""
    for option in OUTPUT_OPTIONS:
        value = getattr(args, option, None)
        if value is not None and str(value) != "":
            check_output(Path(value), option)
