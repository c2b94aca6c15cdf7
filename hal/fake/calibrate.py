"""Per-action success table of the fake cell over many random bins:  python -m hal.fake.calibrate

Each bin is grasped on the highest point of a random uncovered harness, then every action of Table I
runs on a copy of that same bin (same grasp, same latent), through the fake devices: descend, close,
lift, helix, spin, place. A success is a place that delivered exactly one harness. The analytic column
averages p(success) of the outcome model over the same grasps (no sampling noise).

The motions are the cell's own (hal.primitives, the paper's helix H).
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np

from core.actions import ACTIONS, DIRECT_LIFT, Action, nominal_phase_durations_s
from core.observation import CameraModel
from core.poses import TcpPose
from hal import primitives
from hal.fake import FakeBackend, FakeConfig, build_fake_backend
from hal.fake.attempt import AttemptRecord
from hal.fake.outcome import Effort
from hal.geometry import BinGeometry, GripperGeometry
from hal.types import Motion, MotionState

PLACE_POSE = TcpPose(0.30, 0.45, 0.30, 0.0)
HELIX = primitives.HelixParams()  # the paper's


def default_camera() -> CameraModel:
    return CameraModel.looking_down(400, 440, 1000 / 1.1, position_cell_m=(0.45, 0.0, 1.0))


def lift_motion(grasp: TcpPose) -> Motion:
    return primitives.lift(grasp, HELIX, nominal_phase_durations_s(DIRECT_LIFT)[0])


def run_motion(backend: FakeBackend, motion: Motion, step_s: float = 0.05) -> None:
    backend.arm.start_motion(motion)
    while backend.arm.poll_motion().state is MotionState.RUNNING:
        backend.clock.sleep(step_s)


def grasp(backend: FakeBackend, pose: TcpPose) -> None:
    above = TcpPose(pose.x_m, pose.y_m, pose.z_m + 0.1, pose.yaw_rad)
    run_motion(backend, Motion("approach", (above,)))
    run_motion(backend, Motion("descend", (pose,)))
    backend.gripper.close()
    while backend.gripper.is_moving():
        backend.clock.sleep(0.05)


def disentangle(backend: FakeBackend, pose: TcpPose, action: Action) -> None:
    """The motions of one action of Table I after the grasp (the cell's own: lift, then helix, then spin)."""
    for _, make_motion in primitives.action_phases(pose, action, HELIX):
        run_motion(backend, make_motion(backend.arm.tcp_pose()))


def run_attempt(backend: FakeBackend, pose: TcpPose, action: Action) -> AttemptRecord:
    grasp(backend, pose)
    disentangle(backend, pose, action)
    run_motion(backend, Motion("place", (PLACE_POSE,)))
    backend.gripper.open()
    return backend.referee.last_attempt()


def action_effort(action: Action) -> Effort:
    return Effort(1.0, action.helix_angle_rad, 1.0 if action.has_spin else 0.0)


def measure_table(
    config: FakeConfig,
    counts: tuple[int, ...],
    n_bins: int,
    seed: int = 0,
    simulate: bool = True,
    actions: tuple[Action, ...] = ACTIONS,
) -> dict:
    """{n_objects: {"sim": [successes per action], "p": [summed p per action], "n": attempts}}."""
    camera, bin_geometry, gripper = default_camera(), BinGeometry(), GripperGeometry()
    table = {}
    for n_objects in counts:
        sim = np.zeros(len(actions))
        p = np.zeros(len(actions))
        attempts = 0
        for b in range(n_bins):
            bin_seed = seed * 100_003 + n_objects * 1009 + b
            base = build_fake_backend(config, camera, bin_geometry, gripper, n_objects, bin_seed)
            pose = base.world.top_grasp_pose(np.random.default_rng(bin_seed))
            if pose is None:
                continue
            attempts += 1
            if simulate:
                for k, action in enumerate(actions):
                    record = run_attempt(copy.deepcopy(base), pose, action)
                    sim[k] += record.outcome == "single" and record.placed_count == 1
            grasp(base, pose)
            record = base.referee.last_attempt()
            if record.features is not None:
                p += [base.world.model.p_success(record.features, record.difficulty, action_effort(a)) for a in actions]
        table[n_objects] = {"sim": sim, "p": p, "n": attempts}
    return table


def format_table(table: dict, actions: tuple[Action, ...] = ACTIONS, simulated: bool = True) -> str:
    names = " ".join(f"{a.name:>6}" for a in actions)
    lines = [f"{'objects':>8} {'kind':>6} {names}   attempts"]
    total_sim, total_p, total_n = np.zeros(len(actions)), np.zeros(len(actions)), 0

    def row(label, kind, values, n, count=""):
        return f"{label:>8} {kind:>6} " + " ".join(f"{v / max(n, 1):6.2f}" for v in values) + f"   {count}"

    for n_objects, entry in table.items():
        n = entry["n"]
        if simulated:
            lines.append(row(n_objects, "sim", entry["sim"], n, n))
        lines.append(row("" if simulated else n_objects, "p", entry["p"], n, "" if simulated else n))
        total_sim, total_p, total_n = total_sim + entry["sim"], total_p + entry["p"], total_n + entry["n"]
    if simulated:
        lines.append(row("all", "sim", total_sim, total_n, total_n))
    lines.append(row("" if simulated else "all", "p", total_p, total_n, "" if simulated else total_n))
    lines.append(f"{'paper':>8} {'':>6} " + " ".join(f"{a.paper_successes_of_80 / 80:6.2f}" for a in actions))
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bins", type=int, default=100, help="bins per object count")
    parser.add_argument("--objects", type=int, nargs="+", default=[6, 10, 12, 18])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--analytic-only", action="store_true", help="skip the device simulation")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    table = measure_table(FakeConfig(), tuple(args.objects), args.bins, args.seed, not args.analytic_only)
    print(format_table(table, simulated=not args.analytic_only))
    print(f"({time.perf_counter() - started:.1f} s)")


if __name__ == "__main__":
    main()
