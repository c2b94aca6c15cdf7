"""Every number of the fake cell in one frozen dataclass, filled field by field from `[backend.fake]` in TOML.

Fields are plain floats, ints, bools, strings or tuples of floats so that a TOML table maps onto
them one to one (TOML arrays arrive as lists and are turned into tuples here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from hal.types import MOTION_KINDS


@dataclass(frozen=True)
class FakeConfig:
    # --- harness geometry (the paper's harness: 74 cm, two connector pairs, loose rings) ---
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

    # --- bin and surroundings as the camera sees them ---
    bin_wall_thickness_m: float = 0.01
    table_z_m: float = -0.02  # the table the bin stands on, below the bin floor

    # --- depth camera ---
    capture_time_s: float = 1.0  # a structured-light scan and transfer (PhoXi M: about 0.5-1.5 s)
    depth_noise_std_m: float = 0.001
    dropout_fraction: float = 0.015  # share of pixels lost in small NaN blobs
    dropout_blob_radius_max_px: int = 2
    edge_dropout: bool = True  # NaN at some pixels of steep depth edges, as structured light does
    edge_dropout_probability: float = 0.1
    edge_jump_m: float = 0.006

    # --- gripper ---
    gripper_close_time_s: float = 0.5  # open and close alike
    grasp_centre_tolerance_m: float = 0.003  # fingertips may be this far above a cable's centre line and hold it

    # --- arm ---
    home_pose: tuple[float, float, float, float] = (0.45, 0.0, 0.45, 0.0)  # x, y, z, yaw at start
    reach_min_m: tuple[float, float, float] = (0.0, -0.6, -0.005)  # reach box in the cell frame
    reach_max_m: tuple[float, float, float] = (1.0, 0.6, 0.8)
    # Used when a motion carries no nominal duration. Chosen so that an attempt's overhead
    # besides the action (capture, approach, place, ...) is about 13 s: the paper's Table V
    # PPH figures imply 17-22 s per attempt on its slower, uniform-speed motions.
    duration_approach_s: float = 4.0
    duration_descend_s: float = 1.0
    duration_lift_s: float = 1.2
    duration_helix_s: float = 5.0
    duration_spin_s: float = 0.5
    duration_place_s: float = 5.0
    duration_recover_s: float = 5.0
    duration_home_s: float = 2.0
    duration_waypoints_s: float = 1.5
    yaw_path_radius_m: float = 0.05  # a yaw change counts as this lever of path length when timing a path
    helix_center_xy_m: tuple[float, float] = (0.525, 0.065)  # c_H: the helix angle is the path's winding about it
    lift_done_helix_fraction: float = 0.1  # a helix starting without a lift completes the lift in this share
    airborne_height_m: float = 0.03  # a held harness this far above its grasp is out of the bin (not rendered)

    # --- outcome model (logit units; see hal/fake/outcome.py; fitted with hal/fake/calibrate.py) ---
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

    # --- wrist force model ---
    ft_sample_rate_hz: float = 100.0
    ft_noise_std_n: float = 0.05
    ft_torque_noise_std_nm: float = 0.003
    ft_raw_offset_max_n: float = 2.0  # raw sensor offset before bias, drawn per seed
    tcp_offset_m: float = 0.12  # sensor origin above the TCP: the lever of torques
    drag_force_min_n: float = 1.5  # peak pull of a harness still entangled
    drag_force_max_n: float = 11.0
    grip_force_limit_n: float = 8.0  # a pull above this slips out of the fingers
    drag_ramp_distance_m: float = 0.12  # TCP travel over which the pull builds up
    weight_lift_height_m: float = 0.15  # lift above the grasp at which the whole weight hangs on the gripper

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list):
                object.__setattr__(self, f.name, tuple(float(v) for v in value))
        self._check()

    def _check(self) -> None:
        def bad(name, why):
            raise ValueError(f"backend.fake.{name}: {why} (got {getattr(self, name)!r})")

        for lo, hi in (
            ("cable_radius_min_m", "cable_radius_max_m"),
            ("branches_min", "branches_max"),
            ("branch_length_min_m", "branch_length_max_m"),
            ("loop_diameter_min_m", "loop_diameter_max_m"),
            ("drag_force_min_n", "drag_force_max_n"),
        ):
            if getattr(self, lo) > getattr(self, hi):
                bad(lo, f"must not exceed {hi}={getattr(self, hi)!r}")
        for name in (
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
        ):
            if getattr(self, name) <= 0:
                bad(name, "must be positive")
        if not 0.0 <= self.dropout_fraction < 1.0:
            bad("dropout_fraction", "must be in [0, 1)")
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
        for kind in MOTION_KINDS:
            if self.duration_for(kind) <= 0:
                bad(f"duration_{kind}_s", "must be positive")

    def duration_for(self, kind: str) -> float:
        """Default duration of a motion kind (when the motion carries no nominal duration)."""
        return float(getattr(self, f"duration_{kind}_s", self.duration_waypoints_s))
