"""The run loop: tick the pick tree attempt after attempt, stop on any fault, log everything."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from py_trees.common import Status

from behaviors import blackboard as keys
from behaviors.base import FaultRaised
from behaviors.force_check import FREE
from cell.config import CellConfig, to_toml
from cell.display import LineView, LiveView
from cell.labels import Label, Labeller, label_counts, unconfirmed
from cell.metrics import TaskMetrics
from cell.plan_image import save_plan_image
from cell.run_log import RunLog
from cell.safety import SafetySupervisor, workspace_fence
from cell.tree import build_pick_tree
from core.actions import action_by_name
from core.observation import DepthFrame
from hal.errors import HalError
from hal.interfaces import Backend, WallClock
from policy.plan import Plan, Policy

# Called after every finished attempt with its log record, the frame it planned on and the
# plan (data collection records samples this way). Not called for an attempt a fault ended.
AttemptListener = Callable[[dict, DepthFrame | None, Plan | None], None]


@dataclass
class RunResult:
    summary: dict
    fault: keys.Fault | None
    run_dir: Path | None = None
    records: list[dict] = field(default_factory=list)
    arm_stop_error: str | None = None  # why the final stop of the arm failed (a lost link), if it did

    @property
    def stopped_by_fault(self) -> bool:
        return self.fault is not None


class CellRunner:
    def __init__(
        self,
        config: CellConfig,
        backend: Backend,
        policy: Policy,
        log: RunLog | None = None,
        view: LineView | None = None,
        summary_json: str | Path | None = None,
        seed: int = 0,
        attempt_listeners: list[AttemptListener] = (),
        previous_records: list[dict] = (),
        labeller: Labeller | None = None,
    ):
        self.config = config
        self.backend = backend
        self.policy = policy
        self.log = log
        self.view = view or LineView()
        self.summary_json = summary_json
        self.seed = seed
        self.attempt_listeners = list(attempt_listeners)
        # asked only where the backend has no referee (a real cell); the view shows the question and reads the key
        self.labeller = labeller or Labeller(config.run.labels, ask=self.view.ask, say=self.view.message)
        self._answering_s = 0.0  # cell time spent waiting for the operator's labels: not picking time, not in PPH
        self.safety = SafetySupervisor(
            backend.arm,
            backend.wrist,
            workspace_fence(config.bin, config.pick, config.safety),
            config.safety,
            watchdog_thread=isinstance(backend.clock, WallClock),
            clock=backend.clock,
        )
        self.tree = build_pick_tree(config, backend, policy, arm=self.safety)
        self.bb = keys.client(self.tree, writes=keys.ATTEMPT_KEYS)
        # a resumed task carries on counting from the attempts its log already holds
        self.records: list[dict] = list(previous_records)
        self.metrics = TaskMetrics()
        for record in self.records:
            plan = record.get("plan")
            self.metrics.add(record["outcome"], action_by_name(plan["action"]).complexity if plan else None)
        self._cell_time_before_s = self.records[-1]["cell_time_s"] if self.records else 0.0
        self._stop_signal: str | None = None
        self._arm_stop_error: str | None = None

    # ---- the loop ----------------------------------------------------------------------

    def run(self) -> RunResult:
        clock = self.backend.clock
        wall_start = time.monotonic()
        fault, stop_reason = None, None
        restore = self._install_signal_handlers()
        try:
            self.backend.connect()
            self.safety.connect_watchdog()
            self.backend.wrist.set_bias()  # gripper empty and still: this load is zero
            cell_start = clock.now()
            empty_in_a_row = 0
            if self.log:
                self.log.write_config(to_toml(self.config))
            while stop_reason is None:
                if len(self.records) >= self.config.task.attempt_limit():
                    stop_reason = f"attempt limit reached ({self.config.task.attempt_limit()})"
                    break
                keys.reset_attempt(self.bb)
                for node in self.tree.iterate():  # the view shows only this attempt's messages
                    node.feedback_message = ""
                fault, status = self._run_attempt()
                self.metrics.cell_time_s = self._cell_time_before_s + clock.now() - cell_start - self._answering_s
                if fault is not None:
                    stop_reason = fault.describe()
                    break
                if self.bb.get(keys.BIN_EMPTY):
                    stop_reason = "bin empty: no graspable harness left"
                    break
                record = self._record_attempt(status)
                if self._stop_signal:  # Ctrl-C at a label question: the attempt is recorded, nothing more starts
                    break
                empty_in_a_row = empty_in_a_row + 1 if record["outcome"] == "empty_grasp" else 0
                if empty_in_a_row >= self.config.task.max_consecutive_empty_grasps:
                    fault = keys.Fault(
                        "grasp",
                        "EmptyGrasp",
                        f"the gripper closed on nothing {empty_in_a_row} "
                        "times in a row: check the gripper, its fingers and the camera calibration",
                    )
                    stop_reason = fault.describe()
                    break
                if self.config.task.kind == "randomized":
                    self._reload_bin()
        except KeyboardInterrupt:
            stop_reason = "stopped by operator (SIGINT)"
        except HalError as error:  # a HAL call outside the tree (connect, bias)
            fault = keys.Fault("setup", type(error).__name__, str(error))
            stop_reason = fault.describe()
        finally:
            self.tree.stop(Status.INVALID)  # terminate() of whatever still runs stops its motion
            self._stop_arm()
            self.safety.disconnect_watchdog()
            self.backend.disconnect()
            restore()
        if self._stop_signal and fault is None:
            stop_reason = f"stopped by operator ({self._stop_signal})"
        summary = self._summary(stop_reason, time.monotonic() - wall_start)
        if self.backend.referee is None:  # how far the metrics rest on an operator's word
            summary["labels"] = label_counts(self.records)
        if fault is not None:
            summary["fault"] = {"phase": fault.phase, "kind": fault.kind, "message": fault.message}
        if self.log:
            self.log.append({"event": "stop", "stop_reason": stop_reason, "fault": summary.get("fault")})
            self.log.write_summary(summary, self.summary_json)
            self.log.close()
        self.view.close()
        return RunResult(summary, fault, self.log.run_dir if self.log else None, self.records, self._arm_stop_error)

    def _run_attempt(self) -> tuple[keys.Fault | None, Status]:
        """Tick until the attempt ends. Returns the fault that ended it, if any."""
        clock, tick_s = self.backend.clock, self.config.run.tick_period_s
        started_s = clock.now()
        # Simulated time would fly past in the live view: pace it to sim_speed x real time.
        paced = isinstance(self.view, LiveView) and not isinstance(clock, WallClock) and self.config.run.sim_speed > 0
        while True:
            wall_tick = time.monotonic()
            try:
                self.tree.tick_once()
            except FaultRaised as raised:  # a behaviour met a hardware error or bad input
                self.view.tick(self.tree, self._status_lines())
                return raised.fault, Status.FAILURE
            except Exception as error:  # a bug or an unexpected device error inside a behaviour
                return keys.Fault(self._running_leaf(), type(error).__name__, str(error)), Status.FAILURE
            self.view.tick(self.tree, self._status_lines())
            fault = self.bb.get(keys.FAULT)  # recorded without aborting the tick: still a stop
            if fault is not None:
                return fault, Status.FAILURE
            if self.tree.status is not Status.RUNNING:
                return None, self.tree.status
            if self._stop_signal:
                raise KeyboardInterrupt
            if clock.now() - started_s > self.config.task.attempt_timeout_s:
                return keys.Fault(
                    self._running_leaf(),
                    "AttemptTimeout",
                    f"attempt ran {clock.now() - started_s:.0f} s (limit {self.config.task.attempt_timeout_s:.0f} s)",
                ), Status.FAILURE
            try:  # on the sim, the physics steps here: a diverged state belongs to the running behaviour
                clock.sleep(tick_s)
            except HalError as error:
                return keys.Fault(self._running_leaf(), type(error).__name__, str(error)), Status.FAILURE
            if paced:
                time.sleep(max(0.0, tick_s / self.config.run.sim_speed - (time.monotonic() - wall_tick)))

    # ---- bookkeeping -------------------------------------------------------------------

    def _record_attempt(self, status: Status) -> dict:
        plan, frame = self.bb.get(keys.PLAN), self.bb.get(keys.FRAME)
        outcome, placed = self._outcome(status)
        number = len(self.records) + 1
        label = None
        if self.backend.referee is None:  # a real cell: the force check's verdict is only a proposal
            label = self._label(number, outcome)
            outcome = label.outcome
        self.metrics.add(outcome, plan.action.complexity if plan else None)
        record = {
            "attempt": number,
            "outcome": outcome,
            "success": outcome == "single",
            "placed_count": placed,
            "plan": plan.as_dict() if plan else None,
            "force_verdict": self.bb.get(keys.FORCE_VERDICT),
            "result": self.bb.get(keys.RESULT),
            "cell_time_s": round(self.metrics.cell_time_s, 3),
            "objects_left": self._objects_left(),
        }
        if label is not None:
            record["label"] = label.as_dict()
        if self.log and plan is not None and frame is not None and self.config.run.save_plan_images:
            path = self.log.plan_image_path(number)
            save_plan_image(path, frame, plan, self.config.hand)
            record["plan_image"] = str(path.relative_to(self.log.run_dir))
        if self.log:
            self.log.append(record)
        self.records.append(record)
        self.view.attempt(self._attempt_line(record))
        for listener in self.attempt_listeners:
            listener(record, frame, plan)
        return record

    def _label(self, number: int, proposed: str) -> Label:
        """Ask while the arm is parked: the tree has ended, so its last motion (the place, or clear of the bin)
        is done and nothing moves until the next attempt starts."""
        clock = self.backend.clock
        asked_s = clock.now()
        try:
            return self.labeller.label(number, proposed, self.bb.get(keys.FORCE_VERDICT))
        except KeyboardInterrupt:  # Ctrl-C at the question (a raw terminal sends no SIGINT): keep it, then stop
            self._stop_signal = self._stop_signal or "SIGINT"
            return unconfirmed(proposed)
        finally:
            self._answering_s += clock.now() - asked_s

    def _outcome(self, status: Status) -> tuple[str, int | None]:
        if self.bb.get(keys.HOLDING) is False:
            return "empty_grasp", 0
        result = self.bb.get(keys.RESULT)
        if result in ("recovered", "dropped"):
            return result, 0
        if result != "placed" or status is not Status.SUCCESS:
            raise RuntimeError(f"attempt ended {status} with result {result!r} and no fault: a tree bug")
        referee = self.backend.referee
        if referee is None:  # a real cell: the force check proposes (cell/labels.py), the operator may correct
            return ("single" if self.bb.get(keys.FORCE_VERDICT) == FREE else "multiple"), None
        placed = referee.last_placed_count()
        return ("single" if placed == 1 else "multiple" if placed > 1 else "dropped"), placed

    def _reload_bin(self) -> None:
        if self.backend.referee is not None:
            self.backend.referee.reload_bin(self.config.task.objects)
        else:
            self.view.message("randomized task: reload and shuffle the bin")

    def _objects_left(self) -> int | None:
        return self.backend.referee.objects_in_bin() if self.backend.referee else None

    def _stop_arm(self) -> None:
        try:
            self.backend.arm.stop()
        except HalError as error:
            self._arm_stop_error = str(error)
            self.view.message(f"arm stop failed: {error}")

    def _running_leaf(self) -> str:
        tip = self.tree.tip()
        return tip.name if tip else "pick"

    # ---- presentation ------------------------------------------------------------------

    def _summary(self, stop_reason: str | None, wall_time_s: float) -> dict:
        c = self.config
        return {
            **self.metrics.as_dict(),
            "objects_left": self._objects_left(),
            "sim_time_s": round(self.metrics.cell_time_s, 2),
            "wall_time_s": round(wall_time_s, 2),
            "stop_reason": stop_reason,
            "policy": self.policy.name,
            "task": c.task.kind,
            "objects": c.task.objects,
            "recovery": c.task.recovery,
            "backend": self.backend.name,
            "seed": self.seed,
            "run_dir": str(self.log.run_dir) if self.log else None,
        }

    def _status_lines(self) -> list[str]:
        c, m = self.config, self.metrics
        plan = self.bb.get(keys.PLAN)
        current = (
            "planning..."
            if plan is None
            else (
                f"grasp ({plan.grasp.u_px}, {plan.grasp.v_px}) yaw {plan.grasp.yaw_rad:+.2f} rad, "
                f"action {plan.action.name} (A={plan.action.complexity})"
            )
        )
        avg = m.avg_action_complexity
        left = self._objects_left()
        labels = ""
        if self.backend.referee is None:
            counts = label_counts(self.records)
            labels = f"  labels confirmed {counts['confirmed']}/{len(self.records)}"
        return [
            f"harness cell | backend {self.backend.name} | policy {self.policy.name}"
            f"{' + recovery' if c.task.recovery else ''} | {c.task.kind} task, {c.task.objects} objects",
            f"attempt {len(self.records) + 1}: {current}",
            f"picks {m.successes}/{m.attempts}  success {m.success_rate:.1%}  PPH {m.pph:.0f}  "
            f"avg A {'-' if avg is None else f'{avg:.1f}'}  objects left {'?' if left is None else left}  "
            f"cell time {self.backend.clock.now():.1f} s{labels}",
        ]

    def _attempt_line(self, record: dict) -> str:
        m, plan = self.metrics, record["plan"]
        what = f"{plan['action']} at ({plan['grasp']['u_px']}, {plan['grasp']['v_px']})" if plan else "-"
        label = record.get("label")
        how = ""
        if label is not None:
            how = f" ({label['by']}" if label["confirmed"] else " (unconfirmed"
            how += f", proposed {label['proposed']})" if label["outcome"] != label["proposed"] else ")"
        return (
            f"attempt {record['attempt']}: {what} -> {record['outcome']}{how} | picks {m.successes}/{m.attempts} "
            f"success {m.success_rate:.1%} PPH {m.pph:.0f} objects left {record['objects_left']}"
        )

    # ---- signals -----------------------------------------------------------------------

    def _install_signal_handlers(self):
        if threading.current_thread() is not threading.main_thread():
            return lambda: None

        def request_stop(signum, _frame):
            self._stop_signal = signal.Signals(signum).name

        previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        return lambda: [signal.signal(s, h) for s, h in previous.items()]
