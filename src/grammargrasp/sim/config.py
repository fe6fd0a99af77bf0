"""The one configuration of the grasp simulator: scene settings, episode phases, outcome scoring."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ..errors import InputError


@dataclass(frozen=True)
class EpisodeConfig:
    """Every parameter of a scene and a grasp episode (SI units; see docs/simulator.md)."""

    # --- scene ---
    grid_n: int = 32
    """Simulation voxel resolution of the target (cells per side); its voxels are merged into boxes."""
    extent: float = 0.12
    """Side of the target grid, m (DESIGN.md)."""
    fingertip_grid: int = 16
    """Voxel resolution of the fingertips (cells per side of the 0.04 m fingertip grid, as AE2 sees them;
    32 keeps ridges and knurls that 16 flattens, at about 3x the episode cost: `bench physics --ablations`)."""
    timestep: float = 0.002
    """Physics step, s."""
    impratio: float = 2.0
    """Frictional-to-normal impedance ratio (elliptic cones). `bench physics --ablations`: at 10 edge
    squeezes ejected the part (> 100 rad/s) in 3.5 % of tilted top grasps, at 5 two went unstable; 1 and 2
    were clean with the least spin and creep, and 2 keeps the cone harder (docs/simulator.md)."""
    table_friction: float = 0.4
    """Table top friction coefficient."""
    hand_friction: float = 0.5
    """Friction of the hand's housing and finger plates (not the fingertips)."""
    # --- episode ---
    pregrasp_distance: float = 0.05
    """The hand starts this far back along the approach axis, m."""
    approach_time: float = 0.15
    """Duration of the approach (minimum-jerk), s."""
    close_time: float = 0.25
    """Time for the fingers to close under force control and settle, s."""
    grip_force: float = 70.0
    """Squeezing force of each pad during the grasp, N (Franka continuous limit)."""
    lift_height: float = 0.10
    """Lift, m, along +z of the world (also with zero gravity, where it is a disturbance)."""
    lift_time: float = 0.40
    """Duration of the lift (minimum-jerk), s."""
    shake_amplitude: float = 0.010
    """Peak-to-peak shake displacement, m, along (1, 1, 1)/sqrt(3) in the world."""
    shake_frequency: float = 5.0
    """Shake frequency, Hz (peak acceleration 2 pi^2 f^2 A = 4.9 m/s^2 by default)."""
    shake_cycles: int = 2
    """Number of shake cycles."""
    hold_time: float = 0.10
    """Still hold after the shake, before success is judged, s."""
    ramp_time: float = 1.20
    """Duration of the exponential grip-force decay from grip_force to force_floor, s."""
    force_floor: float = 0.2
    """Least grip force of the decay, N."""
    slip_speed: float = 0.005
    """Slip onset: the part moves in the hand faster than this, m/s."""
    slip_stop: float = 0.002
    """The force decay stops once the part has slid this far in the hand, m."""
    held_slip: float = 0.015
    """A lifted part counts as held if it moved less than this in the hand, m."""
    lifted_fraction: float = 0.8
    """A part counts as lifted if it rose at least this share of lift_height."""
    # --- checks ---
    workspace: float = 0.25
    """Poses must lie within this half-side of a cube about the target-frame origin, m."""
    collision_tolerance: float = 0.0005
    """Start-pose penetration allowed before a pose counts as 'starts in collision', m."""
    quat_tolerance: float = 0.05
    """Quaternions within this of unit norm are normalised; others are bad input."""
    max_speed: float = 50.0
    """Any generalised velocity above this (m/s or rad/s) counts as unstable."""
    max_penetration: float = 0.003
    """Hand-part penetration beyond this (m; ~ a thin wall's half voxel) means the contact broke down
    (a pad tunnelling through a wall): the episode is flagged unstable."""
    check_every: int = 25
    """Steps between stability and penetration checks."""
    # --- quality ---
    w_success: float = 0.5
    """Quality weight of success."""
    w_stability: float = 0.25
    """Quality weight of stability: exp(-slip/slip_scale) * exp(-rotation/rotation_scale)."""
    w_force: float = 0.25
    """Quality weight of a low least-holding force: log(F_max/F_hold) / log(F_max/force_floor)."""
    slip_scale_mm: float = 5.0
    """Slip, mm, at which the stability term falls to 1/e."""
    rotation_scale_deg: float = 10.0
    """Rotation, degrees, at which the stability term falls to 1/e."""
    pose_noise: float = 0.0
    """Standard deviation of the optional execution noise on the TCP position, m (needs an rng)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v) or v < 0:
                raise InputError(f"EpisodeConfig.{f.name} must be finite and >= 0, got {v}")
        for name in ("grid_n", "fingertip_grid"):
            if getattr(self, name) not in (16, 32, 64):
                raise InputError(f"EpisodeConfig.{name} must be 16, 32 or 64, got {getattr(self, name)}")
        if not 0 < self.force_floor < self.grip_force <= 140.0:
            raise InputError("EpisodeConfig needs 0 < force_floor < grip_force <= 140 N (Franka peak)")
        if self.timestep <= 0 or self.check_every < 1:
            raise InputError("EpisodeConfig.timestep must be > 0 and check_every >= 1")
        total = self.w_success + self.w_stability + self.w_force
        if abs(total - 1.0) > 1e-12:
            raise InputError(f"EpisodeConfig quality weights must sum to 1, got {total}")

    def steps(self, seconds: float) -> int:
        """Whole number of physics steps covering ``seconds``."""
        return max(1, int(round(seconds / self.timestep)))

    @property
    def max_steps(self) -> int:
        """Upper bound on the physics steps of one episode."""
        shake = self.shake_cycles / self.shake_frequency if self.shake_frequency > 0 else 0.0
        phases = (self.approach_time, self.close_time, self.lift_time, shake, self.hold_time, self.ramp_time)
        return sum(self.steps(t) for t in phases)


DEFAULT_CONFIG = EpisodeConfig()
