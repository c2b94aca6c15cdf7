"""How much of the bin the NEXTAGE arm can pick from, attempt by attempt, as the cell plans it.

    .venv/bin/python benchmarks/nextage_reach.py [--grid 3] [--yaw-step-deg 15] [--actions dl tfs]
        [--heights 0.01 0.06]

The cell plans a whole attempt before it moves (`NextagePlanner.pick_problem`: approach, descend, the action,
then both endings) from the joints the arm holds, and the policy passes over (grasp, action) pairs that do not
plan. This plans such attempts in the chest-assisted placement over a grid of grasp centres 3 cm inside the
walls, at every yaw in [-90, 90) deg by the step given, from the two joint states an attempt starts from: home
(a task's first attempt) and where a place ends (every later one). It prints the share that plans per action
and start, and which motion stopped the rest. `tests/test_nextage_trajectory.py` solves each grasp afresh
instead, at 4 yaws: a pass there does not mean an attempt plans from where the arm is.
"""

from __future__ import annotations

import argparse
import itertools
import math
import re
import time
from collections import Counter

import numpy as np

from core.actions import ACTION_NAMES, action_by_name
from core.poses import TcpPose
from hal import primitives
from hal.errors import DeviceFault, Unreachable
from hal.geometry import BinGeometry
from hal.nextage.model import chest_assisted_config
from hal.nextage.planner import NextagePlanner
from hal.types import MOTION_KINDS

# the cell's default bin, as cell.sim_protocol.BIN (not imported from there: that loads MuJoCo, which this needs not)
BIN = BinGeometry(center_x_m=0.525, center_y_m=0.065)
WALL_MARGIN_M = 0.03


def grasp_grid(n: int, heights_m, yaw_step_deg: float) -> list[TcpPose]:
    x_min, x_max, y_min, y_max = BIN.interior_xy(WALL_MARGIN_M)
    yaws = np.arange(-90.0, 90.0, yaw_step_deg)
    return [
        TcpPose(float(x), float(y), float(z), math.radians(float(yaw)))
        for x, y, z, yaw in itertools.product(
            np.linspace(x_min, x_max, n), np.linspace(y_min, y_max, n), heights_m, yaws
        )
    ]


def pick_at(grasp: TcpPose, action: str) -> primitives.PickSteps:
    return primitives.PickSteps(
        grasp,
        action_by_name(action),
        primitives.HelixParams(),
        primitives.PickGeometry(),
        (BIN.center_x_m, BIN.center_y_m),
    )


def start_joints(planner: NextagePlanner) -> dict[str, np.ndarray]:
    """Home, and the joints a place leaves the arm in (planned from an attempt at the bin centre)."""
    planned = planner.plan_pick(pick_at(TcpPose(BIN.center_x_m, BIN.center_y_m, 0.03, 0.0), "dl"), planner.q_home)
    after_place = next(t.end for m, t in planned if m.kind == "place")
    return {"home": np.asarray(planner.q_home, float), "after a place": np.asarray(after_place, float)}


def failing_motion(problem: Exception) -> str:
    """The motion kind a planner error names first ('approach waypoint 2 ...' -> 'approach'); 'timing' for a
    path whose time parametrisation broke a joint limit (toppra's errors name no motion)."""
    found = re.search(rf"\b({'|'.join(MOTION_KINDS)})\b", str(problem))
    if found:
        return found.group(1)
    return "timing" if isinstance(problem, DeviceFault) else type(problem).__name__


def survey(planner: NextagePlanner, grasps, actions, starts) -> dict:
    """(start, action) -> Counter of 'planned' or the failing motion kind."""
    out = {}
    for (start_name, q), name in itertools.product(starts.items(), actions):
        counts = Counter()
        for grasp in grasps:
            try:
                planner.plan_pick(pick_at(grasp, name), q)
                counts["planned"] += 1
            except (Unreachable, DeviceFault) as problem:
                counts[failing_motion(problem)] += 1
        out[(start_name, name)] = counts
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=3, help="grasp centres per side of the bin")
    parser.add_argument("--yaw-step-deg", type=float, default=15.0)
    parser.add_argument("--heights", type=float, nargs="+", default=[0.01, 0.06], help="grasp heights, m")
    parser.add_argument("--actions", nargs="+", default=["dl", "tfs"], choices=ACTION_NAMES)
    args = parser.parse_args(argv)
    if args.grid < 1 or args.yaw_step_deg <= 0:
        parser.error("--grid must be at least 1 and --yaw-step-deg positive")
    planner = NextagePlanner(chest_assisted_config())
    grasps = grasp_grid(args.grid, args.heights, args.yaw_step_deg)
    wall = time.perf_counter()
    results = survey(planner, grasps, args.actions, start_joints(planner))
    print(
        f"{len(grasps)} grasps ({args.grid} x {args.grid} centres, heights {args.heights} m, yaw step "
        f"{args.yaw_step_deg:g} deg), chest-assisted placement; {time.perf_counter() - wall:.0f} s wall"
    )
    print(f"{'start':>14} {'action':>6} {'planned':>8}  stopped by")
    for (start, name), counts in results.items():
        stopped = ", ".join(f"{kind} {n}" for kind, n in counts.most_common() if kind != "planned") or "-"
        print(f"{start:>14} {name:>6} {counts['planned'] / len(grasps):8.0%}  {stopped}")


if __name__ == "__main__":
    main()
