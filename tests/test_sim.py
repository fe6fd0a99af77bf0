"""The grasp simulator with the real MuJoCo physics (no mocks): physics invariants, contracts, backends."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from grammargrasp import voxels
from grammargrasp.environment import Environment
from grammargrasp.errors import InputError
from grammargrasp.fingertips import FAMILY_NAMES, default_fingertip
from grammargrasp.sim import (
    EpisodeConfig,
    GraspEvaluator,
    GraspOutcome,
    Scene,
    SimTarget,
    box_mesh,
    evaluate,
    run_episode,
)
from grammargrasp.sim.episode import Episode, decay_to_largest
from grammargrasp.sim.scene import combined_friction
from grammargrasp.targets import PHYS_COM, PHYS_MASS, PHYS_MOMENTS

TOP_DOWN = [0.0, 1.0, 0.0, 0.0]  # TCP +z along world -z, fingers closing along world y
CENTRED = [0.0, 0.0, 0.0, *TOP_DOWN]
FLAT = default_fingertip("flat")  # the simulator takes resolved fingertips only


@pytest.fixture(scope="module")
def block_scene() -> Scene:
    return Scene(SimTarget(box_mesh(0.05)), FLAT)


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    """Half anywhere in the workspace, half tilted top-down grasps near the part (the hard cases)."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    far = np.concatenate([rng.uniform(-0.08, 0.08, (n, 3)), q], axis=1)
    near = []
    for _ in range(n):
        yaw, tilt = rng.uniform(-np.pi, np.pi), rng.normal(0.0, 0.3)
        qz = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
        qx = np.array([math.cos(tilt / 2), math.sin(tilt / 2), 0, 0])
        a, b = np.empty(4), np.empty(4)
        mujoco.mju_mulQuat(a, qz, np.array(TOP_DOWN))
        mujoco.mju_mulQuat(b, a, qx)
        near.append(np.r_[rng.normal(0, 0.01, 2), rng.uniform(-0.01, 0.035), b])
    return np.concatenate([far[: n // 2], np.array(near)[: n - n // 2]])


def assert_finite(o: GraspOutcome) -> None:
    for k, v in o.to_dict().items():
        if isinstance(v, float):
            assert math.isfinite(v), k
    assert 0.0 <= o.quality <= 1.0


def test_centred_grasp_across_a_50mm_block_holds(block_scene):
    o = run_episode(block_scene, CENTRED)
    assert o.success and o.failure_reason == "" and not o.unstable
    assert o.lifted_height_m > 0.09
    assert o.slip_mm < 1.0 and o.rotation_deg < 1.0
    assert o.peak_penetration_mm < 1.0  # pads do not sink into the part
    assert o.quality > 0.8


def test_grasp_across_more_than_80mm_fails():
    scene = Scene(SimTarget(box_mesh((0.04, 0.09, 0.04))), FLAT)  # 90 mm along the closing axis
    o = run_episode(scene, CENTRED)
    assert not o.success and o.quality == 0.0
    assert o.failure_reason == "start_in_collision" and o.n_steps == 0


def test_a_miss_fails(block_scene):
    o = run_episode(block_scene, [0.0, 0.1, 0.0, *TOP_DOWN])  # beside the block
    assert not o.success and o.failure_reason == "missed" and o.quality == 0.0


def test_object_at_rest_stays_at_rest(block_scene):
    s = block_scene
    s.reset(np.array([0.0, 0.0, 0.2]), np.array(TOP_DOWN))
    start = s.data.qpos[s.part_qadr : s.part_qadr + 7].copy()
    mujoco.mj_step(s.model, s.data, 1000)  # 2 s
    end = s.data.qpos[s.part_qadr : s.part_qadr + 7]
    assert np.linalg.norm(end[:3] - start[:3]) < 1e-4
    assert abs(abs(float(np.dot(end[3:], start[3:]))) - 1.0) < 1e-8
    assert np.abs(s.data.qvel).max() < 1e-3


def test_scene_uses_exact_mass_properties(block_scene):
    s = block_scene
    mp = voxels.mass_properties(box_mesh(0.05), 1240.0)
    assert s.model.body_mass[s.part_body] == pytest.approx(mp.mass, rel=1e-9)
    np.testing.assert_allclose(s.model.body_ipos[s.part_body], mp.com, atol=1e-12)
    assert sorted(s.model.body_inertia[s.part_body]) == pytest.approx(sorted(mp.principal_moments), rel=1e-6)
    assert s.n_boxes == 1  # the block's voxels merge into one box


def test_random_poses_give_no_nan_and_no_crash(block_scene):
    poses = random_poses(np.random.default_rng(7), 200)
    outcomes = [run_episode(block_scene, p) for p in poses]
    for o in outcomes:
        assert_finite(o)
    assert sum(o.unstable for o in outcomes) <= 2  # instabilities are reported, never raised
    assert any(o.success for o in outcomes)


@pytest.mark.parametrize("mu", [0.3, 0.8])
def test_least_holding_force_agrees_with_coulomb(mu):
    scene = Scene(SimTarget(box_mesh(0.05), friction=mu), FLAT)
    o = run_episode(scene, CENTRED)
    assert o.success
    coulomb = scene.mass_properties.mass * 9.81 / (2 * scene.pad_friction)
    assert o.least_holding_force_N == pytest.approx(coulomb, rel=0.2)


def test_featurenet_part_of_many_boxes_holds_like_coulomb():
    from grammargrasp import targets

    spec = targets.sample_part(np.random.default_rng(1), targets.class_id("o_ring"),
                               targets.TargetConfig(parts=1, samples=1))
    scene = Scene(SimTarget(spec.mesh(), friction=0.4), FLAT)
    assert scene.n_boxes > 10  # seams between merged boxes must not snag the pads
    com = scene.mass_properties.com
    o = run_episode(scene, [com[0], com[1], com[2], *TOP_DOWN])
    assert o.success
    coulomb = scene.mass_properties.mass * 9.81 / (2 * scene.pad_friction)
    assert o.least_holding_force_N == pytest.approx(coulomb, rel=0.2)


def test_humidity_moves_the_least_holding_force_the_documented_way(block_scene):
    dry, humid = Environment(relative_humidity=0.0), Environment(relative_humidity=60.0)
    f_dry = run_episode(block_scene, CENTRED, dry).least_holding_force_N
    f_humid = run_episode(block_scene, CENTRED, humid).least_holding_force_N
    block_scene.apply_environment(Environment())
    # more friction at the humidity peak -> less force needed, in proportion (Coulomb: F ~ 1 / mu)
    assert f_humid < f_dry
    assert f_dry / f_humid == pytest.approx(humid.friction_factor / dry.friction_factor, rel=0.06)


def test_zero_gravity_holds_through_the_disturbance(block_scene):
    o = run_episode(block_scene, CENTRED, Environment(gravity=0.0))
    block_scene.apply_environment(Environment())
    assert o.success and o.slip_mm < 1.0
    assert o.least_holding_force_N == pytest.approx(EpisodeConfig().force_floor, rel=1e-6)


def test_quality_equals_the_sum_of_its_logged_parts(block_scene):
    poses = [CENTRED, [0.0, 0.01, 0.01, *TOP_DOWN], [0.0, 0.1, 0.0, *TOP_DOWN]]
    for o in (run_episode(block_scene, p) for p in poses):
        assert o.quality == o.quality_success + o.quality_stability + o.quality_force
        d = o.to_dict()
        assert d["quality"] == d["quality_success"] + d["quality_stability"] + d["quality_force"]


def test_injected_nan_is_an_unstable_outcome_not_an_exception(block_scene):
    count = [0]

    def poison(phase: str, scene: Scene) -> None:
        count[0] += 1
        if count[0] == 300:
            scene.data.qvel[:] = np.nan

    o = run_episode(block_scene, CENTRED, recorder=poison)
    assert o.unstable and not o.success and o.quality == 0.0 and o.failure_reason == "unstable"
    assert o.lifted_height_m == 0.0  # unstable in the lift: no lift recorded (grasp_summary counts on it)
    assert_finite(o)
    assert run_episode(block_scene, CENTRED).success  # the next reset recovers


def test_decays_side_by_side_stop_once_they_cannot_matter_and_find_the_largest_force():
    """Three blocks of different friction, each held: decaying side by side finds the largest least holding
    force the full episodes give, and stops the others early at bounds between their own force and it."""
    scenes = [Scene(SimTarget(box_mesh(0.05), friction=mu), FLAT) for mu in (0.8, 0.3, 0.5)]
    full = [run_episode(sc, CENTRED) for sc in scenes]
    assert all(o.success for o in full)
    forces = [o.least_holding_force_N for o in full]
    episodes = [Episode(sc, CENTRED) for sc in scenes]
    assert all(e.hold() for e in episodes)
    largest, stopped = decay_to_largest(episodes)
    assert largest == max(forces) and forces.index(largest) == 1  # the least friction needs the most force
    assert set(stopped) == {0, 2}
    for i, bound in stopped.items():
        assert forces[i] <= bound <= largest
        assert episodes[i].outcome().least_holding_force_N is None and episodes[i].outcome().success
        assert episodes[i].stepper.steps < full[i].n_steps
    own, whole = episodes[1].outcome().to_dict(), full[1].to_dict()
    for key in ("n_steps", "sim_time_s", "wall_time_s"):  # it stops once its own force is known
        own.pop(key), whole.pop(key)
    assert own == whole and episodes[1].stepper.steps < full[1].n_steps
    with pytest.raises(ValueError, match="held episodes"):
        decay_to_largest([Episode(scenes[0], [0.0, 0.0, 0.2, *TOP_DOWN])])  # never held: no decay
    twice = [Episode(scenes[0], CENTRED) for _ in range(2)]
    assert all(e.hold() for e in twice)
    with pytest.raises(ValueError, match="its own scene"):
        decay_to_largest(twice)


def test_an_instability_in_a_side_by_side_decay_makes_the_grip_force_the_largest(block_scene):
    count = [0]

    def poison(phase: str, scene: Scene) -> None:
        count[0] += phase == "ramp"
        if count[0] == 30:
            scene.data.qvel[:] = np.nan

    other = Scene(SimTarget(box_mesh(0.05), friction=0.3), FLAT)
    episodes = [Episode(block_scene, CENTRED, recorder=poison), Episode(other, CENTRED)]
    assert all(e.hold() for e in episodes)
    largest, stopped = decay_to_largest(episodes)
    assert largest == EpisodeConfig().grip_force and list(stopped) == [1]
    assert episodes[0].outcome().failure_reason == "unstable" and episodes[1].outcome().success
    assert episodes[0].outcome().lifted_height_m > 0.09  # unstable in the decay: the lift is recorded


def test_repeated_runs_and_backends_give_identical_outcomes():
    target = SimTarget(box_mesh((0.05, 0.04, 0.03)))
    poses = random_poses(np.random.default_rng(3), 6)
    serial = evaluate(target, FLAT, poses, backend="serial")
    assert evaluate(target, FLAT, poses, backend="serial") == serial
    assert evaluate(target, FLAT, poses, backend="process", workers=2) == serial
    with GraspEvaluator(target, FLAT, backend="process", workers=2) as ev:  # one pool, two batches
        assert ev.evaluate(poses[:3]) == serial[:3] and ev.evaluate(poses) == serial
    with GraspEvaluator(target, FLAT, backend="process", workers=2, start_method="spawn") as ev:
        assert ev.evaluate(poses) == serial  # workers that compile their own scene agree too
    noisy = EpisodeConfig(pose_noise=0.002)
    a = evaluate(target, FLAT, poses, backend="serial", config=noisy, seed=11)
    assert evaluate(target, FLAT, poses, backend="process", workers=2, config=noisy, seed=11) == a


def test_ray_backend_matches_or_says_what_is_missing():
    target, poses = SimTarget(box_mesh(0.05)), np.array([CENTRED])
    try:
        import ray  # noqa: F401
    except ImportError:
        with pytest.raises(InputError, match="ray"):
            evaluate(target, FLAT, poses, backend="ray", workers=2)
        return
    assert evaluate(target, FLAT, poses, backend="ray", workers=1) == evaluate(target, FLAT, poses,
                                                                                    backend="serial")


@pytest.mark.parametrize("pose,match", [
    ([0, 0, 0, 0, 1, 0, float("nan")], "NaN"),
    ([0, 0, float("inf"), 0, 1, 0, 0], "NaN"),
    ([0, 0, 0, 0, 2.0, 0, 0], "norm"),
    ([0.5, 0, 0, 0, 1, 0, 0], "workspace"),
    ([0, 0, 0, 1, 0, 0], "7 numbers"),
])
def test_bad_poses_are_input_errors(block_scene, pose, match):
    with pytest.raises(InputError, match=match):
        run_episode(block_scene, pose)
    with pytest.raises(InputError):
        evaluate(SimTarget(box_mesh(0.05)), FLAT, [pose] if len(pose) == 7 else pose, backend="serial")


def test_near_unit_quaternions_are_normalised(block_scene):
    a = run_episode(block_scene, [0, 0, 0, 0, 1.02, 0, 0])
    b = run_episode(block_scene, [0, 0, 0, 0, -1.0, 0, 0])  # -q is the same rotation
    assert a == run_episode(block_scene, CENTRED) == b


def test_the_callers_pose_is_never_written(block_scene):
    pose = np.array([0, 0, 0, 0, -1.02, 0, 0])
    pose.setflags(write=False)  # as Ray and shared memory hand it over
    run_episode(block_scene, pose)
    assert pose.tolist() == [0, 0, 0, 0, -1.02, 0, 0]


def test_empty_or_tiny_targets_are_input_errors():
    with pytest.raises(InputError):
        Scene(voxels.Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)), FLAT)
    with pytest.raises(InputError):
        Scene(SimTarget(box_mesh(0.001)), FLAT)  # smaller than a 3.75 mm voxel
    with pytest.raises(InputError, match="resolve it first"):  # a reference is resolved before the simulator
        Scene(SimTarget(box_mesh(0.05)), "flat")
    with pytest.raises(InputError, match="outside"):
        Scene(SimTarget(box_mesh(0.15)), FLAT)
    bad = box_mesh(0.05)
    with pytest.raises(InputError, match="do not exist"):
        Scene(voxels.Mesh(bad.vertices, bad.faces + 100), FLAT)


def test_target_boxes_are_kept_by_content_and_equal_a_fresh_voxelization():
    """Scenes of one part share its voxelized, merged boxes (sim.scene.target_boxes): the kept array equals a
    fresh voxelization and merge, a part of the same topology but another size gets its own, the array cannot be
    written through, and an episode on a scene built from the kept boxes is the one on a cold cache."""
    from grammargrasp.sim import scene as scene_mod

    cfg = EpisodeConfig()
    scene_mod._BOXES.clear()
    cold = run_episode(Scene(SimTarget(box_mesh(0.05)), FLAT), CENTRED)
    mesh = box_mesh(0.05)
    kept = scene_mod.target_boxes(mesh, cfg.extent, cfg.grid_n)
    fresh = voxels.merge_boxes(voxels.voxelize_mesh(mesh, cfg.extent, cfg.grid_n))
    assert np.array_equal(kept, fresh) and not kept.flags.writeable and len(scene_mod._BOXES) == 1
    other = scene_mod.target_boxes(box_mesh(0.03), cfg.extent, cfg.grid_n)
    assert not np.array_equal(other, kept) and len(scene_mod._BOXES) == 2
    per_voxel = scene_mod.target_boxes(mesh, cfg.extent, cfg.grid_n, merge=False)
    assert len(per_voxel) > len(kept) and (per_voxel[:, 3:] - per_voxel[:, :3] == 1).all()
    warm = run_episode(Scene(SimTarget(box_mesh(0.05)), FLAT), CENTRED)
    drop = {"wall_time_s"}  # the one field that is a clock, not an outcome
    assert {k: v for k, v in warm.to_dict().items() if k not in drop} == {
        k: v for k, v in cold.to_dict().items() if k not in drop}


def test_a_scene_copied_from_another_compile_runs_the_episode_a_compile_gives():
    """Scene(model_from=...) copies a compiled model when only friction or the environment differs (the design
    objective's conditions): the episodes equal those of a scene compiled on its own, field for field, and a
    scene of another density or pad is refused."""
    from dataclasses import replace

    target = SimTarget(box_mesh(0.05), friction=0.6)
    base = Scene(target, FLAT)
    drop = {"wall_time_s"}
    for tip, env in ((replace(FLAT, friction=FLAT.friction * 0.7), None),
                     (FLAT, Environment(relative_humidity=90.0))):
        fresh, copied = Scene(target, tip, env), Scene(target, tip, env, model_from=base)
        assert copied.model is not base.model and copied.pad_friction == fresh.pad_friction
        assert np.array_equal(copied.model.geom_friction, fresh.model.geom_friction)
        for pose in (CENTRED, [0.004, -0.003, 0.01, *TOP_DOWN]):
            a, b = run_episode(fresh, pose).to_dict(), run_episode(copied, pose).to_dict()
            assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}
    assert base.pad_friction == Scene(target, FLAT).pad_friction  # the source's model is left as it was
    with pytest.raises(ValueError, match="compile this one"):
        Scene(replace(target, density=target.density * 1.5), FLAT, model_from=base)
    with pytest.raises(ValueError, match="compile this one"):
        Scene(target, default_fingertip("dome"), model_from=base)


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_every_fingertip_family_mounts_and_grasps(block_scene, family):
    scene = Scene(SimTarget(box_mesh(0.05)), default_fingertip(family))
    o = run_episode(scene, CENTRED)
    assert_finite(o)
    assert not o.unstable
    assert o.success, o.failure_reason


def test_friction_combination_and_environment_are_applied(block_scene):
    s = block_scene
    env = Environment(relative_humidity=0.0, temperature=35.0, irradiance=500.0)
    s.apply_environment(env)
    try:
        expected = combined_friction(s.target.friction, s.tip.friction, env.friction_factor)
        assert s.pad_friction == pytest.approx(expected, rel=1e-12)
        assert s.model.opt.gravity[2] == -env.gravity
    finally:
        s.apply_environment(Environment())


def test_grasp_command_smoke(tmp_path):
    import json

    import trimesh

    from grammargrasp.commands.grasp import grasp, summary

    r = grasp("box:0.05", "flat", "0,0,0,0,1,0,0", "rh=40,t=25,irr=0,g=9.81", json_path=str(tmp_path / "o.json"))
    assert r["success"] and "HELD" in summary(r)
    assert json.loads((tmp_path / "o.json").read_text())["quality"] == r["quality"]
    trimesh.creation.box(extents=(50, 50, 50)).export(tmp_path / "block.stl")  # millimetres
    r2 = grasp(str(tmp_path / "block.stl"), "flat", "0,0,0,0,1,0,0", units="mm")
    assert r2["success"]
    with pytest.raises(InputError):
        grasp("box:0.05", "flat", "0,0,0,1")
    try:
        grasp("box:0.05", "flat", "0,0,0,0,1,0,0", render=str(tmp_path / "g.png"))
    except InputError as exc:  # no EGL on this machine
        pytest.skip(str(exc))
    assert (tmp_path / "g.png").stat().st_size > 1000


def test_one_resolver_reads_every_kind_of_target_reference(tmp_path):
    """box:, a mesh file with units and DATASET.h5:INDEX all go through userparts.resolve_target, and a box is
    the PLA block with the simulator's default part friction it always was."""
    import trimesh

    from grammargrasp.sim.scene import DEFAULT_PART_FRICTION
    from grammargrasp.targets import PHYS_MU, PLA_DENSITY, TargetConfig, generate_targets
    from grammargrasp.userparts import resolve_target

    box = resolve_target("box:0.04,0.03,0.05")
    sim, old = SimTarget.from_sample(box, name=box.source), SimTarget(box_mesh((0.04, 0.03, 0.05)), name=box.source)
    np.testing.assert_array_equal(sim.mesh.vertices, old.mesh.vertices)
    np.testing.assert_array_equal(sim.mesh.faces, old.mesh.faces)
    assert (sim.friction, sim.density, sim.name) == (old.friction, old.density, "box:0.04,0.03,0.05")
    mp = voxels.mass_properties(box.mesh, PLA_DENSITY)
    assert box.physical[PHYS_MASS] == mp.mass and box.physical[PHYS_MU] == DEFAULT_PART_FRICTION
    assert box.voxels.shape == (16, 16, 16) and box.voxels.any()
    assert Environment.from_vector(box.environment) == Environment()  # the lab, as for an imported mesh
    trimesh.creation.box(extents=(40, 30, 20)).export(tmp_path / "block.stl")
    part = resolve_target(str(tmp_path / "block.stl"), "mm", grid=32)
    assert part.voxels.shape == (32, 32, 32) and part.source == str(tmp_path / "block.stl") and part.label == -1
    generate_targets(tmp_path / "t.h5", TargetConfig(parts=2, samples=2, classes=("chamfer",)), seed=0, progress=False)
    assert resolve_target(f"{tmp_path / 't.h5'}:1").source == f"{tmp_path / 't.h5'}:1"
    for bad, message in (("box:x", "bad box target"), ("box:1,2", "one edge or three"), ("box:0", "must be positive"),
                         (f"{tmp_path / 't.h5'}:one", "must be an integer")):
        with pytest.raises(InputError, match=message):
            resolve_target(bad)


def test_bench_sim_smoke(tmp_path):
    from grammargrasp.commands.bench_sim import bench_sim

    r = bench_sim(tmp_path / "b.json", episodes=4)
    assert r["episodes_per_s_1_worker"] > 0 and r["episode_to_raw_ratio"] is not None
    assert (tmp_path / "b.json").exists()


def test_grasp_command_takes_a_pose_that_starts_with_a_minus_sign(tmp_path):
    """The demo prints poses such as [-0.015, -0.005, ...]; pasting one back must work (issue 11.4)."""
    from conftest import run_cli

    proc = run_cli("grasp", "--target", "box:0.05", "--fingertip", "flat", "--pose", "-0.005,-0.002,0.0,0,1,0,0",
                   "--json", str(tmp_path / "g.json"))
    assert proc.returncode == 0, proc.stderr
    import json

    assert json.loads((tmp_path / "g.json").read_text())["success"] in (True, False)


def test_the_simulator_weighs_an_imported_part_at_its_own_density_or_mass(tmp_path):
    """issue 11.6: --density was ignored (always PLA); the body's mass must be the physical vector's."""
    import trimesh

    from grammargrasp.io import read_target
    from grammargrasp.userparts import import_mesh, write_imported

    trimesh.creation.box((4, 4, 4)).export(tmp_path / "cube.stl")
    pla = import_mesh(tmp_path / "cube.stl", "cm")
    steel = import_mesh(tmp_path / "cube.stl", "cm", density=7850.0)
    by_mass = import_mesh(tmp_path / "cube.stl", "cm", mass=0.3)
    assert by_mass.physical[PHYS_MASS] == pytest.approx(0.3, rel=1e-12)
    with pytest.raises(InputError, match="not both"):
        import_mesh(tmp_path / "cube.stl", "cm", density=7850.0, mass=0.3)
    write_imported(tmp_path / "steel.h5", steel, 16, 0.12)
    stored = read_target(tmp_path / "steel.h5", 0)
    assert stored.density == pytest.approx(7850.0, rel=1e-9)
    forces = []
    for part in (pla, steel, by_mass, stored):
        scene = Scene(SimTarget.from_sample(part), FLAT)
        m = scene.model
        assert m.body_mass[scene.part_body] == pytest.approx(part.physical[PHYS_MASS], rel=1e-9)
        np.testing.assert_allclose(m.body_ipos[scene.part_body], part.physical[PHYS_COM], atol=1e-9)
        assert sorted(m.body_inertia[scene.part_body]) == pytest.approx(part.physical[PHYS_MOMENTS], rel=1e-6)
        if part is not stored:
            o = run_episode(scene, CENTRED)
            assert o.success
            forces.append(o.least_holding_force_N)
    assert forces[1] / forces[0] == pytest.approx(7850 / 1240, rel=0.2)  # Coulomb: the force grows with mass
    assert forces[2] / forces[0] == pytest.approx(0.3 / (1240 * 0.04**3), rel=0.2)


def test_a_generated_sample_keeps_the_datasets_density_exactly(tmp_path):
    from grammargrasp.io import read_target
    from grammargrasp.targets import TargetConfig, generate_targets

    out = generate_targets(tmp_path / "t.h5", TargetConfig(parts=2, samples=2), seed=0, progress=False)
    s = read_target(out, 1)
    assert s.density == 1240.0  # bit for bit: generated datasets simulate as before
    scene = Scene(SimTarget.from_sample(s), FLAT)
    assert scene.model.body_mass[scene.part_body] == pytest.approx(s.physical[PHYS_MASS], rel=1e-9)
