"""The adaptation experiment through the real simulator and a (tiny) trained Grammarizer."""

import json

import numpy as np
import pytest

from grammargrasp import checkpoint as ckpt
from grammargrasp.errors import InputError
from grammargrasp.experiments import Task, TaskWorld, feasible_pairs, make_agents, perturbed_poses
from grammargrasp.explore import AdaptConfig, StopConfig, run_protocol, summarize
from grammargrasp.fingertips.data import FingertipDataConfig, generate_fingertips
from grammargrasp.rotations import quat_to_matrix
from grammargrasp.targets import TargetConfig, generate_targets
from grammargrasp.train import AE1Config, AE2Config, AE3Config, train_ae1, train_ae2, train_ae3

TINY = dict(channels=(2, 4, 4), hidden=16, batch_size=8, threads=1)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("experiment")
    t = generate_targets(d / "t.h5", TargetConfig(parts=24, samples=48, edge_range=(0.04, 0.055)), seed=2,
                         progress=False)
    f = generate_fingertips(d / "f.h5", FingertipDataConfig(count=8, poses_per_design=2, families=("flat",)),
                            seed=2, progress=False)
    r1 = train_ae1(AE1Config(data=str(t), out=str(d / "ae1"), epochs=1, latent=6, **TINY))
    r2 = train_ae2(AE2Config(data=str(f), out=str(d / "ae2"), epochs=1, latent=8, pose_latent=3, **TINY))
    r3 = train_ae3(AE3Config(data=str(t), fingertips=str(f), ae1=str(r1.checkpoint), ae2=str(r2.checkpoint),
                             out=str(d / "ae3"), epochs=1, latent=5, hidden=(12,), batch_size=8, threads=1))
    return {"targets": t, "fingertips": f, "weights": r3.checkpoint, "dir": d}


@pytest.fixture
def world(files):
    g, _ = ckpt.load_grammarizer(files["weights"])
    with TaskWorld(files["targets"], files["fingertips"], g) as w:
        yield w


def test_perturbed_poses_are_unit_canonical_and_near_the_prior():
    p0 = np.array([0.01, -0.02, 0.0, 0.0, 1.0, 0.0, 0.0])
    p = perturbed_poses(p0, 200, np.random.default_rng(0))
    np.testing.assert_allclose(np.linalg.norm(p[:, 3:], axis=1), 1.0, rtol=1e-12)
    assert np.all(p[:, 3] >= 0)
    approach = quat_to_matrix(p[:, 3:])[:, :, 2]  # the TCP z axis in the target frame
    assert np.all(approach[:, 2] <= -np.cos(np.deg2rad(20)) + 1e-9)  # downward, tilted at most 20 degrees
    assert np.abs(p[:, :3] - p0[:3]).max() < 0.06


def test_latent_decode_path_gives_unit_quaternions_and_matches_encoding(world):
    task = Task(0, 0)
    space = world.latent_space(task)
    sample = space.to_poses(np.random.default_rng(1).normal(0, 0.5, (16, space.dim)))
    np.testing.assert_allclose(np.linalg.norm(sample.poses[:, 3:], axis=1), 1.0, rtol=1e-6)
    assert np.all(sample.poses[:, 3] >= 0)
    assert np.all(sample.target_penalty >= 0) and np.all(sample.gripper_penalty >= 0)
    z_c, z_t, z_g = world.encode(task)
    assert z_c.shape == (world.grammarizer.latent,) and len(z_t) + len(z_g) > len(z_c)


def test_a_tiny_adaptation_run_completes_through_the_simulator(world, files):
    rng = np.random.default_rng(0)
    pairs = feasible_pairs(world, "target", 1, rng, n_targets=48, n_fingertips=8, presearch=16)
    pairs += feasible_pairs(world, "gripper", 1, rng, n_targets=48, n_fingertips=8, presearch=16)
    assert {p.kind for p in pairs} == {"target", "gripper"}
    config = AdaptConfig(phase1_budget=30, phase2_budget=20, stop=StopConfig(window=5, threshold=0.8))
    records = run_protocol(pairs, make_agents(world), world.objective, seeds=[0], config=config,
                           log_dir=files["dir"] / "adapt", progress=False)
    assert len(records) == 4
    for r in records:
        assert 1 <= r.phase1.episodes_run <= 30 and 1 <= r.phase2.episodes_run <= 20
        assert len(r.phase1.successes) == r.phase1.episodes_run
        if r.phase1.reached:
            assert r.phase1.reached_at >= 5 and np.mean(r.phase1.successes[r.phase1.reached_at - 5:
                                                                             r.phase1.reached_at]) >= 0.8
    lines = (files["dir"] / "adapt" / "latent" / pairs[0].name / "seed0" / "phase1.jsonl").read_text().splitlines()
    first = json.loads(lines[0])
    assert "quality" in first["outcome"] and len(first["pose"]) == 7
    s = summarize(records)
    assert set(s["agents"]) == {"latent", "pose"}


def test_no_feasible_pair_is_a_clear_error(world):
    with pytest.raises(InputError, match="feasible"):
        feasible_pairs(world, "target", 3, np.random.default_rng(0), n_targets=48, n_fingertips=8, presearch=1,
                       max_tries=2)


def test_explore_command_finds_and_writes_the_best_grasp(files, tmp_path):
    import trimesh
    from conftest import run_cli

    proc = run_cli("explore", "--target", f"{files['targets']}:0", "--fingertip", "flat", "--weights",
                   str(files["weights"]), "--budget", "20", "--out", str(tmp_path / "run"), "--json",
                   str(tmp_path / "r.json"))
    assert proc.returncode == 0, proc.stderr
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["episodes"] <= 20 and len(r["best_pose"]) == 7 and 0 <= r["best_quality"] <= 1
    assert len((tmp_path / "run" / "episodes.jsonl").read_text().splitlines()) == r["episodes"]
    again = run_cli("explore", "--target", f"{files['targets']}:0", "--weights", str(files["weights"]), "--out",
                    str(tmp_path / "run"))
    assert again.returncode == 2 and "--resume" in again.stderr
    trimesh.creation.box((10, 10, 10)).export(tmp_path / "wide.stl")  # fits the grid, not the hand
    wide = run_cli("explore", "--target", str(tmp_path / "wide.stl"), "--units", "cm", "--weights",
                   str(files["weights"]), "--out", str(tmp_path / "w"))
    assert wide.returncode == 2 and "100.0 mm wide in every direction" in wide.stderr
    assert len(wide.stderr.strip().splitlines()) == 1
    zero = run_cli("explore", "--target", f"{files['targets']}:0", "--weights", str(files["weights"]), "--budget",
                   "0", "--out", str(tmp_path / "z"))
    assert zero.returncode == 2 and "budget" in zero.stderr


def test_adapt_command_writes_records_summary_and_curves_and_resumes(files, tmp_path):
    from conftest import run_cli

    args = ["adapt", "--targets", str(files["targets"]), "--fingertips", str(files["fingertips"]), "--weights",
            str(files["weights"]), "--pairs", "1", "--seeds", "1", "--budget", "15", "--window", "5",
            "--changes", "target", "--presearch", "12", "--out", str(tmp_path / "a")]
    proc = run_cli(*args)
    assert proc.returncode == 0, proc.stderr
    assert "| latent | target |" in proc.stdout and "| pose | target |" in proc.stdout
    records = (tmp_path / "a" / "records.jsonl").read_text()
    assert len(records.splitlines()) == 2
    assert (tmp_path / "a" / "curves.png").read_bytes()[:4] == b"\x89PNG"
    again = run_cli(*args)  # everything is done: nothing reruns, the same records come back
    assert again.returncode == 0 and (tmp_path / "a" / "records.jsonl").read_text() == records
    other = run_cli(*args[:-2], "--budget", "16", "--out", str(tmp_path / "a"))
    assert other.returncode == 2 and "other settings" in other.stderr


def test_latent_noise_is_matched_to_the_pose_agents_in_pose_space():
    from grammargrasp.experiments import matched_latent_std

    a = np.random.default_rng(3).normal(0, 0.05, (7, 5))  # a linear decoder: 5 latents -> 7 pose numbers

    def decode(z):
        return z @ a.T

    z = np.array([0.0, 0.0, 0.0, 20.0, 0.0])  # decodes to a quaternion near (1, 0, 0, 0) x 20 * a[3:, 3]
    s = matched_latent_std(decode, z)
    e = np.random.default_rng(0).standard_normal((64, 5))
    p = decode(z + s * e)
    pos, quat = p[:, :3].std(axis=0).mean() / 0.01, p[:, 3:].std(axis=0).mean() / 0.1
    assert max(pos, quat) == pytest.approx(1.0, rel=1e-3)  # the tighter of the two limits binds
