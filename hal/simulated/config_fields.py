"""The config fields the fake and sim backends share: one declaration each, the same TOML key in both.

Each group is a frozen dataclass that `FakeConfig` and `SimConfig` inherit. A dataclass puts the fields
of its last base first, so the configs list their bases from their last TOML section back to their first.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BinSurroundings:
    """The bin's walls and the table it stands on, as the camera sees and the physics collides with them."""

    bin_wall_thickness_m: float = 0.01
    table_z_m: float = -0.02  # the table the bin stands on, below the bin floor


@dataclass(frozen=True)
class DepthSensor:
    """The structured-light depth camera: how long a capture takes and its noise and dropouts."""

    capture_time_s: float = 1.0  # a structured-light scan and transfer (PhoXi M: about 0.5-1.5 s)
    depth_noise_std_m: float = 0.001
    dropout_fraction: float = 0.015  # share of pixels lost in small NaN blobs
    dropout_blob_radius_max_px: int = 2
    edge_dropout: bool = True  # NaN at some pixels of steep depth edges, as structured light does
    edge_dropout_probability: float = 0.1
    edge_jump_m: float = 0.006


@dataclass(frozen=True)
class GripperTiming:
    """How fast the two fingers move and how precisely they must meet a cable."""

    gripper_close_time_s: float = 0.5  # open and close alike
    grasp_centre_tolerance_m: float = 0.003  # fingertips may be this far above a cable's centre line and hold it


@dataclass(frozen=True)
class ArmMotion:
    """Where the arm starts and may go, and how long a motion takes when it carries no nominal duration."""

    home_pose: tuple[float, float, float, float] = (0.45, 0.0, 0.45, 0.0)  # x, y, z, yaw at start
    reach_min_m: tuple[float, float, float] = (0.0, -0.6, -0.005)  # reach box in the cell frame
    reach_max_m: tuple[float, float, float] = (1.0, 0.6, 0.8)
    # an attempt's overhead besides the action (capture, approach, place, ...) comes to about 13 s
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

    def duration_for(self, kind: str) -> float:
        """Default duration of a motion kind (when the motion carries no nominal duration)."""
        return float(getattr(self, f"duration_{kind}_s", self.duration_waypoints_s))


@dataclass(frozen=True)
class WristSensor:
    """The wrist force/torque sensor: sampling, noise, offset and where it sits above the TCP."""

    ft_sample_rate_hz: float = 100.0
    ft_noise_std_n: float = 0.05
    ft_torque_noise_std_nm: float = 0.003
    ft_raw_offset_max_n: float = 2.0  # raw sensor offset before bias, drawn per seed
    tcp_offset_m: float = 0.12  # sensor origin above the TCP: the lever of torques
