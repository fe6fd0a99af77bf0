"""The result of one grasp episode and its quality score."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from .config import EpisodeConfig

# failure reasons (``GraspOutcome.failure_reason``; "" on success)
START_COLLISION = "start_in_collision"
MISSED = "missed"
NOT_LIFTED = "not_lifted"
DROPPED = "dropped"
UNSTABLE = "unstable"


@dataclass(frozen=True)
class GraspOutcome:
    """What happened in one episode. ``quality = quality_success + quality_stability + quality_force``."""

    success: bool
    """Lifted and held through the shake and the hold."""
    lifted_height_m: float
    """Rise of the part's centre of mass at the end of the hold, m."""
    slip_mm: float
    """Displacement of the part in the hand from the start of the lift to the end of the hold, mm."""
    rotation_deg: float
    """Rotation of the part in the hand over the same interval, degrees."""
    least_holding_force_N: float | None
    """Grip force per pad at which the part began to slip as the force decayed; None unless success."""
    peak_penetration_mm: float
    """Deepest hand-part contact penetration seen during the episode (sampled every check), mm."""
    failure_reason: str
    """"" on success, else one of start_in_collision, missed, not_lifted, dropped, unstable."""
    unstable: bool
    """The simulation produced NaN, a MuJoCo warning or exploding velocities (then quality is 0)."""
    sim_time_s: float
    """Simulated time, s."""
    n_steps: int
    """Physics steps taken."""
    quality_success: float
    """Success term of the quality."""
    quality_stability: float
    """Stability (low slip and rotation) term of the quality."""
    quality_force: float
    """Low least-holding-force term of the quality."""
    quality: float
    """Grasp quality in [0, 1]: the sum of the three terms."""
    wall_time_s: float = field(default=0.0, compare=False)
    """Wall-clock time of the episode, s (excluded from equality)."""

    def to_dict(self) -> dict[str, object]:
        """Flat JSON-ready dict."""
        return asdict(self)


def quality_terms(config: EpisodeConfig, success: bool, slip_mm: float, rotation_deg: float,
                  holding_force: float | None) -> tuple[float, float, float]:
    """(success, stability, force) terms of the quality; all 0 without success.

    stability = exp(-slip / slip_scale) exp(-rotation / rotation_scale);
    force = clip(log(F_grip / F_hold) / log(F_grip / force_floor), 0, 1): 1 when the part holds at
    the force floor, 0 when it needs the full grip force. The log scale keeps friction visible.
    """
    if not success:
        return 0.0, 0.0, 0.0
    stab = math.exp(-slip_mm / config.slip_scale_mm) * math.exp(-rotation_deg / config.rotation_scale_deg)
    f_hold = config.grip_force if holding_force is None else holding_force
    span = math.log(config.grip_force / config.force_floor)
    force = min(max(math.log(config.grip_force / max(f_hold, config.force_floor)) / span, 0.0), 1.0)
    return config.w_success, config.w_stability * stab, config.w_force * force


def make_outcome(config: EpisodeConfig, *, success: bool, lifted_height_m: float, slip_mm: float,
                 rotation_deg: float, least_holding_force_N: float | None, peak_penetration_mm: float,
                 failure_reason: str, unstable: bool, n_steps: int, wall_time_s: float) -> GraspOutcome:
    """A GraspOutcome with its quality terms filled in (and non-finite figures made safe)."""
    def safe(v: float) -> float:
        return float(v) if math.isfinite(v) else 0.0

    if unstable:
        success, failure_reason, least_holding_force_N = False, UNSTABLE, None
    qs, qst, qf = quality_terms(config, success, safe(slip_mm), safe(rotation_deg), least_holding_force_N)
    return GraspOutcome(
        success=bool(success), lifted_height_m=safe(lifted_height_m), slip_mm=safe(slip_mm),
        rotation_deg=safe(rotation_deg),
        least_holding_force_N=None if least_holding_force_N is None else safe(least_holding_force_N),
        peak_penetration_mm=safe(peak_penetration_mm), failure_reason=failure_reason,
        unstable=bool(unstable), sim_time_s=n_steps * config.timestep, n_steps=int(n_steps),
        quality_success=qs, quality_stability=qst, quality_force=qf, quality=qs + qst + qf,
        wall_time_s=float(wall_time_s),
    )
