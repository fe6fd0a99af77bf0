import os
import subprocess
import sys

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


def run_cli(*args: str, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``grammargrasp ARGS`` in a fresh interpreter, as a user would."""
    return subprocess.run([sys.executable, "-m", "grammargrasp", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def tiny_datasets(d, parts: int, samples: int, designs: int, poses: int, seed: int) -> dict:
    """A small target dataset (parts of 40-55 mm) and fingertip dataset in folder ``d``, for module fixtures."""
    from grammargrasp.fingertips import FingertipDataConfig, generate_fingertips
    from grammargrasp.targets import TargetConfig, generate_targets

    t = generate_targets(d / "t.h5", TargetConfig(parts=parts, samples=samples, edge_range=(0.04, 0.055)),
                         seed=seed, progress=False)
    f = generate_fingertips(d / "f.h5", FingertipDataConfig(count=designs, poses_per_design=poses), seed=seed,
                            progress=False)
    return {"targets": t, "fingertips": f, "dir": d}


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
