"""The agents: the re-anchored pose space's relative transfer, and the same initial spread for every pose agent."""

from __future__ import annotations

import numpy as np
import pytest

from grammargrasp.errors import InputError
from grammargrasp.explore import (
    AdaptConfig,
    Agent,
    ChangePair,
    PoseSpace,
    PoseSpaceConfig,
    ReanchoredPoseSpace,
    StopConfig,
    run_adaptation,
)
from grammargrasp.explore.loop import pose_spread
from grammargrasp.explore.synthetic import BumpObjective
from grammargrasp.rotations import canonical, quat_multiply

TOP_DOWN = (0.0, 1.0, 0.0, 0.0)
PRIORS = {"A": np.array([0.01, -0.02, 0.03, *TOP_DOWN]), "B": np.array([-0.03, 0.02, 0.01, *TOP_DOWN])}
OFFSET = np.array([0.012, -0.008, 0.005])  # where the grasp is, relative to each task's prior pose


def _objective(task):
    p = PRIORS[task]
    return BumpObjective(tuple(np.concatenate([p[:3] + OFFSET, p[3:]])))


def test_the_learned_offset_moves_with_the_prior_pose():
    a, b = ReanchoredPoseSpace(PRIORS["A"]), ReanchoredPoseSpace(PRIORS["B"])
    params = np.array([[0.004, 0.002, -0.001, 0.98, 0.1, -0.1, 0.05]])
    pa, pb = a.to_poses(params).poses[0], b.to_poses(params).poses[0]
    np.testing.assert_allclose(pa[:3] - PRIORS["A"][:3], pb[:3] - PRIORS["B"][:3], atol=1e-15)
    q_rel = params[0, 3:] / np.linalg.norm(params[0, 3:])
    np.testing.assert_allclose(pb[3:], canonical(quat_multiply(PRIORS["B"][3:], q_rel)), atol=1e-12)
    start = a.to_poses(a.initial_mean()[None]).poses[0]
    np.testing.assert_allclose(start, PRIORS["A"], atol=1e-15)  # no offset: the prior pose itself
    with pytest.raises(InputError):
        ReanchoredPoseSpace(np.zeros(7))


def test_reanchored_agent_keeps_its_offset_across_a_target_change_and_the_absolute_one_does_not():
    cfg = AdaptConfig(phase1_budget=300, phase2_budget=60, stop=StopConfig(window=10, threshold=0.8))
    pair = ChangePair("p", "target", "A", "B")
    rel = Agent("pose-reanchored", lambda t: ReanchoredPoseSpace(PRIORS[t]))
    ab = Agent("pose", lambda t: PoseSpace(PoseSpaceConfig(start=tuple(PRIORS[t]))))
    r_rel = run_adaptation(pair, 0, rel, _objective, seed=0, config=cfg)
    r_abs = run_adaptation(pair, 0, ab, _objective, seed=0, config=cfg)
    assert r_rel.phase1.reached and r_abs.phase1.reached
    assert r_rel.phase2.first_batch_success >= 0.7  # the offset learned on A is right on B
    assert r_abs.phase2.first_batch_success == 0.0  # the absolute pose learned on A misses B by 5 cm


def test_pose_agents_start_with_the_same_spread_in_pose_space():
    rng = np.random.default_rng(0)
    prior = PRIORS["A"]
    absolute, relative = PoseSpace(PoseSpaceConfig(start=tuple(prior))), ReanchoredPoseSpace(prior)
    draws = {}
    for name, space in (("pose", absolute), ("rel", relative)):
        params = space.initial_mean()[None] + space.initial_std()[None] * rng.standard_normal((4000, 7))
        draws[name] = pose_spread(space.to_poses(params).poses)
    assert draws["pose"][0] == pytest.approx(draws["rel"][0], rel=0.05)  # mm
    assert draws["pose"][1] == pytest.approx(draws["rel"][1], rel=0.05)  # deg


def test_pose_spread_of_known_batches():
    p = np.tile([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (4, 1))
    p[:, 0] = [-0.01, 0.01, -0.01, 0.01]
    half = np.deg2rad(10) / 2
    p[2:, 3:] = [np.cos(half), np.sin(half), 0.0, 0.0]  # two at the identity, two rotated 10 deg about x
    mm, deg = pose_spread(p)
    assert mm == pytest.approx(10 / 3)  # x std 10 mm, y and z 0
    assert deg == pytest.approx(5.0, rel=1e-6)  # the mean rotation lies half-way: every pose 5 deg from it
