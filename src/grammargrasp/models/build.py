"""A fresh model from its architecture config, its weights drawn from an explicit generator."""

from __future__ import annotations

import torch
from torch import nn

from .autoencoders import FingertipAE, FingertipAEConfig, FusionAE, FusionAEConfig, TargetAE, TargetAEConfig
from .head import GraspHead, GraspHeadConfig
from .layers import init_parameters

MODEL_OF_CONFIG: dict[type, type[nn.Module]] = {
    TargetAEConfig: TargetAE,
    FingertipAEConfig: FingertipAE,
    FusionAEConfig: FusionAE,
    GraspHeadConfig: GraspHead,
}
"""The model class each architecture config builds."""


def fresh_model(config: TargetAEConfig | FingertipAEConfig | FusionAEConfig | GraspHeadConfig,
                generator: torch.Generator) -> nn.Module:
    """The model ``config`` describes, with every weight drawn from ``generator`` (:func:`.init_parameters`),
    so that it depends on the seed only."""
    try:
        model = MODEL_OF_CONFIG[type(config)](config)
    except KeyError:
        raise TypeError(f"no model is built from a {type(config).__name__}") from None
    init_parameters(model, generator)
    return model
