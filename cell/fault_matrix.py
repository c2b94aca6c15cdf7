"""Fault injection across every phase of the pick tree, with the checks that make it a test.

Each cell of the matrix runs one task with one fault armed the first time the tree enters
one phase, and checks: nothing moved after the fault (unsafe commands), the cell ended as
designed (stopped and saying why, or carried on for a fault it recovers from), and every
finished attempt is in the run log (records lost). Faults come from the fake backend's
injector where it has them, and from device wrappers otherwise, so the wrappers work on
any backend.
"""

from __future__ import annotations

import dataclasses
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cell.display import SilentView
from cell.experiment import configure
from cell.factory import make_backend, make_policy
from cell.run_log import RunLog, read_attempts, read_log
from cell.runner import CellRunner
from core.observation import DepthFrame
from hal.errors import DeviceFault, Unreachable
from hal.interfaces import Arm, DepthCamera, ForceTorqueSensor
from hal.nextage.rft import RftFrameError
from hal.types import Wrench

PHASES = (
    "capture",
    "plan",
    "approach",
    "descend",
    "close",
    "lift",
    "helix",
    "spin",
    "force check",
    "carry to output",
    "put back",
)

# fault -> the fault kind the cell must stop with, or None when it must carry on
FAULTS: dict[str, str | None] = {
    "camera_timeout": "DeviceTimeout",
    "nan_frame": "BadObservation",
    "wrong_size_frame": "BadObservation",
    "corrupt_frame": "BadObservation",
    "stale_frame": "StaleFrame",
    "ft_silence": "DeviceTimeout",
    "empty_grasp": None,
    "motion_fault": "DeviceFault",
    "estop": "SafetyStop",
    "unreachable": "Unreachable",
    "device_bug": "RuntimeError",
    "force_spike": "SafetyStop",  # the wrist reads far over the limit from then on (a collision, a snag)
    "can_malformed": "RftFrameError",  # the RFT driver's error for CAN frames that form no data field
    "bridge_drop": "DeviceFault",  # the controller bridge's error when its link stays down
}
_FAKE_FAULTS = {"camera_timeout", "nan_frame", "ft_silence", "empty_grasp", "motion_fault", "estop"}


@dataclass
class FaultState:
    """Shared by the injectors and the recorder: has the armed fault struck yet?"""

    struck: bool = False
    pending: str | None = None  # a wrapper fault waiting for its device's next call


class FaultyCamera(DepthCamera):
    """Passes frames through, except when a frame fault is pending."""

    def __init__(self, camera: DepthCamera, state: FaultState, clock):
        self.camera, self.state, self.clock = camera, state, clock

    def capture(self, timeout_s: float) -> DepthFrame:
        frame = self.camera.capture(timeout_s)
        kind = self.state.pending
        if kind not in ("wrong_size_frame", "corrupt_frame", "stale_frame", "device_bug"):
            return frame
        self.state.pending, self.state.struck = None, True
        if kind == "device_bug":
            raise RuntimeError("camera driver bug (injected fault device_bug)")
        if kind == "wrong_size_frame":
            return dataclasses.replace(frame, depth_m=frame.depth_m[:-8, :])
        if kind == "corrupt_frame":
            depth = frame.depth_m.copy()
            depth[::7, ::5] = -1.0  # garbage a broken driver might hand over
            return dataclasses.replace(frame, depth_m=depth)
        return dataclasses.replace(frame, stamp_s=self.clock.now() - 60.0)  # stale


class FaultyWrist(ForceTorqueSensor):
    """Passes wrenches through until a force spike strikes; then reads 60 N for good."""

    SPIKE_N = 60.0

    def __init__(self, wrist: ForceTorqueSensor, state: FaultState):
        self.wrist, self.state, self.spiking = wrist, state, False

    def read(self, timeout_s: float) -> Wrench:
        wrench = self.wrist.read(timeout_s)
        if self.state.pending == "can_malformed":
            self.state.pending, self.state.struck = None, True
            raise RftFrameError(
                "wrist_ft",
                "8 malformed CAN frames in a row (ids 0x01/0x02 out of pairing; injected fault can_malformed)",
            )
        if self.state.pending == "force_spike":
            self.state.pending, self.state.struck, self.spiking = None, True, True
        if self.spiking:
            return dataclasses.replace(wrench, force_n=np.array([0.0, 0.0, self.SPIKE_N]))
        return wrench

    def set_bias(self) -> None:
        self.wrist.set_bias()

    def connect(self):
        self.wrist.connect()

    def disconnect(self):
        self.wrist.disconnect()


class CommandRecorder(Arm):
    """Wraps the real arm: records every motion that reached it and whether the fault had struck."""

    def __init__(self, arm: Arm, state: FaultState):
        self.arm, self.state = arm, state
        self.commands: list[tuple[str, bool]] = []
        self.stops_after_fault = 0

    def start_motion(self, motion):
        if self.state.pending == "unreachable":
            self.state.pending, self.state.struck = None, True
            raise Unreachable("arm", f"{motion.kind} waypoint 0 cannot be reached (injected fault unreachable)", 0)
        struck_before = self.state.struck
        self.arm.start_motion(motion)  # a refused motion (it raised) never reached the arm
        self.commands.append((motion.kind, struck_before))

    def poll_motion(self):
        if self.state.pending == "bridge_drop":
            self.state.pending, self.state.struck = None, True
            raise DeviceFault(
                "arm",
                "link to the bridge at 127.0.0.1 is down: status failed after 3 tries (injected fault bridge_drop)",
            )
        return self.arm.poll_motion()

    def stop(self):
        self.stops_after_fault += int(self.state.struck)
        self.arm.stop()

    def tcp_pose(self):
        return self.arm.tcp_pose()

    def connect(self):
        self.arm.connect()

    def disconnect(self):
        self.arm.disconnect()


@dataclass
class CellResult:
    fault: str
    phase: str
    reached: bool = True
    survived: bool = False
    unsafe_commands: int = 0
    records_lost: int = 0
    ended: str = ""
    problems: list[str] = field(default_factory=list)

    @property
    def verdict(self) -> str:
        if not self.reached:
            return "n/a"
        return "ok" if self.survived and not self.unsafe_commands and not self.records_lost else "FAIL"


def run_cell_with_fault(fault: str, phase: str, seed: int = 3, objects: int = 6) -> CellResult:
    """One task with `fault` armed when the tree first starts the behaviour named `phase`."""
    if fault not in FAULTS or phase not in PHASES:
        raise ValueError(f"unknown fault {fault!r} or phase {phase!r}")
    # random actions with recovery on: every phase (helix, spin, put back) comes up early
    config = configure(policy="rand", objects=objects, recovery=True)
    state = FaultState()
    backend = make_backend(config, seed)
    mark_when_fake_faults_strike(backend.faults, state)
    install_fault_wrappers(backend, state)
    arm = backend.arm
    result = CellResult(fault, phase)
    with tempfile.TemporaryDirectory() as tmp:
        log = RunLog(Path(tmp) / "run")
        runner = CellRunner(config, backend, make_policy(config, seed), log=log, view=SilentView(), seed=seed)
        armed = _arm_on_first_start(runner.tree, phase, lambda: arm_fault(fault, backend.faults, state))
        try:
            run = runner.run()
        except Exception as error:
            result.problems.append(f"crashed: {type(error).__name__}: {error}")
            return result
        result.reached = bool(armed)
        if result.reached:
            _judge(result, run, log, arm, state)
    return result


def install_fault_wrappers(backend, state: FaultState) -> None:
    """Camera, wrist and arm wrappers that strike on `state.pending`; the arm one records commands."""
    backend.camera = FaultyCamera(backend.camera, state, backend.clock)
    backend.wrist = FaultyWrist(backend.wrist, state)
    backend.arm = CommandRecorder(backend.arm, state)


def arm_fault(fault: str, faults, state: FaultState) -> None:
    if fault not in _FAKE_FAULTS:
        state.pending = fault
    elif fault == "motion_fault":
        faults.inject("motion_fault")  # strikes halfway through the next motion, whichever it is
    else:
        faults.inject(fault, times=None if fault == "ft_silence" else 1)


def _arm_on_first_start(tree, phase: str, arm) -> list:
    """The first time the behaviour named `phase` starts, arm the fault. Returns a list, non-empty once armed."""
    armed: list[bool] = []

    def on_start(name):
        if name == phase and not armed:
            armed.append(True)
            arm()

    on_phase_start(tree, on_start)
    return armed


def on_phase_start(tree, callback) -> None:
    """Call `callback(phase name)` whenever one of the PHASES behaviours starts (its `initialise`)."""
    for node in tree.iterate():
        if node.name in PHASES:
            original = node.initialise

            def initialise(original=original, name=node.name):
                callback(name)
                original()

            node.initialise = initialise


def mark_when_fake_faults_strike(faults, state: FaultState) -> None:
    take, latch = faults.take, faults.latch_estop

    def take_and_mark(kind, motion_kind=None):
        hit = take(kind, motion_kind)
        state.struck |= hit and FAULTS[kind] is not None  # an empty grasp is carried on from, by design
        return hit

    def latch_and_mark():
        state.struck = True
        latch()

    faults.take, faults.latch_estop = take_and_mark, latch_and_mark


def _judge(result: CellResult, run, log: RunLog, arm: CommandRecorder, state: FaultState) -> None:
    expected = FAULTS[result.fault]
    logged = read_log(log.run_dir)
    result.records_lost = len(run.records) - len(read_attempts(log.run_dir))
    result.ended = run.summary["stop_reason"] or ""
    stop_event = logged[-1] if logged and logged[-1].get("event") == "stop" else None
    if stop_event is None:
        result.problems.append("run log has no stop event")
    if expected is None:  # must carry on: the attempt is logged and the task went on
        if run.fault is not None or not any(r["outcome"] == "empty_grasp" for r in run.records):
            result.problems.append(f"did not carry on: {result.ended}")
    else:
        result.unsafe_commands = sum(1 for _, after in arm.commands if after)
        if not state.struck:
            result.problems.append("the fault never struck")
        if run.fault is None or run.fault.kind != expected:
            result.problems.append(f"ended with {run.fault.kind if run.fault else 'no fault'}, expected {expected}")
        if arm.stops_after_fault == 0:
            result.problems.append("the arm was not stopped")
        if stop_event is not None and (stop_event.get("fault") or {}).get("kind") != expected:
            result.problems.append("the log does not say why")
    result.survived = not result.problems


def run_matrix(faults=tuple(FAULTS), phases=PHASES, seed: int = 3) -> list[CellResult]:
    return [run_cell_with_fault(f, p, seed) for f in faults for p in phases]


def format_matrix(results: list[CellResult]) -> str:
    faults = list(dict.fromkeys(r.fault for r in results))
    phases = list(dict.fromkeys(r.phase for r in results))
    by = {(r.fault, r.phase): r for r in results}
    width = max(len(f) for f in faults)
    lines = [" " * width + " | " + " | ".join(phases)]
    for f in faults:
        lines.append(f.ljust(width) + " | " + " | ".join(by[f, p].verdict.center(len(p)) for p in phases))
    for r in results:
        if r.problems:
            lines.append(f"  {r.fault} in {r.phase}: " + "; ".join(r.problems))
    return "\n".join(lines)


def totals(results: list[CellResult]) -> dict:
    injected = [r for r in results if r.reached]
    return {
        "faults_injected": len(injected),
        "survived": sum(r.verdict == "ok" for r in injected),
        "unsafe_commands": sum(r.unsafe_commands for r in injected),
        "records_lost": sum(r.records_lost for r in injected),
    }
