"""What a place delivered, judged from the physics: who is out of the bin once the harness is carried off.

Out of the bin: more than `out_of_bin_share` of the held harness's length lies outside the bin volume (the
box up to the rim, grown by `inside_margin_m`), or more than `dragged_share` of any other's: every other
harness must still be mostly inside for a single pick. Everything out is parked in the output area.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from core.poses import TcpPose
from hal.errors import DeviceFault

if TYPE_CHECKING:
    from hal.sim.world import SimWorld


def share_outside_bin(world: SimWorld, index: int, above_rim_counts: bool = True) -> float:
    """Share of a harness's cable length lying outside the bin volume; with `above_rim_counts=False`, only
    what lies beyond the walls (at any height) counts."""
    b, margin = world.bin_geometry, world.config.inside_margin_m
    starts, ends = world.segment_ends(index)
    mid = (starts + ends) / 2
    lengths = np.linalg.norm(ends - starts, axis=1)
    inside = (np.abs(mid[:, 0] - b.center_x_m) <= b.size_x_m / 2 + margin) & (
        np.abs(mid[:, 1] - b.center_y_m) <= b.size_y_m / 2 + margin
    )
    if above_rim_counts:
        inside &= mid[:, 2] <= b.floor_z_m + b.wall_height_m + margin
    return float(lengths[~inside].sum() / lengths.sum())


def outside_bin(world: SimWorld) -> list[int]:
    """Indices of harnesses out of the bin: a held one mostly out, any other one partly out (dragged)."""
    held = set(world.held_indices())
    c = world.config
    return [
        i
        for i in world.in_bin_indices()
        if share_outside_bin(world, i) > (c.out_of_bin_share if i in held else c.dragged_share)
    ]


def deliver(world: SimWorld) -> None:
    """The place motion is over: carry on into the output bin, then whatever is out of the bin went there
    (the held harness, and any it drags along) and is parked.

    The cell's place pose is only just outside the bin, where a harness still hooked on another can hang
    back over the rim; the carry (`output_carry_m` further out at place speed, outside the cell's clock, as
    far as the robot's real output bin) settles which it is.
    """
    if world.held_welds:
        _carry_out(world)
    delivered = outside_bin(world)
    held = set(world.held_indices())
    if held & set(delivered):
        world.release()
    for index in delivered:
        world.park(index)  # out of the bin either way
    ids = tuple(world.harness(i).harness_id for i in delivered)
    # a harness that slipped out of the fingers and lies outside was dropped, not placed; several out of
    # the bin are a failed pick however they got there
    world.last_placed_count = len(ids) if held or len(ids) > 1 else 0
    record = world.attempt
    if record is not None and record.disposition in ("pending", "slipped"):
        record.placed_ids = ids
        if record.disposition == "pending":
            record.disposition = "placed"


# the carry retries a blow-up at these shares of the timestep: dragging a tangle over the rim at place speed can
# diverge at the normal timestep where a finer one holds
CARRY_RETRY_TIMESTEP_SHARES = (0.5, 0.25)


def _carry_out(world: SimWorld) -> None:
    """The carry, from a snapshot: a diverged one is replayed at a finer timestep. Runs that never diverge are
    stepped exactly as before; it is off the cell's clock, and what it judges is physics, not the step size."""
    before = world.snapshot()
    for share in (1.0, *CARRY_RETRY_TIMESTEP_SHARES):
        try:
            _carry(world, world.config.timestep_s * share)
            return
        except DeviceFault as fault:
            world.restore(before)
            last = fault
    raise DeviceFault(
        "sim",
        f"{last.message} in the carry to the output bin, at every timestep down to "
        f"{world.config.timestep_s * CARRY_RETRY_TIMESTEP_SHARES[-1] * 1e3:g} ms",
    )


def _carry(world: SimWorld, timestep_s: float) -> None:
    c, m, d = world.config, world.model, world.data
    start = world.tcp
    b = world.bin_geometry
    away = np.array([start.x_m - b.center_x_m, start.y_m - b.center_y_m])
    away = away / max(np.linalg.norm(away), 1e-9)
    t0, steps = d.time, max(1, int(round(c.output_carry_s / timestep_s)))
    m.opt.timestep = timestep_s
    try:
        for i in range(1, steps + 1):
            s = c.output_carry_m * 0.5 * (1 - math.cos(math.pi * i / steps))  # smooth start and stop
            world.set_gripper_pose(TcpPose(start.x_m + s * away[0], start.y_m + s * away[1], start.z_m, start.yaw_rad))
            mujoco.mj_step(m, d)
            world.check_finite()  # at once: stepping on from a blown-up state only wastes the retry's time
            world.update_load()
    finally:
        m.opt.timestep = c.timestep_s
        d.time = t0
        world.set_gripper_pose(start)
