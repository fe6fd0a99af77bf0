"""The registry of parametric fingertip primitive families (DESIGN.md "Fingertips").

Every family is a heightfield: its contact surface is ``y = s(x, z)`` over the pad rectangle
``|x| <= width/2``, ``|z| <= height/2`` in the fingertip frame (docs/formats.md), with the mount face
at ``y = MOUNT_Y`` behind it. A flat pad has ``s = 0``; ``s < 0`` protrudes toward the object (-y),
``s > 0`` is recessed toward the mount. Parameters are SI (metres, radians); a discrete parameter
(``along_z``: 1 when the feature's axis runs along z, the approach axis, 0 when along x) takes the
values 0.0 or 1.0 so that every design's parameters are one float vector.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

MOUNT_Y = 0.010
"""y of the face that mounts on the finger (m); the contact surface faces -y."""
MIN_THICKNESS = 0.001
"""Least material between the contact surface and the mount face (m), after perturbation."""
MAX_PROTRUSION = 0.015
"""Deepest the contact surface may reach toward -y (m), after perturbation; keeps it in the grid."""

Params = dict[str, float]


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of a family, with its documented range."""

    name: str
    """Name, used as the key in a design's parameter dict."""
    low: float
    """Least allowed value (SI)."""
    high: float
    """Largest allowed value (SI)."""
    doc: str
    """What it controls, with its unit."""
    discrete: bool = False
    """True for a 0/1 switch (sampled as a fair coin)."""


@dataclass(frozen=True)
class Family:
    """A parametric primitive: parameter specs and the contact surface they define."""

    name: str
    """Registry key."""
    doc: str
    """One line on the shape and what it is good for."""
    specs: tuple[ParamSpec, ...]
    """Parameters in storage order (``designs/params`` columns); width and height come first."""
    surface: Callable[[Params, np.ndarray, np.ndarray], np.ndarray]
    """``surface(params, x, z) -> y`` of the unperturbed contact surface, broadcasting over x, z."""
    breaks: Callable[[Params], tuple[np.ndarray, np.ndarray]] | None = None
    """Kinks of the surface as (x values, z values), added to the sampling grid to keep edges sharp."""
    check: Callable[[Params], str | None] | None = None
    """Constraint between parameters: an error message, or None when the parameters fit."""

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.specs)

    def validate(self, params: Params) -> None:
        """Raise InputError naming the parameter when ``params`` are missing, extra or out of range."""
        names = self.param_names
        missing = [n for n in names if n not in params]
        extra = [n for n in params if n not in names]
        if missing or extra:
            raise InputError(f"fingertip family {self.name!r} takes parameters {', '.join(names)}; "
                             f"missing: {missing or 'none'}, unknown: {extra or 'none'}")
        for s in self.specs:
            v = params[s.name]
            if not np.isfinite(v) or not s.low <= v <= s.high or (s.discrete and v not in (0.0, 1.0)):
                allowed = "0 or 1" if s.discrete else f"[{s.low:g}, {s.high:g}]"
                raise InputError(f"fingertip {self.name}.{s.name} = {v:g} is outside {allowed} ({s.doc})")
        msg = self.check(params) if self.check else None
        if msg:
            raise InputError(f"fingertip {self.name}: {msg}")

    def sample(self, rng: np.random.Generator, max_tries: int = 200) -> Params:
        """Parameters drawn uniformly in their ranges (a fair coin for switches), subject to ``check``."""
        for _ in range(max_tries):
            p = {s.name: float(rng.integers(0, 2)) if s.discrete else float(rng.uniform(s.low, s.high))
                 for s in self.specs}
            if not self.check or self.check(p) is None:
                return p
        raise RuntimeError(f"family {self.name}: no valid parameters in {max_tries} draws")  # a bug


# --- shared parameters and helpers -----------------------------------------------------------

_W = ParamSpec("width", 0.018, 0.022, "pad extent along x, m (the Franka pad is about 0.02)")
_H = ParamSpec("height", 0.020, 0.030, "pad extent along z, the approach axis, m")
_AXIS = ParamSpec("along_z", 0.0, 1.0, "1: feature axis runs along z (approach), 0: along x", True)


def _profile_coord(p: Params, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The coordinate across the feature: x when its axis runs along z, else z."""
    return np.broadcast_to(x if p["along_z"] else z, np.broadcast_shapes(np.shape(x), np.shape(z)))


def _span(p: Params) -> float:
    """Pad extent across the feature, m."""
    return p["width"] if p["along_z"] else p["height"]


def _profile_breaks(p: Params, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(u, dtype=float)
    return (u, np.empty(0)) if p["along_z"] else (np.empty(0), u)


def _cap(r: np.ndarray, radius: float, rise: float) -> np.ndarray:
    """Height above its base of a circular cap (radius ``radius``, peak ``rise``) at distance r."""
    return np.maximum(0.0, np.sqrt(np.maximum(radius**2 - r**2, 0.0)) - (radius - rise))


# --- families -------------------------------------------------------------------------------


def _flat(p: Params, x, z):
    edge = np.minimum(p["width"] / 2 - np.abs(x), p["height"] / 2 - np.abs(z))
    return np.maximum(0.0, p["chamfer"] - edge)  # 45 degree chamfer round the rim


def _flat_breaks(p: Params):
    c = p["chamfer"]
    return (np.array([-1, 1]) * (p["width"] / 2 - c), np.array([-1, 1]) * (p["height"] / 2 - c))


def _groove_half(p: Params) -> float:
    return p["depth"] * np.tan(p["angle"] / 2)


def _v_groove(p: Params, x, z):
    u = np.abs(_profile_coord(p, x, z))
    return p["depth"] * np.maximum(0.0, 1.0 - u / _groove_half(p))


def _v_groove_check(p: Params):
    if 2 * _groove_half(p) > _span(p) - 0.002:
        return (f"groove mouth 2*depth*tan(angle/2) = {2 * _groove_half(p):.4f} m must leave 1 mm lands "
                f"on the {_span(p):.4f} m pad: lower depth or angle")
    return None


def _concave(p: Params, x, z):
    return _cap(_profile_coord(p, x, z), p["radius"], p["depth"])  # the cap's mirror image, recessed


def _chord_half(radius: float, rise: float) -> float:
    return float(np.sqrt(max(radius**2 - (radius - rise) ** 2, 0.0)))


def _cyl_breaks(p: Params, rise_key: str):
    c = _chord_half(p["radius"], p[rise_key])
    return _profile_breaks(p, [-c, c] if c < _span(p) / 2 else [])


def _rise_check(rise_key: str):
    def check(p: Params):
        if p[rise_key] > p["radius"]:
            return f"{rise_key} {p[rise_key]:g} m must not exceed radius {p['radius']:g} m"
        return None

    return check


def _convex(p: Params, x, z):
    return -_cap(_profile_coord(p, x, z), p["radius"], p["protrusion"])


def _dome(p: Params, x, z):
    return -_cap(np.hypot(x, z), p["radius"], p["protrusion"])


def _teeth(u: np.ndarray, pitch: float) -> np.ndarray:
    """Triangle wave in [0, 1]: 1 at multiples of ``pitch`` (tips), 0 half way between (valleys)."""
    return 1.0 - 2.0 * np.abs(u / pitch - np.round(u / pitch))


def _ridged(p: Params, x, z):
    return -p["depth"] * _teeth(_profile_coord(p, x, z), p["pitch"])


def _half_pitch_marks(span: float, pitch: float) -> np.ndarray:
    m = np.floor(span / pitch)
    return np.arange(-m, m + 1) * (pitch / 2)


def _ridged_breaks(p: Params):
    return _profile_breaks(p, _half_pitch_marks(_span(p), p["pitch"]))


def _knurled(p: Params, x, z):
    return -p["depth"] * np.minimum(_teeth(x, p["pitch"]), _teeth(z, p["pitch"]))  # square pyramids


def _knurled_breaks(p: Params):
    return _half_pitch_marks(p["width"], p["pitch"]), _half_pitch_marks(p["height"], p["pitch"])


def _pin_centres(p: Params) -> np.ndarray:
    d = p["spacing"] / 2
    return np.array([[0.0, -d], [0.0, d]]) if p["along_z"] else np.array([[-d, 0.0], [d, 0.0]])


def _pins(p: Params, x, z):
    r, length = p["pin_radius"], p["pin_length"]
    out = np.zeros(np.broadcast_shapes(np.shape(x), np.shape(z)))
    for cx, cz in _pin_centres(p):
        rho = np.hypot(x - cx, z - cz)
        tip = length - r + np.sqrt(np.maximum(r**2 - rho**2, 0.0))  # cylinder with a hemispherical end
        out = np.minimum(out, np.where(rho < r, -tip, 0.0))
    return out


def _pins_check(p: Params):
    r, s = p["pin_radius"], p["spacing"]
    span = p["height"] if p["along_z"] else p["width"]
    if s < 2 * r + 0.001:
        return f"spacing {s:g} m must leave 1 mm between pins of radius {r:g} m"
    if s / 2 + r > span / 2 - 0.0005:
        return f"pins at spacing {s:g} m with radius {r:g} m overhang the {span:g} m pad"
    if p["pin_length"] < r:
        return f"pin_length {p['pin_length']:g} m must be at least pin_radius {r:g} m"
    return None


def _pins_breaks(p: Params):
    c = _pin_centres(p)
    r = p["pin_radius"]
    return np.concatenate([c[:, 0] - r, c[:, 0], c[:, 0] + r]), np.concatenate([c[:, 1] - r, c[:, 1],
                                                                                c[:, 1] + r])


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("flat", "flat pad with a chamfered rim: the stock Franka pad", (
            _W, _H, ParamSpec("chamfer", 0.0, 0.0015, "45-degree chamfer round the rim, m")),
            _flat, _flat_breaks),
        Family("v_groove", "straight V-groove: centres and holds cylinders", (
            _W, _H, _AXIS,
            ParamSpec("angle", np.deg2rad(60), np.deg2rad(150), "included angle of the groove, rad"),
            ParamSpec("depth", 0.001, 0.005, "groove depth into the pad, m")),
            _v_groove, lambda p: _profile_breaks(p, [-_groove_half(p), 0.0, _groove_half(p)]),
            _v_groove_check),
        Family("concave_cylinder", "cylindrical cradle: conforms to round parts", (
            _W, _H, _AXIS,
            ParamSpec("radius", 0.008, 0.040, "cylinder radius, m"),
            ParamSpec("depth", 0.001, 0.005, "depth of the cradle's lowest line, m")),
            _concave, lambda p: _cyl_breaks(p, "depth"), _rise_check("depth")),
        Family("convex_cylinder", "cylindrical bump: a line contact that lets the part pivot", (
            _W, _H, _AXIS,
            ParamSpec("radius", 0.010, 0.050, "cylinder radius, m"),
            ParamSpec("protrusion", 0.001, 0.006, "how far its crest stands out of the pad, m")),
            _convex, lambda p: _cyl_breaks(p, "protrusion"), _rise_check("protrusion")),
        Family("dome", "spherical cap: a point contact", (
            _W, _H,
            ParamSpec("radius", 0.010, 0.050, "sphere radius, m"),
            ParamSpec("protrusion", 0.001, 0.005, "how far its top stands out of the pad, m")),
            _dome, None, _rise_check("protrusion")),
        Family("ridged", "serrated pad: parallel triangular teeth against slip", (
            _W, _H, _AXIS,
            ParamSpec("pitch", 0.0015, 0.004, "tooth pitch, m"),
            ParamSpec("depth", 0.0003, 0.0015, "tooth height, m")),
            _ridged, _ridged_breaks),
        Family("knurled", "cross-serrated pad: square pyramids", (
            _W, _H,
            ParamSpec("pitch", 0.002, 0.005, "pyramid pitch along x and z, m"),
            ParamSpec("depth", 0.0003, 0.0015, "pyramid height, m")),
            _knurled, _knurled_breaks),
        Family("pins", "two round-tipped pins on a back plate: a two-point contact", (
            _W, _H, ParamSpec("along_z", 0.0, 1.0, "1: pins one above the other along z, 0: side by side "
                              "along x", True),
            ParamSpec("pin_radius", 0.0015, 0.003, "pin radius, m"),
            ParamSpec("pin_length", 0.002, 0.006, "pin length out of the plate, tip included, m"),
            ParamSpec("spacing", 0.004, 0.020, "distance between the pin axes, m")),
            _pins, _pins_breaks, _pins_check),
    )
}
"""Registry: family name -> Family. The order fixes the ``designs/family`` index."""

FAMILY_NAMES: tuple[str, ...] = tuple(FAMILIES)
MAX_PARAMS = max(len(f.specs) for f in FAMILIES.values())
"""Columns of ``designs/params`` (NaN-padded)."""


def get_family(name: str) -> Family:
    """The family called ``name``; InputError listing the known ones otherwise."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise InputError(f"unknown fingertip family {name!r}: choose one of {', '.join(FAMILIES)}") from None
