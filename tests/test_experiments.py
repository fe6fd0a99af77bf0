"""The adaptation experiment through the real simulator and a (tiny) trained Grammarizer."""

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from grammargrasp import checkpoint as ckpt
from grammargrasp.errors import InputError
from grammargrasp.experiments import Task, TaskWorld, feasible_pairs, make_agents, perturbed_poses
from grammargrasp.explore import AdaptConfig, StopConfig, run_protocol, summarize
from grammargrasp.fingertips.data import FingertipDataConfig, generate_fingertips
from grammargrasp.grasps import GraspDataConfig, generate_grasps
from grammargrasp.rotations import quat_to_matrix
from grammargrasp.targets import PHYS_COM, TargetConfig, generate_targets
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
    g = generate_grasps(d / "g.h5", GraspDataConfig(targets=str(t), fingertips=str(f), pairs=30, candidates=8),
                        seed=2, progress=False)
    r3 = train_ae3(AE3Config(data=str(t), fingertips=str(f), ae1=str(r1.checkpoint), ae2=str(r2.checkpoint),
                             grasps=str(g), out=str(d / "ae3"), epochs=2, latent=5, hidden=(12,), batch_size=16,
                             threads=1, pose_steps=50, bank=32, head_hidden=(8,)))
    return {"targets": t, "fingertips": f, "weights": r3.checkpoint, "grasps": g, "dir": d}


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


@pytest.mark.slow
def test_a_tiny_adaptation_run_completes_through_the_simulator(world, files):
    rng = np.random.default_rng(0)
    pairs = feasible_pairs(world, "target", 1, rng, np.arange(48), np.arange(8), presearch=16)
    pairs += feasible_pairs(world, "gripper", 1, rng, np.arange(48), np.arange(8), presearch=16)
    assert {p.kind for p in pairs} == {"target", "gripper"}
    config = AdaptConfig(phase1_budget=30, phase2_budget=20, stop=StopConfig(window=5, threshold=0.8))
    records = run_protocol(pairs, make_agents(world), world.objective, seeds=[0], config=config,
                           log_dir=files["dir"] / "adapt", progress=False)
    assert len(records) == 8  # latent-aligned-reopen, pose, pose-reanchored, pose-learned-start on each pair
    for r in records:
        assert 1 <= r.phase1.episodes_run <= 30 and 1 <= r.phase2.episodes_run <= 20
        assert len(r.phase1.successes) == r.phase1.episodes_run
        if r.phase1.reached:
            assert r.phase1.reached_at >= 5 and np.mean(r.phase1.successes[r.phase1.reached_at - 5:
                                                                             r.phase1.reached_at]) >= 0.8
    log = files["dir"] / "adapt" / "latent-aligned-reopen" / pairs[0].name / "seed0" / "phase1.jsonl"
    lines = log.read_text().splitlines()
    first = json.loads(lines[0])
    assert "quality" in first["outcome"] and len(first["pose"]) == 7
    s = summarize(records)
    assert set(s["agents"]) == {"latent-aligned-reopen", "pose", "pose-reanchored", "pose-learned-start"}


def test_no_feasible_pair_is_a_clear_error(world):
    with pytest.raises(InputError, match="feasible"):
        feasible_pairs(world, "target", 3, np.random.default_rng(0), np.arange(48), np.arange(8), presearch=1,
                       max_tries=2)


@pytest.mark.slow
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
    assert json.loads((tmp_path / "run" / "settings.json").read_text())["penalty_on"] == "success"  # the default
    charged = [json.loads(x) for x in (tmp_path / "run" / "episodes.jsonl").read_text().splitlines()]
    assert all((e["reward_parts"]["target_term"] > 0) == e["success"] for e in charged)  # only held grasps pay
    again = run_cli("explore", "--target", f"{files['targets']}:0", "--weights", str(files["weights"]), "--out",
                    str(tmp_path / "run"))
    assert again.returncode == 2 and "--resume" in again.stderr
    assert json.loads((tmp_path / "run" / "settings.json").read_text())["latent_basis"] == "decoder"  # the default
    assert r["weights"] == str(files["weights"]) and f"weights {files['weights']}" in proc.stdout
    settings = json.loads((tmp_path / "run" / "settings.json").read_text())
    assert settings["weights"] == str(files["weights"])
    (tmp_path / "run" / "settings.json").write_text(json.dumps({**settings, "weights": None}))  # an older run
    unnamed = run_cli("explore", "--target", f"{files['targets']}:0", "--out", str(tmp_path / "run"), "--resume",
                      "--budget", "20")
    assert unnamed.returncode == 2 and "does not name its weights" in unnamed.stderr
    named = run_cli("explore", "--target", f"{files['targets']}:0", "--weights", str(files["weights"]), "--out",
                    str(tmp_path / "run"), "--resume", "--budget", "20")
    assert named.returncode == 0, named.stderr
    axes = run_cli("explore", "--target", f"{files['targets']}:0", "--fingertip", "flat", "--weights",
                   str(files["weights"]), "--budget", "20", "--latent-basis", "axes", "--out", str(tmp_path / "axes"))
    assert axes.returncode == 0, axes.stderr
    plain = [json.loads(x) for x in (tmp_path / "axes" / "episodes.jsonl").read_text().splitlines()]
    assert plain[0]["pose"] != charged[0]["pose"]  # the same spread, other axes: other draws
    np.testing.assert_allclose(np.std([e["params"] for e in plain[:10]]), np.std([e["params"] for e in charged[:10]]),
                               rtol=0.5)
    other = run_cli("explore", "--target", f"{files['targets']}:7", "--fingertip", "flat", "--weights",
                    str(files["weights"]), "--budget", "20", "--seed", "3", "--out", str(tmp_path / "run"), "--resume")
    assert other.returncode == 2 and "other settings (seed, target)" in other.stderr  # issue 11.1
    assert "stored seed=0" in other.stderr and "requested seed=3" in other.stderr
    trimesh.creation.box((10, 10, 10)).export(tmp_path / "wide.stl")  # fits the grid, not the hand
    wide = run_cli("explore", "--target", str(tmp_path / "wide.stl"), "--units", "cm", "--weights",
                   str(files["weights"]), "--out", str(tmp_path / "w"))
    assert wide.returncode == 2 and "100.0 mm wide in every direction" in wide.stderr
    assert len(wide.stderr.strip().splitlines()) == 1
    zero = run_cli("explore", "--target", f"{files['targets']}:0", "--weights", str(files["weights"]), "--budget",
                   "0", "--out", str(tmp_path / "z"))
    assert zero.returncode == 2 and "budget" in zero.stderr


def _adapt_args(files, out, *extra):
    return ["adapt", "--targets", str(files["targets"]), "--fingertips", str(files["fingertips"]), "--weights",
            str(files["weights"]), "--pairs", "1", "--seeds", "1", "--budget", "15", "--window", "5",
            "--changes", "target", "--presearch", "12", "--no-episode-logs", "--out", str(out), *extra]


@pytest.mark.slow
def test_adapt_command_writes_records_summary_and_plots_resumes_and_reports(files, tmp_path):
    from conftest import run_cli

    args = _adapt_args(files, tmp_path / "a")
    proc = run_cli(*args)
    assert proc.returncode == 0, proc.stderr
    for agent in ("latent-aligned-reopen", "pose", "pose-reanchored", "pose-learned-start"):
        assert f"| {agent} | target |" in proc.stdout
    assert "| latent-aligned-reopen vs pose | target |" in proc.stdout
    assert "| latent-aligned-reopen vs pose-reanchored | target |" in proc.stdout
    records = (tmp_path / "a" / "records.jsonl").read_text()
    assert len(records.splitlines()) == 4
    for png in ("curves.png", "km.png"):
        assert (tmp_path / "a" / png).read_bytes()[:4] == b"\x89PNG"
    pairs = json.loads((tmp_path / "a" / "pairs.json").read_text())
    assert pairs["settings"]["split"] == "test"  # held-out tasks by default
    again = run_cli(*args)  # everything is done: nothing reruns, the same records come back
    assert again.returncode == 0 and (tmp_path / "a" / "records.jsonl").read_text() == records
    other = run_cli(*_adapt_args(files, tmp_path / "a", "--budget", "16"))
    assert other.returncode == 2 and "other settings (budget)" in other.stderr
    # the report is rebuilt from the records alone, exactly
    rep = run_cli("adapt", "--report", str(tmp_path / "a" / "records.jsonl"), "--out", str(tmp_path / "r"))
    assert rep.returncode == 0, rep.stderr
    assert (tmp_path / "r" / "adapt.md").read_text() == (tmp_path / "a" / "adapt.md").read_text()
    assert (tmp_path / "r" / "summary.json").read_text() == (tmp_path / "a" / "summary.json").read_text()


def test_adapt_command_refuses_bad_arguments_in_one_line(files, tmp_path):
    from conftest import run_cli

    cases = [(["--workers", "0"], "--workers"), (["--address", "auto"], "--address"),
             (["--agents", "latent,bogus"], "bogus"), (["--threshold", "1.5"], "--threshold"),
             (["--baselines", "pose,bogus"], "bogus"), (["--agents", "pose-knn-prior"], "--grasps"),
             (["--agents", "pose", "--baselines", "latent"], "latent not among the agents of --agents")]
    for extra, needle in cases:
        proc = run_cli(*_adapt_args(files, tmp_path / "bad", *extra))
        assert proc.returncode == 2 and needle in proc.stderr, (extra, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1
    missing = run_cli("adapt", "--report", str(tmp_path / "none.jsonl"), "--out", str(tmp_path / "r"))
    assert missing.returncode == 2 and "no such records file" in missing.stderr
    (tmp_path / "file").write_text("x")
    blocked = run_cli(*_adapt_args(files, tmp_path / "file" / "sub"))
    assert blocked.returncode == 2 and "is a file" in blocked.stderr


def test_adapt_report_compares_against_the_baselines_asked_for(tmp_path):
    """--baselines sets which agents the others are measured against (committed records, no simulation)."""
    from pathlib import Path

    from conftest import run_cli

    records = Path(__file__).resolve().parents[1] / "docs" / "data" / "adapt-grasp-aware-v2" / "records.jsonl"
    proc = run_cli("adapt", "--report", str(records), "--baselines", "latent-no-screen,latent", "--out",
                   str(tmp_path / "r"))
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert set(s["improvement"]) == {"latent_vs_latent-no-screen", "pose-learned-start_vs_latent-no-screen",
                                     "pose-learned-start_vs_latent"}


def test_adapt_report_tags_tell_one_agent_run_with_two_weights_apart(tmp_path):
    """--tag: the same agent with other weights on the same pairs (committed validation records) is merged as
    AGENT@TAG and compared like any agent; untagged, the two files collide; a wrong count is a clear error."""
    import dataclasses
    from pathlib import Path

    from conftest import run_cli

    from grammargrasp.explore import summarize
    from grammargrasp.explore.adapt import read_records

    data = Path(__file__).resolve().parents[1] / "docs" / "data" / "val-6d"
    base, six = (data / f"adapt-{w}" / "seed0" / "records.jsonl" for w in ("base", "B"))
    proc = run_cli("adapt", "--report", str(base), str(six), "--tag", "-", "6d", "--baselines",
                   "latent-aligned-reopen", "--out", str(tmp_path / "r"))
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert set(s["agents"]) == {"latent-aligned-reopen", "latent-aligned-reopen@6d"}
    assert s["config"]["agents"] == ["latent-aligned-reopen", "latent-aligned-reopen@6d"]
    assert len(set(s["config"]["weights_by_agent"].values())) == 2
    direct = summarize(read_records(base) + [dataclasses.replace(r, agent="x") for r in read_records(six)],
                       baselines=("latent-aligned-reopen",))
    assert (s["improvement"]["latent-aligned-reopen@6d_vs_latent-aligned-reopen"]
            == direct["improvement"]["x_vs_latent-aligned-reopen"])
    six_base = run_cli("adapt", "--report", str(base), str(six), "--tag", "-", "6d", "--baselines",
                       "latent-aligned-reopen@6d", "--out", str(tmp_path / "b"))
    assert six_base.returncode == 0, six_base.stderr
    assert "latent-aligned-reopen_vs_latent-aligned-reopen@6d" in json.loads(
        (tmp_path / "b" / "summary.json").read_text())["improvement"]
    for extra, message in ((["--tag", "6d"], "1 tag(s) for 2 RECORDS"), ([], "in two of the files"),
                           (["--tag", "-", "a@b"], "holds '@'"),
                           (["--tag", "-", "6d", "--baselines", "nope@6d"], "unknown agent"),
                           (["--tag", "-", "6d", "--baselines", "pose"], "pose not among the agents of the records")):
        bad = run_cli("adapt", "--report", str(base), str(six), *extra, "--out", str(tmp_path / "x"))
        assert bad.returncode == 2 and message in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
    alone = run_cli("adapt", "--tag", "6d", "--targets", "t.h5", "--fingertips", "f.h5", "--out", str(tmp_path / "y"))
    assert alone.returncode == 2 and "use it with --report" in alone.stderr and "--tag picks agents" in alone.stderr


def test_adapt_report_only_keeps_the_agents_asked_for(tmp_path):
    """--only: a merged report drawn with a few of its agents (committed held-out records, no simulation) has
    only their figures, with the full merge's estimates; an agent that did not run is a clear error."""
    from pathlib import Path

    from conftest import run_cli

    data = Path(__file__).resolve().parents[1] / "docs" / "data"
    files = [str(data / f / "records.jsonl") for f in ("adapt-every-size-log", "adapt-tuned-pose")]
    common = ["adapt", "--report", *files, "--tag", "log", "-", "--baselines", "pose,pose-reanchored"]
    full = run_cli(*common, "--out", str(tmp_path / "full"))
    few = run_cli(*common, "--only", "latent-aligned-reopen@log,pose,pose-reanchored", "--out", str(tmp_path / "few"))
    assert full.returncode == 0 and few.returncode == 0, few.stderr
    s, f = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("few", "full"))
    assert set(s["agents"]) == {"latent-aligned-reopen@log", "pose", "pose-reanchored"} < set(f["agents"])
    assert s["config"]["agents"] == ["latent-aligned-reopen@log", "pose", "pose-reanchored"]
    key = "latent-aligned-reopen@log_vs_pose-reanchored"
    for change in ("all", "gripper", "target"):  # the same estimates (the bootstrap's draws follow the agent set)
        for phase in ("phase1", "phase2", "both_reached"):
            assert s["improvement"][key][change][phase]["value"] == f["improvement"][key][change][phase]["value"]
    assert set(s["improvement"]) == {key, "latent-aligned-reopen@log_vs_pose", "pose-reanchored_vs_pose"}
    bad = run_cli(*common, "--only", "pose,latent", "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and "--only: latent not among the agents" in bad.stderr and "Traceback" not in bad.stderr
    alone = run_cli("adapt", "--only", "pose", "--targets", "t.h5", "--fingertips", "f.h5",
                    "--out", str(tmp_path / "y"))
    assert alone.returncode == 2 and "--only picks agents" in alone.stderr


def test_task_pools_hold_out_the_parts_and_designs_the_weights_never_saw(files):
    import h5py

    from grammargrasp.adaptation import task_pools

    _, side = ckpt.load_grammarizer(files["weights"])
    pools = {s: task_pools(files["targets"], files["fingertips"], side["training"], s) for s in
             ("train", "val", "test", "all")}
    with h5py.File(files["targets"], "r") as f:
        part = f["samples/part_index"][:]
    parts = {s: set(part[pools[s][0]]) for s in ("train", "val", "test")}
    assert parts["test"] and not parts["test"] & parts["train"] and not parts["test"] & parts["val"]
    assert sorted(np.concatenate([pools[s][0] for s in ("train", "val", "test")])) == list(pools["all"][0])
    designs = {s: set(pools[s][1]) for s in ("train", "val", "test")}
    assert designs["test"] and not designs["test"] & designs["train"]
    assert set().union(*designs.values()) == set(pools["all"][1])


REFERENCE = dict(pairs_per_kind=1, seeds=1, budget=15, window=5, presearch=12, split="all")
"""The reference experiment of the kill and backend tests: 2 pairs x 1 seed x the 4 default agents."""


@pytest.fixture(scope="module")
def reference(files, tmp_path_factory):
    """The reference experiment run serially, once: (settings, keyword arguments, records, its bytes)."""
    from grammargrasp.adaptation import AdaptExperiment, WorldSpec, run_experiment

    _, side = ckpt.load_grammarizer(files["weights"])
    spec = WorldSpec(str(files["targets"]), str(files["fingertips"]), str(files["weights"]))
    config = AdaptExperiment(**REFERENCE)
    kw = dict(training=side["training"], weights_id="tiny", progress=False, episode_logs=False)
    out = tmp_path_factory.mktemp("reference")
    records = run_experiment(spec, config, out, **kw)
    return spec, config, kw, records, (out / "records.jsonl").read_bytes()


@pytest.mark.slow
def test_records_are_the_same_bytes_on_one_or_two_processes_and_after_a_kill(reference, tmp_path):
    from grammargrasp.adaptation import run_experiment

    spec, config, kw, serial, data = reference
    assert len(serial) == 2 * 1 * 4  # 2 pairs x 1 seed x the 4 default agents
    run_experiment(spec, config, tmp_path / "p", backend="process", workers=2, **kw)
    assert (tmp_path / "p" / "records.jsonl").read_bytes() == data
    # a kill mid-write: one whole record and half of the next remain; the resume redoes only the rest
    lines = data.decode().splitlines(keepends=True)
    (tmp_path / "p" / "records.jsonl").write_text(lines[0] + lines[1][: len(lines[1]) // 2])
    resumed = run_experiment(spec, config, tmp_path / "p", backend="process", workers=2, **kw)
    assert (tmp_path / "p" / "records.jsonl").read_bytes() == data
    assert [r.to_dict() for r in resumed] == [r.to_dict() for r in serial]
    timings = (tmp_path / "p" / "timings.jsonl").read_text().splitlines()
    assert [json.loads(t)["agent"] for t in timings] == [r.agent for r in serial]


def test_records_are_the_same_bytes_on_a_local_ray_instance(files, tmp_path):
    try:
        import ray
    except ImportError:
        pytest.skip("ray is not installed (pip install -e '.[ray]'): the Ray backend is tested where it is")
    from grammargrasp.adaptation import AdaptExperiment, WorldSpec, run_experiment

    _, side = ckpt.load_grammarizer(files["weights"])
    spec = WorldSpec(str(files["targets"]), str(files["fingertips"]), str(files["weights"]))
    config = AdaptExperiment(pairs_per_kind=1, seeds=1, budget=15, window=5, presearch=12, kinds=("target",),
                             split="all")
    kw = dict(training=side["training"], weights_id="tiny", progress=False, episode_logs=False)
    run_experiment(spec, config, tmp_path / "s", **kw)
    try:
        run_experiment(spec, config, tmp_path / "r", backend="ray", workers=2, **kw)
    finally:
        ray.shutdown()
    assert (tmp_path / "r" / "records.jsonl").read_bytes() == (tmp_path / "s" / "records.jsonl").read_bytes()


def test_penalty_is_small_beside_the_quality_spread_at_the_matched_spread(files):
    """Eq. (23) at the defaults: the mean penalty is at most 10 % of the quality's std over a batch."""
    from grammargrasp import weights
    from grammargrasp.calibration import RULE, penalty_scale
    from grammargrasp.explore import RewardConfig

    g, _ = weights.load()  # the shipped weights, on the fixture's generated (never trained on) parts
    cfg = RewardConfig()
    rng = np.random.default_rng(0)
    measured = []
    with TaskWorld(files["targets"], files["fingertips"], g) as world:
        for t in range(0, 48, 3):
            task = Task(t, t % 8)
            if world.presearch(task, 12, rng) == 0:
                continue
            row = penalty_scale(world, [task], 40, rng)[0]
            if row["quality_std"] > 0:
                measured.append(row)
            if len(measured) == 3:
                break
    assert len(measured) == 3
    for row in measured:
        mean_penalty = cfg.alpha * row["penalty_target_mean"] + cfg.beta * row["penalty_gripper_mean"]
        assert mean_penalty <= RULE * row["quality_std"], row
        assert 0.05 < row["penalty_target_mean"] + row["penalty_gripper_mean"] < 20  # standardised: order 1


def test_without_a_success_the_penalty_on_every_episode_narrows_the_latent_search(files):
    """The shipped weights on parts they never saw, every episode failing: the terms on every episode shrink
    the policy's spread on its start, the terms on held grasps only keep it open like the pose agent's."""
    from grammargrasp import weights
    from grammargrasp.calibration import spread_without_success, summarize_failing

    g, _ = weights.load()
    with TaskWorld(files["targets"], files["fingertips"], g) as world:
        rows = [spread_without_success(world, Task(t, t % 8), seed=t, batches=10) for t in (0, 5)]
    s = summarize_failing(rows)
    assert set(s["every"]["std_kept"]) == {"5", "10"}
    assert s["every"]["std_kept"]["10"] < 0.5 * s["success"]["std_kept"]["10"]
    assert s["success"]["std_kept"]["10"] > 0.6 and s["pose-learned-start"]["std_kept"]["10"] > 0.6
    assert s["every"]["last_batch_mm_deg"][0] < s["every"]["first_batch_mm_deg"][0]


def test_penalty_is_taken_in_standardised_units():
    """The eq. (23) terms: per-element mean of squares of the difference over AE3's spread."""
    import torch

    from grammargrasp.explore import grammarizer_callables

    class Fake:
        class ae3:  # noqa: N801
            z_std = torch.tensor([1.0, 2.0, 10.0, 40.0, 40.0])

        @staticmethod
        def decode(z, voxels=False):
            class D:
                pose = np.tile([0, 0, 0, 1.0, 0, 0, 0], (len(z), 1))
                z_t = np.asarray(z)[:, :2]
                z_g = np.asarray(z)[:, 2:]
            return D

    _, penalty = grammarizer_callables(Fake, np.zeros(2), np.zeros(3))
    pt, pg = penalty(np.array([[1.0, 2.0, 10.0, 40.0, 0.0]], dtype=np.float32))
    assert pt[0] == pytest.approx((1 + 1) / 2) and pg[0] == pytest.approx((1 + 1 + 0) / 3)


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


def test_the_pose_agents_executed_rotation_spread_is_below_the_std_it_draws_with():
    """latent-pose-like matches the latent rotation to what the pose agent executes, measured its way."""
    from grammargrasp.experiments import pose_agent_quaternion_spread
    from grammargrasp.explore.spaces import PoseSpace, PoseSpaceConfig

    p0 = np.array([0.0, 0.0, 0.06, 0.0, 1.0, 0.0, 0.0])
    space = PoseSpace(PoseSpaceConfig(start=tuple(p0)))
    draws = space.initial_mean() + space.initial_std() * np.random.default_rng(5).standard_normal((4000, 7))
    q = space.to_poses(draws).poses[:, 3:]
    q = q * np.sign(q @ q[0])[:, None]
    executed = q.std(axis=0).mean()
    measured = pose_agent_quaternion_spread(p0, draws=4000)
    assert measured == pytest.approx(executed, rel=0.03) and measured < 0.85 * PoseSpaceConfig().quaternion_std


@pytest.mark.slow
def test_adapt_killed_mid_run_resumes_to_the_same_records(files, reference, tmp_path):
    """kill -9 of `adapt --workers 2` mid-run, then the same command: the records of an uninterrupted
    serial run of the same experiment (the ``reference`` fixture, run through the library)."""
    import signal
    import subprocess
    import sys
    import time

    from conftest import run_cli

    r = REFERENCE
    args = ["adapt", "--targets", str(files["targets"]), "--fingertips", str(files["fingertips"]), "--weights",
            str(files["weights"]), "--pairs", str(r["pairs_per_kind"]), "--seeds", str(r["seeds"]), "--budget",
            str(r["budget"]), "--window", str(r["window"]), "--presearch", str(r["presearch"]), "--split", r["split"],
            "--changes", "gripper,target", "--no-episode-logs", "--workers", "2", "--out", str(tmp_path / "cut")]
    proc = subprocess.Popen([sys.executable, "-m", "grammargrasp", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    records = tmp_path / "cut" / "records.jsonl"
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if records.exists() and len(records.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(records.read_text().splitlines()) < 8  # killed before the end
    again = run_cli(*args)
    assert again.returncode == 0, again.stderr
    assert records.read_bytes() == reference[4]


# --- grasp-aware weights: the head, the learnt start, the screen -----------------------------------


def test_grasp_aware_weights_carry_the_head_and_its_bank(files):
    g, side = ckpt.load_grammarizer(files["weights"])
    assert g.grasp_aware and side["grasp_aware"] and tuple(g.head.bank.shape) == (32, 7)
    assert 0.0 <= side["metrics"]["head_auc"] <= 1.0 and side["metrics"]["positives"] > 0
    # AE1 and AE2 are read out of the AE3 checkpoint that holds them
    ae1, _ = ckpt.load_component(files["weights"], "ae1", {"target": 16})
    assert ae1.config.latent == g.ae1.config.latent


def test_transfer_keeps_the_learned_grasp_after_a_gripper_change_and_re_encodes_after_a_target_change(world):
    """latent-transfer at a gripper change: the new space decodes, at the mean it returns (zero), to the
    grasp phase 1 learned (the anchor's own decoding error aside); at a target change it is the latent
    agent's space of the new pair with the policy carried as it is."""
    a, b = Task(0, 0), Task(0, 1)
    space_a = world.latent_space(a)
    mean = np.random.default_rng(3).normal(0, 0.3, space_a.dim)
    learned = space_a.to_poses(mean[None]).poses[0]
    space_b, mean_b = world.transferred_latent_space(a, b, space_a, mean)
    np.testing.assert_array_equal(mean_b, np.zeros(space_b.dim))
    at_b = space_b.to_poses(mean_b[None]).poses[0]
    anchored_a = space_a.to_poses(np.zeros((1, space_a.dim))).poses[0]  # how close the anchoring gets
    tol = 3 * np.abs(anchored_a[:3] - world.latent_start(a)[:3]).max() + 2e-3
    np.testing.assert_allclose(at_b[:3], learned[:3], atol=tol)
    assert abs(np.dot(at_b[3:], learned[3:])) > 0.98  # the same orientation
    assert space_b.screens(0) and not space_b.screens(1)  # the first batch after the change is screened
    c = Task(1, 0)
    space_c, mean_c = world.transferred_latent_space(a, c, space_a, mean)
    assert space_c is world.latent_space(c)
    np.testing.assert_array_equal(mean_c, mean)


def test_gated_agent_is_latent_transfer_with_the_penalty_on_held_grasps_in_both_phases(world):
    """latent-gated: the same spaces as latent-transfer (anchor, spread, screen) in phase 1 and after either
    change, with eq. (23)'s terms charged only on successes."""
    agent, ref = make_agents(world, ("latent-gated", "latent-transfer"))
    a = Task(0, 0)
    s1, r1 = agent.space_for(a), ref.space_for(a)
    assert (s1.config.penalty_on, r1.config.penalty_on) == ("success", "every")
    np.testing.assert_array_equal(s1.z_c, r1.z_c)
    np.testing.assert_array_equal(s1.initial_std(), r1.initial_std())
    assert s1.screens(0) and not s1.screens(1)
    mean = np.random.default_rng(5).normal(0, 0.3, s1.dim)
    for b in (Task(0, 1), Task(1, 0)):  # a gripper change, a target change
        s2, m2 = agent.space_after(a, b, s1, mean)
        t2, n2 = ref.space_after(a, b, r1, mean)
        assert s2.config.penalty_on == "success"
        np.testing.assert_array_equal(s2.z_c, t2.z_c)
        np.testing.assert_array_equal(m2, n2)
        sample = s2.to_poses(m2[None])
        assert sample.penalty_on == "success"
        np.testing.assert_array_equal(sample.poses, t2.to_poses(n2[None]).poses)


def test_reanchored_transfer_moves_the_learned_grasp_with_the_centre_of_mass(world):
    """latent-reanchored: after a target change the new space decodes, at zero, to the grasp phase 1
    learned shifted by the change of centre of mass; after a gripper change it is latent-transfer."""
    a, c = Task(0, 0), Task(1, 0)
    space_a = world.latent_space(a)
    mean = np.random.default_rng(4).normal(0, 0.3, space_a.dim)
    learned = space_a.to_poses(mean[None]).poses[0]
    shift = world.start_pose(c)[:3] - world.start_pose(a)[:3]
    assert np.abs(shift).max() > 1e-4  # the two parts' centres of mass differ
    space_c, mean_c = world.reanchored_latent_space(a, c, space_a, mean)
    np.testing.assert_array_equal(mean_c, np.zeros(space_c.dim))
    at_c = space_c.to_poses(mean_c[None]).poses[0]
    anchored_a = space_a.to_poses(np.zeros((1, space_a.dim))).poses[0]
    tol = 3 * np.abs(anchored_a[:3] - world.latent_start(a)[:3]).max() + 2e-3
    np.testing.assert_allclose(at_c[:3], learned[:3] + shift, atol=tol)
    assert abs(np.dot(at_c[3:], learned[3:])) > 0.98
    assert space_c.screens(0) and not space_c.screens(1)
    b = Task(0, 1)
    space_b, _ = world.reanchored_latent_space(a, b, space_a, mean)
    ref_b, _ = world.transferred_latent_space(a, b, space_a, mean)
    np.testing.assert_allclose(space_b.to_poses(np.zeros((1, space_b.dim))).poses,
                               ref_b.to_poses(np.zeros((1, ref_b.dim))).poses)
    assert [a.name for a in make_agents(world, ("latent-reanchored",))] == ["latent-reanchored"]


def test_an_agent_with_space_after_recenters_its_policy_at_the_change(files):
    from grammargrasp.explore import ChangePair, run_adaptation

    g, _ = ckpt.load_grammarizer(files["weights"])
    with TaskWorld(files["targets"], files["fingertips"], g) as w:
        pair = ChangePair("t", "target", Task(0, 0), Task(1, 0))
        agent = make_agents(w, ("latent-transfer",))[0]
        seen = {}

        def spy(before, after, space, mean):
            seen["mean"] = mean
            out = w.transferred_latent_space(before, after, space, mean)
            seen["space"] = out[0]
            return out

        from dataclasses import replace

        cfg = AdaptConfig(phase1_budget=10, phase2_budget=10, stop=StopConfig(window=5, threshold=0.8))
        rec = run_adaptation(pair, 0, replace(agent, space_after=spy), w.objective, 0, cfg)
        assert rec.phase2.episodes_run > 0 and seen["mean"].shape == (seen["space"].dim,)
        again = run_adaptation(pair, 0, agent, w.objective, 0, cfg)
        assert again.to_dict() == rec.to_dict()  # the same run without the spy: deterministic


def test_learnt_start_is_the_best_scored_free_candidate_of_proposals_and_bank(world):
    from grammargrasp.experiments import encode_task, start_proposals
    from grammargrasp.explore import finalize_poses

    task = Task(0, 0)
    s, tip, ev = world.target(0), world.fingertip(0), world.evaluator(Task(0, 0))
    pose = world.learnt_start(task)
    proposals = start_proposals(s, collides=ev.starts_in_collision)
    assert 0 < len(proposals) <= 64
    np.testing.assert_array_equal(proposals, start_proposals(s, collides=ev.starts_in_collision))  # deterministic
    placed, _, _ = world.grammarizer.start_candidates(s.voxels[None].astype(np.uint8), s.physical[None],
                                                      s.environment[None], tip.voxels(16)[None].astype(np.uint8))
    bank = world.grammarizer.head.bank.numpy()
    np.testing.assert_allclose(placed[:, :3] - s.physical[PHYS_COM], bank[:, :3], atol=1e-6)  # offsets from the COM
    pool = np.concatenate([proposals, finalize_poses(placed.astype(np.float64), 0.2)])
    _, z_t, z_g = encode_task(world.grammarizer, s, tip, s.environment, world.start_pose(task))
    scores = world.grammarizer.pose_scores(z_t[None], z_g[None], pool)
    ranked = pool[np.argsort(-scores, kind="stable")]
    free = ~ev.starts_in_collision(ranked)
    assert free.any()
    np.testing.assert_allclose(pose, ranked[np.argmax(free)], atol=1e-6)  # the best whose hand starts free
    learned = world.learned_start_pose_space(task).to_poses(np.array([[0, 0, 0, 1.0, 0, 0, 0]])).poses[0]
    np.testing.assert_allclose(learned, pose, atol=1e-9)  # pose-learned-start starts exactly there


def test_screened_space_keeps_the_best_scored_candidates(world):
    task = Task(1, 1)
    screened, plain = world.latent_space(task, screen="every"), world.latent_space(task, screen="none")
    first = world.latent_space(task)  # the default: the first batch of each phase screened
    assert screened.oversample == 4 and plain.oversample == 1 and plain.screen is None
    assert first.screens(0) and not first.screens(1) and screened.screens(7) and not plain.screens(0)
    np.testing.assert_array_equal(first.z_c, plain.z_c)
    pool = np.random.default_rng(0).normal(0, screened.config.std, (12, screened.dim))
    keep = screened.select(pool, 3)
    scores = screened.screen(screened.z_c[None] + pool)
    assert sorted(keep) == list(keep) and set(keep) == set(np.argsort(-scores, kind="stable")[:3])
    np.testing.assert_array_equal(plain.select(pool, 3), [0, 1, 2])


def test_learnt_spread_is_the_rms_latent_offset_of_the_next_best_start_candidates(world):
    from grammargrasp.experiments import SPREAD_CANDIDATES, SPREAD_RANGE, encode_task

    task = Task(0, 0)
    ranked = world.ranked_starts(task)
    assert 2 <= len(ranked) <= SPREAD_CANDIDATES
    np.testing.assert_array_equal(ranked[0], world.learnt_start(task))  # the learnt start leads
    assert not world.evaluator(task).starts_in_collision(ranked).any()
    matched, learnt = world.latent_space(task), world.latent_space(task, spread="learnt")
    np.testing.assert_array_equal(learnt.z_c, matched.z_c)  # same anchor, another spread
    s = matched.config.std
    assert np.all(matched.initial_std() == s)
    _, z_t, z_g = encode_task(world.grammarizer, world.target(0), world.fingertip(0), world.target(0).environment,
                              world.start_pose(task))
    z = world.grammarizer.pose_codes(z_t[None], z_g[None], ranked).astype(np.float64)
    want = np.clip(np.sqrt(((z[1:] - z[0]) ** 2).mean(axis=0)), SPREAD_RANGE[0] * s, SPREAD_RANGE[1] * s)
    np.testing.assert_allclose(learnt.initial_std(), want, rtol=1e-12)
    assert not np.allclose(learnt.initial_std(), s)  # candidates that differ give a spread of their own
    with pytest.raises(InputError, match="unknown spread"):
        world.latent_space(task, spread="wide")


def test_knn_prior_moves_a_training_parts_own_grasps_back_onto_it(files):
    """The kNN prior (agent pose-knn-prior) uses only train-split pairs; on a training part with k = 1 its
    mean is the quality-weighted mean of that part's own successful grasps (those of the best one's mode)."""
    import h5py

    from grammargrasp.grasps.prior import MIN_STD, _variants, build_prior, from_part, part_frame, to_part
    from grammargrasp.io import read_target

    prior = build_prior(files["grasps"], files["targets"])
    with h5py.File(files["grasps"]) as g:
        split, target, pair = g["pairs/split"][:], g["pairs/target"][:], g["pairs/pair"][:]
        cp, ok, pose = g["candidates/pair"][:], g["candidates/success"][:], g["candidates/pose"][:]
    train_hits = {int(target[i]) for i in np.flatnonzero(split == 0) if ok[cp == pair[i]].any()}
    assert len(prior.descriptors) == sum(ok[cp == pair[i]].any() for i in np.flatnonzero(split == 0))
    t = min(train_hits)
    s = read_target(files["targets"], t)
    com, yaw = part_frame(s.voxels, s.physical, prior.extent)
    own = pose[ok & np.isin(cp, pair[(split == 0) & (target == t)])]
    np.testing.assert_allclose(to_part(from_part(own, com, yaw), com, yaw)[:, :3], own[:, :3], atol=1e-12)
    mean, std = prior.fit(s.voxels, s.physical, k=1)
    assert np.isclose(np.linalg.norm(mean[3:]), 1.0) and mean[3] >= 0
    assert (std[:3] >= MIN_STD[0]).all() and (std[3:] >= MIN_STD[1]).all()
    sym = _variants(own, com)[:, :, :3].reshape(-1, 3)  # its grasps and their symmetric twins
    lo, hi = sym.min(axis=0) - 1e-9, sym.max(axis=0) + 1e-9
    assert np.all((lo <= mean[:3]) & (mean[:3] <= hi))  # a weighted mean of its own grasps' positions
    again = prior.fit(s.voxels, s.physical, k=1)
    np.testing.assert_array_equal(again[0], mean)  # deterministic
    with TaskWorld(files["targets"], files["fingertips"], grasps=files["grasps"]) as w:
        space = w.knn_prior_space(Task(t, 0))
        np.testing.assert_allclose(space.anchor, prior.fit(s.voxels, s.physical)[0], atol=1e-12)
        assert space.name == "pose-knn-prior" and space.initial_std().shape == (7,)
    with TaskWorld(files["targets"], files["fingertips"]) as w, pytest.raises(InputError, match="--grasps"):
        w.knn_prior_space(Task(t, 0))


def test_learnt_start_needs_a_head(files):
    g, _ = ckpt.load_grammarizer(files["weights"])
    g.head = None
    with TaskWorld(files["targets"], files["fingertips"], g) as w:
        with pytest.raises(InputError, match="grasp-aware"):
            w.learned_start_pose_space(Task(0, 0))
        np.testing.assert_allclose(w.latent_start(Task(0, 0)), w.start_pose(Task(0, 0)))  # the top-down prior


def test_grasp_aware_training_resumes_bit_identically(files, tmp_path):
    from grammargrasp.train import AE3Config, train_ae3

    kw = dict(data=str(files["targets"]), fingertips=str(files["fingertips"]), ae1=str(files["weights"]),
              ae2=str(files["weights"]), grasps=str(files["grasps"]), latent=5, hidden=(12,), batch_size=16,
              threads=1, pose_steps=20, bank=16, head_hidden=(8,))
    full = train_ae3(AE3Config(out=str(tmp_path / "a"), epochs=2, **kw))
    train_ae3(AE3Config(out=str(tmp_path / "b"), epochs=1, **kw))
    resumed = train_ae3(AE3Config(out=str(tmp_path / "b"), epochs=2, **kw), resume=True)
    from safetensors.torch import load_file

    a, b = load_file(full.checkpoint), load_file(resumed.checkpoint)  # (header key order is not fixed)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert resumed.best_epoch == full.best_epoch


def test_tuned_pose_encoder_learns_with_ae3_and_resumes_bit_identically(files, tmp_path):
    """--tune-pose: AE2's pose encoder (encoder) or encoder and decoder (path) train with AE3 and the head,
    the checkpoint carries them, and a resumed run gives the same bytes."""
    from safetensors.torch import load_file

    from grammargrasp.train import AE3Config, train_ae3

    kw = dict(data=str(files["targets"]), fingertips=str(files["fingertips"]), ae1=str(files["weights"]),
              ae2=str(files["weights"]), grasps=str(files["grasps"]), latent=5, hidden=(12,), batch_size=16,
              threads=1, pose_steps=20, bank=16, head_hidden=(8,))
    plain = load_file(train_ae3(AE3Config(out=str(tmp_path / "p"), epochs=2, **kw)).checkpoint)
    full = train_ae3(AE3Config(out=str(tmp_path / "a"), epochs=2, tune_pose="encoder", **kw))
    train_ae3(AE3Config(out=str(tmp_path / "b"), epochs=1, tune_pose="encoder", **kw))
    resumed = train_ae3(AE3Config(out=str(tmp_path / "b"), epochs=2, tune_pose="encoder", **kw), resume=True)
    a, b = load_file(full.checkpoint), load_file(resumed.checkpoint)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    enc = [k for k in a if "pose_encoder" in k]
    dec = [k for k in a if "pose_decoder" in k]
    assert enc and dec
    assert any(not torch.equal(a[k], plain[k]) for k in enc)  # the encoder learnt beyond the refit
    assert all(torch.equal(a[k], plain[k]) for k in dec)      # the decoder is the refit one, frozen
    assert "val_pose_path" in (tmp_path / "a" / "log.csv").read_text()  # its round-trip term is logged
    path = load_file(train_ae3(AE3Config(out=str(tmp_path / "c"), epochs=2, tune_pose="path", **kw)).checkpoint)
    assert any(not torch.equal(path[k], plain[k]) for k in dec)  # "path": the decoder learns as well
    with pytest.raises(ValueError, match="grasps"):
        AE3Config(data="t", fingertips="f", ae1="a", ae2="b", tune_pose="encoder")
    with pytest.raises(ValueError, match="choose one of"):
        AE3Config(data="t", fingertips="f", ae1="a", ae2="b", grasps="g", tune_pose="all")


def test_target_rows_make_ae3_carry_targets_beyond_the_grasp_pairs_and_resume_bit_identically(files, tmp_path):
    """--target-rows: each batch also asks AE3 for the z_T of targets drawn from the whole split. Against the
    same recipe without them, the z_T slots of the targets the grasp pairs never hold come back
    closer; the term is logged, a resumed run gives the same bytes, and K = 0 leaves the recipe untouched."""
    from safetensors.torch import load_file

    from grammargrasp.train import AE3Config, train_ae3
    from grammargrasp.train.data import load_fingertips, load_targets, split_by_group
    from grammargrasp.train.grasp import _encode_rows, frozen_encodings, load_grasps

    kw = dict(data=str(files["targets"]), fingertips=str(files["fingertips"]), ae1=str(files["weights"]),
              ae2=str(files["weights"]), grasps=str(files["grasps"]), latent=5, hidden=(12,), batch_size=16,
              threads=1, pose_steps=20, bank=16, head_hidden=(8,), epochs=6, patience=6)
    plain = train_ae3(AE3Config(out=str(tmp_path / "p"), **kw))
    zero = train_ae3(AE3Config(out=str(tmp_path / "z"), target_rows=0, target_weight=3.0, **kw))
    a, z = load_file(plain.checkpoint), load_file(zero.checkpoint)
    assert all(torch.equal(a[k], z[k]) for k in a)  # no rows: the weight is never used
    rows = dict(target_rows=32, target_weight=4.0)
    full = train_ae3(AE3Config(out=str(tmp_path / "a"), **rows, **kw))
    train_ae3(AE3Config(out=str(tmp_path / "b"), **rows, **{**kw, "epochs": 3}))
    resumed = train_ae3(AE3Config(out=str(tmp_path / "b"), **rows, **kw), resume=True)
    f, r = load_file(full.checkpoint), load_file(resumed.checkpoint)
    assert f.keys() == r.keys() and all(torch.equal(f[k], r[k]) for k in f)
    assert "val_target_rows" in (tmp_path / "a" / "log.csv").read_text()
    assert any(not torch.equal(f[k], a[k]) for k in a if k.startswith("ae3."))

    targets = load_targets(files["targets"])
    split = split_by_group(targets.part_index, 0.1, 0.1, 0, "parts")
    grasps, tips = load_grasps(files["grasps"]), load_fingertips(files["fingertips"])
    pos = torch.from_numpy(np.flatnonzero(grasps.success.numpy() > 0.5))
    in_pairs = set(grasps.target.tolist())
    val = torch.from_numpy(np.array([i for i in range(len(targets)) if i not in in_pairs]))
    assert len(val) >= 10 and len(set(split["train"]) & set(val.tolist())) < len(val)  # held-out parts among them

    def z_t_error(checkpoint) -> float:
        g, _ = ckpt.load_grammarizer(checkpoint)
        z_t = _encode_rows(lambda i: g.ae1.encode(targets.voxels[val[i]], targets.physical[val[i]],
                                                  targets.environment[val[i]]), len(val))
        m = z_t.shape[1]
        beside = frozen_encodings(g.ae1, g.ae2, grasps, targets, tips)(pos)[:, m:]  # F_G, F_p of real grasps
        zgt = torch.cat([z_t, beside[torch.arange(len(val)) % len(beside)]], dim=1)
        with torch.no_grad():
            back = g.ae3.decode(g.ae3.encode(zgt))
        return float((g.ae3.normalise(back) - g.ae3.normalise(zgt))[:, :m].square().mean())

    assert z_t_error(full.checkpoint) < 0.9 * z_t_error(plain.checkpoint)
    with pytest.raises(ValueError, match="grasps"):
        AE3Config(data="t", fingertips="f", ae1="a", ae2="b", target_rows=8)
    with pytest.raises(ValueError, match=">= 0"):
        AE3Config(data="t", fingertips="f", ae1="a", ae2="b", grasps="g", target_rows=-1)


def test_pose_rows_keep_ae2s_round_trip_on_its_own_poses_and_resume_bit_identically(files, tmp_path):
    """--pose-rows: the refit of AE2's pose path and, tuned, its round trip also ask back random poses of the
    fingertip dataset (AE2's own training poses). Against the same recipe without them, AE2's round trip on
    the fingertip dataset's held-out poses comes back closer; the term is logged, a resumed run gives the
    same bytes, K = 0 leaves the recipe untouched, and --pose-steps 0 leaves the pose path as AE2 was trained."""
    from safetensors.torch import load_file

    from grammargrasp.train import AE3Config, train_ae3
    from grammargrasp.train.data import load_fingertips, split_by_group
    from grammargrasp.train.grasp import random_pose_metrics

    kw = dict(data=str(files["targets"]), fingertips=str(files["fingertips"]), ae1=str(files["weights"]),
              ae2=str(files["weights"]), grasps=str(files["grasps"]), latent=5, hidden=(12,), batch_size=16,
              threads=1, pose_steps=300, bank=16, head_hidden=(8,), epochs=3, patience=3, tune_pose="path")
    plain = train_ae3(AE3Config(out=str(tmp_path / "p"), **kw))
    zero = train_ae3(AE3Config(out=str(tmp_path / "z"), pose_rows=0, **kw))
    a, z = load_file(plain.checkpoint), load_file(zero.checkpoint)
    assert all(torch.equal(a[k], z[k]) for k in a)
    full = train_ae3(AE3Config(out=str(tmp_path / "a"), pose_rows=64, **kw))
    train_ae3(AE3Config(out=str(tmp_path / "b"), pose_rows=64, **{**kw, "epochs": 2}))
    resumed = train_ae3(AE3Config(out=str(tmp_path / "b"), pose_rows=64, **kw), resume=True)
    f, r = load_file(full.checkpoint), load_file(resumed.checkpoint)
    assert f.keys() == r.keys() and all(torch.equal(f[k], r[k]) for k in f)
    assert "val_pose_rows" in (tmp_path / "a" / "log.csv").read_text()

    tips = load_fingertips(files["fingertips"])
    held = tips.pose[torch.from_numpy(split_by_group(tips.design_index, 0.1, 0.1, 0, "designs")["test"])]

    def deg(checkpoint) -> float:
        g, _ = ckpt.load_grammarizer(checkpoint)
        return random_pose_metrics(g.ae2, held)["random_pose_error_deg"]

    assert deg(full.checkpoint) < deg(plain.checkpoint)
    side = json.loads(full.checkpoint.with_suffix(".json").read_text())
    assert side["training"]["pose_rows"] == 64 and "random_pose_error_deg" in side["metrics"]

    kept = train_ae3(AE3Config(out=str(tmp_path / "k"), **{**kw, "pose_steps": 0, "tune_pose": "none",
                                                            "epochs": 1}))
    g0, _ = ckpt.load_grammarizer(files["weights"])
    g1, _ = ckpt.load_grammarizer(kept.checkpoint)
    for name, t in g1.ae2.state_dict().items():
        assert torch.equal(t, g0.ae2.state_dict()[name]), name  # nothing of AE2 moved, its scales included
    with pytest.raises(ValueError, match="grasps"):
        AE3Config(data="t", fingertips="f", ae1="a", ae2="b", pose_rows=8)
    with pytest.raises(ValueError, match=">= 0"):
        AE3Config(data="t", fingertips="f", ae1="a", ae2="b", grasps="g", pose_rows=-1)


def test_pose_hidden_gives_ae2_a_fresh_pose_path_and_keeps_its_voxel_path(files, tmp_path):
    """--pose-hidden W: the checkpoint's AE2 has pose MLPs of width W, trained by the refit; every voxel-path
    tensor and scale is the source AE2's; F_p keeps its size; no refit, no fresh path."""
    from grammargrasp.train import AE3Config, train_ae3

    kw = dict(data=str(files["targets"]), fingertips=str(files["fingertips"]), ae1=str(files["weights"]),
              ae2=str(files["weights"]), grasps=str(files["grasps"]), latent=5, hidden=(12,), batch_size=16,
              threads=1, pose_steps=40, bank=16, head_hidden=(8,), epochs=1)
    res = train_ae3(AE3Config(out=str(tmp_path / "w"), pose_hidden=24, pose_rows=16, **kw))
    g0, _ = ckpt.load_grammarizer(files["weights"])
    g1, side = ckpt.load_grammarizer(res.checkpoint)
    assert g1.ae2.config.pose_hidden == 24 and side["architecture"]["ae2"]["pose_hidden"] == 24
    assert g1.ae2.config.pose_latent == g0.ae2.config.pose_latent
    assert g1.ae2.pose_encoder[0].out_features == 24
    old = g0.ae2.state_dict()
    for name, t in g1.ae2.state_dict().items():
        if not name.startswith(("pose_encoder.", "pose_decoder.", "position_")):
            assert torch.equal(t, old[name]), name
    assert side["training"]["pose_hidden"] == 24 and np.isfinite(side["pose_path_final_loss"])
    with pytest.raises(ValueError, match="--pose-steps >= 1"):
        AE3Config(**{**kw, "pose_steps": 0}, out="x", pose_hidden=24)
    with pytest.raises(ValueError, match="give grasps"):
        AE3Config(data="t", fingertips="f", ae1="a", ae2="b", pose_hidden=24)


def test_train_ae3_cli_passes_target_rows_and_fusion_widths_through(files, tmp_path):
    from conftest import run_cli

    proc = run_cli("train", "ae3", "--data", str(files["targets"]), "--fingertips", str(files["fingertips"]),
                   "--ae1", str(files["weights"]), "--ae2", str(files["weights"]), "--grasps", str(files["grasps"]),
                   "--epochs", "1", "--batch-size", "16", "--latent", "5", "--threads", "1", "--target-rows", "8",
                   "--target-weight", "2", "--fusion-hidden", "16,8", "--pose-rows", "4", "--pose-steps", "7",
                   "--out", str(tmp_path / "r"))
    assert proc.returncode == 0, proc.stderr
    g, side = ckpt.load_grammarizer(tmp_path / "r")
    assert tuple(g.ae3.config.hidden) == (16, 8)
    assert (side["training"]["target_rows"], side["training"]["target_weight"]) == (8, 2.0)
    assert (side["training"]["pose_rows"], side["pose_path_steps"]) == (4, 7)
    proc = run_cli("train", "ae1", "--data", str(files["targets"]), "--pose-rows", "4", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "give them to train ae3 --grasps" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_evaluate_head_reports_both_aucs(files, tmp_path):
    from conftest import run_cli

    proc = run_cli("evaluate", "head", "--checkpoint", str(files["weights"]), "--data", str(files["targets"]),
                   "--fingertips", str(files["fingertips"]), "--grasps", str(files["grasps"]), "--split", "val",
                   "--json", str(tmp_path / "h.json"))
    assert proc.returncode == 0, proc.stderr
    m = json.loads((tmp_path / "h.json").read_text())
    assert {"head_auc", "raw_pose_auc", "head_beats_raw_pose"} <= set(m) and m["split"] == "val"
    assert "AUC from z_C" in proc.stdout
    pose = [m[f"{a}_pose_{u}"] for a in ("ae3", "ae2") for u in ("mm", "deg")]
    assert all(math.isfinite(v) and v > 0 for v in pose) and "AE2's pose path alone" in proc.stdout
    named = run_cli("evaluate", "head", "--checkpoint", "grasp-aware", "--data", str(files["targets"]),
                    "--fingertips", str(files["fingertips"]), "--grasps", str(files["grasps"]), "--split", "val")
    assert named.returncode == 0 and "AUC from z_C" in named.stdout, named.stderr  # a shipped name works too
    bad = run_cli("evaluate", "head", "--checkpoint", str(files["weights"]), "--data", str(files["targets"]))
    assert bad.returncode == 2 and "--grasps" in bad.stderr


@pytest.mark.slow
def test_sweep_command_same_records_for_any_worker_count_and_resumes(files, tmp_path):
    from conftest import run_cli

    args = ["sweep", "--targets", str(files["targets"]), "--weights", str(files["weights"]), "--families", "flat",
            "--budget", "10"]
    one = run_cli(*args, "--workers", "1", "--out", str(tmp_path / "a"))
    assert one.returncode == 0, one.stderr
    two = run_cli(*args, "--workers", "2", "--out", str(tmp_path / "b"))
    assert two.returncode == 0, two.stderr
    recs = (tmp_path / "a" / "records.jsonl").read_text()
    assert recs == (tmp_path / "b" / "records.jsonl").read_text()
    rows = [json.loads(line) for line in recs.splitlines()]
    assert rows and {r["space"] for r in rows} == {"latent", "pose"} and not (tmp_path / "a" / "partial.jsonl").exists()
    assert "| latent |" in one.stdout and "| pose |" in one.stdout
    again = run_cli(*args, "--workers", "1", "--out", str(tmp_path / "a"))  # all done: the same file back
    assert again.returncode == 0 and (tmp_path / "a" / "records.jsonl").read_text() == recs
    folder = [str(Path(files["weights"]).parent) if a == str(files["weights"]) else a for a in args]
    by_folder = run_cli(*folder, "--workers", "1", "--out", str(tmp_path / "a"))  # the run folder names the same file
    assert by_folder.returncode == 0 and (tmp_path / "a" / "records.jsonl").read_text() == recs, by_folder.stderr
    other = run_cli(*args[:-1], "11", "--out", str(tmp_path / "a"))
    assert other.returncode == 2 and "other settings (budget)" in other.stderr
    bad = run_cli(*args[:-4], "--families", "spoon", "--out", str(tmp_path / "c"))
    assert bad.returncode == 2 and "unknown fingertip family spoon" in bad.stderr
    ungated = run_cli(*args, "--penalty-on", "every", "--out", str(tmp_path / "a"))  # not the default: refused
    assert ungated.returncode == 2 and "other settings (penalty_on)" in ungated.stderr
    axes = run_cli(*args, "--latent-basis", "axes", "--out", str(tmp_path / "a"))  # not the default: refused
    assert axes.returncode == 2 and "other settings (latent_basis)" in axes.stderr
    settings = json.loads((tmp_path / "a" / "settings.json").read_text())
    assert settings["latent_basis"] == "decoder"
    del settings["latent_basis"]  # a folder made before the option existed: it was searched over the latent axes
    (tmp_path / "a" / "settings.json").write_text(json.dumps(settings))
    legacy = run_cli(*args, "--workers", "1", "--out", str(tmp_path / "a"))
    assert legacy.returncode == 2 and "other settings (latent_basis)" in legacy.stderr
    legacy = run_cli(*args, "--latent-basis", "axes", "--workers", "1", "--out", str(tmp_path / "a"))
    assert legacy.returncode == 0 and (tmp_path / "a" / "records.jsonl").read_text() == recs, legacy.stderr
    pose = run_cli(*args, "--spaces", "pose", "--out", str(tmp_path / "p"))  # the pose runs alone, the same bytes
    assert pose.returncode == 0, pose.stderr
    assert (tmp_path / "p" / "records.jsonl").read_text().splitlines() == [x for x in recs.splitlines()
                                                                          if '"space": "pose"' in x]
    same = run_cli("sweep", "--compare", str(tmp_path / "a" / "records.jsonl"), str(tmp_path / "b" / "records.jsonl"))
    n = sum(r["space"] == "latent" for r in rows)
    assert same.returncode == 0 and f"({n} runs)" in same.stdout and "mean +0.0 [+0.0, +0.0]" in same.stdout
    none = run_cli("sweep", "--compare", str(tmp_path / "p" / "records.jsonl"), str(tmp_path / "b" / "records.jsonl"))
    assert none.returncode == 2 and "no run of space latent has a counterpart" in none.stderr


def test_paired_sweep_comparison_counts_runs_and_bounds_the_mean_difference():
    from grammargrasp.sweep import paired

    def rec(t, space, reached, graspable=True):
        return {"target": t, "family": "flat", "seed": 0, "space": space, "reached_at": reached, "budget": 200,
                "graspable": graspable}

    a = [rec(0, "latent", 40), rec(1, "latent", None), rec(2, "latent", 60), rec(3, "latent", 20, False)]
    b = [rec(0, "pose", 50), rec(1, "pose", 100), rec(2, "pose", None), rec(3, "pose", 30)]
    p = paired(a, b, "latent", "pose")
    assert (p["runs"], p["both_reached"], p["only_a"], p["only_b"]) == (3, 1, 1, 1)  # part 3: not graspable
    assert p["mean_difference"] == pytest.approx((-10 + 100 - 140) / 3)
    assert p["interval"][0] <= p["mean_difference"] <= p["interval"][1]
    assert paired(a, b, "latent", "pose") == p  # seeded
    with pytest.raises(InputError, match="no run of space pose"):
        paired(a, a, "pose", "latent")


@pytest.mark.slow
def test_adapt_report_merges_runs_of_other_agents_on_the_same_pairs(files, tmp_path):
    from conftest import run_cli

    for name, agents in (("p", "pose"), ("l", "latent,pose-learned-start")):
        proc = run_cli(*_adapt_args(files, tmp_path / name, "--agents", agents))
        assert proc.returncode == 0, proc.stderr
    both = run_cli("adapt", "--report", str(tmp_path / "p" / "records.jsonl"), str(tmp_path / "l" / "records.jsonl"),
                   "--out", str(tmp_path / "m"))
    assert both.returncode == 0, both.stderr
    s = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert set(s["agents"]) == {"pose", "latent", "pose-learned-start"} and "latent_vs_pose" in s["improvement"]
    assert s["config"]["agents"] == ["pose", "latent", "pose-learned-start"]
    twice = run_cli("adapt", "--report", str(tmp_path / "p" / "records.jsonl"), str(tmp_path / "p" / "records.jsonl"),
                    "--out", str(tmp_path / "t"))
    assert twice.returncode == 2 and "in two of the files" in twice.stderr
    proc = run_cli(*_adapt_args(files, tmp_path / "o", "--agents", "latent", "--budget", "16"))
    assert proc.returncode == 0, proc.stderr
    other = run_cli("adapt", "--report", str(tmp_path / "p" / "records.jsonl"), str(tmp_path / "o" / "records.jsonl"),
                    "--out", str(tmp_path / "x"))
    assert other.returncode == 2 and "budget" in other.stderr


def test_stage_clock_keeps_the_seconds_of_a_killed_stage(tmp_path):
    """A stage killed with SIGKILL and rerun reports the seconds of both runs; a done stage is skipped."""
    import json
    import signal
    import subprocess
    import sys
    import time

    from grammargrasp.commands.reproduce import StageClock

    child = (f"import time; from pathlib import Path; from grammargrasp.commands.reproduce import StageClock; "
             f"StageClock(Path({str(tmp_path)!r}), every=0.1).run('slow', lambda: time.sleep(60))")
    proc = subprocess.Popen([sys.executable, "-c", child])
    clock_file = tmp_path / "stage_clock.json"
    deadline = time.time() + 60
    def spent_so_far() -> float:
        return json.loads(clock_file.read_text()).get("slow", 0.0) if clock_file.exists() else 0.0

    while time.time() < deadline and spent_so_far() <= 0.5:
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    spent = json.loads(clock_file.read_text())["slow"]
    assert spent > 0.5 and not (tmp_path / "stage_times.json").exists()
    clock = StageClock(tmp_path, every=0.1)
    clock.run("slow", lambda: time.sleep(0.2))
    assert clock.times["slow"] >= spent + 0.2
    assert json.loads((tmp_path / "stage_times.json").read_text())["slow"] == clock.times["slow"]
    assert json.loads(clock_file.read_text()) == {}  # nothing partial is left
    ran = []
    StageClock(tmp_path).run("slow", lambda: ran.append(1))
    assert ran == []  # done before: not run again


@pytest.mark.slow
def test_reproduce_runs_every_stage_end_to_end_and_resumes(tmp_path):
    """The whole pipeline at a tiny scale of one's own: every stage runs (the evaluation once failed on
    AE2's run folder), report.md has Table I with the default latent agent, and a rerun redoes nothing."""
    import json

    from grammargrasp.commands.reproduce import Scale, reproduce

    tiny = Scale(samples=240, designs=40, epochs=(1, 1, 2), pairs=1, seeds=1, budget=20, grasp_pairs=8,
                 grasp_candidates=8, pose_steps=50)
    report = reproduce(tiny, tmp_path / "r", workers=1)
    text = report.read_text()
    times = json.loads((tmp_path / "r" / "stage_times.json").read_text())
    assert list(times) == ["targets", "fingertips", "ae1", "ae2", "grasps", "ae3", "evaluate", "adapt"]
    assert "# grammargrasp reproduction (custom)" in text and "| AE3 | 71.16% |" in text
    assert "after a change, latent-aligned-reopen vs pose" in text and "| total |" in text
    metrics = json.loads((tmp_path / "r" / "ae_metrics.json").read_text())
    assert set(metrics) == {"ae1", "ae2", "ae3"} and 0 <= metrics["ae2"]["iou"] <= 1
    assert reproduce(tiny, tmp_path / "r", workers=1).read_text() == text  # resumed: nothing reruns


def test_shipped_tuned_pose_weights_are_the_documented_recipe():
    """--weights tuned-pose: grasp-aware, with the pose path tuned at round-trip weight 10, and a head."""
    from grammargrasp import weights
    from grammargrasp.checkpoint import read_sidecar

    g, _ = weights.load("tuned-pose")
    assert g.grasp_aware
    t = read_sidecar(weights.resolve("tuned-pose"), "ae3")["training"]
    assert t["grasps"] and t["tune_pose"] == "path" and t["pose_path_weight"] == 10.0


def test_shipped_tuned_pose_6d_weights_hold_the_longer_trained_autoencoders():
    """--weights tuned-pose-6d: the tuned-pose recipe on the committed 50-epoch AE1 and 6d-rotation AE2,
    whose weight files' hashes its sidecar names; its pose decoder gives unit quaternions."""
    from grammargrasp import weights
    from grammargrasp.checkpoint import read_sidecar

    root = Path(__file__).resolve().parents[1] / "docs" / "data"
    g, side = weights.load("tuned-pose-6d")
    assert g.grasp_aware and g.ae2.config.rotation == "6d" and side["architecture"]["ae2"]["rotation"] == "6d"
    t = side["training"]
    assert t["grasps"] == "grasps1500.h5" and t["tune_pose"] == "path" and t["pose_path_weight"] == 10.0
    for kind, folder in (("ae1", "reproduce-full/state/ae1"), ("ae2", "ablation-ae2-full/6d-constant")):
        digest = hashlib.sha256((root / folder / f"{kind}.safetensors").read_bytes()).hexdigest()
        assert side[f"{kind}_sha256"] == digest
    assert read_sidecar(root / "reproduce-full" / "state" / "ae1" / "ae1.safetensors", "ae1")["epoch"] == 50
    pose = g.decode_pose(np.zeros((4, g.latent), dtype=np.float32))
    np.testing.assert_allclose(np.linalg.norm(pose[:, 3:], axis=1), 1.0, rtol=1e-5)
    assert np.all(pose[:, 3] >= 0)


def test_shipped_every_size_weights_hold_the_every_size_ae1():
    """--weights every-size: the tuned-pose-6d recipe, AE2 and grasp data on the committed 50-epoch
    --log-scales AE1 of every size; they are the AE3 of the committed validation screen, and their training
    range is that AE1's."""
    from grammargrasp import weights

    root = Path(__file__).resolve().parents[1] / "docs" / "data"
    g, side = weights.load("every-size")
    six = weights.load("tuned-pose-6d")[1]
    assert g.grasp_aware and side["ae2_sha256"] == six["ae2_sha256"] and side["ae1_sha256"] != six["ae1_sha256"]
    digest = hashlib.sha256((root / "ae1-wide" / "wide-log-50" / "ae1.safetensors").read_bytes()).hexdigest()
    assert side["ae1_sha256"] == digest and g.ae1.config.log_scales
    screened = json.loads((root / "ae1-wide" / "ae3-wlog" / "ae3.json").read_text())
    assert side == screened  # the very weights the screen ran
    t = side["training"]
    assert (t["grasps"], t["tune_pose"], t["pose_path_weight"]) == (six["training"]["grasps"], "path", 10.0)
    assert side["training_range"]["generator"]["edge_range"] == [0.04, 0.11]
    assert side["training_range"]["mass_kg"][1] > 1.5 > six["training_range"]["mass_kg"][1]


def test_docs_list_every_shipped_checkpoint_and_the_default():
    from grammargrasp import weights

    doc = (Path(__file__).resolve().parents[1] / "docs" / "autoencoders.md").read_text()
    table = doc[doc.index("## The shipped weights"):doc.index("The figures of this section")]
    for name, path in weights.NAMED.items():
        assert f"| `{name}`" in table and f"| `{path.stem}` |" in table, name
    assert f"| `{weights.DEFAULT}` (the default" in table and table.count("(the default since") == 1
    count = {5: "Five", 6: "Six", 7: "Seven", 8: "Eight"}[len(weights.NAMED)]
    assert f"{count} checkpoints ship" in table


def test_the_anchors_adam_is_torchs_adam_bit_for_bit() -> None:
    # experiments.Adam stands in for torch.optim.Adam (whose import costs each worker about 2 s): the same
    # arithmetic, so 300 steps on a non-convex loss give the very same parameters.
    import torch

    from grammargrasp.experiments import Adam

    torch.manual_seed(0)
    w = torch.randn(8, 5)
    mine = torch.zeros(1, 8, requires_grad=True)
    ref = torch.zeros(1, 8, requires_grad=True)
    opt, ref_opt = Adam(mine, lr=0.05), torch.optim.Adam([ref], lr=0.05)
    for _ in range(300):
        for p, o in ((mine, opt), (ref, ref_opt)):
            p.grad = None
            (torch.tanh(p @ w) - 0.3).square().sum().backward()
            o.step()
    assert torch.equal(mine, ref) and not torch.equal(mine, torch.zeros(1, 8))


def test_stage_clock_rewrites_a_missing_dataset_uncounted_and_checks_its_bytes(tmp_path):
    # reproduce resumed on a machine that has the run folder's small files but not its datasets
    from grammargrasp.commands.reproduce import StageClock

    data = tmp_path / "data.bin"
    calls = []

    def write(content: bytes):
        def fn():
            calls.append(content)
            data.write_bytes(content)
        return fn

    clock = StageClock(tmp_path)
    clock.run("data", write(b"same bytes"), data)
    seconds = clock.times["data"]
    recorded = json.loads((tmp_path / "stage_outputs.json").read_text())["data"]
    assert recorded == hashlib.sha256(b"same bytes").hexdigest()
    StageClock(tmp_path).run("data", write(b"never called"), data)  # done, file present: skipped
    assert calls == [b"same bytes"]
    data.unlink()
    again = StageClock(tmp_path)
    again.run("data", write(b"same bytes"), data)
    assert calls == [b"same bytes", b"same bytes"] and data.read_bytes() == b"same bytes"
    assert again.times["data"] == seconds  # the rewrite is not counted
    data.unlink()
    with pytest.raises(InputError, match="differs from the first run's"):
        StageClock(tmp_path).run("data", write(b"other bytes"), data)


def test_stage_clock_leaves_a_missing_dataset_unwritten_when_no_stage_left_reads_it(tmp_path):
    from grammargrasp.commands.reproduce import StageClock

    data, calls = tmp_path / "grasps.h5", []
    StageClock(tmp_path).run("grasps", lambda: (calls.append(1), data.write_bytes(b"grasps")), data)
    data.unlink()
    StageClock(tmp_path).run("grasps", lambda: calls.append(2), data, needed=False)  # AE3 already trained
    assert calls == [1] and not data.exists()
    StageClock(tmp_path).run("grasps", lambda: (calls.append(3), data.write_bytes(b"grasps")), data)
    assert calls == [1, 3] and data.read_bytes() == b"grasps"  # needed again: written and checked


def test_stage_clock_records_the_blas_kernels_and_names_the_first_runs_on_a_mismatch(tmp_path):
    # numpy's OpenBLAS picks kernels by CPU; a dataset rewritten on another CPU can differ in its last bits
    from grammargrasp.commands.reproduce import StageClock, openblas_core

    here = openblas_core()
    assert here  # numpy's wheels bundle OpenBLAS
    data = tmp_path / "data.bin"
    StageClock(tmp_path).run("data", lambda: data.write_bytes(b"first"), data)
    assert json.loads((tmp_path / "stage_machine.json").read_text()) == {"openblas_core": here}
    (tmp_path / "stage_machine.json").write_text(json.dumps({"openblas_core": "Penryn"}))
    data.unlink()
    with pytest.raises(InputError, match=f"ran {here} kernels here and Penryn in the first run: rerun with "
                                         "OPENBLAS_CORETYPE=Penryn"):
        StageClock(tmp_path).run("data", lambda: data.write_bytes(b"second"), data)


def test_aligned_carry_agent_is_the_gated_agent_in_the_decoders_basis_carried_to_phase_2(world):
    """latent-aligned-carry: latent-gated's anchor, spread, screen and penalty rule, with its explorer's axes
    the decoder's pose-sensitive directions at the phase-1 anchor; after either change the policy keeps them."""
    from grammargrasp.experiments import decoder_basis

    agent, ref = make_agents(world, ("latent-aligned-carry", "latent-gated"))
    a = Task(0, 0)
    s1, r1 = agent.space_for(a), ref.space_for(a)
    assert r1.basis is None and s1.config.penalty_on == "success"
    np.testing.assert_array_equal(s1.z_c, r1.z_c)
    np.testing.assert_array_equal(s1.initial_std(), r1.initial_std())
    np.testing.assert_array_equal(s1.basis, decoder_basis(s1.decode, s1.z_c))
    u = np.random.default_rng(6).normal(0, 0.3, (4, s1.dim))
    np.testing.assert_array_equal(s1.to_poses(u).poses, r1.to_poses(u @ s1.basis.T).poses)
    for b in (Task(0, 1), Task(1, 0)):  # a gripper change, a target change
        s2, m2 = agent.space_after(a, b, s1, u[0])
        t2, n2 = ref.space_after(a, b, r1, u[0] @ s1.basis.T)
        np.testing.assert_array_equal(s2.basis, s1.basis)
        np.testing.assert_array_equal(s2.z_c, t2.z_c)
        np.testing.assert_allclose(s2.delta(m2[None])[0], n2, atol=1e-12)
    with pytest.raises(InputError, match="unknown latent basis 'skew'"):
        world.latent_space(a, basis="skew")


def test_rebased_aligned_agents_take_the_decoder_basis_of_the_new_anchor_and_keep_the_perturbation(world):
    """latent-aligned-rebased: after either change the space's basis is the decoder's at its new anchor, and
    a carried mean is the same perturbation of z_C; latent-aligned does so after a target change only and
    keeps the phase-1 basis after a gripper change, as latent-aligned-carry does after either."""
    from grammargrasp.experiments import decoder_basis

    both, target_only, carry = make_agents(world, ("latent-aligned-rebased", "latent-aligned",
                                                   "latent-aligned-carry"))
    a = Task(0, 0)
    s1 = both.space_for(a)
    np.testing.assert_array_equal(s1.basis, carry.space_for(a).basis)
    mean = np.random.default_rng(7).normal(0, 0.3, s1.dim)
    for agent, b, rebased in ((both, Task(0, 1), True), (both, Task(1, 0), True),
                              (target_only, Task(0, 1), False), (target_only, Task(1, 0), True)):
        s2, m2 = agent.space_after(a, b, s1, mean)
        c2, n2 = carry.space_after(a, b, s1, mean)
        np.testing.assert_array_equal(s2.z_c, c2.z_c)
        np.testing.assert_array_equal(s2.basis, decoder_basis(s2.decode, s2.z_c) if rebased else s1.basis)
        np.testing.assert_allclose(s2.delta(m2[None]), c2.delta(n2[None]), atol=1e-12)  # the same perturbation
    assert not np.array_equal(decoder_basis(s1.decode, s1.z_c), both.space_after(a, Task(1, 0), s1, mean)[0].basis)


def test_whitened_agent_is_the_reopening_aligned_agent_with_one_pose_std_per_decoder_direction(world):
    """latent-whitened: latent-aligned-reopen's anchor, basis, screen, penalty rule, re-open rule and transfer,
    its initial spread whitened_std in that basis; the whitened spread needs the decoder basis."""
    from grammargrasp.experiments import POWER_OPTIONS, whitened_std

    agent, ref = make_agents(world, ("latent-whitened", "latent-aligned-reopen"))
    a = Task(0, 0)
    s1, r1 = agent.space_for(a), ref.space_for(a)
    np.testing.assert_array_equal(s1.z_c, r1.z_c)
    np.testing.assert_array_equal(s1.basis, r1.basis)
    assert s1.config.penalty_on == r1.config.penalty_on == "success" and s1.oversample == r1.oversample
    m = r1.initial_std()
    assert np.ptp(m) == 0  # the reference is isotropic
    np.testing.assert_array_equal(s1.initial_std(), whitened_std(s1.decode, s1.z_c, s1.basis, m[0]))
    assert not np.array_equal(s1.initial_std(), m)
    assert POWER_OPTIONS["latent-whitened"] == POWER_OPTIONS["latent-aligned-reopen"]
    mean = np.random.default_rng(8).normal(0, 0.3, s1.dim)
    for b in (Task(0, 1), Task(1, 0)):
        s2, m2 = agent.space_after(a, b, s1, mean)
        t2, n2 = ref.space_after(a, b, r1, mean)
        np.testing.assert_array_equal(s2.z_c, t2.z_c)
        np.testing.assert_array_equal(s2.basis, t2.basis)
        np.testing.assert_array_equal(m2, n2)
    with pytest.raises(InputError, match="decoder basis"):
        world.latent_space(a, spread="whitened", basis="axes")


def test_decoder_sensitivity_reports_falling_singular_values_in_pose_units(world):
    """bench basis's figures on the tiny model: falling, non-negative singular values, the pose's in pose-agent
    stds per matched step and the position's in mm, consistent with the Jacobian they come from."""
    from grammargrasp.calibration import decoder_sensitivity, summarize_sensitivity
    from grammargrasp.experiments import pose_jacobian

    rows = [decoder_sensitivity(world, Task(i, 0)) for i in range(2)]
    for r in rows:
        for key in ("pose_std_per_step", "mm_per_step", "deg_per_step"):
            v = np.array(r[key])
            assert np.all(v >= 0) and np.all(np.diff(v) <= 1e-12) and v[0] > 0, (key, v)
        space = world.latent_space(Task(*r["task"]), penalty_on="success")
        jac = pose_jacobian(space.decode, space.z_c)
        assert r["pose_std_per_step"][0] == pytest.approx(np.linalg.norm(jac, 2) * r["matched_std"])
        assert r["mm_per_step"][0] == pytest.approx(np.linalg.norm(jac[:3], 2) * 10 * r["matched_std"])
    s = summarize_sensitivity(rows)
    assert s["tasks"] == 2 and s["pose_ratio_1_to_6_median"] >= 1 and s["rotation_ratio_median"] >= 1


def test_the_reopening_agent_is_latent_aligned_with_a_reopening_power(world):
    from grammargrasp.explore import PoWERConfig

    agent, ref = make_agents(world, ("latent-aligned-reopen", "latent-aligned"))
    assert agent.explorer_config == PoWERConfig(rule="episodic", reopen_without_signal=True)
    assert ref.explorer_config is None
    np.testing.assert_array_equal(agent.space_for(Task(0, 0)).basis, ref.space_for(Task(0, 0)).basis)
    paper, cmaes = make_agents(world, ("latent-aligned-reopen",), "power_paper")[0], \
        make_agents(world, ("latent-aligned-reopen",), "cmaes")[0]
    assert paper.explorer_config.rule == "paper" and cmaes.explorer_config is None
