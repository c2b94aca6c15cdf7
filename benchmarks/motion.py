"""NEXTAGE motion planning speed and the resulting trajectory durations, per action (Table I).

For each of the seven actions, from one representative grasp over the default bin: IK time per dense
waypoint (median over the action's waypoints and the repetitions, warm-started along the path),
planning time (IK + toppra for the action's lift, helix and spin, median over repetitions), and the
duration of the timed trajectories under the default joint limits, next to the paper's execution
times (the paper moved at a uniform, slower speed). Prints a table; the last line is
`plan_tfs_ms=<median planning time of tfs>`.

    .venv/bin/python benchmarks/motion.py [--repeats N] [--chest-assisted]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from core.actions import ACTIONS
from core.poses import TcpPose
from hal import primitives
from hal.nextage.model import NextageConfig, chest_assisted_config
from hal.nextage.planner import NextagePlanner

# at the bin centre (4.5 cm to the robot's right of it), fingers 29 deg off the cell x axis: all seven plan
REPRESENTATIVE_GRASP = TcpPose(0.525, 0.02, 0.03, 0.5)


def time_action(planner: NextagePlanner, action, grasp: TcpPose, q_grasp, helix, repeats: int):
    """(IK ms per dense waypoint, planning ms, trajectory duration s, dense waypoints) of one action."""
    ik_per_waypoint_ms, plan_ms = [], []
    duration_s = n_waypoints = 0
    for _ in range(repeats + 1):  # the first run warms caches up and is not counted
        ik_s = toppra_s = 0.0
        waypoints = 0
        duration_s = 0.0
        q = q_grasp
        for make in primitives.PickSteps(grasp, action, helix, primitives.PickGeometry(), (0, 0)).action_steps():
            motion = make(planner.tcp_pose(q))
            start = time.perf_counter()
            path = planner.solve_motion(motion, q)
            middle = time.perf_counter()
            trajectory = planner.time(path)
            end = time.perf_counter()
            ik_s += middle - start
            toppra_s += end - middle
            waypoints += len(path.poses)
            duration_s += trajectory.duration_s
            q = trajectory.end
        ik_per_waypoint_ms.append(1e3 * ik_s / waypoints)
        plan_ms.append(1e3 * (ik_s + toppra_s))
        n_waypoints = waypoints
    return (statistics.median(ik_per_waypoint_ms[1:]), statistics.median(plan_ms[1:]), duration_s, n_waypoints)


def time_pick_check(planner: NextagePlanner, grasp: TcpPose, helix, repeats: int) -> tuple[float, float, int]:
    """The reach check a policy runs before committing to a pair: every motion of the attempt (approach
    from the output bin, descend, lift, helix, spin, place, recover). Returns (median ms of a tfs pair on a
    new grasp, median ms of all seven actions of one grasp, motions of the tfs attempt); the way to the
    grasp is planned once per grasp (the planner's cache), so the seven cost less than seven new grasps."""
    geometry = primitives.PickGeometry()
    at_output_bin = planner.solve_pose(TcpPose(geometry.place_x_m, geometry.place_y_m, geometry.place_z_m, 0.0))
    picks = [primitives.PickSteps(grasp, action, helix, geometry, (grasp.x_m, grasp.y_m)) for action in ACTIONS]
    tfs_ms, seven_ms, motions = [], [], 0
    for _ in range(repeats + 1):
        planner.clear_plan_cache()
        start = time.perf_counter()
        motions = len(planner.plan_pick(picks[-1], at_output_bin))
        tfs_ms.append(1e3 * (time.perf_counter() - start))
        planner.clear_plan_cache()
        start = time.perf_counter()
        for pick in picks:
            planner.plan_pick(pick, at_output_bin)
        seven_ms.append(1e3 * (time.perf_counter() - start))
    return statistics.median(tfs_ms[1:]), statistics.median(seven_ms[1:]), motions


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="timed runs per action (default 15)")
    parser.add_argument(
        "--chest-assisted",
        action="store_true",
        help="plan with chest_assisted_config() (chest joint on, its placement) instead of the default",
    )
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")

    config = chest_assisted_config() if args.chest_assisted else NextageConfig()
    planner = NextagePlanner(config)
    helix = primitives.HelixParams()
    grasp = REPRESENTATIVE_GRASP
    q_grasp = planner.solve_pose(grasp)
    name = "chest_assisted_config()" if args.chest_assisted else "default NextageConfig"
    print(
        f"NEXTAGE left arm, {name} (base {config.base_x_m, config.base_y_m, config.base_z_m} m, "
        f"yaw {config.base_yaw_rad} rad, chest {'on' if config.use_chest_joint else 'off'}); grasp "
        f"{grasp.as_list()}; {args.repeats} runs per action"
    )
    print(f"{'action':6s} {'waypoints':>9s} {'IK ms/wp':>9s} {'plan ms':>8s} {'traj s':>7s} {'paper s':>8s}")
    plan_ms_by_action = {}
    for action in ACTIONS:
        ik_ms, plan_ms, duration_s, n = time_action(planner, action, grasp, q_grasp, helix, args.repeats)
        plan_ms_by_action[action.name] = plan_ms
        print(f"{action.name:6s} {n:9d} {ik_ms:9.3f} {plan_ms:8.1f} {duration_s:7.2f} {action.paper_duration_s:8.1f}")
    check_ms, seven_ms, motions = time_pick_check(planner, grasp, helix, args.repeats)
    print(
        f"whole-attempt reach check from the output bin (IK + toppra): tfs on a new grasp ({motions} motions) "
        f"pick_check_tfs_ms={check_ms:.1f}; all seven actions of one grasp pick_check_seven_ms={seven_ms:.1f}"
    )
    print(f"plan_tfs_ms={plan_ms_by_action['tfs']:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
