"""The grasp dataset: candidate samplers on exact meshes, the split kept, outcomes replayable, same bytes."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from conftest import tiny_datasets

from grammargrasp.errors import InputError
from grammargrasp.grasps import (
    FAILURES,
    GraspDataConfig,
    SamplerConfig,
    antipodal_poses,
    generate_grasps,
    grasp_summary,
    propose,
    split_pools,
    top_down_poses,
)
from grammargrasp.rotations import quat_to_matrix
from grammargrasp.voxels import Mesh


def _box(a=0.05, b=0.03, c=0.04) -> Mesh:
    import trimesh

    m = trimesh.creation.box((a, b, c))
    return Mesh(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64))


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tiny_datasets(tmp_path_factory.mktemp("grasps"), parts=24, samples=48, designs=12, poses=2, seed=3)


def test_antipodal_candidates_close_across_the_part_and_never_come_from_below():
    mesh = _box()
    groups = antipodal_poses(mesh, 40, np.random.default_rng(0), variants=3)
    assert groups.shape[1:] == (3, 7) and 0 < len(groups) <= 40
    p = groups.reshape(-1, 7)
    np.testing.assert_allclose(np.linalg.norm(p[:, 3:], axis=1), 1.0, rtol=1e-12)
    assert np.all(p[:, 3] >= 0)
    r = quat_to_matrix(p[:, 3:])
    y, z = r[:, :, 1], r[:, :, 2]
    assert np.all(z[:, 2] <= SamplerConfig().max_approach_up + 1e-9)  # from above or the side
    assert np.all(np.abs(np.einsum("ij,ij->i", y, z)) < 1e-9)  # the approach is perpendicular to the closing
    # without the roll jitter, a box's antipodal closing axes are exactly its face normals
    exact = antipodal_poses(mesh, 40, np.random.default_rng(0), SamplerConfig(roll_jitter_deg=0.0)).reshape(-1, 7)
    assert np.allclose(np.abs(quat_to_matrix(exact[:, 3:])[:, :, 1]).max(axis=1), 1.0, atol=1e-9)
    assert np.all(np.abs(p[:, :3]) < 0.05)
    again = antipodal_poses(mesh, 40, np.random.default_rng(0), variants=3)
    np.testing.assert_array_equal(groups, again)  # pure: the same generator, the same candidates


def test_a_part_too_wide_between_every_pair_of_faces_has_no_antipodal_candidates():
    assert antipodal_poses(_box(0.09, 0.09, 0.09), 20, np.random.default_rng(0)).shape == (0, 1, 7)


def test_top_down_candidates_follow_the_findings_sampler():
    com = np.array([0.002, -0.001, 0.01])
    p = top_down_poses(com, 500, np.random.default_rng(1))
    approach = quat_to_matrix(p[:, 3:])[:, :, 2]
    assert np.all(approach[:, 2] <= -np.cos(np.deg2rad(10)) + 1e-9)  # down, tilted at most 10 degrees
    dz = p[:, 2] - com[2]
    assert dz.min() >= -0.020 and dz.max() <= 0.030


def test_propose_fills_every_pair_and_screens_with_the_collision_check():
    mesh = _box()
    calls = []

    def closes_along_x(poses):
        return np.abs(quat_to_matrix(poses[:, 3:])[:, 0, 1]) > 0.5

    def collides(poses):  # a stand-in check: the hand "collides" when its fingers close along x
        calls.append(len(poses))
        return closes_along_x(poses)

    poses, codes = propose(mesh, np.zeros(3), 30, np.random.default_rng(2), collides=collides, variants=4)
    assert poses.shape == (30, 7) and len(codes) == 30 and set(codes) <= {0, 1, 2}
    assert calls and not closes_along_x(poses[codes != 2]).any()  # screened candidates start "free"
    unscreened, _ = propose(mesh, np.zeros(3), 30, np.random.default_rng(2))
    assert closes_along_x(unscreened[:24]).any()  # without the check some would not
    with pytest.raises(InputError):
        SamplerConfig(mix=(0.5, -0.1, 0.6))


@pytest.mark.slow
def test_grasp_dataset_keeps_the_split_replays_and_is_the_same_for_any_worker_count(data, tmp_path):
    from grammargrasp.fingertips import load_fingertip
    from grammargrasp.io import read_target
    from grammargrasp.sim import GraspEvaluator, SimTarget

    cfg = GraspDataConfig(targets=str(data["targets"]), fingertips=str(data["fingertips"]), pairs=6, candidates=8,
                          val_fraction=0.2, test_fraction=0.3)
    a = generate_grasps(tmp_path / "a.h5", cfg, seed=1, workers=1, chunk_size=2, progress=False)
    b = generate_grasps(tmp_path / "b.h5", cfg, seed=1, workers=2, chunk_size=2, progress=False)
    assert a.read_bytes() == b.read_bytes()
    pools = split_pools(cfg)
    with h5py.File(a, "r") as f:
        assert f.attrs["kind"] == "grasps" and json.loads(f.attrs["failures"]) == list(FAILURES)
        split, tgt, tip = f["pairs/split"][:], f["pairs/target"][:], f["pairs/fingertip"][:]
        for s, t, g in zip(split, tgt, tip, strict=True):  # each pair lies inside its own split's pools
            name = ("train", "val", "test")[s]
            assert t in pools[name][0] and g in pools[name][1]
        assert f["candidates/pose"].shape == (6 * 8, 7) and f["pairs/graspable"][:].all()
        pair, pose, success = f["candidates/pair"][:], f["candidates/pose"][:], f["candidates/success"][:]
    i = int(np.argmax(success)) if success.any() else 0  # replay one stored candidate: the same outcome
    sample, ft = read_target(data["targets"], int(tgt[pair[i]])), load_fingertip(data["fingertips"], int(tip[pair[i]]))
    from grammargrasp.environment import Environment

    with GraspEvaluator(SimTarget.from_sample(sample), ft,
                        Environment.from_vector(sample.environment), backend="serial") as ev:
        assert ev.evaluate(pose[i : i + 1])[0].success == bool(success[i])
    s = grasp_summary(a)
    assert s["episodes"] == 48 and s["all"]["candidates"] == 48 and set(s["by_sampler"]) == {
        "antipodal", "top_down", "random"}
    u = s["unstable"]
    assert u["held_through_the_hold"] == int(success.sum()) + u["in_the_grip_decay"]
    assert 0 <= u["in_the_grip_decay"] <= u["episodes"]


def test_pairs_the_hand_cannot_take_are_recorded_not_dropped(data, tmp_path):
    import trimesh

    from grammargrasp.userparts import append_imported, import_mesh, write_imported

    trimesh.creation.box((0.1, 0.1, 0.1)).export(tmp_path / "wide.stl")  # 100 mm every way: the hand opens 80
    part = import_mesh(tmp_path / "wide.stl", "m")
    write_imported(tmp_path / "wide.h5", part, 16, 0.12)
    for _ in range(2):  # three parts: enough to fill a train, a val and a test split
        append_imported(tmp_path / "wide.h5", part)
    cfg = GraspDataConfig(targets=str(tmp_path / "wide.h5"), fingertips=str(data["fingertips"]), pairs=3,
                          candidates=4, val_fraction=0.34, test_fraction=0.33)
    out = generate_grasps(tmp_path / "w.h5", cfg, progress=False)
    with h5py.File(out, "r") as f:
        assert list(f["pairs/graspable"][:]) == [False] * 3 and list(f["pairs/n_candidates"][:]) == [0] * 3
        assert f["pairs/min_width_m"][:].min() == pytest.approx(0.1, abs=1e-6)
        assert f["candidates/pose"].shape == (0, 7)
    s = grasp_summary(out)
    assert s["ungraspable_pairs"] == 3 and s["episodes"] == 0


@pytest.mark.slow
def test_data_grasps_command(data, tmp_path):
    from conftest import run_cli

    args = ["data", "grasps", "--targets", str(data["targets"]), "--fingertips", str(data["fingertips"]),
            "--pairs", "3", "--candidates", "6", "--workers", "1", "--out", str(tmp_path / "g.h5")]
    proc = run_cli(*args, "--json", str(tmp_path / "g.json"))
    assert proc.returncode == 0, proc.stderr
    assert "positive rate" in proc.stdout
    s = json.loads((tmp_path / "g.json").read_text())
    assert s["pairs"] == 3 and s["episodes"] == 18 and "by_class" in s and "by_family" in s
    again = run_cli(*args)
    assert again.returncode == 2 and "--overwrite" in again.stderr
    bad = run_cli(*args[:-2], "--mix", "0.5,0.5", "--out", str(tmp_path / "h.h5"))
    assert bad.returncode == 2 and "three shares" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_missing_or_swapped_datasets_get_the_same_one_line_error_as_every_command(data, tmp_path):
    cfg = GraspDataConfig(targets=str(data["targets"]), fingertips=str(tmp_path / "none.h5"), pairs=2, candidates=4)
    with pytest.raises(InputError, match=r"dataset .*none.h5 does not exist: make it with `grammargrasp data "
                                         r"fingertips`"):
        generate_grasps(tmp_path / "g.h5", cfg, progress=False)
    swapped = GraspDataConfig(targets=str(data["fingertips"]), fingertips=str(data["targets"]), pairs=2, candidates=4)
    with pytest.raises(InputError, match="is not a grammargrasp targets dataset"):
        generate_grasps(tmp_path / "g.h5", swapped, progress=False)
