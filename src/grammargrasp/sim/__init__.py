"""The grasp simulator (the project's "Gazebo"): MuJoCo scene, Franka hand, episodes, outcomes.

- :mod:`.config`: :class:`EpisodeConfig`, every scene and episode parameter.
- :mod:`.hand`: the Franka hand from published figures, fingertip collision boxes.
- :mod:`.scene`: :class:`Scene` (table + target boxes with exact mass properties + hand), compiled
  once per (target, fingertip) and reset between poses.
- :mod:`.episode`: :func:`run_episode` (approach, close, lift, shake, hold, grip decay).
- :mod:`.outcome`: :class:`GraspOutcome` and the quality formula.
- :mod:`.evaluate`: :func:`evaluate`, batches on serial / process / Ray backends.
- :mod:`.render`: offscreen PNG / GIF of an episode.
"""

from .config import DEFAULT_CONFIG, EpisodeConfig
from .episode import run_episode, validate_pose
from .evaluate import BACKENDS, GraspEvaluator, evaluate
from .hand import FingertipGeometry, fingertip_geometry, flat_pad
from .outcome import GraspOutcome, quality_terms
from .scene import PLA_DENSITY, Scene, SimTarget, box_mesh

__all__ = [
    "BACKENDS", "DEFAULT_CONFIG", "PLA_DENSITY", "EpisodeConfig", "FingertipGeometry", "GraspEvaluator", "GraspOutcome",
    "Scene", "SimTarget", "box_mesh", "evaluate", "fingertip_geometry", "flat_pad", "quality_terms",
    "run_episode", "validate_pose",
]
