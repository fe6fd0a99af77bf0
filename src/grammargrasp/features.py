"""The 24 FeatureNet machining-feature classes as parametric cutters on a cube stock.

Parameters and ranges follow the FeatureNet feature list (shared/reference/featurenet/), given in
cm for a 10 cm stock; here they are in "reference units" (stock edge = 10) and scaled to the
sampled stock edge. Reference coordinates put the stock corner at the origin: X, Y span the top face
(Z = 10), depths ``D`` are measured down from the top. Where the table does not fix a position (the
horizontal circular-end slot), docs/targets.md states the choice made here. Cutters reach ``MARGIN``
beyond the stock so that no face of a cutter coincides with a face of the stock.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .csg import ALONG_Y, ALONG_Z, Cut, Part, Prism, circle

MARGIN = 1.0  # reference units beyond the stock
REF_EDGE = 10.0


@dataclass(frozen=True)
class FeatureClass:
    """One machining-feature class: its parameter names, sampler and cutter builder."""

    name: str
    params: tuple[str, ...]
    sample: Callable[[np.random.Generator], tuple[float, ...]]
    cuts: Callable[..., list]  # (_Frame, *params) -> list[Cut]
    ranges: tuple[str, ...]  # the reference table's ranges, for docs and errors


class _Frame:
    """Turns reference-unit polygons into part-frame prisms for a stock of edge ``edge`` (m)."""

    def __init__(self, edge: float):
        self.edge, self.u = edge, edge / REF_EDGE

    def _xy(self, poly) -> np.ndarray:
        return np.asarray(poly, dtype=np.float64) * self.u - self.edge / 2

    def top(self, poly, depth: float) -> Prism:
        """A polygon of the top face (X, Y), cut from the top down to ``depth``."""
        return Prism(self._xy(poly), (REF_EDGE - depth) * self.u - self.edge / 2,
                     (REF_EDGE + MARGIN) * self.u - self.edge / 2, ALONG_Z)

    def through_z(self, poly) -> Prism:
        return self.top(poly, REF_EDGE + MARGIN)

    def front(self, poly, y0: float = -MARGIN, y1: float = REF_EDGE + MARGIN) -> Prism:
        """A polygon of the front face (X, Z), extruded along +Y from ``y0`` to ``y1``."""
        ya, yb = y0 * self.u - self.edge / 2, y1 * self.u - self.edge / 2
        return Prism(self._xy(poly), -yb, -ya, ALONG_Y)


def _u(rng, lo, hi):
    return float(rng.uniform(lo, hi))


def _centre(rng):
    r = _u(rng, 1, 4.5)
    return r, _u(rng, r + 0.5, 9.5 - r), _u(rng, r + 0.5, 9.5 - r)


def _rect(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _tri(L, X, Y):
    return [(X, Y), (X + L, Y), (X + L / 2, Y + L * np.sqrt(3) / 2)]


def _hexagon(cx, cy, r):
    t = np.arange(6) * np.pi / 3
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], axis=1)


def _stadium(x0, x1, yc, r):
    return np.vstack([circle(x1, yc, r, -np.pi / 2, np.pi / 2), circle(x0, yc, r, np.pi / 2, 3 * np.pi / 2)])


def _through_and_blind(through: str, blind: str, outline: Callable) -> tuple[FeatureClass, FeatureClass]:
    """The two classes of one outline ``outline(Cx, Cy, R)`` centred on the top face: cut through the
    stock, and cut down to a depth D (a hole and a blind hole, a hexagonal passage and pocket)."""
    ranges = ("R [1, 4.5]", "Cx [R+0.5, 9.5-R]", "Cy [R+0.5, 9.5-R]")
    return (FeatureClass(through, ("R", "Cx", "Cy"), _centre,
                         lambda f, R, cx, cy: [Cut(f.through_z(outline(cx, cy, R)))], ranges),
            FeatureClass(blind, ("R", "Cx", "Cy", "D"), lambda g: (*_centre(g), _u(g, 1, 9)),
                         lambda f, R, cx, cy, D: [Cut(f.top(outline(cx, cy, R), D))], (*ranges, "D [1, 9]")))


M = MARGIN
T = REF_EDGE

_CLASSES = [
    FeatureClass(
        "o_ring", ("R", "r", "Cx", "Cy", "D"),
        lambda g: (lambda R: (R, _u(g, R / 3, R - 0.2), _u(g, R + .5, 9.5 - R), _u(g, R + .5, 9.5 - R),
                              _u(g, 1, 9)))(_u(g, 1, 4.5)),
        lambda f, R, r, cx, cy, D: [Cut(f.top(circle(cx, cy, R), D), (f.through_z(circle(cx, cy, r)),))],
        ("R [1, 4.5]", "r [R/3, R-0.2]", "Cx [R+0.5, 9.5-R]", "Cy [R+0.5, 9.5-R]", "D [1, 9]")),
    *_through_and_blind("through_hole", "blind_hole", circle),
    FeatureClass(
        "triangular_passage", ("L", "X", "Y"),
        lambda g: (lambda L: (L, _u(g, .5, 9.5 - L), _u(g, .5, 9.5 - L)))(_u(g, 1, 9)),
        lambda f, L, X, Y: [Cut(f.through_z(_tri(L, X, Y)))],
        ("L [1, 9]", "X [0.5, 9.5-L]", "Y [0.5, 9.5-L]")),
    FeatureClass(
        "rectangular_passage", ("L", "W", "X", "Y"),
        lambda g: (lambda L, W: (L, W, _u(g, .5, 9.5 - L), _u(g, .5, 9.5 - W)))(_u(g, 1, 9), _u(g, 1, 9)),
        lambda f, L, W, X, Y: [Cut(f.through_z(_rect(X, Y, X + L, Y + W)))],
        ("L [1, 9]", "W [1, 9]", "X [0.5, 9.5-L]", "Y [0.5, 9.5-W]")),
    FeatureClass(
        "circular_through_slot", ("R", "X"),
        lambda g: (lambda R: (R, _u(g, R + .5, 9.5 - R)))(_u(g, 1, 4.5)),
        lambda f, R, X: [Cut(f.front(circle(X, T, R)))],
        ("R [1, 4.5]", "X [R+0.5, 9.5-R]")),
    FeatureClass(
        "triangular_through_slot", ("W", "X", "D"),
        lambda g: (lambda W: (W, _u(g, .5, 9.5 - W), _u(g, 1, 9)))(_u(g, 1, 9)),
        lambda f, W, X, D: [Cut(f.front([(X, T + M), (X, T), (X + W / 2, T - D), (X + W, T), (X + W, T + M)]))],
        ("W [1, 9]", "X [0.5, 9.5-W]", "D [1, 9]")),
    FeatureClass(
        "rectangular_through_slot", ("W", "X", "D"),
        lambda g: (lambda W: (W, _u(g, .5, 9.5 - W), _u(g, 1, 9)))(_u(g, 1, 9)),
        lambda f, W, X, D: [Cut(f.front(_rect(X, T - D, X + W, T + M)))],
        ("W [1, 9]", "X [0.5, 9.5-W]", "D [1, 9]")),
    FeatureClass(
        "rectangular_blind_slot", ("W", "H", "D", "X"),
        lambda g: (lambda W: (W, _u(g, 1, 9), _u(g, 1, 9), _u(g, .5, 9.5 - W)))(_u(g, 1, 9)),
        lambda f, W, H, D, X: [Cut(f.top(_rect(X, -M, X + W, H), D))],
        ("W [1, 9]", "H [1, 9]", "D [1, 9]", "X [0.5, 9.5-W]")),
    FeatureClass(
        "triangular_pocket", ("L", "X", "Y", "D"),
        lambda g: (lambda L: (L, _u(g, .5, 9.5 - L), _u(g, .5, 9.5 - L), _u(g, 1, 9)))(_u(g, 1, 9)),
        lambda f, L, X, Y, D: [Cut(f.top(_tri(L, X, Y), D))],
        ("L [1, 9]", "X [0.5, 9.5-L]", "Y [0.5, 9.5-L]", "D [1, 9]")),
    FeatureClass(
        "rectangular_pocket", ("L", "W", "X", "Y", "D"),
        lambda g: (lambda L, W: (L, W, _u(g, .5, 9.5 - L), _u(g, .5, 9.5 - W), _u(g, 1, 9)))(
            _u(g, 1, 9), _u(g, 1, 9)),
        lambda f, L, W, X, Y, D: [Cut(f.top(_rect(X, Y, X + L, Y + W), D))],
        ("L [1, 9]", "W [1, 9]", "X [0.5, 9.5-L]", "Y [0.5, 9.5-W]", "D [1, 9]")),
    FeatureClass(
        "circular_end_pocket", ("W", "L", "X", "Y", "D"),
        lambda g: (lambda W: (lambda L: (W, L, _u(g, W / 2 + .5, 9.5 - W / 2 - L), _u(g, 1, 9 - W),
                                         _u(g, 1, 9)))(_u(g, 1, 9 - W)))(_u(g, 1, 8)),
        lambda f, W, L, X, Y, D: [Cut(f.top(_stadium(X, X + L, Y + W / 2, W / 2), D))],
        ("W [1, 8]", "L [1, 9-W]", "X [W/2+0.5, 9.5-W/2-L]", "Y [1, 9-W]", "D [1, 9]")),
    FeatureClass(
        "triangular_blind_step", ("X", "Y", "D"),
        lambda g: (_u(g, 1, 9), _u(g, 1, 9), _u(g, 1, 9)),
        lambda f, X, Y, D: [Cut(f.top([(-M, -M), (X * (1 + M / Y), -M), (-M, Y * (1 + M / X))], D))],
        ("X [1, 9]", "Y [1, 9]", "D [1, 9]")),
    FeatureClass(
        "circular_blind_step", ("R", "D"), lambda g: (_u(g, 1, 9), _u(g, 1, 9)),
        lambda f, R, D: [Cut(f.top(np.vstack([[(-M, -M), (R, -M)], circle(0, 0, R, 0, np.pi / 2), [(-M, R)]]),
                                   D))],
        ("R [1, 9]", "D [1, 9]")),
    FeatureClass(
        "rectangular_blind_step", ("X", "Y", "D"),
        lambda g: (_u(g, 1, 9), _u(g, 1, 9), _u(g, 1, 9)),
        lambda f, X, Y, D: [Cut(f.top(_rect(-M, -M, X, Y), D))],
        ("X [1, 9]", "Y [1, 9]", "D [1, 9]")),
    FeatureClass(
        "rectangular_through_step", ("W", "H"), lambda g: (_u(g, 1, 9), _u(g, 1, 9)),
        lambda f, W, H: [Cut(f.front(_rect(-M, T - H, W, T + M)))],
        ("W [1, 9]", "H [1, 9]")),
    FeatureClass(
        "two_sides_through_step", ("A", "B", "D"),
        lambda g: (lambda A: (A, _u(g, A + .5, 9), _u(g, 1, 9)))(_u(g, 1, 8)),
        lambda f, A, B, D: [Cut(f.top(_rect(-M, -M, A, T + M), D)), Cut(f.top(_rect(-M, -M, T + M, A), D)),
                            Cut(f.top([(-M, -M), (A + B + M, -M), (-M, A + B + M)], D))],
        ("A [1, 8]", "B [A+0.5, 9]", "D [1, 9]")),
    FeatureClass(
        "slanted_through_step", ("A", "B", "D"),
        lambda g: (_u(g, 1, 9), _u(g, 1, 9), _u(g, 1, 9)),
        lambda f, A, B, D: [Cut(f.top([(-M, -M), (A - (B - A) * M / T, -M), (B + (B - A) * M / T, T + M),
                                       (-M, T + M)], D))],
        ("A [1, 9]", "B [1, 9]", "D [1, 9]")),
    FeatureClass(
        "chamfer", ("X", "Y"), lambda g: (_u(g, 1, 9), _u(g, 1, 9)),
        lambda f, X, Y: [Cut(f.front([(-M, T + M), (-M, T - Y * (1 + M / X)), (X * (1 + M / Y), T + M)]))],
        ("X [1, 9]", "Y [1, 9]")),
    FeatureClass(
        "round", ("R",), lambda g: (_u(g, 1, 9),),
        lambda f, R: [Cut(f.front(_rect(-M, T - R, R, T + M)),
                          (f.front(circle(R, T - R, R), -2 * M, T + 2 * M),))],
        ("R [1, 9]",)),
    FeatureClass(
        "vertical_circular_end_blind_slot", ("W", "H", "D", "X"),
        lambda g: (lambda W: (W, _u(g, 1, 9.5 - W / 2), _u(g, 1, 9), _u(g, .5, 9.5 - W)))(_u(g, 1, 9)),
        lambda f, W, H, D, X: [Cut(f.top(np.vstack([[(X, -M), (X + W, -M)],
                                                    circle(X + W / 2, H, W / 2, 0, np.pi)]), D))],
        ("W [1, 9]", "H [1, 9.5-W/2]", "D [1, 9]", "X [0.5, 9.5-W]")),
    FeatureClass(
        "horizontal_circular_end_blind_slot", ("W", "L", "D"),
        lambda g: (lambda W: (W, _u(g, 1, 9 - 2 * W), _u(g, 1, 9)))(_u(g, 1, 4)),
        lambda f, W, L, D: [Cut(f.front(_stadium(T / 2 - L / 2, T / 2 + L / 2, T - W, W / 2), -M, D))],
        ("W [1, 4]", "L [1, 9-2W]", "D [1, 9]")),
    *_through_and_blind("six_sides_passage", "six_sides_pocket", _hexagon),
]

FEATURE_CLASSES: dict[str, FeatureClass] = {c.name: c for c in _CLASSES}
CLASS_NAMES: list[str] = [c.name for c in _CLASSES]
MAX_PARAMS = 8


def build_part(class_id: int, params_ref: tuple[float, ...], edge: float) -> Part:
    """The CSG part of class ``class_id`` with reference-unit parameters on a stock of edge ``edge`` m."""
    fc = _CLASSES[class_id]
    return Part(edge, tuple(fc.cuts(_Frame(edge), *params_ref)))
