"""A k-nearest-neighbour grasp prior: the successful training grasps of the parts most like a new one,
moved onto it (the cheap, strong baseline of shared/FINDINGS.md, agent ``pose-knn-prior``).

It re-uses training grasps without any learnt latent space, so it says how much of what a grasp-aware
latent space offers a lookup table already gives:

1. **Describe each part** (:func:`part_descriptor`) by the extents of its inertia-equivalent box (from
   the principal moments and the mass of the physical vector), its height (from the voxels) and
   ``(mass / density)^(1/3)``; the features are standardised over the training parts.
2. **Canonical frame** (:func:`part_frame`): origin at the centre of mass, x along the part's major
   horizontal axis (the principal axis of its voxels in the xy plane). A grasp stored in this frame
   moves to another part by that part's centre of mass and axis.
3. **Fit** (:meth:`GraspPrior.fit`): the ``K_NEIGHBOURS`` nearest training parts' successful grasps are
   moved onto the new part; of each grasp's four symmetric variants (the axis' sign, and the jaw turned
   by 180 deg about its approach, which swaps two identical fingers) the one nearest the best-quality
   grasp is kept, and those within ``MODE_DEG`` of its rotation (its approach); the quality-weighted mean
   and per-component spread of those poses are the prior.

Only pairs of the grasp dataset's **train** split are used (the autoencoders' split, kept by
``grammargrasp data grasps``), so validation and test parts never feed it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..rotations import canonical, quat_multiply
from ..targets import PHYS_COM, PHYS_MASS, PHYS_MOMENTS

K_NEIGHBOURS = 5
"""Training parts whose grasps make the prior."""

MODE_DEG = 45.0
"""Grasps whose rotation lies further than this from the best-quality one's belong to another mode (another
approach) and are left out of the fit: a Gaussian over two approaches would centre between them."""

MIN_STD = (0.001, 0.01)
"""Least prior spread: position (m) and quaternion component; a prior from near-identical grasps would
otherwise not explore at all."""

_JAW_FLIP = np.array([0.0, 0.0, 0.0, 1.0])  # 180 deg about the TCP approach axis (+z): the fingers swap


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """(n,) yaw angles -> (n, 4) quaternions about the world z axis."""
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    return np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)


def part_frame(voxels: np.ndarray, physical: np.ndarray, extent: float) -> tuple[np.ndarray, float]:
    """(centre of mass (3,), yaw of the major horizontal axis in [0, pi)) of one part."""
    from ..voxels import cell_centres

    occ = np.asarray(voxels, dtype=bool)
    com = np.asarray(physical, dtype=np.float64)[PHYS_COM]
    pts = cell_centres(extent, occ.shape[0])[occ][:, :2] - com[:2]  # (n, 2) occupied cells, xy
    if len(pts) < 2:
        return com, 0.0
    w, v = np.linalg.eigh(pts.T @ pts)
    major = v[:, int(np.argmax(w))]
    return com, float(np.arctan2(major[1], major[0]) % np.pi)


def part_descriptor(voxels: np.ndarray, physical: np.ndarray, density: float, extent: float) -> np.ndarray:
    """(5,) inertia-equivalent box extents (ascending, m), height (m) and (mass/density)^(1/3) (m)."""
    from ..voxels import cell_centres_1d

    phys = np.asarray(physical, dtype=np.float64)
    m = phys[PHYS_MASS]
    i1, i2, i3 = phys[PHYS_MOMENTS]
    # a solid box with sides a, b, c has I = m/12 (b^2 + c^2), ...: a^2 = 6 (I2 + I3 - I1) / m, and so on
    sides = np.sqrt(np.maximum(6 * np.array([i2 + i3 - i1, i1 + i3 - i2, i1 + i2 - i3]) / max(m, 1e-12), 0.0))
    occ = np.asarray(voxels, dtype=bool)
    z = cell_centres_1d(extent, occ.shape[0])[occ.any(axis=(0, 1))]
    height = float(z.max() - z.min() + extent / occ.shape[0]) if len(z) else 0.0
    return np.concatenate([np.sort(sides), [height, (m / density) ** (1 / 3)]])


def to_part(poses: np.ndarray, com: np.ndarray, yaw: float) -> np.ndarray:
    """(n, 7) poses in a part's canonical frame -> (n, 7) in the target frame of the part at (com, yaw)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 7)
    c, s = np.cos(yaw), np.sin(yaw)
    r = p[:, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T + com
    q = quat_multiply(np.broadcast_to(_yaw_quat(yaw)[0], (len(p), 4)), p[:, 3:])
    return np.concatenate([r, canonical(q)], axis=1)


def from_part(poses: np.ndarray, com: np.ndarray, yaw: float) -> np.ndarray:
    """The inverse of :func:`to_part`: target-frame poses -> the part's canonical frame."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 7)
    c, s = np.cos(-yaw), np.sin(-yaw)
    r = (p[:, :3] - com) @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T
    q = quat_multiply(np.broadcast_to(_yaw_quat(-yaw)[0], (len(p), 4)), p[:, 3:])
    return np.concatenate([r, canonical(q)], axis=1)


def _variants(poses: np.ndarray, com: np.ndarray) -> np.ndarray:
    """(n, 4, 7): each pose, turned 180 deg about the vertical through ``com``, and with its jaw flipped."""
    turned = to_part(from_part(poses, com, 0.0), com, np.pi)
    out = []
    for p in (poses, turned):
        flipped = canonical(quat_multiply(p[:, 3:], np.broadcast_to(_JAW_FLIP, (len(p), 4))))
        out += [p, np.concatenate([p[:, :3], flipped], axis=1)]
    return np.stack(out, axis=1)


@dataclass(frozen=True, eq=False)
class GraspPrior:
    """Training parts' descriptors and their successful grasps in each part's canonical frame."""

    descriptors: np.ndarray
    """(P, 5) :func:`part_descriptor` of each training part with a successful grasp."""
    poses: tuple[np.ndarray, ...]
    """P arrays (n_i, 7): that part's successful grasps in its canonical frame."""
    qualities: tuple[np.ndarray, ...]
    """P arrays (n_i,): their grasp qualities (the weights of the fit)."""
    density: float
    """Material density of the target dataset, kg/m^3."""
    extent: float
    """Side of the target voxel grid, m."""
    source: str = ""
    """The grasp dataset it was built from."""

    @property
    def scale(self) -> np.ndarray:
        """(5,) per-feature spread over the training parts (the kNN metric's units)."""
        return np.maximum(self.descriptors.std(axis=0), 1e-9)

    def neighbours(self, descriptor: np.ndarray, k: int = K_NEIGHBOURS) -> np.ndarray:
        """Indices of the ``k`` training parts nearest ``descriptor`` (standardised distance; ties by index)."""
        d = np.linalg.norm((self.descriptors - descriptor) / self.scale, axis=1)
        return np.argsort(d, kind="stable")[:k]

    def fit(self, voxels: np.ndarray, physical: np.ndarray, k: int = K_NEIGHBOURS) -> tuple[np.ndarray, np.ndarray]:
        """(mean pose (7,), spread (7,)) of the prior on a new part (module docstring, step 3)."""
        idx = self.neighbours(part_descriptor(voxels, physical, self.density, self.extent), k)
        com, yaw = part_frame(voxels, physical, self.extent)
        poses = np.concatenate([to_part(self.poses[i], com, yaw) for i in idx])
        w = np.concatenate([self.qualities[i] for i in idx]) + 1e-6
        ref = poses[int(np.argmax(w))]
        var = _variants(poses, com)  # (n, 4, 7)
        cost = (np.linalg.norm(var[:, :, :3] - ref[:3], axis=2) / 0.01
                + 1 - np.einsum("nvk,k->nv", var[:, :, 3:], ref[3:]) ** 2)
        chosen = var[np.arange(len(var)), np.argmin(cost, axis=1)]
        chosen[:, 3:] *= np.sign(chosen[:, 3:] @ ref[3:] + 1e-12)[:, None]  # one hemisphere
        angle = 2 * np.degrees(np.arccos(np.clip(np.abs(chosen[:, 3:] @ ref[3:]), 0.0, 1.0)))
        keep = angle <= MODE_DEG  # the best grasp's mode (it is always in it)
        chosen, w = chosen[keep], w[keep] / w[keep].sum()
        mean = w @ chosen
        mean[3:] /= np.linalg.norm(mean[3:])
        std = np.sqrt(w @ (chosen - mean) ** 2)
        std = np.maximum(std, np.array([MIN_STD[0]] * 3 + [MIN_STD[1]] * 4))
        return np.concatenate([mean[:3], canonical(mean[3:])]), std


def build_prior(grasps: str | Path, targets: str | Path) -> GraspPrior:
    """The prior from a grasp dataset's **train** pairs and the target dataset they index."""
    from ..dataset import open_dataset

    keys = ("pairs/target", "pairs/split", "pairs/pair", "candidates/pair", "candidates/pose",
            "candidates/success", "candidates/quality")
    with open_dataset(grasps, "grasps", keys) as g:
        splits = json.loads(g.attrs["splits"])
        train = g["pairs/split"][:] == splits.index("train")
        pair_ids, targets_of = g["pairs/pair"][:][train], g["pairs/target"][:][train]
        cp, ok = g["candidates/pair"][:], g["candidates/success"][:]
        pose, quality = g["candidates/pose"][:], g["candidates/quality"][:]
    with open_dataset(targets, "targets", ("samples/voxels", "samples/physical")) as t:
        density, extent = float(t.attrs["density"]), float(t.attrs["extent"])
        order = np.argsort(targets_of, kind="stable")
        rows = np.unique(targets_of)
        vox = dict(zip(rows.tolist(), t["samples/voxels"][rows], strict=True))
        phys = dict(zip(rows.tolist(), t["samples/physical"][rows], strict=True))
    descriptors, poses, qualities = [], [], []
    for i in order:
        sel = (cp == pair_ids[i]) & ok
        if not sel.any():
            continue
        v, p = vox[int(targets_of[i])], phys[int(targets_of[i])]
        com, yaw = part_frame(v, p, extent)
        descriptors.append(part_descriptor(v, p, density, extent))
        poses.append(from_part(pose[sel], com, yaw))
        qualities.append(np.asarray(quality[sel], dtype=np.float64))
    if not descriptors:
        raise InputError(f"{grasps} has no successful grasp on a train-split pair: the kNN prior needs some "
                         "(make a larger grasp dataset with `grammargrasp data grasps`)")
    return GraspPrior(np.array(descriptors), tuple(poses), tuple(qualities), density, extent, str(grasps))
