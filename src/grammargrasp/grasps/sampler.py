"""Candidate TCP poses for a part, on its exact mesh: antipodal, top-down, and random negatives.

Poses are ``[x, y, z, qw, qx, qy, qz]`` in the target frame (z up; the part rests on the table at its
lowest point), TCP +z the approach direction, the fingers closing along TCP y (docs/formats.md).

- ``antipodal``: a point ``p`` drawn uniformly on the surface (area-weighted), a ray from just inside
  it along the inward normal to the opposite wall ``q``; kept when the width ``|q - p|`` fits the open
  hand (with a margin) and the two normals are antipodal within ``cone`` (friction-cone-like). The
  closing axis is ``q - p``, the TCP the midpoint pushed ``depth`` along the approach, and the
  approach any direction perpendicular to the closing axis that does not come from below the table
  (from above and from the sides), with a small roll jitter about it.
- ``top_down``: the hand straight above the centre of mass, approaching down, yaw uniform in
  [0, pi) (the jaw is symmetric), tilt up to 10 degrees, TCP height at the centre of mass -20..+30 mm
  and about 5 mm of xy offset (the simple sampler of shared/FINDINGS.md: 27 % success there).
- ``random``: the fingertip dataset's pose distribution (:mod:`..fingertips.poses`), about 2 %
  successes: the negatives a grasp-quality model must see.

All functions are pure: arrays in, new arrays out, every draw from the given Generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..fingertips.poses import sample_poses
from ..rotations import canonical, quat_multiply
from ..sim.hand import HAND_OPENING
from ..voxels import Mesh

SAMPLERS = ("antipodal", "top_down", "random")
"""Candidate samplers, by code (their index is stored with every candidate)."""


@dataclass(frozen=True)
class SamplerConfig:
    """How candidates are proposed (module docstring)."""

    mix: tuple[float, float, float] = (0.5, 0.3, 0.2)
    """Shares of antipodal, top-down and random candidates (normalised)."""
    hand_opening: float = HAND_OPENING
    """Widest jaw opening, m (2 x 40 mm)."""
    width_margin: float = 0.006
    """Antipodal widths must be below hand_opening minus this, m."""
    cone_deg: float = 25.0
    """Largest angle between the inward normal at p and the outward normal at q, degrees."""
    depth: tuple[float, float] = (-0.008, 0.012)
    """TCP shift along the approach from the contact midpoint, m (positive: deeper)."""
    roll_jitter_deg: float = 8.0
    """Std of the roll about the approach axis added to antipodal poses, degrees."""
    max_approach_up: float = 0.1
    """Antipodal approaches may point up (z component) at most this much: never from under the table."""

    def __post_init__(self) -> None:
        m = np.asarray(self.mix, dtype=float)
        if m.shape != (3,) or (m < 0).any() or m.sum() <= 0:
            raise InputError(f"SamplerConfig.mix must be 3 non-negative shares, got {self.mix!r}")
        if not 0 < self.width_margin < self.hand_opening:
            raise InputError("SamplerConfig.width_margin must lie in (0, hand_opening)")


def _rotation_to_quat(r: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return canonical(Rotation.from_matrix(r).as_quat(scalar_first=True))


def _perpendicular_basis(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3), (n, 3): two unit vectors spanning the plane perpendicular to each unit row of y."""
    ref = np.where(np.abs(y[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(y, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(y, u)


def antipodal_poses(mesh: Mesh, n: int, rng: np.random.Generator, config: SamplerConfig = SamplerConfig(),
                    variants: int = 1, oversample: int = 6) -> np.ndarray:
    """(m, variants, 7) antipodal candidates, m <= n (fewer when the part offers few antipodal pairs that
    fit): per contact pair, ``variants`` approach directions evenly spaced about the closing axis from a
    random phase (each with its own depth and roll jitter)."""
    import trimesh

    if n <= 0:
        return np.zeros((0, variants, 7))
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    k = oversample * n
    points, faces = trimesh.sample.sample_surface(tm, k, seed=rng)
    normals = tm.face_normals[faces]
    origins = points - normals * 1e-5
    with np.errstate(divide="ignore", invalid="ignore"):  # trimesh's barycentrics on degenerate sliver faces
        hits, ray_idx, tri = tm.ray.intersects_location(origins, -normals, multiple_hits=False)
    if len(hits) == 0:
        return np.zeros((0, variants, 7))
    order = np.argsort(ray_idx, kind="stable")  # intersectors return hits in their own order
    hits, ray_idx, tri = hits[order], ray_idx[order], tri[order]
    p, n_p = points[ray_idx], normals[ray_idx]
    width = np.linalg.norm(hits - p, axis=1)
    cos = np.einsum("ij,ij->i", tm.face_normals[tri], -n_p)  # outward normal at q against the closing axis
    ok = (width > 0.002) & (width < config.hand_opening - config.width_margin) & (
        cos >= np.cos(np.deg2rad(config.cone_deg)))
    p, q, y = p[ok], hits[ok], -n_p[ok]
    if len(p) == 0:
        return np.zeros((0, variants, 7))
    keep = rng.permutation(len(p))[:n]
    m = len(keep)
    p, q, y = (np.repeat(a[keep], variants, axis=0) for a in (p, q, y))  # (m * variants, 3)
    u, v = _perpendicular_basis(y)
    phi = (rng.uniform(0, 2 * np.pi, m)[:, None] + np.arange(variants)[None] * 2 * np.pi / variants).reshape(-1)
    z = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v
    z = np.where(z[:, 2:3] > config.max_approach_up, -z, z)  # never from under the table
    m = len(z)
    x = np.cross(y, z)
    rot = np.stack([x, y, z], axis=2)  # (m, 3, 3), columns = TCP axes in the target frame
    quat = _rotation_to_quat(rot)
    roll = np.deg2rad(config.roll_jitter_deg) * rng.standard_normal(m)
    quat = canonical(quat_multiply(quat, np.stack([np.cos(roll / 2), 0 * roll, 0 * roll, np.sin(roll / 2)], 1)))
    depth = rng.uniform(*config.depth, m)
    centre = 0.5 * (p + q) + depth[:, None] * z
    return np.concatenate([centre, quat], axis=1).reshape(-1, variants, 7)


def top_down_poses(com: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 7) top-down candidates about the centre of mass ``com`` (module docstring)."""
    if n <= 0:
        return np.zeros((0, 7))
    yaw = rng.uniform(0, np.pi, n)
    tilt = rng.uniform(0, np.deg2rad(10), n)
    tilt_axis = rng.uniform(0, 2 * np.pi, n)
    down = np.broadcast_to([0.0, 1.0, 0.0, 0.0], (n, 4))  # 180 deg about x: TCP +z points down
    q_tilt = np.stack([np.cos(tilt / 2), np.sin(tilt / 2) * np.cos(tilt_axis), np.sin(tilt / 2) * np.sin(tilt_axis),
                       0 * tilt], 1)
    q_yaw = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)
    q = canonical(quat_multiply(quat_multiply(q_tilt, down), q_yaw))
    r = np.asarray(com, dtype=float)[None] + np.concatenate(
        [rng.normal(0, 0.005, (n, 2)), rng.uniform(-0.020, 0.030, (n, 1))], axis=1)
    return np.concatenate([r, q], axis=1)


def _screen(groups: np.ndarray, n: int, collides) -> np.ndarray:
    """(min(n, m), 7) from groups of variants (m, k, 7): groups with a collision-free variant first (in
    their drawn order), each represented by its first free variant, then the others by their first."""
    if collides is None or len(groups) == 0:
        return groups[:n, 0]
    bad = collides(groups.reshape(-1, 7)).reshape(groups.shape[:2])  # (m, k)
    pick = np.where(bad.all(axis=1), 0, np.argmax(~bad, axis=1))
    order = np.argsort(bad.all(axis=1), kind="stable")[:n]
    return groups[order, pick[order]]


def propose(mesh: Mesh, com: np.ndarray, n: int, rng: np.random.Generator,
            config: SamplerConfig = SamplerConfig(), collides=None, variants: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """(n, 7) candidate poses and (n,) their sampler codes (indices into SAMPLERS), in a fixed order.

    ``collides``: an optional ``(k, 7) poses -> (k,) bool`` start-collision check (the simulator's,
    which takes no physics step). With it, each antipodal contact pair and each top-down draw tries
    ``variants`` approach directions (yaws for top-down) and keeps the first whose hand starts free;
    three times as many antipodal contact pairs are drawn as needed and those with a free approach
    are kept first. Random candidates are never screened (they are the negatives). The
    antipodal share that the part cannot supply (too few antipodal pairs that fit the hand) is filled
    with top-down candidates, so every pair gets ``n`` candidates.
    """
    mix = np.asarray(config.mix, dtype=float) / np.sum(config.mix)
    k = variants if collides is not None else 1
    n_anti = int(round(mix[0] * n))
    n_rand = int(round(mix[2] * n))
    anti = _screen(antipodal_poses(mesh, n_anti * (3 if collides is not None else 1), rng, config, variants=k),
                   n_anti, collides)
    n_top = n - len(anti) - n_rand
    top = top_down_poses(com, n_top * k, rng).reshape(n_top, k, 7) if n_top > 0 else np.zeros((0, k, 7))
    if k > 1 and n_top > 0:  # variants differ in yaw only: spread them evenly over [0, pi) from the first
        yaw = np.arange(k) * np.pi / k
        spin = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)
        top = np.concatenate([top[:, :, :3], canonical(quat_multiply(np.broadcast_to(top[:, :1, 3:], (n_top, k, 4)),
                                                                     np.broadcast_to(spin, (n_top, k, 4))))], axis=2)
        top[:, :, :3] = top[:, :1, :3]
    top = _screen(top, n_top, collides)
    rand = sample_poses(rng, n_rand)
    poses = np.concatenate([anti, top, rand], axis=0)
    codes = np.concatenate([np.full(len(anti), 0), np.full(n_top, 1), np.full(n_rand, 2)]).astype(np.int8)
    return poses, codes
