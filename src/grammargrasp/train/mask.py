"""The masking schedule of the masked AE3 (``train ae3 --grasps ... --mask``; docs/design.md).

Every successful training triple ``z_GT = [z_T, F_G, F_p]`` is reconstructed twice: once whole, as
in the unmasked AE3, and once from a masked copy, in which some slots are replaced by AE3's learned
mask token (``FusionAE.mask``). Both copies must decode to the whole z_GT, so the masked one learns
to complete what is hidden: a fingertip for a given target and pose, for a target alone, or for a
pose alone. Each masked copy draws one mode, with the probabilities of :data:`MASK_SCHEDULE`:

- ``fingertip``: all of F_G hidden (target and pose given);
- ``fingertip_part``: each F_G slot hidden with probability :data:`PART_RATE` (at least one);
- ``fingertip_pose``: F_G and F_p hidden (the target alone given);
- ``fingertip_target``: F_G and z_T hidden (the pose alone given).

The draws come from a generator seeded by the batch's rows, like the latent noise, so validation
masks are fixed and a resumed run sees the masks of an uninterrupted one.
"""

from __future__ import annotations

import torch

MASK_MODES = ("fingertip", "fingertip_part", "fingertip_pose", "fingertip_target")
"""The masking modes, in the order of a schedule's probabilities."""
MASK_SCHEDULE = (0.5, 0.2, 0.2, 0.1)
"""Default probabilities of the modes for each masked copy (they sum to 1)."""
PART_RATE = 0.5
"""Share of F_G slots hidden in the ``fingertip_part`` mode."""


def check_schedule(schedule: tuple[float, ...]) -> None:
    """A ValueError naming the problem unless ``schedule`` has one probability per mode summing to 1."""
    if len(schedule) != len(MASK_MODES) or any(not (p >= 0) for p in schedule):
        raise ValueError(f"mask_schedule needs {len(MASK_MODES)} probabilities >= 0 "
                         f"({', '.join(MASK_MODES)}), got {schedule}")
    if abs(sum(schedule) - 1.0) > 1e-6:
        raise ValueError(f"mask_schedule must sum to 1, got {sum(schedule):g} for {schedule}")


def slot_ranges(m_t: int, k_g: int, m_g: int) -> dict[str, slice]:
    """Where z_T, F_G and F_p lie in z_GT (eq. 10-11): [:m_T], [m_T:m_T+k_G], [m_T+k_G:m_T+m_G]."""
    return {"target": slice(0, m_t), "fingertip": slice(m_t, m_t + k_g), "pose": slice(m_t + k_g, m_t + m_g)}


def fingertip_mask(m_t: int, k_g: int, m_g: int, with_pose: bool = False) -> torch.Tensor:
    """(1, m_T + m_G) bool: all of F_G hidden (and F_p with ``with_pose``): what ``design`` encodes."""
    s = slot_ranges(m_t, k_g, m_g)
    mask = torch.zeros(1, m_t + m_g, dtype=torch.bool)
    mask[:, s["fingertip"]] = True
    if with_pose:
        mask[:, s["pose"]] = True
    return mask


def draw_masks(n: int, m_t: int, k_g: int, m_g: int, schedule: tuple[float, ...],
               generator: torch.Generator) -> torch.Tensor:
    """(n, m_T + m_G) bool masks, one mode per row drawn from ``schedule`` (module docstring)."""
    s = slot_ranges(m_t, k_g, m_g)
    mode = torch.multinomial(torch.tensor(schedule, dtype=torch.float64), n, replacement=True, generator=generator)
    part = torch.rand(n, k_g, generator=generator) < PART_RATE
    part[torch.arange(n), torch.randint(0, k_g, (n,), generator=generator)] = True  # at least one slot
    mask = torch.zeros(n, m_t + m_g, dtype=torch.bool)
    mask[:, s["fingertip"]] = (mode != 1)[:, None] | part
    mask[:, s["pose"]] = (mode == 2)[:, None]
    mask[:, s["target"]] = (mode == 3)[:, None]
    return mask
