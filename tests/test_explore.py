"""Exploration core: spaces, reward, PoWER (both rules), CMA-ES, the loop, resume and determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest

from grammargrasp.errors import InputError
from grammargrasp.explore import (
    CMAES,
    EXPLORERS,
    LatentSpace,
    PoseSpace,
    PoseSpaceConfig,
    PoWER,
    PoWERConfig,
    RewardConfig,
    SpaceSample,
    StopConfig,
    StopRule,
    compute_rewards,
    grammarizer_callables,
    make_explorer,
    meta_path,
    pose_seed,
    run,
    state_path,
)
from grammargrasp.explore.bench import main as bench_main
from grammargrasp.explore.bench import random_pose_task
from grammargrasp.explore.synthetic import BumpObjective, SyntheticLatent, SyntheticOutcome, rotation_angle


# ---------------------------------------------------------------- PoWER updates, by hand
def test_paper_rule_hand_computed():
    p = PoWER(np.zeros(2), np.ones(2), PoWERConfig(rule="paper", batch_size=2, eta=0.5, positive="clip"))
    p.tell(np.array([[1.0, 0.0], [3.0, 2.0]]), np.array([1.0, 3.0]))
    # w = [1/4, 3/4]; step = [2.5, 1.5]; mean = 0 + 0.5 step
    np.testing.assert_allclose(p.mean, [1.25, 0.75], rtol=0, atol=1e-15)
    # var_w = [0.25*1 + 0.75*9, 0.75*4] = [7, 3]; var = 0.5*1 + 0.5*var_w = [4, 2]; ceiling 2 x std0
    np.testing.assert_allclose(p.std, [2.0, np.sqrt(2.0)], rtol=0, atol=1e-15)


def test_paper_rule_clips_nonpositive_returns():
    p = PoWER(np.zeros(1), np.ones(1), PoWERConfig(rule="paper", batch_size=2, epsilon=1e-6, adapt_std=False,
                                                positive="clip"))
    p.tell(np.array([[1.0], [3.0]]), np.array([-5.0, 0.0]))  # both clipped to epsilon: equal weights
    np.testing.assert_allclose(p.mean, [2.0], atol=1e-15)
    np.testing.assert_array_equal(p.std, [1.0])


def test_episodic_rule_hand_computed():
    p = PoWER(np.zeros(1), np.ones(1), PoWERConfig(rule="episodic", batch_size=3, best_k=2, positive="clip"))
    p.tell(np.array([[1.0], [2.0], [3.0]]), np.array([0.5, 2.0, -1.0]))
    # best 2: (2, R=2), (1, R=0.5): w = [0.8, 0.2]; mean = 1.8; var_w = 0.8*4 + 0.2*1 = 3.4
    np.testing.assert_allclose(p.mean, [1.8], atol=1e-15)
    np.testing.assert_allclose(p.std, [np.sqrt(3.4)], atol=1e-15)
    assert p.memory_rewards == [2.0, 0.5]
    p.tell(np.array([[5.0], [0.0], [9.0]]), np.array([1.0, 3.0, 0.1]))
    # best 2 so far: (0, R=3), (2, R=2): w = [0.6, 0.4]; mean = 1.8 + 0.6 (0 - 1.8) + 0.4 (2 - 1.8) = 0.8
    np.testing.assert_allclose(p.mean, [0.8], atol=1e-14)
    assert p.memory_params == [[0.0], [2.0]]
    p.on_change()
    assert p.memory_rewards == [] and p.mean[0] == pytest.approx(0.8)


def test_paper_rule_shift_hand_computed():
    p = PoWER(np.zeros(1), np.ones(1), PoWERConfig(rule="paper", batch_size=3, positive="shift", epsilon=1e-12,
                                                   adapt_std=False))
    p.tell(np.array([[1.0], [2.0], [4.0]]), np.array([-1.0, 0.0, 2.0]))
    # shifted returns [0, 1, 3] (+eps): w = [0, 1/4, 3/4]; mean = 0.25*2 + 0.75*4 = 3.5
    np.testing.assert_allclose(p.mean, [3.5], atol=1e-11)


def test_episodic_shift_and_floor():
    p = PoWER(np.zeros(1), np.ones(1), PoWERConfig(rule="episodic", batch_size=2, best_k=2, positive="shift",
                                                   epsilon=1e-12, std_floor=0.1))
    p.tell(np.array([[0.0], [1.0]]), np.array([-1.0, -3.0]))  # shifted: [2, eps]: all weight on theta = 0
    np.testing.assert_allclose(p.mean, [0.0], atol=1e-11)
    np.testing.assert_allclose(p.std, [0.1])  # var_w ~ 0 -> the floor


def test_power_config_validates():
    with pytest.raises(InputError, match="rule"):
        PoWERConfig(rule="nope")
    with pytest.raises(InputError, match="eta"):
        PoWERConfig(eta=0.0)


# ---------------------------------------------------------------- spaces and reward
def test_pose_space_unit_canonical_quaternions():
    space = PoseSpace(PoseSpaceConfig(workspace=0.2))
    rng = np.random.default_rng(0)
    params = rng.normal(0, 1, (200, 7))
    params[0, 3:] = 0.0  # no direction -> identity
    params[1, 3:] = [-0.5, 0.5, 0.5, 0.5]
    before = params.copy()
    s = space.to_poses(params)
    np.testing.assert_array_equal(params, before)  # inputs untouched
    np.testing.assert_allclose(np.linalg.norm(s.poses[:, 3:], axis=1), 1.0, atol=1e-12)
    assert (s.poses[:, 3] >= 0).all() and np.abs(s.poses[:, :3]).max() <= 0.2
    np.testing.assert_array_equal(s.poses[0, 3:], [1, 0, 0, 0])
    np.testing.assert_allclose(s.poses[1, 3:], [0.5, -0.5, -0.5, -0.5])
    assert not s.target_penalty.any() and not s.gripper_penalty.any()
    with pytest.raises(InputError):
        space.to_poses(np.zeros((3, 6)))


def test_latent_space_linear_decoder_and_reanchor():
    syn = SyntheticLatent(np.random.default_rng(1), k=4)
    z = np.array([0.1, -0.2, 0.3, 0.0])
    pen = lambda zc: (np.sum(zc**2, axis=1), np.sum(zc, axis=1) ** 2)  # noqa: E731
    space = LatentSpace(z_c=z, decode=syn.decode, penalty=pen)
    delta = np.random.default_rng(2).normal(0, 0.3, (5, 4))
    s = space.to_poses(delta)
    raw = (z + delta) @ syn.A.T + syn.b
    np.testing.assert_allclose(s.poses[:, :3], raw[:, :3], atol=1e-15)
    np.testing.assert_allclose(s.poses[:, 3:], raw[:, 3:] / np.linalg.norm(raw[:, 3:], axis=1, keepdims=True)
                               * np.sign(raw[:, 3:4]), atol=1e-12)
    np.testing.assert_allclose(s.target_penalty, np.sum((z + delta) ** 2, axis=1))
    moved = space.reanchored(z + 1.0)
    assert moved.dim == 4 and moved.penalty is None
    np.testing.assert_allclose(moved.to_poses(delta).poses[:, :3], ((z + 1 + delta) @ syn.A.T + syn.b)[:, :3])
    np.testing.assert_array_equal(space.initial_mean(), np.zeros(4))
    with pytest.raises(InputError):
        space.reanchored(np.zeros(3))


def test_grammarizer_adapter_decodes_once():
    import torch

    class Fake:
        calls = 0

        class ae3:  # noqa: N801  (AE3's per-element spread of z_GT: the penalty's units)
            z_std = torch.tensor([1.0, 1.0, 2.0])

        def decode(self, z, voxels=True):
            assert not voxels  # the explorer needs no voxels: their decoders are the costly part
            Fake.calls += 1
            b = len(z)

            class D:
                pose = np.tile([0.0, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0], (b, 1))
                z_t = z[:, :2] + 1.0
                z_g = z[:, 2:]
            return D

    decode, penalty = grammarizer_callables(Fake(), z_t=np.zeros(2), z_g=np.zeros(1))
    space = LatentSpace(z_c=np.zeros(3), decode=decode, penalty=penalty)
    s = space.to_poses(np.array([[0.0, 0.0, 2.0], [1.0, 1.0, 0.0]], dtype=np.float32).astype(float))
    assert Fake.calls == 1
    np.testing.assert_allclose(s.target_penalty, [1.0, 4.0])  # per-element means of squares
    np.testing.assert_allclose(s.gripper_penalty, [1.0, 0.0])  # (2 / 2)^2: standardised by AE3's spread


def test_reward_eq23_parts_sum():
    outcomes = [SyntheticOutcome(True, 0.9, 0, 0), SyntheticOutcome(False, 0.0, 0, 0)]
    sample = SpaceSample(np.zeros((2, 7)), np.array([1.0, 4.0]), np.array([2.0, 0.5]))
    r = compute_rewards(outcomes, sample, RewardConfig(alpha=0.1, beta=0.2))
    np.testing.assert_allclose(r.total, [0.9 - 0.1 - 0.4, 0.0 - 0.4 - 0.1])
    np.testing.assert_allclose(r.total, r.f_quality - r.target_term - r.gripper_term, rtol=0, atol=0)
    r2 = compute_rewards(outcomes, sample, RewardConfig(quality_fn="success_bonus", alpha=0, beta=0))
    np.testing.assert_allclose(r2.total, [0.95, 0.0])


def test_penalty_on_success_charges_only_grasps_that_held():
    outcomes = [SyntheticOutcome(True, 0.9, 0, 0), SyntheticOutcome(False, 0.0, 0, 0)]
    every = SpaceSample(np.zeros((2, 7)), np.array([1.0, 4.0]), np.array([2.0, 0.5]))
    gated = SpaceSample(every.poses, every.target_penalty, every.gripper_penalty, penalty_on="success")
    cfg = RewardConfig(alpha=0.1, beta=0.2)
    r, g = compute_rewards(outcomes, every, cfg), compute_rewards(outcomes, gated, cfg)
    assert g.total[0] == r.total[0]  # the held grasp is charged as eq. (23) charges it
    assert g.total[1] == 0.0 and r.total[1] < 0  # the failed one is not
    np.testing.assert_array_equal(g.target_term, [0.1, 0.0])
    with pytest.raises(InputError, match="penalty_on 'never'"):
        SpaceSample(every.poses, every.target_penalty, every.gripper_penalty, penalty_on="never")


def test_latent_space_passes_its_penalty_rule_to_the_rewards():
    from grammargrasp.explore import LatentSpaceConfig

    lat = SyntheticLatent(np.random.default_rng(0), k=6)
    space = LatentSpace(z_c=np.zeros(6), decode=lat.decode, penalty=lambda z: ((z**2).mean(1), (z**2).mean(1)),
                        config=LatentSpaceConfig(penalty_on="success"))
    assert space.to_poses(np.ones((3, 6))).penalty_on == "success"
    assert LatentSpace(z_c=np.zeros(6), decode=lat.decode).to_poses(np.ones((1, 6))).penalty_on == "every"
    with pytest.raises(InputError, match="penalty_on"):
        LatentSpaceConfig(penalty_on="sometimes")


@pytest.mark.parametrize("rule", ["every", "success"])
def test_without_a_success_only_the_gated_penalty_keeps_the_latent_search_open(rule):
    """Every episode fails: with the terms on every episode the returns differ by the penalty alone, PoWER
    follows the least-perturbed rollouts and the spread collapses on the start; gated, it stays open."""
    from grammargrasp.explore import LatentSpaceConfig
    from grammargrasp.explore.synthetic import ScriptedObjective

    lat = SyntheticLatent(np.random.default_rng(1), k=8)
    space = LatentSpace(z_c=np.zeros(8), decode=lat.decode, penalty=lambda z: ((z**2).mean(1), (z**2).mean(1)),
                        config=LatentSpaceConfig(std=1.0, penalty_on=rule))
    explorer = make_explorer("power", space)
    r = run(ScriptedObjective(lambda i: False), space, explorer, 100, seed=0, progress=False)
    assert r.episodes == 100 and not any(r.successes)
    kept = float(np.mean(explorer.std / space.initial_std()))
    if rule == "every":
        assert kept < 0.3
    else:
        assert kept > 0.6


def test_stop_rule_counts():
    rule = StopRule(StopConfig(window=5, threshold=0.8))
    seq = [0, 1, 1, 1, 1, 0, 1]  # windows: ..., [1,1,1,1,0] at 6 -> 0.8
    held = [rule.update(bool(s)) for s in seq]
    assert held == [False, False, False, False, True, True, True]
    assert rule.reached_at == 5


# ---------------------------------------------------------------- convergence, every explorer
# (position m, rotation rad) tolerances: the paper rule (one batch, eta = 1) stalls about 0.15 rad off in
# rotation once its spread reaches the floor (quality ~0.85, every episode a success); see docs/exploration.md.
TOLERANCE = {"power": (0.001, 0.05), "power_paper": (0.003, 0.25), "cmaes": (0.001, 0.05)}


@pytest.mark.parametrize("name", list(EXPLORERS))
def test_explorers_converge_on_bump(name):
    space = PoseSpace()
    opt = random_pose_task(np.random.default_rng(3), space.initial_mean())
    objective = BumpObjective(opt)
    explorer = make_explorer(name, space)
    res = run(objective, space, explorer, 400, seed=7, stop=None, progress=False)
    assert res.episodes == 400
    final = space.to_poses(explorer.mean[None, :]).poses[0]
    tol_r, tol_q = TOLERANCE[name]
    assert np.linalg.norm(final[:3] - np.array(opt[:3])) < tol_r
    assert rotation_angle(final[3:], np.array(opt[3:])) < tol_q
    assert np.mean(res.successes[-50:]) >= 0.7


# ---------------------------------------------------------------- the loop: logs, budget, resume
def _latent_setup():
    syn = SyntheticLatent(np.random.default_rng(5), k=5, bias=2.0)
    z_star = np.random.default_rng(6).standard_normal(5)
    return syn.space(syn.encode(z_star, np.random.default_rng(7))), BumpObjective(syn.task_optimum(z_star))


def test_jsonl_lines_and_determinism(tmp_path):
    space, objective = _latent_setup()
    a, b, c = tmp_path / "a.jsonl", tmp_path / "b.jsonl", tmp_path / "c.jsonl"
    run(objective, space, make_explorer("power", space), 60, 11, a, stop=None, progress=False)
    run(objective, space, make_explorer("power", space), 60, 11, b, stop=None, progress=False)
    run(objective, space, make_explorer("power", space), 60, 12, c, stop=None, progress=False)
    assert a.read_bytes() == b.read_bytes() != c.read_bytes()
    lines = [json.loads(x) for x in a.read_text().splitlines()]
    assert [x["episode"] for x in lines] == list(range(60))
    first = lines[0]
    assert set(first) >= {"episode", "batch", "params", "pose", "outcome", "reward", "reward_parts",
                          "policy_mean", "policy_std", "success"}
    assert first["policy_mean"] == [0.0] * 5 and first["outcome"]["quality"] == pytest.approx(first["reward"])
    meta = json.loads(meta_path(a).read_text())
    assert (meta["seed"], meta["budget"], meta["explorer"], meta["space"]) == (11, 60, "power", "latent")
    assert "cma" in meta["versions"] and meta["stop"] is None


def test_budget_cuts_last_batch_and_does_not_tell_it():
    space, objective = _latent_setup()
    ex = make_explorer("power", space)
    res = run(objective, space, ex, 25, 0, stop=None, progress=False)
    assert res.episodes == 25 and len(res.successes) == 25 and ex.n_told == 20


class _Crash(Exception):
    pass


class _CrashingObjective:
    def __init__(self, inner, crash_on_call: int) -> None:
        self.inner, self.crash_on_call, self.calls = inner, crash_on_call, 0

    def __call__(self, poses):
        self.calls += 1
        if self.calls == self.crash_on_call:
            raise _Crash
        return self.inner(poses)


@pytest.mark.parametrize("name", list(EXPLORERS))
def test_resume_equals_uninterrupted(tmp_path, name):
    space, objective = _latent_setup()
    whole, parts = tmp_path / "whole.jsonl", tmp_path / "parts.jsonl"
    ex_whole = make_explorer(name, space)
    r_whole = run(objective, space, ex_whole, 95, 21, whole, stop=None, progress=False)
    ex1 = make_explorer(name, space)
    with pytest.raises(_Crash):
        run(_CrashingObjective(objective, 4), space, ex1, 95, 21, parts, stop=None, progress=False)
    with open(parts, "ab") as f:  # a batch cut short while being written
        f.write(b'{"episode": 30, "half a li')
    ex2 = make_explorer(name, space)  # a fresh process: nothing but the files
    r_parts = run(objective, space, ex2, 95, 21, parts, resume=True, stop=None, progress=False)
    assert parts.read_bytes() == whole.read_bytes()
    assert ex2.state_dict() == ex_whole.state_dict()
    np.testing.assert_array_equal(ex2.mean, ex_whole.mean)
    assert (r_parts.episodes, r_parts.successes, r_parts.rewards) == (r_whole.episodes, r_whole.successes,
                                                                       r_whole.rewards)
    st = json.loads(state_path(parts).read_text())
    assert st["episodes"] == 95 and st["jsonl_bytes"] == len(whole.read_bytes())


def test_resume_of_finished_run_is_a_no_op(tmp_path):
    space, objective = _latent_setup()
    p = tmp_path / "r.jsonl"
    r1 = run(objective, space, make_explorer("power", space), 200, 3, p, progress=False)
    before = p.read_bytes()
    r2 = run(objective, space, make_explorer("power", space), 200, 3, p, resume=True, progress=False)
    assert p.read_bytes() == before and r2.reached_at == r1.reached_at and r2.episodes == r1.episodes


def test_cma_state_round_trip_continues_identically():
    space, _ = _latent_setup()
    a = CMAES(space.initial_mean(), space.initial_std())
    rng = np.random.default_rng(0)
    for _ in range(3):
        x = a.ask(rng)
        a.tell(x, -np.sum(x**2, axis=1))
    b = CMAES(np.ones(5), np.ones(5))
    b.load_state_dict(json.loads(json.dumps(a.state_dict())))
    np.testing.assert_array_equal(a.mean, b.mean)
    state = rng.bit_generator.state
    xa = a.ask(rng)
    rng.bit_generator.state = state
    np.testing.assert_array_equal(xa, b.ask(rng))


def test_cma_refuses_foreign_batch():
    ex = CMAES(np.zeros(3), np.ones(3))
    x = ex.ask(np.random.default_rng(0))
    with pytest.raises(ValueError):
        ex.tell(x + 1.0, np.zeros(len(x)))


def test_bench_smoke(capsys):
    bench_main(["rules", "--seeds", "1", "--budget", "40", "--explorers", "power,cmaes"])
    assert "pose/power" in capsys.readouterr().out


def test_pose_seed_is_a_function_of_the_poses():
    p = np.random.default_rng(0).normal(size=(4, 7))
    assert pose_seed(p, 1) == pose_seed(p.copy(), 1) != pose_seed(p, 2)
    assert pose_seed(p[:3], 1) != pose_seed(p, 1) and 0 <= pose_seed(p) < 2**63


def _mixed_decoder(k: int = 12, spectrum=(5.0, 2.0, 1.0, 1.0, 1.0, 1.0, 0.5)):
    """An affine z_C -> pose decoder whose pose directions have the given sensitivities, each mixed into
    every latent coordinate (as AE3 + AE2 mix position and rotation)."""
    rng = np.random.default_rng(100)
    u = np.linalg.qr(rng.standard_normal((7, 7)))[0]
    v = np.linalg.qr(rng.standard_normal((k, k)))[0][:, :7]
    a = np.array([0.01] * 3 + [0.1] * 4)[:, None] * (u @ np.diag(spectrum) @ v.T)
    b = np.array([0.0, 0.0, 0.06, 0.0, 1.0, 0.0, 0.0])
    return lambda z: np.asarray(z, dtype=np.float64) @ a.T + b


def test_a_basis_maps_the_explorers_coordinates_to_the_same_latent_perturbation():
    from dataclasses import replace

    decode = _mixed_decoder()
    plain = LatentSpace(z_c=np.linspace(-1, 1, 12), decode=decode, screen=lambda z: -np.abs(z).sum(1), oversample=2)
    basis = np.linalg.qr(np.random.default_rng(3).standard_normal((12, 12)))[0]
    rotated = replace(plain, basis=basis)
    u = np.random.default_rng(4).standard_normal((6, 12))
    np.testing.assert_allclose(rotated.delta(u), u @ basis.T)
    np.testing.assert_array_equal(rotated.to_poses(u).poses, plain.to_poses(u @ basis.T).poses)
    np.testing.assert_array_equal(rotated.select(u, 3), plain.select(u @ basis.T, 3))
    np.testing.assert_array_equal(plain.delta(u), u)  # no basis: the latent axes
    np.testing.assert_array_equal(rotated.reanchored(np.zeros(12)).basis, basis)  # the axes carry over a change
    with pytest.raises(InputError, match="orthonormal"):
        replace(plain, basis=2 * basis)
    with pytest.raises(InputError, match="orthonormal"):
        replace(plain, basis=np.eye(11))


def test_the_decoder_basis_orders_latent_directions_by_their_pose_sensitivity():
    from grammargrasp.experiments import decoder_basis

    decode = _mixed_decoder()
    z0 = np.zeros(12)
    b = decoder_basis(decode, z0)
    np.testing.assert_allclose(b.T @ b, np.eye(12), atol=1e-10)
    scale = np.array([0.01] * 3 + [0.1] * 4)
    jac = np.stack([(decode(z0[None] + 1e-3 * b[:, i][None]) - decode(z0[None]))[0] / 1e-3 / scale
                    for i in range(12)], axis=1)  # (7, 12): each basis direction's scaled pose change
    gain = np.linalg.norm(jac, axis=0)
    np.testing.assert_allclose(gain[:7], [5.0, 2.0, 1.0, 1.0, 1.0, 1.0, 0.5], rtol=1e-6)
    assert gain[7:].max() < 1e-8  # the directions that leave the pose unchanged come last
    assert np.all(b[np.abs(b).argmax(axis=0), np.arange(12)] > 0)  # each sign fixed by the decoder alone
    np.testing.assert_array_equal(b, decoder_basis(decode, z0))


def test_in_the_decoder_basis_power_narrows_the_sensitive_direction_and_reaches_sooner():
    """A decoder that turns the rotation 10 times faster along one direction than along another, mixed
    into every latent coordinate: PoWER's diagonal spread over the latent axes cannot narrow that direction
    alone, and in the decoder's basis it can, so it reaches 80 % in fewer episodes on every seed."""
    from dataclasses import replace

    from grammargrasp.experiments import decoder_basis

    decode = _mixed_decoder()
    optimum = tuple(decode(np.full((1, 12), 0.05))[0])
    objective = BumpObjective(optimum, position_scale=0.004, rotation_scale=0.08, success_quality=0.6)
    plain = LatentSpace(z_c=np.zeros(12), decode=decode)
    aligned = replace(plain, basis=decoder_basis(decode, plain.z_c))
    reached = {}
    for name, space in (("axes", plain), ("decoder", aligned)):
        reached[name] = [run(objective, space, make_explorer("power", space), 300, seed=s, progress=False).reached_at
                         for s in range(6)]
    assert None not in reached["decoder"]
    axes = [300 if r is None else r for r in reached["axes"]]
    assert np.mean(reached["decoder"]) < 0.75 * np.mean(axes), reached


def test_the_whitened_spread_gives_each_pose_direction_one_pose_agent_std():
    """whitened_std on an affine decoder with a known spectrum: each pose-sensitive basis direction gets
    1 / its sensitivity (clipped at WHITEN_CLIP x matched), the pose-blind ones keep the matched std, and
    the decoded draws then spread one pose-agent std along every pose direction, where the isotropic
    matched std overshoots along the most sensitive one and leaves the others short."""
    from grammargrasp.experiments import WHITEN_CLIP, decoder_basis, matched_latent_std, whitened_std

    spectrum = (5.0, 2.0, 1.0, 1.0, 1.0, 1.0, 0.5)
    decode = _mixed_decoder(spectrum=spectrum)
    z0 = np.zeros(12)
    b = decoder_basis(decode, z0)
    matched = matched_latent_std(decode, z0)
    std = whitened_std(decode, z0, b, matched)
    want = np.minimum(1.0 / np.array(spectrum), WHITEN_CLIP * matched)
    np.testing.assert_allclose(std[:7], want, rtol=1e-6)
    np.testing.assert_array_equal(std[7:], matched)
    scale = np.array([0.01] * 3 + [0.1] * 4)
    draws = np.random.default_rng(5).standard_normal((20000, 12))
    u_svd = np.linalg.svd(np.stack([(decode(b[:, i][None]) - decode(z0[None]))[0] / scale for i in range(12)], 1))[0]
    for s_, wide in ((std, True), (np.full(12, matched), False)):
        poses = (decode(draws * s_ @ b.T) - decode(z0[None])) / scale  # in pose-agent stds
        along = (poses @ u_svd[:, :7]).std(axis=0)  # the spread along each pose direction
        if wide:
            np.testing.assert_allclose(along[:7], np.minimum(1.0, WHITEN_CLIP * matched * np.array(spectrum)),
                                       rtol=0.03)
        else:
            assert along[0] > 1.5 and np.all(along[2:] < 0.5)  # too wide along one, short along the rest


@pytest.mark.parametrize("rule", ["episodic", "paper"])
def test_without_a_preferred_rollout_the_reopening_power_goes_back_to_its_initial_spread(rule):
    """reopen_without_signal: equal returns (no grasp has held) send the spread back to the initial one; any
    preferred rollout adapts it as usual; off (the default), equal returns leave the draws' spread."""
    rng = np.random.default_rng(2)
    for reopen in (True, False):
        p = PoWER(np.zeros(4), np.ones(4), PoWERConfig(rule=rule, reopen_without_signal=reopen))
        p.tell(0.01 * rng.standard_normal((10, 4)), np.linspace(0, 1, 10))  # a signal: the spread narrows
        narrowed = p.std
        assert np.all(narrowed < 0.2)
        p.on_change()  # the memory of the old task goes; the narrowed policy carries over
        p.tell(p.ask(rng), np.zeros(10))  # every rollout fails alike
        if reopen:
            np.testing.assert_array_equal(p.std, np.ones(4))
        else:
            assert np.all(p.std < 0.5)
    p = PoWER(np.zeros(4), np.ones(4), PoWERConfig(rule=rule, reopen_without_signal=True))
    p.tell(0.01 * rng.standard_normal((10, 4)), np.r_[np.zeros(9), 1.0])  # one success is a signal
    assert np.all(p.std < 0.2)
