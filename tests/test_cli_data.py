"""The data and show commands as a user runs them: help, outputs, and one-line errors (exit 2)."""

import json

import h5py
import numpy as np
import pytest
import trimesh
from conftest import run_cli


def assert_one_line_error(proc, *words):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for w in words:
        assert w in lines[0], lines[0]


def test_help_explains_every_stage():
    proc = run_cli("--help")
    assert proc.returncode == 0
    for cmd in ("data", "show", "bench"):
        assert cmd in proc.stdout
    proc = run_cli("data", "targets", "--help")
    assert proc.returncode == 0 and "--count" in proc.stdout and "resumable" in proc.stdout


@pytest.mark.slow
def test_data_targets_then_show(tmp_path):
    proc = run_cli("data", "targets", "--count", "48", "--seed", "3", "--out", "t.h5", "--json", "s.json",
                   cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    with h5py.File(tmp_path / "t.h5") as f:
        assert f["samples/voxels"].shape == (48, 16, 16, 16)
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["samples_per_s"] > 0 and summary["poses"]["axis_aligned"] == 0.0  # uniform: never aligned
    assert 34 <= summary["poses"]["size_mm"][0] <= summary["poses"]["size_mm"][1] <= 75
    assert sum(b["samples"] for b in summary["poses"]["bands"]) == 48 and "axis-aligned samples: 0.0 %" in proc.stdout
    proc = run_cli("show", "t.h5", "--index", "0,5", "--out", "s.png", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_bad_inputs_get_one_line_errors_and_leave_nothing_behind(tmp_path):
    assert_one_line_error(run_cli("data", "targets", "--count", "0", "--out", "a.h5", cwd=tmp_path), "count")
    assert_one_line_error(run_cli("data", "targets", "--count", "-5", "--out", "a.h5", cwd=tmp_path), "count")
    assert_one_line_error(run_cli("data", "targets", "--count", "24", "--classes", "sprocket", "--out", "a.h5",
                                  cwd=tmp_path), "unknown feature class", "o_ring")
    (tmp_path / "keep.h5").write_bytes(b"mine")
    assert_one_line_error(run_cli("data", "targets", "--count", "24", "--out", "keep.h5", cwd=tmp_path),
                          "--overwrite")
    assert (tmp_path / "keep.h5").read_bytes() == b"mine"
    trimesh.creation.box((30, 3, 3)).export(tmp_path / "big.stl")
    assert_one_line_error(run_cli("data", "import-mesh", "big.stl", "--units", "cm", "--out", "b.h5",
                                  cwd=tmp_path), "300.0 x 30.0 x 30.0 mm", "120 mm")
    assert_one_line_error(run_cli("data", "import-mesh", "big.stl", "--units", "inch", "--out", "b.h5",
                                  cwd=tmp_path), "inch")
    (tmp_path / "junk.stl").write_bytes(np.random.default_rng(1).bytes(500))
    assert_one_line_error(run_cli("data", "import-mesh", "junk.stl", "--units", "mm", "--out", "b.h5",
                                  cwd=tmp_path))
    (tmp_path / "trunc.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    assert_one_line_error(run_cli("show", "trunc.h5", cwd=tmp_path), "trunc.h5")
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["x"] = 1
    assert_one_line_error(run_cli("show", "foreign.h5", cwd=tmp_path), "not a grammargrasp targets dataset")
    leftovers = sorted(p.name for p in tmp_path.iterdir())
    assert leftovers == ["big.stl", "foreign.h5", "junk.stl", "keep.h5", "trunc.h5"]


def test_import_mesh_takes_a_density_or_a_mass_not_both(tmp_path):
    import json

    trimesh.creation.box((4, 4, 4)).export(tmp_path / "cube.stl")
    proc = run_cli("data", "import-mesh", "cube.stl", "--units", "cm", "--mass", "0.5", "--out", "c.h5", "--json",
                   "c.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "c.json").read_text())
    assert summary["mass_kg"] == pytest.approx(0.5, rel=1e-9)
    assert summary["density_kg_m3"] == pytest.approx(0.5 / 0.04**3, rel=1e-6)  # STL stores float32
    assert_one_line_error(run_cli("data", "import-mesh", "cube.stl", "--units", "cm", "--mass", "0.5", "--density",
                                  "7850", "--out", "d.h5", cwd=tmp_path), "--density", "--mass")
    assert not (tmp_path / "d.h5").exists()


@pytest.mark.slow
def test_demo_runs_every_stage_with_the_shipped_weights(tmp_path):
    proc = run_cli("demo", "--out", "d", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "best grasp:" in proc.stdout and "skipped" not in proc.stdout
    for name in ("classes.png", "samples.png", "best_grasp.png"):
        assert (tmp_path / "d" / name).read_bytes()[:4] == b"\x89PNG"
    assert len((tmp_path / "d" / "explore.jsonl").read_text().splitlines()) >= 20


def test_shipped_weights_load_and_decode_unit_quaternions():
    from grammargrasp import weights

    g, side = weights.load()
    assert side["grid_n"] == {"target": 16, "fingertip": 16} and g.latent < g.ae1.config.latent + g.ae2.config.latent
    pose = g.decode_pose(np.zeros((4, g.latent), dtype=np.float32))
    np.testing.assert_allclose(np.linalg.norm(pose[:, 3:], axis=1), 1.0, rtol=1e-5)
    assert np.all(pose[:, 3] >= 0)


def test_the_default_weights_are_the_every_size_ones():
    from grammargrasp import weights

    assert weights.resolve(None) == weights.SHIPPED == weights.NAMED["every-size"]
    g, side = weights.load()
    assert g.grasp_aware and side["training"]["tune_pose"] == "path" and side["training"]["pose_path_weight"] == 10
    assert g.ae2.config.rotation == "6d" and g.ae1.config.log_scales
    assert side["training_range"]["size_m"][1] > 0.1  # trained on parts as large as FeatureNet's 100 mm cubes
    assert weights.names_help().startswith("every-size (the default), tuned-pose-6d, tuned-pose, grasp-aware")
    for earlier in ("tuned-pose-6d", "grasp-aware"):  # earlier defaults, still by name
        assert weights.resolve(earlier) == weights.NAMED[earlier] and weights.resolve(earlier).is_file()


def test_show_refuses_a_non_png_output_and_makes_its_folder(tmp_path):
    assert run_cli("data", "targets", "--count", "24", "--out", "t.h5", cwd=tmp_path).returncode == 0
    assert_one_line_error(run_cli("show", "t.h5", "--out", "t.h5", cwd=tmp_path), "PNG")
    assert h5py.is_hdf5(tmp_path / "t.h5")  # the dataset named as --out is untouched
    proc = run_cli("show", "t.h5", "--index", "0", "--out", "pics/s.png", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "pics" / "s.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args", [
    ["data", "fingertips", "--chunk-size", "0"],
    ["evaluate", "ae1", "--checkpoint", "x", "--data", "y", "--batch-size", "0"],
    ["bench", "train", "--steps", "0"],
    ["train", "ae1", "--data", "y", "--latent", "-3"],
    ["train", "ae1", "--data", "y", "--latent", "0"],
    ["adapt", "--targets", "t.h5", "--fingertips", "f.h5", "--seeds", "0"],
    ["data", "grasps", "--targets", "t.h5", "--fingertips", "f.h5", "--candidates", "zero"],
])
def test_bad_numbers_are_one_line_usage_errors_before_any_work(args, tmp_path):
    """Issue 11.3: validated at parse time: exit 2, one line, nothing written."""
    from conftest import run_cli

    proc = run_cli(*args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and ("positive integer" in lines[0] or "not an integer" in lines[0]), lines
    assert list(tmp_path.iterdir()) == []
