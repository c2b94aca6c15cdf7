"""The MuJoCo model of the cell, built in code with MjSpec: table, bin, harness trees, gripper.

Collision filtering: the bin and table own bit 0; harness k owns bit 1 + k % 30 and collides with every
bit but its own, so harnesses hit each other and the bin but not themselves (neighbouring capsules of a
bent cable would otherwise fight). The gripper is a mocap body without collision geoms; it holds what
it grasps through one inactive weld per segment, switched on at grasp time (see `hal.sim.world`).
Geom groups: 0 the cell as the camera sees it, 3 the gripper and the stirrer (left out of ray casts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from hal.geometry import BinGeometry, GripperGeometry
from hal.sim.config import SimConfig
from hal.sim.harness import CONNECTOR_BLOCKS, HarnessLayout, Segment, blocks, segment_tree

GRIPPER_GROUP = 3
ALL_BITS = 0x7FFFFFFF
_Z_TO_X = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])  # capsule axis z -> body x


@dataclass(frozen=True)
class Placement:
    """Where a harness starts: rest shape rotated by `rotation` and moved by `offset_m` (cell frame)."""

    layout: HarnessLayout
    rotation: np.ndarray  # (3, 3)
    offset_m: np.ndarray  # (3,)


@dataclass
class HarnessIndex:
    """Ids of one harness in the compiled model."""

    harness_id: int
    layout: HarnessLayout
    segments: list[Segment]
    bodies: np.ndarray  # body id per segment
    cable_geoms: np.ndarray  # capsule geom id per segment
    connector_geoms: np.ndarray
    clip_geoms: np.ndarray
    welds: np.ndarray  # weld equality id per segment (gripper -> segment)
    qpos_adr: int  # the root's free joint
    dof_adr: int
    n_dof: int
    mass_kg: float

    @property
    def radius_m(self) -> float:
        return self.layout.radius_m


@dataclass
class Scene:
    model: mujoco.MjModel
    harnesses: list[HarnessIndex]
    gripper_body: int
    gripper_mocap: int
    stirrer_mocap: int  # the rod that shuffles a fresh bin (`hal.sim.shuffle`), parked out of reach otherwise
    lid_geom: int  # a lid over the bin while it is shuffled (an operator's hand): collides only then
    geom_harness: np.ndarray  # harness list index of every geom, -1 for the cell and the gripper


def build_scene(
    config: SimConfig,
    bin_geometry: BinGeometry,
    gripper: GripperGeometry,
    placements: list[Placement],
    first_harness_id: int = 0,
) -> Scene:
    spec = mujoco.MjSpec()
    _options(spec, config)
    _cell(spec, config, bin_geometry)
    _gripper(spec, config, gripper)
    _stirrer(spec, config, bin_geometry)
    names = []
    for k, placement in enumerate(placements):
        names.append(_harness(spec, config, k, placement))
    model = spec.compile()
    harnesses = []
    for k, (placement, segments) in enumerate(zip(placements, names)):
        bodies = np.array([model.body(f"h{k}s{s.index}").id for s in segments])
        cable = np.array([model.geom(f"h{k}s{s.index}c").id for s in segments])
        parts = [
            (b.name, model.geom(f"h{k}s{s.index}{b.name}").id) for s in segments for b in blocks(s, placement.layout)
        ]
        connectors = np.array([g for name, g in parts if name in CONNECTOR_BLOCKS], int)
        clips = np.array([g for name, g in parts if name not in CONNECTOR_BLOCKS], int)
        welds = np.array([model.equality(f"h{k}s{s.index}w").id for s in segments])
        joint = model.body_jntadr[bodies[0]]
        tree_dofs = model.body_dofnum[bodies].sum()
        mass = float(model.body_mass[bodies].sum())
        harnesses.append(
            HarnessIndex(
                first_harness_id + k,
                placement.layout,
                segments,
                bodies,
                cable,
                connectors,
                clips,
                welds,
                int(model.jnt_qposadr[joint]),
                int(model.jnt_dofadr[joint]),
                int(tree_dofs),
                mass,
            )
        )
    geom_harness = np.full(model.ngeom, -1, np.int32)
    for k, h in enumerate(harnesses):
        geom_harness[h.cable_geoms] = k
        geom_harness[h.connector_geoms] = k
        geom_harness[h.clip_geoms] = k
    gripper_body = model.body("gripper").id
    stirrer_mocap = int(model.body_mocapid[model.body("stirrer").id])
    return Scene(
        model,
        harnesses,
        gripper_body,
        int(model.body_mocapid[gripper_body]),
        stirrer_mocap,
        model.geom("shuffle_lid").id,
        geom_harness,
    )


def _options(spec: mujoco.MjSpec, config: SimConfig) -> None:
    o = spec.option
    o.timestep = config.timestep_s
    o.integrator = mujoco.mjtIntegrator.mjINT_DISCRETE
    o.solver = mujoco.mjtSolver.mjSOL_CG  # Newton's factorisation does not scale to big piles
    o.iterations = config.solver_iterations
    o.noslip_iterations = config.noslip_iterations
    o.tolerance = config.solver_tolerance
    o.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    o.impratio = config.friction_impratio
    o.sleep_tolerance = config.sleep_tolerance_m_s
    flags = 0
    if config.sleep:
        flags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    if config.speculative:
        flags |= mujoco.mjtEnableBit.mjENBL_SPECULATIVE
    o.enableflags = int(flags)
    o.disableflags = int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)  # a blow-up must surface, not restart the bin


def _contact(geom, config: SimConfig, contype: int, conaffinity: int, sliding: float | None = None) -> None:
    geom.contype = contype
    geom.conaffinity = conaffinity
    geom.friction = [config.friction if sliding is None else sliding, 0.005, 0.0001]
    geom.solref = [config.contact_timeconst_s, 1.0]
    geom.solimp = [*config.contact_impedance, 0.5, 2.0]  # MuJoCo's default midpoint and power


def _bin_contact(geom, config: SimConfig) -> None:
    """A geom of the table or the bin: with `bin_friction` set, its sliding friction wins over a cable's (priority)."""
    if config.bin_friction:
        geom.priority = 1
    _contact(geom, config, 1, ALL_BITS, sliding=config.bin_friction or None)


def _cell(spec: mujoco.MjSpec, config: SimConfig, b: BinGeometry) -> None:
    """The table (a plane, also the parking area) and the bin: a floor slab and four walls."""
    world = spec.worldbody
    table = world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], pos=[0, 0, config.table_z_m])
    _bin_contact(table, config)
    th = config.bin_wall_thickness_m
    floor_thickness = b.floor_z_m - config.table_z_m
    if floor_thickness > 0:
        slab = world.add_geom(
            name="bin_floor",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[b.size_x_m / 2 + th, b.size_y_m / 2 + th, floor_thickness / 2],
            pos=[b.center_x_m, b.center_y_m, config.table_z_m + floor_thickness / 2],
        )
        _bin_contact(slab, config)
    z_lo, z_hi = config.table_z_m, b.floor_z_m + b.wall_height_m
    half_z, mid_z = (z_hi - z_lo) / 2, (z_hi + z_lo) / 2
    for sign in (-1, 1):
        x_wall = world.add_geom(
            name=f"wall_x{sign:+d}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[th / 2, b.size_y_m / 2 + th, half_z],
            pos=[b.center_x_m + sign * (b.size_x_m / 2 + th / 2), b.center_y_m, mid_z],
        )
        y_wall = world.add_geom(
            name=f"wall_y{sign:+d}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[b.size_x_m / 2, th / 2, half_z],
            pos=[b.center_x_m, b.center_y_m + sign * (b.size_y_m / 2 + th / 2), mid_z],
        )
        _bin_contact(x_wall, config)
        _bin_contact(y_wall, config)


def _gripper(spec: mujoco.MjSpec, config: SimConfig, g: GripperGeometry) -> None:
    """A mocap body at the TCP (fingertips' centre), z up, x along the closing direction; fingers for show."""
    x, y, z, yaw = config.home_pose
    body = spec.worldbody.add_body(
        name="gripper", mocap=True, pos=[x, y, z], quat=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
    )
    for sign in (-1, 1):
        finger = body.add_geom(
            name=f"finger{sign:+d}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[g.finger_thickness_m / 2, g.finger_width_m / 2, g.finger_length_m / 2],
            pos=[sign * (g.opening_m + g.finger_thickness_m) / 2, 0, g.finger_length_m / 2],
            group=GRIPPER_GROUP,
            rgba=[0.3, 0.3, 0.35, 1],
        )
        finger.contype = finger.conaffinity = 0


STIRRER_PARKED_M = (-5.0, 0.0, 1.0)  # far from the bin and the park area: touches nothing


def _stirrer(spec: mujoco.MjSpec, config: SimConfig, b: BinGeometry) -> None:
    """A vertical rod, its tip at the body origin, that collides with the harnesses (bit 0, like the bin), and
    a lid on the walls that collides with nothing until a shuffle switches it on (cables pushed against a
    wall would climb over it)."""
    r, half = config.shuffle_rod_radius_m, 0.15
    body = spec.worldbody.add_body(name="stirrer", mocap=True, pos=list(STIRRER_PARKED_M))
    rod = body.add_geom(
        name="stirrer_rod",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[r, half, 0],
        pos=[0, 0, r + half],
        group=GRIPPER_GROUP,
        rgba=[0.2, 0.6, 0.9, 1],
    )
    _contact(rod, config, 1, ALL_BITS)
    th, lid_half = config.bin_wall_thickness_m, 0.025  # thick: a cable the rod flicks up does not tunnel through
    lid = spec.worldbody.add_geom(
        name="shuffle_lid",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[b.size_x_m / 2 + th, b.size_y_m / 2 + th, lid_half],
        pos=[b.center_x_m, b.center_y_m, b.floor_z_m + b.wall_height_m + lid_half],
        group=GRIPPER_GROUP,
        rgba=[0.2, 0.6, 0.9, 0.2],
    )
    _contact(lid, config, 0, 0)


def _harness(spec: mujoco.MjSpec, config: SimConfig, k: int, placement: Placement) -> list[Segment]:
    layout = placement.layout
    segments = segment_tree(layout)
    bit = 1 << (1 + k % 30)
    contype, conaffinity = bit, (ALL_BITS & ~bit) | 1
    radius = layout.radius_m
    stiffness = config.bending_stiffness_nm2 / config.segment_length_m
    R = placement.rotation
    bodies = []
    for s in segments:
        if s.parent < 0:
            pos = R @ s.start + placement.offset_m
            quat = _quat(R @ s.frame)
            body = spec.worldbody.add_body(name=f"h{k}s{s.index}", pos=pos, quat=quat)
            body.add_freejoint(name=f"h{k}root")
        else:
            parent = segments[s.parent]
            pos = [parent.length_m, 0.0, 0.0] if s.at_parent_end else [0.0, 0.0, 0.0]
            body = bodies[s.parent].add_body(name=f"h{k}s{s.index}", pos=pos, quat=_quat(parent.frame.T @ s.frame))
            body.add_joint(
                name=f"h{k}s{s.index}j",
                type=mujoco.mjtJoint.mjJNT_BALL,
                stiffness=stiffness,
                damping=config.joint_damping_nms,
                armature=config.joint_armature_kgm2,
            )
        bodies.append(body)
        length = s.length_m
        cable = body.add_geom(
            name=f"h{k}s{s.index}c",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[radius, length / 2, 0],
            pos=[length / 2, 0, 0],
            quat=_Z_TO_X,
            mass=config.cable_mass_per_m_kg * length,
            rgba=[0.85, 0.55, 0.2, 1],
        )
        _contact(cable, config, contype, conaffinity)
        for block in blocks(s, layout):
            mass = config.connector_mass_kg if block.name == "k" else config.clip_mass_kg
            geom = body.add_geom(
                name=f"h{k}s{s.index}{block.name}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=block.half_size,
                pos=block.pos,
                mass=mass,
                rgba=[0.9, 0.9, 0.9, 1],
            )
            _contact(geom, config, contype, conaffinity)
        spec.add_equality(
            name=f"h{k}s{s.index}w",
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1="gripper",
            name2=f"h{k}s{s.index}",
            active=False,
        )
    return segments


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q
