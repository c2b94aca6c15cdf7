"""What the physics knows about the harness just grasped, and the camera does not: sim-only features.

Measured once the fingers have closed, before any action. They are not inputs of the policy (a real cell
has none of them); `cell datagen` records them with every sample so that what decides an outcome in the sim
can be studied, and used as extra training targets. Besides contacts and cover, it measures how far the
held harness winds around each other one (`hal.sim.entanglement`), as outcomes depend on how harnesses interlock.
"""

from __future__ import annotations

import mujoco
import numpy as np

from hal.sim.entanglement import harness_lines, harness_linking
from hal.sim.world import SimWorld

_POINTS_PER_SEGMENT = (0.25, 0.5, 0.75)  # where along each segment the covered test looks up
_UP = np.array([0.0, 0.0, 1.0])


def held_harness_features(world: SimWorld) -> dict | None:
    """Features of the one harness the gripper holds, None unless it holds exactly one.

    - contacts: contact points between it and other harnesses now;
    - touching_harnesses: how many other harnesses it touches;
    - covered_share: share of points along its axis with another harness straight above them (what lies
      on it, whether or not it shows in the depth image);
    - linking_sum, linking_max: the sum and the largest of |Gauss linking| between its segment axes and each
      other harness's in the bin (a cable lying across it adds about 0.5, a ring threaded on it about 1).
    """
    held = world.held_indices()
    if len(held) != 1:
        return None
    index = held[0]
    d = forward_copy(world)
    partners = world.contact_partners(index, d)
    linking = np.array(list(linking_with_others(world, d, index).values()))
    return {
        "contacts": len(partners),
        "touching_harnesses": len(set(partners.tolist())),
        "covered_share": round(_covered_share(world, d, index), 4),
        "linking_sum": round(float(np.sum(linking)), 4),
        "linking_max": round(float(np.max(linking, initial=0.0)), 4),
    }


def forward_copy(world: SimWorld) -> mujoco.MjData:
    """A copy of the world's state with every contact found, sleeping pairs' too; the world's own state (and which
    trees sleep) does not change."""
    m = world.model
    d = mujoco.MjData(m)
    mujoco.mj_copyData(d, m, world.data)
    flags = m.opt.enableflags
    m.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    try:
        mujoco.mj_forward(m, d)
    finally:
        m.opt.enableflags = flags
    return d


def linking_with_others(
    world: SimWorld, d: mujoco.MjData, index: int, main_lines_only: bool = False
) -> dict[int, float]:
    """|Gauss linking| (`harness_linking`) of harness `index` with each other harness in the bin, in `d`; with
    `main_lines_only`, of the two main lines alone."""

    def shape(k):
        h = world.harness(k)
        lines = harness_lines(h.layout.lines[0], list(h.layout.lines[1:]), [(s.start, s.end) for s in h.segments])
        return world.segment_ends(k, d), lines[:1] if main_lines_only else lines

    held = shape(index)
    return {other: harness_linking(*held, *shape(other)) for other in world.in_bin_indices() if other != index}


def _covered_share(world: SimWorld, d: mujoco.MjData, index: int) -> float:
    m, owner = world.model, world.scene.geom_harness
    starts, ends = world.segment_ends(index, d)
    lift = world.harness(index).radius_m + 0.001  # start the ray just above the cable's own top
    hit = np.array([-1], np.int32)
    covered = total = 0
    for start, end in zip(starts, ends):
        for t in _POINTS_PER_SEGMENT:
            point = start + t * (end - start) + lift * _UP
            total += 1
            if mujoco.mj_ray(m, d, point, _UP, None, 1, -1, hit) >= 0 and owner[hit[0]] not in (-1, index):
                covered += 1
    return covered / total if total else 0.0
