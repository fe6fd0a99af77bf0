"""The two entry points of the public API (``import grammargrasp``) that no stage module had in a
notebook's shape: the shipped Grammarizer alone, and one grasp of a target sample."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .environment import Environment
    from .fingertips import Fingertip
    from .io import TargetSample
    from .models.grammarizer import Grammarizer
    from .sim import GraspOutcome


def load_weights(weights: str | Path | None = None) -> Grammarizer:
    """The Grammarizer (AE1 + AE2 + AE3, with the grasp head when grasp-aware): a shipped name
    (``every-size``, the default; ``tuned-pose-6d``, ``tuned-pose``, ``grasp-aware``, ``random-pairing``,
    ``masked``), an AE3
    checkpoint or a run folder; the sidecar with the training config is ``weights.load(name)[1]`` after
    ``from grammargrasp import weights``."""
    from . import weights as shipped

    return shipped.load(weights)[0]


def grasp(target: TargetSample | str, fingertip: Fingertip | str, pose: np.ndarray | list[float],
          environment: Environment | None = None, render: str | Path | None = None) -> GraspOutcome:
    """One grasp in MuJoCo: ``target`` (a sample, or a reference read as on the CLI: ``DATASET.h5:INDEX``, a
    mesh file with its units guessed, ``box:EDGE``) held by ``fingertip`` (a design, a family name such as
    ``flat``, or ``DATASET.h5:INDEX``) at ``pose`` (TCP ``[x, y, z, qw, qx, qy, qz]``
    in the target frame, m), under ``environment`` (default: the sample's own). ``render``: also write a
    picture (.png) or an animation (.gif) of it."""
    from .environment import Environment
    from .fingertips import resolve_fingertip
    from .sim import GraspEvaluator, Scene, SimTarget
    from .userparts import resolve_target

    sample = resolve_target(target) if isinstance(target, str) else target
    fingertip = resolve_fingertip(fingertip) if isinstance(fingertip, str) else fingertip
    env = environment or Environment.from_vector(sample.environment)
    part = SimTarget.from_sample(sample, name=sample.source)
    if render is not None:
        from .sim.render import render_episode

        return render_episode(Scene(part, fingertip, env), pose, render)
    with GraspEvaluator(part, fingertip, env, backend="serial") as ev:
        return ev.evaluate(np.asarray(pose, dtype=np.float64).reshape(1, -1))[0]
