"""Models of paper section III: AE1 (target), AE2 (fingertip + pose), AE3 (fusion), the Grammarizer."""

from .autoencoders import (
    LOG_COLUMNS,
    N_ENVIRONMENT,
    N_PHYSICAL,
    N_POSE,
    FingertipAE,
    FingertipAEConfig,
    FusionAE,
    FusionAEConfig,
    TargetAE,
    TargetAEConfig,
)
from .build import MODEL_OF_CONFIG, fresh_model
from .grammarizer import Decoded, Grammarizer
from .head import GraspHead, GraspHeadConfig
from .layers import init_parameters, quat_canonical, standardiser
from .losses import ae1_loss, ae2_loss, ae3_loss, pose_loss, voxel_loss

__all__ = [
    "LOG_COLUMNS",
    "N_ENVIRONMENT",
    "N_PHYSICAL",
    "N_POSE",
    "MODEL_OF_CONFIG",
    "Decoded",
    "FingertipAE",
    "FingertipAEConfig",
    "FusionAE",
    "FusionAEConfig",
    "Grammarizer",
    "GraspHead",
    "GraspHeadConfig",
    "TargetAE",
    "TargetAEConfig",
    "ae1_loss",
    "ae2_loss",
    "ae3_loss",
    "fresh_model",
    "init_parameters",
    "pose_loss",
    "quat_canonical",
    "standardiser",
    "voxel_loss",
]
