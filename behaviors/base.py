"""Behaviour bases: hardware errors become a recorded fault, motions are started and polled."""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviors import blackboard as keys
from core.observation import BadObservation
from hal.errors import HalError
from hal.interfaces import Arm, ForceTorqueSensor
from hal.types import Motion, MotionState


class FaultRaised(Exception):
    """Aborts the tick: a fault must stop the cell, not send a selector on to its next option."""

    def __init__(self, fault: keys.Fault):
        super().__init__(fault.describe())
        self.fault = fault


class CellBehaviour(py_trees.behaviour.Behaviour):
    """Turns a HAL error or a bad observation met in `step()` into a `fault` record and `FaultRaised`.

    A fault never becomes a plain FAILURE: a selector would take that as "try the next
    option" and, say, place what it could not put back. The runner catches `FaultRaised`,
    stops the arm and ends the task. Subclasses implement `step()` instead of `update()`;
    they never block the tick.
    """

    READS: tuple[str, ...] = ()
    WRITES: tuple[str, ...] = ()

    def __init__(self, name: str):
        super().__init__(name)
        self.bb = keys.client(self, reads=self.READS, writes=tuple(self.WRITES) + (keys.FAULT,))

    def step(self) -> Status:
        raise NotImplementedError

    def update(self) -> Status:
        try:
            return self.step()
        except (HalError, BadObservation) as error:
            self.raise_fault(type(error).__name__, str(error))

    def raise_fault(self, kind: str, message: str):
        """Record the fault on the blackboard and abort the tick."""
        self.feedback_message = f"{kind}: {message}"
        fault = keys.Fault(self.name, kind, message)
        self.bb.set(keys.FAULT, fault, overwrite=True)
        raise FaultRaised(fault)


class MoveArm(CellBehaviour):
    """Start one motion on the first tick, then poll it; stop the arm if pre-empted.

    `make_motion()` builds the motion from the blackboard when the behaviour starts,
    so it always plans from the current state. With `record_force` the wrist force is
    sampled every tick into the force trace, for the force check.
    """

    def __init__(
        self,
        name: str,
        arm: Arm,
        wrist: ForceTorqueSensor | None = None,
        record_force: bool = False,
        force_timeout_s: float = 0.2,
    ):
        self.arm = arm
        self.wrist = wrist
        self.record_force = record_force
        self.force_timeout_s = force_timeout_s
        self._started = False
        super().__init__(name)
        if record_force:
            self.bb.register_key(key=keys.FORCE_TRACE, access=py_trees.common.Access.WRITE)

    def make_motion(self) -> Motion | None:
        """The motion to run, or None when this step has nothing to do for this attempt."""
        raise NotImplementedError

    def initialise(self) -> None:
        self._started = False
        self.feedback_message = ""

    def step(self) -> Status:
        if not self._started:
            motion = self.make_motion()
            if motion is None:
                return Status.SUCCESS
            self.arm.start_motion(motion)  # checks the whole motion first; raises before moving
            self._started = True
        if self.record_force:
            wrench = self.wrist.read(self.force_timeout_s)
            self.bb.get(keys.FORCE_TRACE).append((wrench.stamp_s, wrench.force_magnitude_n))
        progress = self.arm.poll_motion()
        self.feedback_message = f"{progress.kind} {progress.fraction:.0%}"
        if progress.state is MotionState.DONE:
            return Status.SUCCESS
        if progress.state is MotionState.RUNNING:
            return Status.RUNNING
        self.raise_fault("MotionStopped", f"{progress.kind} motion ended in state {progress.state.value}")

    def terminate(self, new_status: Status) -> None:
        # Pre-empted (INVALID) or failed while our motion runs: the arm must not keep going.
        if self._started and new_status in (Status.INVALID, Status.FAILURE):
            try:
                self.arm.stop()
            except HalError as error:  # a lost link: the runner stops again and reports; the bridge's watchdog holds
                self.feedback_message = f"stop failed: {error}"
        self._started = False
