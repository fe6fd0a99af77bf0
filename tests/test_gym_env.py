"""GraspEnv: Gymnasium's checker, seeding bit for bit, a holding pose rewarded and a miss not, bad input."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym  # the optional extra grammargrasp[gym]; the [test] extra installs it
import numpy as np
import pytest
from conftest import tiny_datasets
from gymnasium.utils.env_checker import check_env

from grammargrasp.errors import InputError
from grammargrasp.gym_env import ENV_ID, GraspEnv, GraspEnvConfig
from grammargrasp.io import read_target

HOLDS = 2
"""The fixture's target sample that the flat fingertip holds at the top-down prior pose (docs/api.md)."""


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tiny_datasets(tmp_path_factory.mktemp("gym"), parts=8, samples=8, designs=4, poses=1, seed=1)


def checked(env, allowed: tuple[str, ...] = ()) -> list[str]:
    """Run Gymnasium's env checker; the warnings it gave, apart from the unbounded physical vector's and z_C's
    and those matching ``allowed``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    return [str(w.message) for w in caught if not any(a in str(w.message) for a in ("infinity", *allowed))]


def test_pose_mode_passes_the_env_checker_through_gymnasium_make(data):
    env = gym.make(ENV_ID, targets=data["targets"], fingertips=data["fingertips"], render_mode="rgb_array")
    assert checked(env.unwrapped) == []  # with a spec, the checker also builds the env for each render mode
    obs, info = env.reset(seed=0)
    assert set(obs) == {"target_voxels", "fingertip_voxels", "physical", "environment", "prior_pose"}
    assert obs["target_voxels"].shape == (16, 16, 16) and env.action_space.shape == (6,)
    _, _, terminated, truncated, _ = env.step(env.action_space.sample())
    assert terminated and not truncated
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 0


def test_latent_mode_passes_the_env_checker_and_its_reward_is_eq_23(data):
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the shared cores: anchoring z_C is much slower on two contended threads
    try:
        env = GraspEnv(read_target(data["targets"], HOLDS), "flat", mode="latent")
        assert checked(env, allowed=("not having a spec",)) == []  # made directly: no other render modes to try
        obs, info = env.reset(seed=0)
        assert obs.shape == env.action_space.shape == (env.grammarizer.latent,)
        _, reward, _, _, info = env.step(np.zeros(obs.shape, dtype=np.float32))
    finally:
        torch.set_num_threads(threads)
    parts = info["reward_parts"]
    assert parts["target_term"] > 0 and parts["gripper_term"] > 0  # the decoded latents are not exact
    assert reward == parts["f_quality"] - parts["target_term"] - parts["gripper_term"]
    assert parts["f_quality"] == info["outcome"]["quality"]


def test_the_same_seed_gives_the_same_tasks_and_bytes_and_rendering_changes_nothing(data):
    def episodes(seed: int, render: bool) -> list:
        env = GraspEnv(targets=data["targets"], fingertips=data["fingertips"],
                       render_mode="rgb_array" if render else None)
        env.action_space.seed(seed)
        out = []
        for k in range(4):
            obs, info = env.reset(seed=seed if k == 0 else None)
            if render and k == 0:
                env.render()
            step = env.step(env.action_space.sample())
            if render:
                env.render()
            out.append(({key: v.tobytes() for key, v in obs.items()}, info, step[1], step[4]))
        return out

    a, b = episodes(7, render=False), episodes(7, render=True)
    assert a == b
    tasks = [(info["target_index"], info["fingertip_index"]) for _, info, _, _ in a]
    assert len(set(tasks)) > 1  # each reset draws a task from the seeded generator
    other = [(info["target_index"], info["fingertip_index"]) for _, info, _, _ in episodes(8, render=False)]
    assert other != tasks


def test_the_prior_pose_holds_and_a_grasp_beside_the_part_misses(data):
    sample = read_target(data["targets"], HOLDS)
    env = GraspEnv(sample, "flat", config=GraspEnvConfig(position_range=0.1))
    _, info = env.reset(seed=0)
    _, reward, _, _, held = env.step(np.zeros(6))  # the zero action is the top-down prior
    assert held["success"] and reward == held["outcome"]["quality"] > 0  # no penalty terms in pose space
    np.testing.assert_allclose(held["pose"], info["prior_pose"], atol=1e-12)
    env.reset()
    _, reward, _, _, missed = env.step(np.array([1.0, 0, 0, 0, 0, 0]))  # 10 cm aside: the jaws close on air
    assert not missed["success"] and reward == 0.0
    assert missed["pose"][0] == pytest.approx(info["prior_pose"][0] + 0.1)


def test_bad_input_is_one_clear_error(data):
    tips = data["fingertips"]
    with pytest.raises(InputError, match="not both or neither"):
        GraspEnv(read_target(data["targets"], 0), targets=data["targets"], fingertips=tips)
    with pytest.raises(InputError, match="mode 'joint'"):
        GraspEnv(targets=data["targets"], mode="joint")
    with pytest.raises(InputError, match="target_indices must be non-empty and within the 8"):
        GraspEnv(targets=data["targets"], target_indices=[8])
    with pytest.raises(InputError, match="position_range must be a positive number"):
        GraspEnvConfig(position_range=0)
    env = GraspEnv(targets=data["targets"], target_indices=[0, 1])
    with pytest.raises(InputError, match="call reset"):
        env.step(np.zeros(6))
    with pytest.raises(InputError, match="not in this environment's pool"):
        env.reset(options={"target": 5})
    with pytest.raises(InputError, match="unknown reset option"):
        env.reset(options={"pose": 1})
    _, info = env.reset(seed=0, options={"target": 1})
    assert info["target_index"] == 1 and info["fingertip_index"] is None  # the flat fingertip, given
    with pytest.raises(InputError, match=r"shape \(6,\)"):
        env.step(np.zeros(7))
    with pytest.raises(InputError, match="within \\[-1, 1\\].*np.clip"):
        env.step(np.full(6, 2.0))
    env.step(np.zeros(6))
    with pytest.raises(InputError, match="one grasp per episode"):
        env.step(np.zeros(6))


def test_without_gymnasium_the_env_asks_for_the_extra():
    code = ("import sys; sys.modules['gymnasium'] = None\n"
            "import grammargrasp as gg\n"
            "try:\n    gg.GraspEnv\nexcept gg.InputError as e:\n    print(e)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "grammargrasp.GraspEnv needs Gymnasium: pip install 'grammargrasp[gym]'"
