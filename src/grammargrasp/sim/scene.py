"""The grasp scene: table, target (merged voxel boxes with the exact mass properties) and the hand.

A scene is compiled once per (target, fingertip) and reused for every pose: :meth:`Scene.reset`
restores the initial state, :meth:`Scene.apply_environment` rewrites friction and gravity in place.
World frame: table top is the plane z = 0; the target frame starts at (0, 0, z0) with the part's
lowest collision box resting on the table, and is unrotated.
"""

from __future__ import annotations

import copy
import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass

import mujoco
import numpy as np

from .. import voxels
from ..environment import Environment
from ..errors import InputError
from ..targets import PHYS_MU, PLA_DENSITY
from .config import DEFAULT_CONFIG, EpisodeConfig
from .hand import (
    CONTACT_SOLIMP,
    CONTACT_SOLREF,
    FINGER_ARMATURE,
    FINGER_STROKE,
    FingertipGeometry,
    add_hand,
    fingertip_geometry,
)

DEFAULT_PART_FRICTION = 0.4  # PLA, 3D printed, at the reference environment (targets.TargetConfig default)

# collision bits: part collides with table and hand; the hand with table and part, never itself
_PART = dict(contype=1, conaffinity=6, priority=1, solref=CONTACT_SOLREF, solimp=CONTACT_SOLIMP)
_TABLE = dict(contype=2, conaffinity=0, priority=0)
_HAND = dict(contype=4, conaffinity=2, priority=2)


@dataclass(frozen=True)
class SimTarget:
    """A target part for the simulator: its exact mesh (target frame) and material."""

    mesh: voxels.Mesh
    """Exact closed mesh in the target frame, m."""
    friction: float = DEFAULT_PART_FRICTION
    """Part friction coefficient at the reference environment."""
    density: float = PLA_DENSITY
    """Material density, kg/m^3."""
    name: str = "target"
    """Label for logs and reports."""

    @classmethod
    def from_sample(cls, sample, name: str = "target") -> SimTarget:
        """The simulator's part for a target sample (io.TargetSample, userparts.ImportedPart): its mesh,
        friction (physical[PHYS_MU]) and density, so the simulated mass and inertia are its physical vector's."""
        return cls(sample.mesh, friction=float(sample.physical[PHYS_MU]), density=float(sample.density), name=name)


@dataclass(frozen=True)
class SceneOverrides:
    """The override hook of :mod:`.ablations`: settings docs/simulator.md justifies, which a scene can be
    rebuilt without to reproduce the justification. The defaults are the simulator's own; nothing else
    passes other values."""

    finger_armature: float = FINGER_ARMATURE
    """Reflected inertia of each finger joint, kg."""
    limit_solref: tuple[float, float] = CONTACT_SOLREF
    """solref of the finger joint limits (timeconst s, damping ratio)."""
    limit_solimp: tuple[float, float, float, float, float] = CONTACT_SOLIMP
    """solimp of the finger joint limits (dmin, dmax, width m, midpoint, power)."""
    contact_solref: tuple[float, float] = CONTACT_SOLREF
    """solref of the part's and the hand's contacts."""
    contact_solimp: tuple[float, float, float, float, float] = CONTACT_SOLIMP
    """solimp of the part's and the hand's contacts."""
    merge_target_boxes: bool = True
    """Merge the target's voxels into few boxes (False: one collision box per voxel)."""


DEFAULT_OVERRIDES = SceneOverrides()


def box_mesh(size: float | tuple[float, float, float]) -> voxels.Mesh:
    """A closed box mesh centred on the target-frame origin (edge or (x, y, z) edges, m)."""
    import trimesh

    dims = np.broadcast_to(np.asarray(size, dtype=np.float64), (3,))
    if not (np.isfinite(dims).all() and (dims > 0).all()):
        raise InputError(f"box edges must be positive, got {dims.tolist()}")
    b = trimesh.creation.box(extents=dims)
    return voxels.Mesh(np.asarray(b.vertices, dtype=np.float64), np.asarray(b.faces, dtype=np.int64))


def as_target(target: object) -> SimTarget:
    """A SimTarget from a SimTarget or a bare voxels.Mesh (PLA defaults)."""
    if isinstance(target, SimTarget):
        return target
    if isinstance(target, voxels.Mesh):
        return SimTarget(target)
    raise InputError(f"cannot use {type(target).__name__} as a target: give a voxels.Mesh or SimTarget")


def combined_friction(mu_a: float, mu_b: float, factor: float) -> float:
    """Friction of a contact between two materials: geometric mean times the environment factor."""
    return math.sqrt(mu_a * mu_b) * factor


_BOXES: OrderedDict[tuple, np.ndarray] = OrderedDict()
_BOXES_KEPT = 8


def target_boxes(mesh: voxels.Mesh, extent: float, grid_n: int, merge: bool = True) -> np.ndarray:
    """The target's collision boxes in grid cells, (B, 6) ``[i0, j0, k0, i1, j1, k1]``: the mesh voxelized at
    ``grid_n``^3 over ``extent`` and merged into boxes (or one box per voxel when ``merge`` is false).

    A pure function of the mesh's vertices and faces and the three settings, so the last few parts' boxes are
    kept by content: a design search compiles four scenes for each of some hundreds of pads on one part, and
    voxelizing and merging the same part again each time was a tenth of its time (docs/benchmarks.md). The
    result is the same array either way (read-only)."""
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    digest = hashlib.blake2b(v.tobytes(), digest_size=16)
    digest.update(f.tobytes())
    key = (digest.hexdigest(), v.shape, f.shape, v.dtype.str, f.dtype.str, float(extent), int(grid_n), bool(merge))
    if key in _BOXES:
        _BOXES.move_to_end(key)
        return _BOXES[key]
    occ = voxels.voxelize_mesh(mesh, extent, grid_n)
    if not occ.any():
        raise InputError(f"target has no voxels at {grid_n}^3 over {extent} m: too small or outside the grid")
    if merge:
        boxes = voxels.merge_boxes(occ)
    else:  # one box per voxel: [i, j, k, i + 1, j + 1, k + 1]
        cells = np.argwhere(occ).astype(np.int64)
        boxes = np.concatenate([cells, cells + 1], axis=1)
    boxes.setflags(write=False)
    _BOXES[key] = boxes
    while len(_BOXES) > _BOXES_KEPT:
        _BOXES.popitem(last=False)
    return boxes


class Scene:
    """A compiled MuJoCo model and data for one (target, fingertip), reused across poses.

    Both come resolved: a SimTarget (or a bare voxels.Mesh) and a ``fingertips.Fingertip`` (or a
    FingertipGeometry); a reference string is resolved before, by ``userparts.resolve_target`` and
    ``fingertips.resolve_fingertip``.
    """

    def __init__(self, target: object, fingertip: object, environment: Environment | None = None,
                 config: EpisodeConfig = DEFAULT_CONFIG, overrides: SceneOverrides = DEFAULT_OVERRIDES,
                 model_from: Scene | None = None) -> None:
        """``model_from``: a scene of the same part (mesh and density), the same pad boxes, config and
        overrides, whose compiled model is copied instead of compiling again; the two may differ in the part's
        and the pad's friction and in the environment, which are set in the model after compiling
        (``apply_environment``), so the copy is the model a compile would give (tested)."""
        self.target = as_target(target)
        self.overrides = overrides
        self.tip: FingertipGeometry = fingertip_geometry(fingertip, config.fingertip_grid)
        self.config = config
        mesh = self.target.mesh
        if mesh.faces.size == 0 or mesh.vertices.size == 0:
            raise InputError("target mesh is empty: give a closed, non-empty mesh")
        v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise InputError(f"target mesh needs (V, 3) vertices and (F, 3) faces, got {v.shape} and {f.shape}")
        if not np.isfinite(v).all():
            raise InputError("target mesh has NaN or infinite vertices")
        if f.min() < 0 or f.max() >= len(v):
            raise InputError("target mesh faces index vertices that do not exist")
        if np.abs(v).max() > config.extent / 2:
            raise InputError(f"target extends {np.abs(v).max() * 1e3:.1f} mm from the grid centre, outside the "
                             f"{config.extent * 1e3:.0f} mm target grid: centre or scale it")
        self.mass_properties = voxels.mass_properties(mesh, self.target.density)
        boxes = target_boxes(mesh, config.extent, config.grid_n, overrides.merge_target_boxes)
        self.box_centres, self.box_halves = voxels.boxes_to_metric(boxes, config.extent, config.grid_n)
        self.rest_height = float(-(self.box_centres[:, 2] - self.box_halves[:, 2]).min())
        if model_from is None:
            self.model = self._compile()
        else:
            self._check_same_model(model_from)
            self.model = copy.copy(model_from.model)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.part_body = m.body("part").id
        self.hand_body = m.body("hand").id
        self.part_geoms = np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] == self.part_body])
        self.table_geom = m.geom("table").id
        finger_bodies = {m.body("finger_left").id: 0, m.body("finger_right").id: 1}
        self.hand_geoms = np.array([g for g in range(m.ngeom)
                                    if m.geom_bodyid[g] == self.hand_body or m.geom_bodyid[g] in finger_bodies])
        self.geom_finger = np.full(m.ngeom, -1)
        for g in range(m.ngeom):
            self.geom_finger[g] = finger_bodies.get(int(m.geom_bodyid[g]), -1)
        self.pad_geoms = np.array([m.geom(n).id for n in _names(m, mujoco.mjtObj.mjOBJ_GEOM) if n.startswith("pad_")])
        self.is_part_geom = np.zeros(m.ngeom, dtype=bool)
        self.is_part_geom[self.part_geoms] = True
        self.is_hand_geom = np.zeros(m.ngeom, dtype=bool)
        self.is_hand_geom[self.hand_geoms] = True
        is_table = np.arange(m.ngeom) == self.table_geom
        self._pair_code = np.zeros((m.ngeom, m.ngeom), dtype=np.int8)  # 1 hand-part, 2 hand-table, 3 part-table
        for code, a, b in ((1, self.is_hand_geom, self.is_part_geom), (2, self.is_hand_geom, is_table),
                           (3, self.is_part_geom, is_table)):
            pair = np.outer(a, b)
            self._pair_code[pair | pair.T] = code
        self.finger_qadr = np.array([m.jnt_qposadr[m.joint(f"finger_{s}").id] for s in ("left", "right")])
        self.part_qadr = m.jnt_qposadr[m.joint("part_free").id]
        self.hand_qadr = m.jnt_qposadr[m.joint("hand_free").id]
        self.environment = environment or Environment()
        self.apply_environment(self.environment)

    def _check_same_model(self, other: Scene) -> None:
        a, b = self.target, other.target
        same = (a.mesh is b.mesh and a.density == b.density and self.config == other.config
                and self.overrides == other.overrides and np.array_equal(self.tip.centres, other.tip.centres)
                and np.array_equal(self.tip.halves, other.tip.halves))
        if not same:
            raise ValueError("model_from: that scene has another part, density, pad geometry or config: "
                             "compile this one (leave model_from out)")

    @property
    def n_boxes(self) -> int:
        """Collision boxes of the target."""
        return len(self.box_centres)

    def _compile(self) -> mujoco.MjModel:
        cfg, ov = self.config, self.overrides
        spec = mujoco.MjSpec()
        spec.modelname = "grammargrasp_grasp"
        opt = spec.option
        opt.timestep = cfg.timestep
        opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
        opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        opt.impratio = cfg.impratio
        opt.iterations = 50
        opt.ls_iterations = 20
        spec.visual.global_.offwidth = 1280
        spec.visual.global_.offheight = 960
        spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
        world = spec.worldbody
        world.add_light(pos=[0.3, -0.3, 1.0], dir=[-0.3, 0.3, -1.0], diffuse=[0.8, 0.8, 0.8])
        world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.4, 0.4, 0.01],
                       rgba=[0.55, 0.45, 0.35, 1], friction=[cfg.table_friction, 0.005, 0.0001], **_TABLE)
        part = world.add_body(name="part", pos=[0, 0, self.rest_height])
        part.add_freejoint(name="part_free")
        mp = self.mass_properties
        part.explicitinertial = True
        part.mass = mp.mass
        part.ipos = mp.com
        i = mp.inertia
        part.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
        for b, (c, h) in enumerate(zip(self.box_centres, self.box_halves, strict=True)):
            part.add_geom(name=f"part_{b}", type=mujoco.mjtGeom.mjGEOM_BOX, size=h, pos=c,
                          rgba=[0.3, 0.55, 0.85, 1], condim=3,
                          **{**_PART, "solref": ov.contact_solref, "solimp": ov.contact_solimp})
        add_hand(spec, self.tip, **_HAND, armature=ov.finger_armature, limit_solref=ov.limit_solref,
                 limit_solimp=ov.limit_solimp, solref=ov.contact_solref, solimp=ov.contact_solimp)
        try:
            return spec.compile()
        except Exception as exc:  # mujoco raises ValueError with the compiler's message
            raise InputError(f"could not build the grasp scene: {exc}".replace("\n", " ")) from None

    def apply_environment(self, environment: Environment) -> None:
        """Set friction (from the environment model) and gravity in the compiled model, in place."""
        m, cfg, k = self.model, self.config, environment.friction_factor
        mu_part = self.target.friction
        m.geom_friction[self.part_geoms, 0] = combined_friction(mu_part, cfg.table_friction, k)
        m.geom_friction[self.hand_geoms, 0] = combined_friction(mu_part, cfg.hand_friction, k)
        m.geom_friction[self.pad_geoms, 0] = combined_friction(mu_part, self.tip.friction, k)
        m.opt.gravity[:] = [0.0, 0.0, -environment.gravity]
        self.environment = environment

    @property
    def pad_friction(self) -> float:
        """Effective friction coefficient of a pad-part contact in the current environment."""
        return float(self.model.geom_friction[self.pad_geoms[0], 0])

    def reset(self, hand_pos: np.ndarray, hand_quat: np.ndarray, opening: float = FINGER_STROKE) -> None:
        """Initial state: part at rest on the table, hand (and its mocap target) at a world pose."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self.hand_qadr : self.hand_qadr + 3] = hand_pos
        d.qpos[self.hand_qadr + 3 : self.hand_qadr + 7] = hand_quat
        d.qpos[self.finger_qadr] = opening
        d.mocap_pos[0] = hand_pos
        d.mocap_quat[0] = hand_quat
        mujoco.mj_kinematics(m, d)  # poses and contacts only: all the start checks need (mj_step does the rest)
        mujoco.mj_collision(m, d)

    def penetrations(self) -> tuple[float, float, float]:
        """Deepest current penetration (m, >= 0) of hand-part, hand-table and part-table contacts."""
        d = self.data
        n = d.ncon
        if n == 0:
            return 0.0, 0.0, 0.0
        g = d.contact.geom[:n]
        code, depth = self._pair_code[g[:, 0], g[:, 1]], -d.contact.dist[:n]
        return tuple(float(depth[code == c].max(initial=0.0)) for c in (1, 2, 3))

    def hand_part_penetration(self) -> float:
        """Deepest current hand-part penetration, m (>= 0)."""
        d = self.data
        n = d.ncon
        if n == 0:
            return 0.0
        g = d.contact.geom[:n]
        return float(np.max(-d.contact.dist[:n], where=self._pair_code[g[:, 0], g[:, 1]] == 1, initial=0.0))

    def fingers_touching_part(self) -> tuple[bool, bool]:
        """Whether the left and the right finger each touch the part now."""
        d = self.data
        n = d.ncon
        if n == 0:
            return False, False
        g = d.contact.geom[:n]
        part = self.is_part_geom[g]
        fing = self.geom_finger[g]
        other = np.where(part[:, 0], fing[:, 1], np.where(part[:, 1], fing[:, 0], -1))
        return bool((other == 0).any()), bool((other == 1).any())


def _names(m: mujoco.MjModel, objtype: mujoco.mjtObj) -> list[str]:
    count = {mujoco.mjtObj.mjOBJ_GEOM: m.ngeom}[objtype]
    return [mujoco.mj_id2name(m, objtype, i) or "" for i in range(count)]
