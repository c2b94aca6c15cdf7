"""Cartesian motion primitives of a pick, generated from the one action table.

Every backend receives the same waypoints: the fake one times them, the NEXTAGE one
turns them into joint trajectories. Heights are cell-frame z (bin floor = 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from core.actions import Action, nominal_phase_durations_s
from core.poses import TcpPose
from hal.types import Motion


@dataclass(frozen=True)
class HelixParams:
    """H = (c_H, r_x, r_y, h_0, h) of the paper, with its values as defaults (section V.B)."""

    center_x_m: float = 0.525  # c_H, in the cell frame
    center_y_m: float = 0.065
    radius_x_m: float = 0.10  # r_x, r_y: the semi-axes of the helix's ellipse
    radius_y_m: float = 0.225
    start_height_m: float = 0.32  # h_0: the grasp is lifted straight up to here first
    rise_m: float = 0.14  # h: height gained over the whole helix
    full_angle_rad: float = 4 * math.pi  # the helix H spans this angle; theta_H says how far along it to go
    waypoints_per_turn: int = 24


@dataclass(frozen=True)
class PickGeometry:
    """Where the gripper goes around a pick."""

    approach_height_m: float = 0.10  # above the grasp point before descending
    travel_height_m: float = 0.30  # moves between bin and output bin happen at least this high
    place_x_m: float = 0.30
    place_y_m: float = 0.45
    place_z_m: float = 0.25
    recover_height_m: float = 0.12  # put back into the bin: released this high over the bin centre
    wall_margin_m: float = 0.015  # grasp centres stay this far inside the bin walls (fingers clear the rim)


def approach(start: TcpPose, grasp: TcpPose, geometry: PickGeometry) -> Motion:
    """Up to travel height, over to above the grasp, turned to the grasp yaw."""
    above = max(geometry.travel_height_m, start.z_m)
    hover_z = grasp.z_m + geometry.approach_height_m
    return Motion(
        "approach",
        (
            TcpPose(start.x_m, start.y_m, above, start.yaw_rad),
            TcpPose(grasp.x_m, grasp.y_m, max(hover_z, above), grasp.yaw_rad),
            TcpPose(grasp.x_m, grasp.y_m, hover_z, grasp.yaw_rad),
        ),
    )


def descend(grasp: TcpPose) -> Motion:
    return Motion("descend", (grasp,))


def lift(grasp: TcpPose, helix: HelixParams, duration_s: float | None = None) -> Motion:
    """Straight up to h_0: all of a direct lift, and the start of every helix."""
    return Motion("lift", (TcpPose(grasp.x_m, grasp.y_m, helix.start_height_m, grasp.yaw_rad),), duration_s)


def helix_path(start: TcpPose, helix: HelixParams, angle_rad: float) -> tuple[TcpPose, ...]:
    """Follow the elliptic helix around c_H for `angle_rad`, starting from the lifted grasp.

    The path starts at the lifted grasp, whose polar angle about c_H fixes the phase,
    and blends out onto the ellipse over the first quarter turn so it stays continuous.
    It rises `rise_m * angle / full_angle`: theta_H picks the stop point on one helix H.
    The gripper stays vertical with the grasp's yaw.
    """
    dx, dy = start.x_m - helix.center_x_m, start.y_m - helix.center_y_m
    phase = math.atan2(dy / helix.radius_y_m, dx / helix.radius_x_m)
    n = max(2, math.ceil(helix.waypoints_per_turn * angle_rad / (2 * math.pi)))
    blend_rad = math.pi / 2
    path = []
    for i in range(1, n + 1):
        s = angle_rad * i / n
        w = min(1.0, s / blend_rad)
        ex = helix.center_x_m + helix.radius_x_m * math.cos(phase + s)
        ey = helix.center_y_m + helix.radius_y_m * math.sin(phase + s)
        x = (1 - w) * start.x_m + w * ex
        y = (1 - w) * start.y_m + w * ey
        z = helix.start_height_m + helix.rise_m * s / helix.full_angle_rad
        path.append(TcpPose(x, y, z, start.yaw_rad))
    return tuple(path)


def helix_motion(start: TcpPose, helix: HelixParams, action: Action, duration_s: float | None = None) -> Motion:
    return Motion("helix", helix_path(start, helix, action.helix_angle_rad), duration_s)


def spin_motion(at: TcpPose, action: Action, duration_s: float | None = None) -> Motion:
    """Two-way spin about the vertical axis at the TCP: +theta_S, -theta_S, back."""
    s = action.spin_angle_rad
    return Motion("spin", tuple(TcpPose(at.x_m, at.y_m, at.z_m, at.yaw_rad + d) for d in (s, -s, 0.0)), duration_s)


def place(start: TcpPose, geometry: PickGeometry) -> Motion:
    above = max(geometry.travel_height_m, start.z_m)
    return Motion(
        "place",
        (
            TcpPose(start.x_m, start.y_m, above, start.yaw_rad),
            TcpPose(geometry.place_x_m, geometry.place_y_m, max(above, geometry.place_z_m), start.yaw_rad),
            TcpPose(geometry.place_x_m, geometry.place_y_m, geometry.place_z_m, start.yaw_rad),
        ),
    )


def recover(start: TcpPose, bin_center_xy_m: tuple[float, float], geometry: PickGeometry) -> Motion:
    """Carry the still-entangled harness back over the bin and lower it to release height."""
    x, y = bin_center_xy_m
    above = max(geometry.travel_height_m, start.z_m)
    return Motion(
        "recover",
        (
            TcpPose(start.x_m, start.y_m, above, start.yaw_rad),
            TcpPose(x, y, above, start.yaw_rad),
            TcpPose(x, y, geometry.recover_height_m, start.yaw_rad),
        ),
    )


def clear_of_bin(start: TcpPose, geometry: PickGeometry) -> Motion:
    """After a put-back, a lost harness or an empty grasp: up to travel height and over to the place pose,
    where a place leaves the arm too.

    The next capture then sees the bin without the arm over it (a real arm at release height hides much
    of the bin from the camera), and the released harness has fallen and come to rest meanwhile. Captured at
    once, it was still moving, and grasps planned on it closed on nothing far more often (README, FM-R)."""
    return Motion("home", place(start, geometry).waypoints)  # the place's path, with nothing held


MotionStep = Callable[[TcpPose], Motion]  # builds a motion from where the gripper is when it starts
ACTION_PHASES = ("lift", "helix", "spin")


def pose_of(grasp) -> TcpPose:
    """A policy's GraspCandidate as the TCP pose the arm goes to."""
    return TcpPose(grasp.x_m, grasp.y_m, grasp.z_m, grasp.yaw_rad)


def action_phases(grasp: TcpPose, action: Action, helix: HelixParams) -> list[tuple[str, MotionStep]]:
    """The action's motions in order, those it has of ACTION_PHASES, each timed to its share of Table I."""
    lift_s, helix_s, spin_s = nominal_phase_durations_s(action)
    phases = [("lift", lambda pose: lift(grasp, helix, lift_s))]
    if action.has_helix:
        phases.append(("helix", lambda pose: helix_motion(pose, helix, action, helix_s)))
    if action.has_spin:
        phases.append(("spin", lambda pose: spin_motion(pose, action, spin_s)))
    return phases


@dataclass(frozen=True)
class PickSteps:
    """The motions of one pick attempt, built as the behaviours build them, so that an arm can plan the
    whole attempt before the first one moves: approach and descend; lift, helix and spin of the action
    (those it has); then place, or recover and clear of the bin, either from where the action ends; and the
    way out of the bin from the grasp, should the fingers close on nothing."""

    grasp: TcpPose
    action: Action
    helix: HelixParams
    geometry: PickGeometry
    bin_center_xy_m: tuple[float, float]

    def to_grasp(self) -> list[MotionStep]:
        return [lambda pose: approach(pose, self.grasp, self.geometry), lambda pose: descend(self.grasp)]

    def action_steps(self) -> list[MotionStep]:
        return [make for _, make in action_phases(self.grasp, self.action, self.helix)]

    def endings(self) -> list[list[MotionStep]]:
        """The two ways an attempt ends, each a chain of steps from where the action ends: place; or put back
        (the gripper opens in between) and clear of the bin."""
        return [
            [lambda pose: place(pose, self.geometry)],
            [
                lambda pose: recover(pose, self.bin_center_xy_m, self.geometry),
                lambda pose: clear_of_bin(pose, self.geometry),
            ],
        ]

    def after_empty_grasp(self) -> list[MotionStep]:
        """From the grasp, when the fingers closed on nothing: clear of the bin."""
        return [lambda pose: clear_of_bin(pose, self.geometry)]

    def nominal_motions(self, start: TcpPose) -> list[tuple[TcpPose, Motion]]:
        """(start pose, motion) of every step, each starting where the one before ends on paper."""
        out, end = _chained(self.to_grasp() + self.action_steps(), start)
        for chain in self.endings():
            out += _chained(chain, end)[0]
        return out + _chained(self.after_empty_grasp(), self.grasp)[0]


def _chained(steps: list[MotionStep], start: TcpPose) -> tuple[list[tuple[TcpPose, Motion]], TcpPose]:
    """(start pose, motion) of each step from where the one before ends on paper, and where the last ends."""
    out, pose = [], start
    for make in steps:
        motion = make(pose)
        out.append((pose, motion))
        pose = motion.waypoints[-1]
    return out, pose
