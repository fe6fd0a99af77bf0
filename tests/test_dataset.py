"""The target dataset on disk: round trip, determinism to the byte, resume after a kill."""

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from grammargrasp.dataset import open_dataset
from grammargrasp.errors import InputError
from grammargrasp.io import read_target
from grammargrasp.targets import PHYS_MASS, TargetConfig, generate_targets, make_chunk
from grammargrasp.voxels import mass_properties

SMALL = TargetConfig(parts=30, samples=75)


def test_round_trip_matches_the_generator(tmp_path):
    out = generate_targets(tmp_path / "t.h5", SMALL, seed=5, progress=False, chunk_size=8)
    direct = make_chunk(SMALL.to_dict(), 0, 30, 5)
    with open_dataset(out, "targets") as f:
        assert f["samples/voxels"].shape == (75, 16, 16, 16)
        for key, value in direct.items():
            assert np.array_equal(f[key][()], value, equal_nan=True), key
        assert json.loads(f.attrs["config"]) == json.loads(json.dumps(SMALL.to_dict(), sort_keys=True))
        assert len(json.loads(f.attrs["class_names"])) == 24
        assert json.loads(f.attrs["physical_names"])[0] == "mass_kg"
        assert f["samples/voxels"].compression == "gzip"
    s = read_target(out, 10)
    assert np.array_equal(s.voxels, direct["samples/voxels"][10].astype(bool))
    assert mass_properties(s.mesh, 1240).mass == pytest.approx(s.physical[PHYS_MASS], rel=1e-9)
    assert not (tmp_path / "t.h5.partial").exists()


def test_same_seed_gives_identical_bytes_whatever_the_workers(tmp_path):
    a = generate_targets(tmp_path / "a.h5", SMALL, seed=1, workers=1, progress=False, chunk_size=4)
    b = generate_targets(tmp_path / "b.h5", SMALL, seed=1, workers=2, progress=False, chunk_size=4)
    c = generate_targets(tmp_path / "c.h5", SMALL, seed=2, workers=1, progress=False, chunk_size=4)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()


def test_an_existing_output_is_kept_unless_overwrite(tmp_path):
    out = tmp_path / "t.h5"
    out.write_bytes(b"precious")
    with pytest.raises(InputError, match="--overwrite"):
        generate_targets(out, SMALL, seed=0, progress=False)
    assert out.read_bytes() == b"precious"
    generate_targets(out, SMALL, seed=0, progress=False, overwrite=True)
    assert h5py.is_hdf5(out)


@pytest.mark.slow
def test_resume_after_a_kill_gives_the_same_file(tmp_path):
    args = ["data", "targets", "--count", "1400", "--parts", "720", "--workers", "1", "--seed", "9"]
    ref = tmp_path / "ref.h5"
    subprocess.run([sys.executable, "-m", "grammargrasp", *args, "--out", str(ref)], check=True,
                   capture_output=True)
    out = tmp_path / "t.h5"
    proc = subprocess.Popen([sys.executable, "-m", "grammargrasp", *args, "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    partial = tmp_path / "t.h5.partial"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(partial.glob("chunk_*.npz"))) < 3:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list(partial.glob("chunk_*.npz")))
    assert not out.exists() and 3 <= done < 23, "the kill should land mid-run"
    subprocess.run([sys.executable, "-m", "grammargrasp", *args, "--out", str(out)], check=True,
                   capture_output=True)
    assert out.read_bytes() == ref.read_bytes()
    assert not partial.exists()


def test_resume_with_other_settings_is_refused(tmp_path):
    out = tmp_path / "t.h5"
    partial = tmp_path / "t.h5.partial"
    partial.mkdir()
    (partial / "manifest.json").write_text(json.dumps({"kind": "targets", "seed": 99}))
    with pytest.raises(InputError, match="interrupted run with other settings") as err:
        generate_targets(out, SMALL, seed=0, progress=False)
    assert "seed=99" in str(err.value) and "seed=0" in str(err.value)  # stored and requested values
    assert f"delete {partial} to start over" in str(err.value)


def test_overwrite_leaves_only_the_new_output_and_a_folder_is_refused_before_any_work(tmp_path):
    tiny = TargetConfig(parts=2, samples=2)
    out = generate_targets(tmp_path / "t.h5", tiny, seed=0, progress=False)
    first = out.read_bytes()
    generate_targets(out, tiny, seed=1, progress=False, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.h5"] and out.read_bytes() != first
    (tmp_path / "dir").mkdir()
    (tmp_path / "dir" / "keep").write_text("x")
    with pytest.raises(InputError, match="is a folder: give a file name"):  # issue 11.2
        generate_targets(tmp_path / "dir", tiny, seed=0, progress=False, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "t.h5"]  # no .dir.tmp, no dir.partial
    assert (tmp_path / "dir" / "keep").read_text() == "x"


def test_truncated_and_foreign_files_are_refused(tmp_path):
    out = generate_targets(tmp_path / "t.h5", SMALL, seed=0, progress=False)
    cut = tmp_path / "cut.h5"
    cut.write_bytes(out.read_bytes()[: out.stat().st_size // 2])
    with pytest.raises(InputError, match="truncated|damaged"):
        read_target(cut, 0)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.zeros(3)
    with pytest.raises(InputError, match="not a grammargrasp targets dataset"):
        read_target(foreign, 0)
    with pytest.raises(InputError, match="out of range"):
        read_target(out, 1000)


def test_content_digest_ignores_the_commit_and_sees_every_value(tmp_path):
    # reproduce checks a rewritten dataset by this digest: a later commit must not count as a change of data
    import h5py
    import numpy as np

    from grammargrasp.dataset import content_digest

    def write(name: str, revision: str, value: float) -> str:
        with h5py.File(tmp_path / name, "w") as f:
            f.attrs.update({"git_revision": revision, "seed": 3})
            f.create_dataset("samples/x", data=np.array([[1.0, np.nan], [value, 4.0]]), track_times=False)
            f["samples/x"].attrs["unit"] = "m"
        return content_digest(tmp_path / name)

    base = write("a.h5", "abc", 2.0)
    assert write("b.h5", "def", 2.0) == base  # another commit, the same content
    assert write("c.h5", "abc", 2.5) != base  # one value changed
    with h5py.File(tmp_path / "b.h5", "a") as f:
        f.attrs["seed"] = 4
    assert content_digest(tmp_path / "b.h5") != base  # any other attribute counts
