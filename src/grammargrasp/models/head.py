"""The grasp-quality head on z_C and the learnt start it gives the latent agent (grasp-aware AE3).

``GraspHead`` maps z_C (B, m_C) to a success logit and a grasp quality in [0, 1]. It is trained with
AE3 on the simulated grasp dataset (positives and negatives, :mod:`..train.grasp`), so z_C has to carry
what decides a grasp. It also holds a bank of successful training grasps as poses relative to their
part's centre of mass: the candidates from which the learnt start is chosen (:func:`learnt_start`).
Scoring costs no simulated episode.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from ..output import config_json
from .autoencoders import N_POSE
from .layers import mlp


@dataclass(frozen=True)
class GraspHeadConfig:
    """Architecture of the grasp-quality head (stored in the checkpoint sidecar)."""

    latent: int = 32
    """m_C, the size of its input z_C."""
    hidden: tuple[int, ...] = (128, 64)
    """Hidden widths of the MLP."""
    bank: int = 2048
    """Successful training grasps kept as start candidates (poses relative to the part's centre of mass)."""

    def __post_init__(self) -> None:
        if self.latent < 1 or self.bank < 1 or any(h < 1 for h in self.hidden):
            raise ValueError("GraspHeadConfig: latent, bank and hidden widths must be >= 1")

    def to_json(self) -> dict:
        return config_json(self)


class GraspHead(nn.Module):
    """z_C (B, m_C) -> (success logit (B,), quality (B,) in [0, 1]); ``bank`` (K, 7) start candidates."""

    def __init__(self, config: GraspHeadConfig) -> None:
        super().__init__()
        self.config = c = config
        self.net = mlp([c.latent, *c.hidden, 2])
        self.register_buffer("bank", torch.zeros(c.bank, N_POSE))

    def forward(self, z_c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.net(z_c)  # (B, 2)
        return out[:, 0], torch.sigmoid(out[:, 1])

    def score(self, z_c: torch.Tensor) -> torch.Tensor:
        """(B,) expected quality: P(success) x predicted quality (what the start and the screen rank by)."""
        logit, quality = self(z_c)
        return torch.sigmoid(logit) * quality
