"""Every number of the physics-simulated cell in one frozen dataclass (`[backend.sim]` in TOML, field by field).

Fields are plain floats, ints, bools, strings or tuples of floats, like `FakeConfig`, so that a TOML table
maps onto them one to one. The sensor, gripper and arm fields that mean the same thing as the fake's are
declared once in `hal.simulated.config_fields` (the fake's motion path and depth noise run on them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hal.simulated.config_checks import FieldChecks, lists_to_tuples
from hal.simulated.config_fields import ArmMotion, BinSurroundings, DepthSensor, GripperTiming, WristSensor


@dataclass(frozen=True)
class HarnessKind:
    """One kind of harness: the paper's training harness and its two unseen kinds (Table IV)."""

    length_m: float  # main line, end connector to end connector
    branches_min: int
    branches_max: int
    loop_diameter_min_m: float  # they lie as loose rings this wide
    loop_diameter_max_m: float


HARNESS_KINDS: dict[str, HarnessKind] = {
    "training": HarnessKind(0.74, 1, 2, 0.20, 0.30),
    "short": HarnessKind(0.45, 1, 1, 0.16, 0.22),
    "long": HarnessKind(1.15, 1, 2, 0.22, 0.32),
}

TRAJECTORY_SOURCES = ("cartesian", "nextage")
DROP_PACKINGS = ("interleave", "weave")


@dataclass(frozen=True)
class SimPile:
    """The harnesses, how a bin is filled with them, and the physics they move under."""

    # --- harnesses (a tree of capsules per harness: free root at the first junction, ball joints) ---
    harness_kind: str = "training"  # one of HARNESS_KINDS
    cable_radius_min_m: float = 0.004  # per harness radius drawn in [min, max]: 8-10 mm bundles
    cable_radius_max_m: float = 0.005
    branch_length_min_m: float = 0.10
    branch_length_max_m: float = 0.20
    segment_length_m: float = 0.06  # capsule length; shorter is smoother and slower to simulate
    # EI of the bundle; joint stiffness is EI / segment length. Stiffer rings keep their loops when lifted
    # and hook more, softer ones drape and slide off
    bending_stiffness_nm2: float = 4e-3
    # plastic set: once a bin is filled, each cable's rest shape moves this share of the way (per joint) to
    # the shape it lies in, as a taped bundle keeps the bends it was packed in; 0: every harness springs back
    # to its made ring, 1: to how it lies
    rest_shape_set: float = 0.0
    joint_damping_nms: float = 2e-4  # per ball joint, N m s / rad
    joint_armature_kgm2: float = 2e-6  # per ball joint: keeps 3 g segments stable at 4 ms
    cable_mass_per_m_kg: float = 0.08
    # along the cable, across, high: about the real housings, so that connectors catch on straight lifts
    connector_size_m: tuple[float, float, float] = (0.035, 0.025, 0.018)
    clips_per_harness: int = 2  # clip tabs along the main line (the real harness has them); without, fewer tangles
    clip_size_m: tuple[float, float, float] = (0.012, 0.012, 0.008)  # along, sticking out, high
    # a head across the tab's outer end (along, out, high), as the real fir-tree clips have: a T whose
    # undercuts can hook a cable; zeros: a plain tab
    clip_head_size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # a locking latch on top of each connector's far end (along, across, high), as automotive housings have:
    # a step a cable can catch on; zeros: a plain block
    connector_latch_size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    clip_mass_kg: float = 0.0005
    connector_mass_kg: float = 0.002  # a harness then weighs 0.74-0.87 N, as the force check expects
    # sliding friction of cables and connectors on each other and on the bin during motions (and grasps);
    # with a firm grip a rough contact lets a straight lift carry hooked harnesses along
    friction: float = 1.0
    # MuJoCo's impratio: frictional over normal impedance of the elliptic cones. At 1 a loaded contact creeps;
    # larger values hold a static hook
    friction_impratio: float = 1.0
    # sliding friction of cables on the bin and the table during motions (the geoms' priority makes theirs
    # count); 0: `friction`, as for every other contact
    bin_friction: float = 0.0
    loop_ellipticity_max: float = 0.15  # rest shape: rings are not circles
    loop_spiral_max: float = 0.15  # rest shape: radius drift per turn, the overlapping ends do not coincide
    loop_pitch_max_m: float = 0.03  # rest shape: a coil rises up to this much per turn (rings are not flat)
    loop_wave_max_m: float = 0.03  # rest shape: up-and-down waves along the main line (1.5-3 per turn)

    # --- how a bin is filled: rings laid out in the bin, let fall, settled, stirred and rested ---
    # weave: rings laid flat, each crossing over or under by the two harnesses' layer values (`hal.sim.weave`),
    # a mat of nested rings; interleave: each rigid, tilted ring lowered into the pile as a whole
    # (`hal.sim.drop`), what the shipped models, their data and the recorded tables were made on
    drop_packing: str = "interleave"
    # each harness's layer value is a level drawn in [0, 1] plus a wave of this amplitude along its cable:
    # a harness goes over some cables and under others, and two cross both ways. 0: flat rings stacked
    weave_layer_wave: float = 0.5
    # interleave only: tilt of each ring from the horizontal; tilted rings thread into others
    drop_tilt_max_rad: float = 1.3
    drop_clearance_m: float = 0.004  # gap kept between harnesses in the initial packing
    drop_gap_m: float = 0.01  # interleave only: extra height above the packing each harness falls from
    settle_time_max_s: float = 3.0  # simulated seconds a fresh bin may take to come to rest
    settle_speed_m_s: float = 0.01  # ... it is at rest when no point moves faster than this
    settle_speculative: bool = True  # speculative contacts while settling: falling cables do not tunnel
    # then the bin rests under the motions' solver options until every harness sleeps, at most this long
    # (simulated s), before the cell may look at it: a pile called settled still creeps. 0: no rest
    rest_time_max_s: float = 8.0
    # ... and so does a pile a pick disturbed, before each capture of a run (also at most rest_time_max_s),
    # so that a grasp is planned on a pile that stays where the frame shows it
    rest_before_capture: bool = True
    wall_margin_m: float = 0.005  # the initial packing keeps cables this clear of the inner walls
    # the paper's operators shuffle a reloaded bin by hand: a rod stirs the settled pile this many turns
    # around the bin centre near the floor, then the pile settles again (0: no shuffle)
    shuffle_turns: float = 2.0
    shuffle_rod_radius_m: float = 0.012
    shuffle_circle_share: float = 0.3  # circle radius as a share of the bin's smaller inner side
    shuffle_tip_height_m: float = 0.025  # rod tip above the bin floor while stirring
    shuffle_speed_m_s: float = 0.3

    # --- physics ---
    timestep_s: float = 0.004
    solver_iterations: int = 100  # a cap: CG converges in about 25 on a pile being pulled
    # MuJoCo's noslip post-solver (iterations; 0: off) in the motions and the rests before captures, not while
    # a bin is filled: it removes the creep of soft frictional contacts, so a loaded hook holds
    noslip_iterations: int = 0
    solver_tolerance: float = 1e-4  # during motions (and grasps)
    settle_solver_tolerance: float = 1e-4  # while a fresh bin settles: how the pile lies and holds
    # impratio while a bin is filled (dropped, settled, shuffled): apart from friction_impratio, so that a
    # probe of how hooks hold under a pull runs on the very same piles
    settle_friction_impratio: float = 1.0
    # sliding friction while a bin is filled, apart from `friction` for the same reason; lower, as a bin is
    # filled by shaking and cables shaken slide into each other
    settle_friction: float = 0.6
    contact_timeconst_s: float = 0.008  # geom solref; at least two timesteps
    # geom solimp (dmin, dmax, width in m) during motions and grasps: how hard a contact is (MuJoCo's default)
    contact_impedance: tuple[float, float, float] = (0.9, 0.95, 0.001)
    settle_contact_impedance: tuple[float, float, float] = (0.9, 0.95, 0.001)  # ... while a bin is filled
    speculative: bool = False  # speculative contacts during motions (settling has its own switch)
    sleep: bool = True  # resting harnesses drop out of the pipeline (the main speed-up in big piles)
    sleep_tolerance_m_s: float = 5e-3  # the pile creeps at 2-3 mm/s under soft contacts; that is rest


@dataclass(frozen=True)
class SimParking:
    """Where delivered harnesses go: out of view, far from the bin."""

    park_origin_m: tuple[float, float, float] = (5.0, 0.0, 0.0)  # the first is parked here
    park_spacing_m: float = 1.5  # the next ones this far apart along cell x


@dataclass(frozen=True)
class SimGrip:
    """What the fingers hold and when it slips, and where the arm's motions come from."""

    # a rigid block (connector, clip tab) is clamped by its flat sides: held once the fingertips reach this
    # far below its top (a round cable needs the tips under its centre line instead)
    block_grip_depth_m: float = 0.005
    # a pull above this (held for grip_slip_time_s) slips out of the fingers: about what a two-finger grip of
    # some 30 N on a taped bundle holds. It equals the cell's protective stop (cell/safety.py max_force_n)
    grip_force_limit_n: float = 30.0
    grip_slip_time_s: float = 0.1  # how long such a pull must last
    # the fingers caught more than one segment of a harness: the one nearest the TCP is welded in full, the
    # others held at their position with this share of a weld's torque (1: in full)
    extra_weld_torquescale: float = 0.0
    # ... unless it shares a joint with a segment already held (its parent, its child, a sibling on the same
    # junction): the joint ties it to the fingers already, and welding it too can make the chain diverge
    weld_joined_segments: bool = False
    gripper_mass_kg: float = 0.35  # hangs below the wrist sensor; set_bias removes its weight

    # --- arm ---
    # nextage: the NEXTAGE planner's IK and toppra timing, the gripper on forward kinematics, as the robot
    # moves; cartesian: uniform speed along the waypoints over the per-kind durations (the fake arm's)
    trajectory_source: str = "nextage"


@dataclass(frozen=True)
class SimConfig(WristSensor, ArmMotion, SimGrip, GripperTiming, DepthSensor, SimParking, BinSurroundings, SimPile):
    """The whole `[backend.sim]` table; the bases are its sections from last to first (see config_fields)."""

    ft_filter_time_s: float = 0.02  # the weld force is averaged over this long (one sample of a real sensor)

    # --- referee ---
    out_of_bin_share: float = 0.5  # the held harness is out with more than this share of its length out of the bin
    # any other harness with more than this share out was dragged out with it; less is still in the bin (a
    # tail draped over the rim): the pick took one harness, as the paper counts a success
    dragged_share: float = 0.5
    inside_margin_m: float = 0.02  # "inside the bin": within the bin box grown by this much
    output_carry_m: float = 0.3  # after a place the held harness is carried this much further out, then judged
    output_carry_s: float = 3.0

    def __post_init__(self):
        lists_to_tuples(self)
        self._check()

    def _check(self) -> None:
        check = FieldChecks(self, "sim")
        bad = check.bad
        check.one_of("harness_kind", HARNESS_KINDS)
        check.one_of("drop_packing", DROP_PACKINGS)
        check.one_of("trajectory_source", TRAJECTORY_SOURCES)
        check.ordered(("cable_radius_min_m", "cable_radius_max_m"), ("branch_length_min_m", "branch_length_max_m"))
        check.positive(
            "cable_radius_min_m",
            "segment_length_m",
            "bending_stiffness_nm2",
            "cable_mass_per_m_kg",
            "connector_mass_kg",
            "timestep_s",
            "solver_iterations",
            "contact_timeconst_s",
            "capture_time_s",
            "gripper_close_time_s",
            "grip_force_limit_n",
            "ft_sample_rate_hz",
            "settle_time_max_s",
            "park_spacing_m",
            "friction_impratio",
            "block_grip_depth_m",
            "solver_tolerance",
            "settle_solver_tolerance",
            "settle_friction_impratio",
            "settle_friction",
            "shuffle_rod_radius_m",
            "shuffle_speed_m_s",
        )
        if self.contact_timeconst_s < 2 * self.timestep_s:
            bad("contact_timeconst_s", f"must be at least two timesteps ({2 * self.timestep_s} s)")
        check.share("dropout_fraction")
        for name in ("out_of_bin_share", "dragged_share"):
            if not 0.0 < getattr(self, name) < 1.0:
                bad(name, "must be in (0, 1)")
        for name in ("rest_shape_set", "extra_weld_torquescale"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                bad(name, "must be in [0, 1]")
        if not 0.0 <= self.drop_tilt_max_rad <= math.pi / 2:
            bad("drop_tilt_max_rad", "must be in [0, pi/2]")
        check.not_negative("shuffle_turns", "rest_time_max_s", "bin_friction", "noslip_iterations", "weave_layer_wave")
        if not 0.0 < self.shuffle_circle_share < 0.5:
            bad(
                "shuffle_circle_share",
                "must be in (0, 0.5): the circle's radius is this share of the bin's smaller "
                "side, so at 0.5 the rod would run along the wall",
            )
        check.not_negative("clips_per_harness")
        for name in ("clip_head_size_m", "connector_latch_size_m"):
            sizes = getattr(self, name)
            if any(v < 0 for v in sizes) or (0 < sum(v > 0 for v in sizes) < 3):
                bad(name, "must be three sizes > 0 or all 0 (none)")
        for name, n in (
            ("connector_size_m", 3),
            ("clip_size_m", 3),
            ("clip_head_size_m", 3),
            ("connector_latch_size_m", 3),
            ("helix_center_xy_m", 2),
            ("home_pose", 4),
            ("contact_impedance", 3),
            ("settle_contact_impedance", 3),
            ("reach_min_m", 3),
            ("reach_max_m", 3),
            ("park_origin_m", 3),
        ):
            if len(getattr(self, name)) != n:
                bad(name, f"must have {n} values")
        for name in ("contact_impedance", "settle_contact_impedance"):
            low, high, width = getattr(self, name)
            if not (0.0 < low < 1.0 and 0.0 < high < 1.0 and width > 0):
                bad(name, "must be (dmin, dmax, width): impedances in (0, 1) and a width > 0 in metres")
        check.motion_durations()

    @property
    def kind(self) -> HarnessKind:
        return HARNESS_KINDS[self.harness_kind]
