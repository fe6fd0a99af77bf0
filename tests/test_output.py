"""The one output module: atomic writes that leave no half file and no temporary, provenance, config JSON."""

from __future__ import annotations

import json
import math
import subprocess
from dataclasses import dataclass

import pytest

from grammargrasp import output
from grammargrasp.errors import InputError
from grammargrasp.output import (
    LIBRARIES,
    atomic_output,
    config_json,
    git_revision,
    library_versions,
    provenance,
    save_figure,
    strict_json,
    write_bytes,
    write_json,
    write_text,
)


def names(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_failed_write_leaves_no_temporary_and_the_old_file_intact(tmp_path):
    path = write_text(tmp_path / "out.json", "old")
    with pytest.raises(RuntimeError):
        with atomic_output(path) as tmp:
            tmp.write_text("half")
            raise RuntimeError
    assert names(tmp_path) == ["out.json"] and path.read_text() == "old"


def test_a_failed_rename_leaves_no_temporary_and_the_old_file_intact(tmp_path, monkeypatch):
    path = write_bytes(tmp_path / "w.safetensors", b"old")

    def no_rename(src, dst):
        raise OSError("rename refused")

    monkeypatch.setattr(output.os, "replace", no_rename)
    with pytest.raises(OSError, match="rename refused"):
        write_bytes(path, b"new")
    assert names(tmp_path) == ["w.safetensors"] and path.read_bytes() == b"old"


def test_a_write_replaces_the_file_makes_missing_folders_and_refuses_a_folder(tmp_path):
    path = write_bytes(tmp_path / "a" / "b" / "x.bin", b"1")
    assert write_bytes(path, b"22") == path and path.read_bytes() == b"22"
    assert names(path.parent) == ["x.bin"]
    with pytest.raises(InputError, match="is a folder: give a file name"):
        write_text(tmp_path / "a", "x")


def test_the_temporary_keeps_the_suffix_so_writers_pick_the_format_from_it(tmp_path):
    with atomic_output(tmp_path / "picture.png") as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".png" and tmp.name.startswith(".")
        tmp.write_bytes(b"png")


def test_json_round_trip_and_the_formats_the_committed_files_use(tmp_path):
    obj = {"b": [1, 2.5, None], "a": {"z": "text", "y": True}}
    p = write_json(tmp_path / "r.json", obj)
    assert json.loads(p.read_text()) == obj
    assert p.read_text() == json.dumps(obj, indent=2)  # the default: bench and summary files
    write_json(p, obj, indent=1, sort_keys=True)  # pairs.json, settings.json of explore
    assert p.read_text() == json.dumps(obj, indent=1, sort_keys=True)
    write_json(p, obj, sort_keys=True, newline=True)  # checkpoint sidecars, run meta
    assert p.read_text() == json.dumps(obj, indent=2, sort_keys=True) + "\n"
    write_json(p, obj, indent=None, sort_keys=True)  # the explorer's resumable state
    assert p.read_text() == json.dumps(obj, sort_keys=True)


def test_an_unserialisable_object_writes_nothing(tmp_path):
    with pytest.raises(TypeError):
        write_json(tmp_path / "x.json", {"a": object()})
    assert names(tmp_path) == []
    write_json(tmp_path / "x.json", {"a": 1.5j}, default=lambda c: [c.real, c.imag])
    assert json.loads((tmp_path / "x.json").read_text()) == {"a": [0.0, 1.5]}


def test_strict_json_writes_nan_and_infinity_as_null():
    assert json.loads(strict_json({"x": math.nan, "y": [math.inf, 1.0]})) == {"x": None, "y": [None, 1.0]}


def test_a_figure_is_saved_atomically_and_closed(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(1, 1))
    out = save_figure(fig, tmp_path / "f" / "fig.png")
    assert out.read_bytes().startswith(b"\x89PNG") and not plt.fignum_exists(fig.number)
    fig = plt.figure(figsize=(1, 1))
    with pytest.raises(ValueError):
        save_figure(fig, tmp_path / "bad.unknownformat")
    assert names(tmp_path) == ["f"] and not plt.fignum_exists(fig.number)


def test_provenance_names_the_libraries_and_the_revision_or_none(monkeypatch):
    versions = library_versions()
    assert set(versions) == {"grammargrasp", *LIBRARIES} and all(isinstance(v, str) and v for v in versions.values())
    rev = git_revision()
    assert rev is None or (len(rev) == 40 and int(rev, 16) >= 0)
    assert set(provenance()) == {"versions", "git_revision"}

    def no_git(*args, **kwargs):
        raise FileNotFoundError("git")

    monkeypatch.setattr(subprocess, "run", no_git)
    assert git_revision() is None
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: subprocess.CompletedProcess(a, 128, "", "not a repo"))
    assert git_revision() is None


@dataclass(frozen=True)
class _Inner:
    span: tuple[float, float] = (0.1, 0.2)


@dataclass(frozen=True)
class _Config:
    name: str = "x"
    sizes: tuple[int, ...] = (8, 32)
    inner: _Inner = _Inner()
    nested: tuple[tuple[int, int], ...] = ((1, 2),)


def test_config_json_gives_lists_and_dicts_equal_to_the_config_read_back():
    d = config_json(_Config())
    assert d == {"name": "x", "sizes": [8, 32], "inner": {"span": [0.1, 0.2]}, "nested": [[1, 2]]}
    assert json.loads(json.dumps(d)) == d
    with pytest.raises(TypeError, match="dataclass instance"):
        config_json(_Config)

