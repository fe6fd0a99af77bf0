"""Fingertip designs for the parallel-jaw Franka hand (AE2's data; DESIGN.md "Fingertips").

- :mod:`.families`: the registry ``FAMILIES`` of parametric primitives (heightfield contact surfaces).
- :mod:`.design`: :class:`Fingertip` (family + parameters + contact-surface perturbation + friction),
  its exact watertight ``mesh``, ``mirrored()`` mesh, ``voxels(n)``, :func:`collision_boxes` and
  :func:`sample_fingertip`.
- :mod:`.poses`: the gripper pose distribution of the dataset, :func:`sample_pose`.
- :mod:`.data`: the ``fingertips`` HDF5 dataset (chunks for :mod:`grammargrasp.dataset`), reading back.
- :mod:`.gallery`: a PNG gallery of the families.

Frame: docs/formats.md "Fingertip frame" (mount face y = +0.010 m, contact surface toward -y).
"""

from .data import FingertipDataConfig, generate_fingertips, load_fingertip, resolve_fingertip
from .design import (
    DEFAULT_FRICTION,
    DEFAULT_GRID,
    FINGERTIP_EXTENT,
    FRICTION_RANGE,
    MAX_AMPLITUDE,
    MODES,
    N_MODES,
    Fingertip,
    build_mesh,
    collision_boxes,
    default_fingertip,
    fingertip_from_row,
    heightfield_mesh,
    mirror_mesh,
    perturbation_field,
    sample_fingertip,
    sample_perturbation,
)
from .families import FAMILIES, FAMILY_NAMES, MAX_PARAMS, MOUNT_Y, Family, ParamSpec, get_family
from .gallery import draw_gallery, gallery_items
from .poses import PoseDistribution, sample_pose, sample_poses

__all__ = [
    "DEFAULT_FRICTION", "DEFAULT_GRID", "FAMILIES", "FAMILY_NAMES", "FINGERTIP_EXTENT", "FRICTION_RANGE",
    "MAX_AMPLITUDE", "MAX_PARAMS", "MODES", "MOUNT_Y", "N_MODES", "Family", "Fingertip", "ParamSpec",
    "build_mesh", "collision_boxes", "default_fingertip", "fingertip_from_row", "get_family",
    "heightfield_mesh", "mirror_mesh", "perturbation_field", "sample_fingertip", "sample_perturbation",
    "FingertipDataConfig", "generate_fingertips", "load_fingertip", "resolve_fingertip",
    "draw_gallery", "gallery_items", "PoseDistribution", "sample_pose", "sample_poses",
]
