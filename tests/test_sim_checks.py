"""``grammargrasp bench physics --quick`` as a user runs it: the physics checks' JSON, finite and near Coulomb."""

import json
import math

import pytest
from conftest import run_cli

from grammargrasp.sim.checks import QUICK, ChecksConfig


@pytest.mark.slow
def test_bench_physics_quick_writes_the_documented_figures(tmp_path):
    proc = run_cli("bench", "physics", "--quick", "--out", "p.json", cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Coulomb" in proc.stdout and "p99" in proc.stdout
    r = json.loads((tmp_path / "p.json").read_text())
    assert r["quick"] is True and r["seed"] == 0 and r["command"].startswith("grammargrasp bench physics --quick")
    assert r["config"] == QUICK.to_dict() != ChecksConfig().to_dict()
    for key in ("coulomb_blocks_ratio", "featurenet_ratio", "gravity_ratio"):  # F_hold / (m g / (2 mu))
        assert 0.8 <= r[f"{key}_min"] <= r[f"{key}_max"] <= 1.2, key
    assert r["coulomb_blocks_held"] == r["coulomb_blocks_cases"] == 2
    assert r["featurenet_held"] == r["featurenet_classes"] == 2
    assert r["humidity_held"] == 1 and r["humidity_deviation_pct_max"] < 6.0  # F_dry / F_humid ~ k_humid / k_dry
    for s in ("anywhere", "near"):
        assert r[f"poses_{s}_n"] == QUICK.poses_per_set
        assert r[f"poses_{s}_nonfinite"] == r[f"poses_{s}_exceptions"] == 0
        assert r[f"poses_{s}_unstable"] <= 1
        assert 0.0 <= r[f"poses_{s}_penetration_p99_mm"] <= r[f"poses_{s}_penetration_max_mm"] < 3.0
    figures = {k: v for k, v in r.items() if isinstance(v, float)}
    assert figures and all(math.isfinite(v) for v in figures.values()), figures


@pytest.mark.parametrize("draw", ["anywhere_poses", "near_top_poses"])
def test_random_pose_sets_are_seeded_unit_poses(draw):
    import numpy as np

    from grammargrasp.sim import checks

    f = getattr(checks, draw)
    a = f(np.random.default_rng(5), 50, np.zeros(3))
    assert a.shape == (50, 7)
    np.testing.assert_array_equal(a, f(np.random.default_rng(5), 50, np.zeros(3)))
    np.testing.assert_allclose(np.linalg.norm(a[:, 3:], axis=1), 1.0, atol=1e-12)
    assert (a[:, 3] >= 0).all()


def test_same_seed_gives_the_same_figures():
    from grammargrasp.sim.checks import run_checks

    tiny = ChecksConfig(block_edges_m=(0.05,), block_frictions=(0.4,), classes=("chamfer",), humidity_frictions=(0.4,),
                        gravities_m_s2=(9.81,), pose_parts=1, poses_per_set=6)

    def figures(seed: int) -> dict:  # timings aside
        return {k: v for k, v in run_checks(tiny, seed).items() if not k.endswith(("_wall_s", "_per_s", "_ms_mean"))}

    first = figures(4)
    assert first, "run_checks returned no figures"  # an empty dict would equal itself
    assert first == figures(4)


@pytest.mark.slow
def test_bench_physics_ablations_quick_shows_what_each_setting_buys(tmp_path):
    proc = run_cli("bench", "physics", "--ablations", "--quick", "--out", "a.json", cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "impratio 10" in proc.stdout and "one box per voxel" in proc.stdout
    r = json.loads((tmp_path / "a.json").read_text())
    from grammargrasp.sim.ablations import QUICK_ABLATIONS, AblationsConfig

    assert r["ablations"] is True and r["command"].startswith("grammargrasp bench physics --ablations --quick")
    assert r["config"] == QUICK_ABLATIONS.to_dict() != AblationsConfig().to_dict()
    # stiff limits and a heavy armature stop a miss near the closed stop; MuJoCo's softness lets it pass
    assert r["armature_default_miss_overshoot_mm"] < 1.0
    assert r["armature_light_armature_miss_overshoot_mm"] > 2.0 and r["armature_soft_limits_miss_overshoot_mm"] > 2.0
    # MuJoCo's default contacts let a 70 N squeeze sink the pads by millimetres; the stiff ones do not
    assert r["contacts_stiff_close_hand_part_mm"] < 1.0 < r["contacts_mujoco_default_close_hand_part_mm"]
    assert r["grid_ridged_32_boxes"] > r["grid_ridged_16_boxes"] == 1
    assert r["voxel_merged_boxes"] == 1 and r["voxel_per_voxel_boxes"] == 8**3  # 30 mm in 3.75 mm cells
    for imp in QUICK_ABLATIONS.impratios:
        assert r[f"impratio_{imp:g}_poses"] == QUICK_ABLATIONS.impratio_poses
        assert 0.8 <= r[f"impratio_{imp:g}_centred_coulomb_ratio"] <= 1.2
    figures = {k: v for k, v in r.items() if isinstance(v, float)}
    assert figures and all(math.isfinite(v) for v in figures.values()), figures


def test_scene_overrides_default_to_the_simulator_and_change_only_their_setting():
    import numpy as np

    from grammargrasp.fingertips import default_fingertip
    from grammargrasp.sim import Scene, box_mesh, run_episode
    from grammargrasp.sim.ablations import VARIANTS
    from grammargrasp.sim.scene import SceneOverrides

    pose = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    flat = default_fingertip("flat")
    plain, hooked = Scene(box_mesh(0.04), flat), Scene(box_mesh(0.04), flat, overrides=SceneOverrides())
    assert run_episode(plain, pose) == run_episode(hooked, pose)
    soft = Scene(box_mesh(0.04), flat, overrides=VARIANTS["soft_limits"])
    np.testing.assert_array_equal(soft.model.geom_solref, plain.model.geom_solref)
    assert not np.array_equal(soft.model.jnt_solref, plain.model.jnt_solref)
    assert Scene(box_mesh(0.04), flat, overrides=VARIANTS["one_box_per_voxel"]).n_boxes > plain.n_boxes == 1


def test_same_seed_gives_the_same_ablation_figures():
    from dataclasses import replace

    from grammargrasp.sim.ablations import QUICK_ABLATIONS, run_ablations

    tiny = replace(QUICK_ABLATIONS, impratios=(2.0,), impratio_poses=4, armature_poses=4, contact_poses=2,
                   grid_poses=1, voxel_edge_m=0.02)

    def figures(seed: int) -> dict:  # timings aside
        return {k: v for k, v in run_ablations(tiny, seed).items() if not k.endswith(("_s", "_ms", "_ratio"))
                or k.endswith("coulomb_ratio")}

    first = figures(2)
    assert first, "run_ablations returned no figures"  # an empty dict would equal itself
    assert first == figures(2)
