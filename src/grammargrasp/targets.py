"""Target parts (AE1's data): FeatureNet parts, their augmentation, and the physical vector.

A part is a cube stock minus one machining feature (``features``); a sample is that part under a
random similarity transform (rotation, uniform scale, shift) that keeps it inside the fixed target
grid, voxelized exactly from the same CSG description as its mesh, with the physical vector
``[mass, com(3), I1, I2, I3, mu]`` of the exact mesh and an environment vector.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field

import numpy as np

from .environment import ENVIRONMENT_NAMES
from .errors import InputError
from .features import CLASS_NAMES, FEATURE_CLASSES, MAX_PARAMS, REF_EDGE, build_part
from .output import config_json
from .rotations import canonical, quat_to_matrix, random_quaternion
from .voxels import SUPPORTED_GRIDS, Mesh, cell_centres, mass_properties, supersample_points

PHYSICAL_NAMES = ["mass_kg", "com_x_m", "com_y_m", "com_z_m", "I1_kgm2", "I2_kgm2", "I3_kgm2", "mu"]
N_PHYSICAL = len(PHYSICAL_NAMES)
# slots of the physical vector (DESIGN.md): index it as physical[..., PHYS_COM], never by bare numbers
PHYS_MASS = 0  # mass, kg
PHYS_COM = slice(1, 4)  # centre of mass (x, y, z) in the target frame, m
PHYS_MOMENTS = slice(4, 7)  # principal moments I1 <= I2 <= I3, kg m^2
PHYS_MU = 7  # friction coefficient
PLA_DENSITY = 1240.0  # kg/m^3 (DESIGN.md)


def _cube_rotations() -> np.ndarray:
    """(24, 4) unit quaternions (w >= 0) of the proper rotations that map an axis-aligned cube onto itself."""
    quats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) > 0:
                quats.append(matrix_to_quat(m))
    return np.array(quats)


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """A proper rotation matrix (3, 3) -> its unit quaternion (w, x, y, z), canonical (w >= 0)."""
    tr = np.trace(m)
    k = int(np.argmax([tr, m[0, 0], m[1, 1], m[2, 2]]))  # divide by the largest component (Shepperd)
    if k == 0:
        w = np.sqrt(1.0 + tr) / 2
        q = [w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w)]
    elif k == 1:
        x = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) / 2
        q = [(m[2, 1] - m[1, 2]) / (4 * x), x, (m[0, 1] + m[1, 0]) / (4 * x), (m[0, 2] + m[2, 0]) / (4 * x)]
    elif k == 2:
        y = np.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2]) / 2
        q = [(m[0, 2] - m[2, 0]) / (4 * y), (m[0, 1] + m[1, 0]) / (4 * y), y, (m[1, 2] + m[2, 1]) / (4 * y)]
    else:
        z = np.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2]) / 2
        q = [(m[1, 0] - m[0, 1]) / (4 * z), (m[0, 2] + m[2, 0]) / (4 * z), (m[1, 2] + m[2, 1]) / (4 * z), z]
    q = np.asarray(q)
    return canonical(q / np.linalg.norm(q))


ROTATIONS = ("uniform", "cube", "fit")
"""Augmentation rotation modes of :class:`TargetConfig`."""
CUBE_ROTATIONS = _cube_rotations()
FIT_UNIFORM_TRIES = 20
"""``rotation="fit"``: uniform rotations tried before the draw falls back to the 24 cube rotations."""


@dataclass(frozen=True)
class TargetConfig:
    """Settings of the target dataset; the defaults are the paper's sizes."""

    parts: int = 24_000
    """Distinct parts, assigned to the classes round-robin (1,000 per class by default)."""
    samples: int = 140_000
    """Augmented samples in all, spread evenly over the parts."""
    grid: int = 16
    """Cells per side of the target grid (16, 32 or 64)."""
    extent: float = 0.12
    """Side of the target grid cube, m."""
    edge_range: tuple[float, float] = (0.040, 0.075)
    """Stock edge range, m (the Franka hand opens 80 mm)."""
    density: float = PLA_DENSITY
    """Material density, kg/m^3 (PLA)."""
    friction_range: tuple[float, float] = (0.35, 0.45)
    """Friction coefficient of the printed part's surface, drawn per part (equal bounds: a constant)."""
    scale_range: tuple[float, float] = (0.85, 1.15)
    """Augmentation: uniform scale factor; a draw whose scaled edge exceeds ``edge_range[1]`` (kept below
    the hand's 80 mm opening) is redrawn."""
    max_shift: float = 0.03
    """Augmentation: largest shift along each axis, m; a draw that leaves the grid is redrawn."""
    humidity_range: tuple[float, float] = (10.0, 90.0)
    """Environment: relative humidity, %."""
    temperature_range: tuple[float, float] = (0.0, 40.0)
    """Environment: temperature, degC."""
    irradiance_range: tuple[float, float] = (0.0, 1000.0)
    """Environment: solar irradiance, W/m^2."""
    rotation: str = "uniform"
    """Augmentation rotation: "uniform" (any rotation, the shipped weights' data) or "cube" (one of the 24
    rotations that map the stock cube onto itself: the stock stays axis-aligned, so every stock edge below
    the grid extent fits, e.g. FeatureNet's 100 mm parts with ``edge_range=(0.1, 0.1)``) or "fit" (a uniform
    rotation wherever the part fits the grid in one; a part that fits in none of ``FIT_UNIFORM_TRIES`` uniform
    draws gets a cube rotation, so one dataset spans every stock edge below the extent, e.g.
    ``edge_range=(0.04, 0.11)``: small parts in any pose, large ones axis-aligned)."""
    supersample: int = 0
    """Sub-samples per axis for an occupancy fraction per cell (0: none)."""
    classes: tuple[str, ...] = tuple(CLASS_NAMES)
    """Feature classes to draw from."""

    def __post_init__(self) -> None:
        def need(ok: bool, msg: str) -> None:
            if not ok:
                raise InputError(msg)

        need(self.parts > 0, f"parts must be positive, got {self.parts}")
        need(self.samples > 0, f"count must be positive, got {self.samples}")
        need(self.samples >= self.parts, f"count ({self.samples}) must be at least the number of parts "
             f"({self.parts}): every part needs a sample")
        need(self.grid in SUPPORTED_GRIDS, f"grid must be one of {SUPPORTED_GRIDS}, got {self.grid}")
        need(self.extent > 0, f"extent must be positive, got {self.extent}")
        lo, hi = self.edge_range
        need(0 < lo <= hi, f"edge_range must satisfy 0 < min <= max, got {self.edge_range}")
        need(hi < self.extent, f"stock edge up to {hi} m does not fit the {self.extent} m grid: "
             "shrink edge_range or enlarge the extent")
        need(self.density > 0, f"density must be positive, got {self.density}")
        need(0 < self.scale_range[0] <= self.scale_range[1], f"bad scale_range {self.scale_range}")
        need(self.supersample >= 0, f"supersample must be >= 0, got {self.supersample}")
        need(self.rotation in ROTATIONS, f"rotation must be one of {', '.join(ROTATIONS)}, got {self.rotation!r}")
        unknown = [c for c in self.classes if c not in FEATURE_CLASSES]
        need(not unknown, f"unknown feature class {', '.join(unknown)}: known are {', '.join(CLASS_NAMES)}")
        need(len(self.classes) > 0, "classes must not be empty")

    def to_dict(self) -> dict:
        return config_json(self)

    @classmethod
    def from_dict(cls, d: dict) -> TargetConfig:
        fields = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in fields})


@dataclass(frozen=True)
class PartSpec:
    """Enough to rebuild a part's exact mesh: class, parameters (SI, m) and stock edge (m)."""

    class_id: int
    params: tuple[float, ...]
    edge: float
    friction: float = 0.4

    @property
    def class_name(self) -> str:
        return CLASS_NAMES[self.class_id]

    def params_array(self) -> np.ndarray:
        out = np.full(MAX_PARAMS, np.nan)
        out[: len(self.params)] = self.params
        return out

    def part(self):
        u = self.edge / REF_EDGE
        return build_part(self.class_id, tuple(p / u for p in self.params), self.edge)

    def mesh(self) -> Mesh:
        return self.part().mesh()


def class_id(name_or_id: str | int) -> int:
    """A feature class index from its name or index, with a clear error for an unknown one."""
    if isinstance(name_or_id, int | np.integer):
        if 0 <= int(name_or_id) < len(CLASS_NAMES):
            return int(name_or_id)
    elif name_or_id in FEATURE_CLASSES:
        return CLASS_NAMES.index(name_or_id)
    raise InputError(f"unknown feature class {name_or_id!r}: known are {', '.join(CLASS_NAMES)}")


def sample_part(rng: np.random.Generator, cls: int, config: TargetConfig) -> PartSpec:
    """Draw a part of class ``cls``: stock edge, then the feature parameters from the table's ranges."""
    edge = float(rng.uniform(*config.edge_range))
    ref = FEATURE_CLASSES[CLASS_NAMES[cls]].sample(rng)
    u = edge / REF_EDGE
    mu = float(rng.uniform(*config.friction_range))
    return PartSpec(cls, tuple(float(p * u) for p in ref), edge, mu)


def part_mesh(cls: str | int, params: np.ndarray, edge: float) -> Mesh:
    """The exact mesh of a stored part (``parts/params`` row, NaN-padded) in the part frame."""
    cid = class_id(cls)
    n = len(FEATURE_CLASSES[CLASS_NAMES[cid]].params)
    return PartSpec(cid, tuple(float(p) for p in np.asarray(params)[:n]), float(edge)).mesh()


# --- augmentation ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Augmentation:
    """A similarity transform: part frame -> target frame, ``x' = scale * R x + translation``."""

    rotation: np.ndarray
    scale: float
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def matrix(self) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = self.scale * quat_to_matrix(self.rotation)
        m[:3, 3] = self.translation
        return m


def sample_augmentation(rng: np.random.Generator, vertices: np.ndarray, edge: float,
                        config: TargetConfig, max_tries: int = 1000) -> Augmentation:
    """Draw rotation, scale and shift; redraw any draw that would leave the grid."""
    half = config.extent / 2
    if config.rotation == "fit":
        return _fit_augmentation(rng, vertices, edge, config, max_tries)
    for _ in range(max_tries):
        q = random_quaternion(rng) if config.rotation == "uniform" else CUBE_ROTATIONS[rng.integers(24)]
        s = float(rng.uniform(*config.scale_range))
        t = rng.uniform(-config.max_shift, config.max_shift, size=3)
        if edge * s > config.edge_range[1]:
            continue
        v = s * vertices @ quat_to_matrix(q).T + t
        if np.all(np.abs(v) <= half):
            return Augmentation(q, s, t)
    raise InputError(f"no augmentation keeps a {edge * 1000:.0f} mm part inside the {config.extent * 1000:.0f} "
                     "mm grid: enlarge the grid extent or shrink the edge/scale ranges")


def _fit_augmentation(rng: np.random.Generator, vertices: np.ndarray, edge: float, config: TargetConfig,
                      max_tries: int) -> Augmentation:
    """``rotation="fit"``: a uniform rotation and scale, redrawn while the scaled, rotated part is wider than the
    grid, falling back to cube rotations after ``FIT_UNIFORM_TRIES``; the shift is then drawn uniformly from the
    shifts (up to ``max_shift`` per axis) that keep every vertex inside, so no draw is lost on the shift."""
    half = config.extent / 2
    for i in range(max_tries):
        q = random_quaternion(rng) if i < FIT_UNIFORM_TRIES else CUBE_ROTATIONS[rng.integers(24)]
        s = float(rng.uniform(*config.scale_range))
        if edge * s > config.edge_range[1]:
            continue
        v = s * vertices @ quat_to_matrix(q).T
        lo = np.maximum(-half - v.min(axis=0), -config.max_shift)
        hi = np.minimum(half - v.max(axis=0), config.max_shift)
        if np.all(lo <= hi):
            return Augmentation(q, s, rng.uniform(lo, hi))
    raise InputError(f"no augmentation keeps a {edge * 1000:.0f} mm part inside the {config.extent * 1000:.0f} "
                     "mm grid: enlarge the grid extent or shrink the edge/scale ranges")


def poses_by_size(sizes: np.ndarray, rotations: np.ndarray, band_mm: float = 10.0) -> dict:
    """What a target set holds, size by size: the samples' size range and, per ``band_mm`` band of size
    (stock edge x scale), how many samples there are and the fraction whose rotation is one of the 24 cube
    rotations (axis-aligned). ``sizes`` (S,) m, ``rotations`` (S, 4) unit quaternions (w >= 0)."""
    sizes = np.asarray(sizes, dtype=np.float64)
    q = np.asarray(rotations, dtype=np.float64)
    aligned = (np.abs(q[:, None, :] @ CUBE_ROTATIONS.T[None]).max(axis=(1, 2)) > 1 - 1e-9)  # |<q, c>| = 1
    mm = sizes * 1e3
    known = np.isfinite(mm)
    if not known.any():  # no stored stock (an imported set): the poses alone
        return {"size_mm": None, "axis_aligned": float(aligned.mean()), "bands": []}
    bands = []
    for lo in np.arange(np.floor(mm[known].min() / band_mm) * band_mm, mm[known].max() + band_mm, band_mm):
        inside = (mm >= lo) & (mm < lo + band_mm)
        if inside.any():
            bands.append({"size_mm": [float(lo), float(lo + band_mm)], "samples": int(inside.sum()),
                          "axis_aligned": float(aligned[inside].mean())})
    return {"size_mm": [float(mm[known].min()), float(mm[known].max())], "axis_aligned": float(aligned.mean()),
            "bands": bands}


def physical_vector(props, aug: Augmentation, mu: float) -> np.ndarray:
    """``[mass, com(3), I1, I2, I3, mu]`` of the part after ``aug`` (props from the part frame)."""
    s = aug.scale
    com = s * quat_to_matrix(aug.rotation) @ props.com + aug.translation
    return np.concatenate([[props.mass * s**3], com, props.principal_moments * s**5, [mu]])


def voxelize_part(part, aug: Augmentation, n: int, extent: float, supersample: int = 0):
    """Exact occupancy of the transformed part: True where the cell centre is inside the solid.

    Returns (voxels (n, n, n) uint8, occupancy fraction (n, n, n) float16 or None).
    """
    inv_r = quat_to_matrix(aug.rotation).T / aug.scale  # maps target-frame offsets back to the part

    def inside(points):
        return part.contains((points - aug.translation) @ inv_r.T)

    vox = inside(cell_centres(extent, n)).astype(np.uint8)
    occ = None
    if supersample:
        occ = inside(supersample_points(extent, n, supersample)).mean(axis=-1).astype(np.float16)
    return vox, occ


def environment_vector(rng: np.random.Generator, config: TargetConfig) -> np.ndarray:
    return np.array([rng.uniform(*config.humidity_range), rng.uniform(*config.temperature_range),
                     rng.uniform(*config.irradiance_range)])


def samples_per_part(config: TargetConfig, part: int) -> int:
    base, extra = divmod(config.samples, config.parts)
    return base + (1 if part < extra else 0)


def part_class(config: TargetConfig, part: int) -> int:
    return CLASS_NAMES.index(config.classes[part % len(config.classes)])


def make_chunk(config_dict: dict, start: int, stop: int, seed: int) -> dict[str, np.ndarray]:
    """Parts ``start..stop-1`` and all their samples (the dataset engine's chunk function)."""
    from .dataset import unit_rng

    config = TargetConfig.from_dict(config_dict)
    cols: dict[str, list] = {k: [] for k in (
        "parts/class_id", "parts/stock_edge", "parts/params", "samples/part_index", "samples/label",
        "samples/voxels", "samples/physical", "samples/environment", "samples/transform",
        "samples/rotation", "samples/scale", "samples/translation")}
    if config.supersample:
        cols["samples/occupancy"] = []
    for p in range(start, stop):
        rng = unit_rng(seed, p)
        spec = sample_part(rng, part_class(config, p), config)
        part = spec.part()
        mesh = part.mesh()
        props = mass_properties(mesh, config.density)
        cols["parts/class_id"].append(spec.class_id)
        cols["parts/stock_edge"].append(spec.edge)
        cols["parts/params"].append(spec.params_array())
        for _ in range(samples_per_part(config, p)):
            aug = sample_augmentation(rng, mesh.vertices, spec.edge, config)
            vox, occ = voxelize_part(part, aug, config.grid, config.extent, config.supersample)
            cols["samples/part_index"].append(p)
            cols["samples/label"].append(spec.class_id)
            cols["samples/voxels"].append(vox)
            cols["samples/physical"].append(physical_vector(props, aug, spec.friction))
            cols["samples/environment"].append(environment_vector(rng, config))
            cols["samples/transform"].append(aug.matrix)
            cols["samples/rotation"].append(aug.rotation)
            cols["samples/scale"].append(aug.scale)
            cols["samples/translation"].append(aug.translation)
            if occ is not None:
                cols["samples/occupancy"].append(occ)
    dtypes = {"parts/class_id": np.int16, "samples/label": np.int16, "samples/part_index": np.int64,
              "samples/voxels": np.uint8, "samples/occupancy": np.float16}
    return {k: np.asarray(v, dtype=dtypes.get(k, np.float64)) for k, v in cols.items()}


def dataset_attrs(config: TargetConfig) -> dict:
    return {
        "grid_n": config.grid, "extent": config.extent, "class_names": CLASS_NAMES,
        "physical_names": PHYSICAL_NAMES, "environment_names": list(ENVIRONMENT_NAMES),
        "param_names": {c.name: list(c.params) for c in FEATURE_CLASSES.values()},
        "density": config.density,
    }


def generate_targets(out, config: TargetConfig, seed: int, workers: int = 1, overwrite: bool = False,
                     progress: bool = True, chunk_size: int = 32):
    """Write the target dataset (docs/formats.md) to ``out``; resumable, parallel, deterministic."""
    from .dataset import generate

    return generate(out, "targets", config.to_dict(), config.parts, make_chunk, seed, chunk_size=chunk_size,
                    workers=workers, overwrite=overwrite, attrs=dataset_attrs(config), progress=progress)
