"""grammargrasp: grammarization-based grasping with multi-autoencoder latent spaces.

Data flow (see DESIGN.md): targets / fingertips -> datasets (HDF5) -> AE1, AE2 -> AE3 (Grammarizer)
-> PoWER exploration of z_C, each grasp executed in MuJoCo (sim) -> adaptation experiment -> report.

The names a notebook needs are importable from here (``docs/api.md`` walks through them); each is
loaded on first use, so ``import grammargrasp`` stays fast and pulls in neither torch nor MuJoCo.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    # make data
    "TargetConfig": "targets", "generate_targets": "targets",
    "FingertipDataConfig": "fingertips", "generate_fingertips": "fingertips",
    "read_target": "io", "load_fingertip": "fingertips", "default_fingertip": "fingertips",
    "Environment": "environment",
    # the shipped weights, one grasp
    "load_weights": "api", "grasp": "api",
    # explore one part, the adaptation experiment
    "start_pose": "experiments", "explore_part": "experiments",
    "AdaptExperiment": "adaptation", "run_adapt": "adaptation",
    # the Gymnasium environment (the optional extra grammargrasp[gym])
    "GraspEnv": "gym_env", "GraspEnvConfig": "gym_env",
    "InputError": "errors",
}
"""Public name -> the module (under grammargrasp) that defines it."""

__all__ = [
    "AdaptExperiment", "Environment", "FingertipDataConfig", "GraspEnv", "GraspEnvConfig", "InputError",
    "TargetConfig", "default_fingertip", "explore_part", "generate_fingertips", "generate_targets", "grasp",
    "load_fingertip", "load_weights", "read_target", "run_adapt", "start_pose",
]


def __getattr__(name: str) -> object:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'grammargrasp' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


TYPE_CHECKING = False  # what typing.TYPE_CHECKING is, without importing typing
if TYPE_CHECKING:  # for type checkers and editors; at run time the names load lazily
    from .adaptation import AdaptExperiment, run_adapt
    from .api import grasp, load_weights
    from .environment import Environment
    from .errors import InputError
    from .experiments import explore_part, start_pose
    from .fingertips import FingertipDataConfig, default_fingertip, generate_fingertips, load_fingertip
    from .gym_env import GraspEnv, GraspEnvConfig
    from .io import read_target
    from .targets import TargetConfig, generate_targets
