"""Every number of the fake cell in one frozen dataclass, filled field by field from `[backend.fake]` in TOML.

Fields are plain floats, ints, bools, strings or tuples of floats so that a TOML table maps onto
them one to one (TOML arrays arrive as lists and are turned into tuples here). The fields the sim
backend shares are declared once in `hal.simulated.config_fields`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hal.simulated.config_checks import FieldChecks, lists_to_tuples
from hal.simulated.config_fields import ArmMotion, BinSurroundings, DepthSensor, GripperTiming, WristSensor


@dataclass(frozen=True)
class FakeHarnessGeometry:
    """The harnesses the fake bin is filled with and how they lie (the paper's harness: 74 cm, loose rings)."""

    harness_length_m: float = 0.74  # main line, end connector to end connector
    cable_radius_min_m: float = 0.004  # per harness radius drawn in [min, max]: 8-10 mm bundles
    cable_radius_max_m: float = 0.005
    branches_min: int = 1
    branches_max: int = 2
    branch_length_min_m: float = 0.10
    branch_length_max_m: float = 0.20
    connector_size_m: tuple[float, float, float] = (0.020, 0.015, 0.012)  # along the cable, across, high
    loop_diameter_min_m: float = 0.20  # the real harnesses lie as loose rings 0.2-0.3 m across
    loop_diameter_max_m: float = 0.30
    loop_ellipticity_max: float = 0.15  # relative radius modulation (rings are not circles)
    loop_spiral_max: float = 0.15  # radius drift per turn, so that the overlapping ends do not coincide
    cable_mass_per_m_kg: float = 0.08
    connector_mass_kg: float = 0.001
    segment_length_m: float = 0.01  # polyline resolution of every cable
    drape_smoothing_m: float = 0.02  # how gradually a cable rises over what it lies on
    support_resolution_m: float = 0.002  # cell size of the bin height field used for stacking
    join_length_m: float = 0.03  # near a junction a cable piece does not rest on its own harness
    wall_margin_m: float = 0.003  # cables keep this clear of the inner walls


@dataclass(frozen=True)
class FakeOutcomeModel:
    """How the fake arm's motions disentangle a held harness, and how likely that frees it (logit units)."""

    lift_done_helix_fraction: float = 0.1  # a helix starting without a lift completes the lift in this share
    airborne_height_m: float = 0.03  # a held harness this far above its grasp is out of the bin (not rendered)

    # --- outcome model (see hal/fake/outcome.py; fitted with hal/fake/calibrate.py) ---
    base_logit: float = 2.12  # logit of success after a direct lift, before any difficulty
    helix_logit_angles_rad: tuple[float, ...] = (0.0, math.pi, 2 * math.pi, 4 * math.pi)
    helix_logit: tuple[float, ...] = (0.0, 1.18, 2.78, 3.44)  # logit gained by the helix angle done so far
    spin_logit: tuple[float, ...] = (0.6, 1.28, 0.13, 0.37)  # gained by a two-way spin after that helix angle
    spin_base_share: float = 0.3  # share of the spin gain that needs no connector hook (occluded tangles)
    spin_hook_cap: int = 4  # hooks beyond this add nothing more to what a spin frees
    # counts (crossings, hooks) enter as log(1 + count): the first cable over the target matters most
    weight_over_near: float = 1.1  # other cables crossing over the target near the grasp
    weight_over_far: float = 0.25  # other cables crossing over the target far from the grasp
    weight_under_near: float = 0.1  # cables the target crosses over near the grasp
    weight_under_far: float = 0.0
    weight_hook: float = 0.35  # connectors caught on cables (others' on the target, the target's under others)
    weight_end: float = 1.5  # at a grasp right at a harness end; falls linearly to 0 at end_scale_m
    weight_objects: float = 0.02  # per object in the bin
    weight_threaded: float = 0.7  # per hidden threaded loop (not visible from the top)
    near_radius_m: float = 0.065
    hook_radius_m: float = 0.02  # a connector this close to a cable (beyond touching) can catch on it
    end_scale_m: float = 0.15
    thread_probability: float = 0.08  # chance that two harnesses crossing twice or more are threaded, hidden
    proneness_std: float = 0.6  # hidden per-harness difficulty spread


@dataclass(frozen=True)
class FakeConfig(
    WristSensor, FakeOutcomeModel, ArmMotion, GripperTiming, DepthSensor, BinSurroundings, FakeHarnessGeometry
):
    """The whole `[backend.fake]` table; the bases are its sections from last to first (see config_fields)."""

    # --- wrist force model (the fake's own): the pull of a harness still entangled
    drag_force_min_n: float = 1.5  # peak pull of a harness still entangled
    drag_force_max_n: float = 11.0
    grip_force_limit_n: float = 8.0  # a pull above this slips out of the fingers
    drag_ramp_distance_m: float = 0.12  # TCP travel over which the pull builds up
    weight_lift_height_m: float = 0.15  # lift above the grasp at which the whole weight hangs on the gripper

    def __post_init__(self):
        lists_to_tuples(self)
        self._check()

    def _check(self) -> None:
        check = FieldChecks(self, "fake")
        check.ordered(
            ("cable_radius_min_m", "cable_radius_max_m"),
            ("branches_min", "branches_max"),
            ("branch_length_min_m", "branch_length_max_m"),
            ("loop_diameter_min_m", "loop_diameter_max_m"),
            ("drag_force_min_n", "drag_force_max_n"),
        )
        check.positive(
            "harness_length_m",
            "cable_radius_min_m",
            "segment_length_m",
            "support_resolution_m",
            "capture_time_s",
            "gripper_close_time_s",
            "ft_sample_rate_hz",
            "grip_force_limit_n",
            "drag_ramp_distance_m",
            "weight_lift_height_m",
            "end_scale_m",
            "near_radius_m",
        )
        check.share("dropout_fraction")
        bad = check.bad
        if len(self.connector_size_m) != 3:
            bad("connector_size_m", "must be (along, across, height)")
        if len(self.helix_center_xy_m) != 2:
            bad("helix_center_xy_m", "must be (x, y)")
        if len(self.home_pose) != 4:
            bad("home_pose", "must be (x, y, z, yaw)")
        if len(self.reach_min_m) != 3 or len(self.reach_max_m) != 3:
            bad("reach_min_m", "reach_min_m and reach_max_m must be (x, y, z)")
        if len(self.helix_logit) != len(self.helix_logit_angles_rad):
            bad("helix_logit", "needs one value per helix_logit_angles_rad entry")
        if any(b < a for a, b in zip(self.helix_logit_angles_rad, self.helix_logit_angles_rad[1:])):
            bad("helix_logit_angles_rad", "must increase")
        if any(b < a for a, b in zip(self.helix_logit, self.helix_logit[1:])):
            bad("helix_logit", "must not decrease (more helix never hurts)")
        if len(self.spin_logit) != len(self.helix_logit_angles_rad) or min(self.spin_logit) < 0:
            bad("spin_logit", "needs one non-negative value per helix_logit_angles_rad entry")
        check.motion_durations()
