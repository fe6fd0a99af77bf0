"""``grammargrasp bench physics --quick`` as a user runs it: the physics checks' JSON, finite and near Coulomb."""

import json
import math

import pytest
from conftest import run_cli

from grammargrasp.sim.checks import QUICK, ChecksConfig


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

    assert figures(4) == figures(4)
