"""The Franka Emika hand, built with ``mujoco.MjSpec`` from published figures, with fingertips.

Frame: everything is placed in the TCP frame (+z approach, fingers close along y; docs/formats.md).
Published figures used: 0.73 kg hand, flange-to-TCP 103.4 mm, finger joints 58.4 mm below the flange,
2 x 40 mm stroke, 70 N continuous and 140 N peak grip force. The housing and fingers are boxes of the
hand's approximate outer dimensions (not the CAD); only the fingertips vary between designs.

Fingertip frame (docs/formats.md): the design for the +y finger, contact face toward -y (a flat pad's
at y = 0), mounted on the plane y = +0.010 m, spanning x and z (+z toward the part) in a 0.04 m cube.
The finger at opening ``q`` (0-40 mm) carries that frame at TCP y = +q; the -y finger the mirror.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .. import fingertips, voxels
from ..errors import InputError
from ..fingertips.design import FINGERTIP_EXTENT
from ..fingertips.families import MOUNT_Y

HAND_MASS = 0.73  # kg, whole hand with fingers (Franka Emika data sheet)
FINGER_MASS = 0.015  # kg each, finger with fingertip
FLANGE_TO_TCP = 0.1034  # m
FLANGE_TO_FINGER_BASE = 0.0584  # m
FINGER_STROKE = 0.040  # m per finger
HAND_OPENING = 2 * FINGER_STROKE  # m, widest jaw opening (80 mm)
GRIP_FORCE_CONTINUOUS = 70.0  # N
GRIP_FORCE_PEAK = 140.0  # N
PALM_HALF = (0.0315, 0.102, FLANGE_TO_FINGER_BASE / 2)  # m half sizes: ~63 x 204 x 58 mm housing
FINGER_HALF = (0.010, 0.005)  # x half width, y half thickness of the finger plate
FINGER_BASE_Z = -(FLANGE_TO_TCP - FLANGE_TO_FINGER_BASE)  # finger base plane in the TCP frame, m
FINGER_ARMATURE = 1.0  # kg: reflected drive inertia; keeps the pads from sinking and overshooting
FINGER_DAMPING = 300.0  # N s/m: free closing speed = force / damping (0.23 m/s at 70 N)

# stiff contacts and limits (timeconst = 2 timesteps, impedance 0.95 -> 0.99 within 0.5 mm): with
# MuJoCo's defaults a 70 N squeeze sinks the pads 3.7 mm into the part, and tilted grasps press the part up
# to 8 mm into the table (`grammargrasp bench physics --ablations`)
CONTACT_SOLREF = (0.004, 1.0)
CONTACT_SOLIMP = (0.95, 0.99, 0.0005, 0.5, 2.0)
MUJOCO_SOLREF = (0.02, 1.0)  # MuJoCo's own defaults (contacts and limits); only sim/ablations.py uses them
MUJOCO_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)

FINGERTIP_GRID = 16


@dataclass(frozen=True)
class FingertipGeometry:
    """Collision boxes of one fingertip design in its fingertip frame (the +y finger's)."""

    name: str
    """Registry name or a description of where the design came from."""
    centres: np.ndarray
    """(K, 3) box centres, m."""
    halves: np.ndarray
    """(K, 3) box half sizes, m."""
    friction: float
    """Pad material friction coefficient at the reference environment."""

    def mirrored_centres(self) -> np.ndarray:
        """(K, 3) centres for the -y finger (y -> -y; boxes are symmetric, half sizes unchanged)."""
        return self.centres * np.array([1.0, -1.0, 1.0])


def fingertip_from_mesh(mesh: voxels.Mesh, friction: float, name: str = "mesh",
                        n: int = FINGERTIP_GRID) -> FingertipGeometry:
    """Voxelize a fingertip mesh (fingertip frame) and merge its voxels into boxes."""
    occ = voxels.voxelize_mesh(mesh, FINGERTIP_EXTENT, n)
    if not occ.any():
        raise InputError(f"fingertip {name!r} has no voxels in the {FINGERTIP_EXTENT} m fingertip grid")
    if not (np.isfinite(friction) and 0 < friction <= 5):
        raise InputError(f"fingertip {name!r} friction must be in (0, 5], got {friction}")
    return fingertip_from_voxels(occ, friction, name)


def fingertip_from_voxels(occ: np.ndarray, friction: float, name: str = "voxels") -> FingertipGeometry:
    """Merged boxes of a fingertip occupancy grid (cube of side FINGERTIP_EXTENT)."""
    occ = np.asarray(occ, dtype=bool)
    if occ.ndim != 3 or len(set(occ.shape)) != 1 or not occ.any():
        raise InputError(f"fingertip {name!r}: need a non-empty cubic occupancy grid, got {occ.shape}")
    boxes = voxels.merge_boxes(occ)
    centres, halves = voxels.boxes_to_metric(boxes, FINGERTIP_EXTENT, occ.shape[0])
    return FingertipGeometry(name, centres, halves, float(friction))


def flat_pad(friction: float = 1.0) -> FingertipGeometry:
    """Development stand-in for the registry's flat pad: 20 x 10 x 40 mm, contact face at y = 0."""
    centres = np.array([[0.0, MOUNT_Y / 2, 0.0]])
    halves = np.array([[0.010, MOUNT_Y / 2, 0.020]])
    return FingertipGeometry("flat", centres, halves, friction)


def fingertip_geometry(spec: object, n: int = FINGERTIP_GRID) -> FingertipGeometry:
    """The collision boxes of a resolved fingertip: a geometry (kept as is), a ``fingertips.Fingertip`` or a
    design with ``mesh`` and ``friction`` (voxelized at ``n`` cells per side of the fingertip grid).

    A name or ``DATASET.h5:INDEX`` is resolved before the simulator, by ``fingertips.resolve_fingertip``.
    """
    if isinstance(spec, FingertipGeometry):
        return spec
    if isinstance(spec, str):
        raise InputError(f"fingertip {spec!r} is a reference, not a design: resolve it first with "
                         "fingertips.resolve_fingertip")
    if isinstance(spec, fingertips.Fingertip):
        centres, halves = fingertips.collision_boxes(spec, n)
        if len(centres) == 0:
            raise InputError(f"fingertip {spec.family!r} has no voxels in the fingertip grid")
        return FingertipGeometry(spec.family, centres, halves, float(spec.friction))
    if hasattr(spec, "mesh") and hasattr(spec, "friction"):
        return fingertip_from_mesh(spec.mesh, float(spec.friction), str(getattr(spec, "name", "design")), n)
    raise InputError(f"cannot use {type(spec).__name__} as a fingertip: give a Fingertip or a FingertipGeometry")


def add_hand(spec: mujoco.MjSpec, tip: FingertipGeometry, *, contype: int, conaffinity: int,
             priority: int, armature: float = FINGER_ARMATURE, limit_solref: tuple = CONTACT_SOLREF,
             limit_solimp: tuple = CONTACT_SOLIMP, solref: tuple = CONTACT_SOLREF,
             solimp: tuple = CONTACT_SOLIMP) -> None:
    """Add the free-floating hand (body ``hand``), its mocap target and weld, fingers and actuators.

    ``armature``, ``limit_sol*`` (finger joint limits) and ``sol*`` (hand contacts) default to the
    simulator's settings; only the ablations (``scene.SceneOverrides``) pass others.
    """
    world = spec.worldbody
    mocap = world.add_body(name="hand_target", mocap=True)
    mocap.add_site(name="hand_target_site", size=[0.005, 0, 0], rgba=[0, 1, 0, 0.3])
    hand = world.add_body(name="hand", gravcomp=1.0)
    hand.add_freejoint(name="hand_free")
    palm_mass = HAND_MASS - 2 * FINGER_MASS
    px, py, pz = PALM_HALF
    hand.explicitinertial = True
    hand.mass = palm_mass
    hand.ipos = [0, 0, FINGER_BASE_Z - pz]
    # finger plates run from the palm to the fingertip's far end (never beyond it)
    z_tip = float((tip.centres[:, 2] + tip.halves[:, 2]).max())
    zc, zh = (FINGER_BASE_Z + z_tip) / 2, (z_tip - FINGER_BASE_Z) / 2
    hand.inertia = palm_mass / 3 * np.array([py**2 + pz**2, px**2 + pz**2, px**2 + py**2])
    common = dict(contype=contype, conaffinity=conaffinity, priority=priority, condim=3,
                  solref=solref, solimp=solimp)
    hand.add_geom(name="palm", type=mujoco.mjtGeom.mjGEOM_BOX, size=[px, py, pz],
                  pos=[0, 0, FINGER_BASE_Z - pz], rgba=[0.9, 0.9, 0.92, 1], friction=[0.5, 0.005, 0.0001],
                  **common)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        finger = hand.add_body(name=f"finger_{side}", gravcomp=1.0)
        finger.explicitinertial = True
        finger.mass = FINGER_MASS
        finger.ipos = [0, sign * (MOUNT_Y + FINGER_HALF[1]), zc]
        finger.inertia = [2e-6, 2e-6, 1e-6]
        # joint q = this finger's pad distance from the TCP: 0 closed, FINGER_STROKE open
        finger.add_joint(name=f"finger_{side}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, sign, 0],
                         range=[0, FINGER_STROKE], armature=armature, damping=FINGER_DAMPING,
                         solref_limit=limit_solref, solimp_limit=limit_solimp)
        finger.add_geom(name=f"finger_{side}_plate", type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=[FINGER_HALF[0], FINGER_HALF[1], zh],
                        pos=[0, sign * (MOUNT_Y + FINGER_HALF[1]), zc], rgba=[0.2, 0.2, 0.22, 1],
                        friction=[0.5, 0.005, 0.0001], **common)
        centres = tip.centres if sign > 0 else tip.mirrored_centres()
        for b, (c, h) in enumerate(zip(centres, tip.halves, strict=True)):
            finger.add_geom(name=f"pad_{side}_{b}", type=mujoco.mjtGeom.mjGEOM_BOX, size=h, pos=c,
                            rgba=[0.85, 0.35, 0.1, 1], friction=[tip.friction, 0.005, 0.0001],
                            **common)
        act = spec.add_actuator(name=f"grip_{side}", target=f"finger_{side}",
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gainprm[0] = -1.0  # ctrl is the closing (squeezing) force in N
        act.ctrlrange = [0, GRIP_FORCE_PEAK]
        act.ctrllimited = True
    coupling = spec.add_equality(name="finger_coupling", type=mujoco.mjtEq.mjEQ_JOINT,
                                 name1="finger_left", name2="finger_right")
    coupling.solref = CONTACT_SOLREF
    weld = spec.add_equality(name="hand_weld", type=mujoco.mjtEq.mjEQ_WELD, name1="hand_target",
                             name2="hand", objtype=mujoco.mjtObj.mjOBJ_BODY)
    weld.solref = [0.01, 1.0]
    weld.data[:11] = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1]  # anchor, relative pose = identity, torquescale
