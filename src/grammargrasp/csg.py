"""A tiny constructive-solid description shared by the exact mesh and the exact voxels.

A :class:`Part` is a cube stock minus a union of :class:`Cut` cutters; a cutter is a convex prism,
optionally minus other convex prisms. The same description answers two questions exactly: the
watertight mesh (manifold3d booleans) and point membership (half-space tests, vectorised), so a
voxel grid computed from points and the mesh built from booleans describe one solid. Circles are
regular polygons with ``CIRCLE_SEGMENTS`` sides in both.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import manifold3d as m3
import numpy as np

from .voxels import Mesh

CIRCLE_SEGMENTS = 48

# Local prism frames: columns map the prism's (u, v, w) axes to the part's (x, y, z); all proper
# rotations. The prism's polygon lies in (u, v) and is extruded along w.
ALONG_Z = np.eye(3)  # top-view polygons (x, y), extruded along z
ALONG_Y = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # polygons in (x, z), w = -y


def circle(cx: float, cy: float, r: float, start: float = 0.0, stop: float = 2 * np.pi) -> np.ndarray:
    """Vertices of a regular polygon approximating a circle (or an arc from start to stop)."""
    if np.isclose(stop - start, 2 * np.pi):
        t = start + np.arange(CIRCLE_SEGMENTS) * (2 * np.pi / CIRCLE_SEGMENTS)
    else:
        k = max(2, int(np.ceil(CIRCLE_SEGMENTS * (stop - start) / (2 * np.pi))))
        t = np.linspace(start, stop, k + 1)
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], axis=1)


def _ccw(poly: np.ndarray) -> np.ndarray:
    poly = np.asarray(poly, dtype=np.float64)
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return poly if area > 0 else poly[::-1].copy()


@dataclass(frozen=True)
class Prism:
    """A convex polygon in the local (u, v) plane, extruded along local w from ``w0`` to ``w1``."""

    polygon: np.ndarray
    w0: float
    w1: float
    axes: np.ndarray = field(default_factory=lambda: ALONG_Z)

    def __post_init__(self) -> None:
        object.__setattr__(self, "polygon", _ccw(self.polygon))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: points (N, 3) in the part frame inside the prism."""
        local = points @ self.axes  # (N, 3) in (u, v, w)
        inside = (local[:, 2] >= self.w0) & (local[:, 2] <= self.w1)
        p = self.polygon
        e = np.roll(p, -1, axis=0) - p  # (K, 2) edges
        for k in range(len(p)):
            cross = e[k, 0] * (local[:, 1] - p[k, 1]) - e[k, 1] * (local[:, 0] - p[k, 0])
            inside &= cross >= 0
        return inside

    def manifold(self) -> m3.Manifold:
        solid = m3.Manifold.extrude(m3.CrossSection([self.polygon]), self.w1 - self.w0)
        solid = solid.translate([0.0, 0.0, self.w0])
        return solid.transform(np.hstack([self.axes, np.zeros((3, 1))]))


@dataclass(frozen=True)
class Cut:
    """A cutter: a convex prism minus any number of convex prisms."""

    body: Prism
    minus: tuple[Prism, ...] = ()

    def contains(self, points: np.ndarray) -> np.ndarray:
        inside = self.body.contains(points)
        for m in self.minus:
            inside &= ~m.contains(points)
        return inside

    def manifold(self) -> m3.Manifold:
        solid = self.body.manifold()
        for m in self.minus:
            solid = solid - m.manifold()
        return solid


@dataclass(frozen=True)
class Part:
    """A cube stock of edge ``edge`` centred on the origin, minus the union of ``cuts``."""

    edge: float
    cuts: tuple[Cut, ...]

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(...) bool for points (..., 3) in the part frame."""
        shape = points.shape[:-1]
        p = points.reshape(-1, 3)
        inside = np.all(np.abs(p) <= self.edge / 2, axis=1)
        for c in self.cuts:
            inside &= ~c.contains(p)
        return inside.reshape(shape)

    def manifold(self) -> m3.Manifold:
        solid = m3.Manifold.cube([self.edge] * 3, True)
        if self.cuts:
            solid = solid - m3.Manifold.batch_boolean([c.manifold() for c in self.cuts], m3.OpType.Add)
        return solid

    def mesh(self) -> Mesh:
        """The exact watertight triangle mesh, outward-oriented, in metres."""
        mesh = self.manifold().to_mesh64()
        return Mesh(np.asarray(mesh.vert_properties[:, :3], dtype=np.float64),
                    np.asarray(mesh.tri_verts, dtype=np.int64))
