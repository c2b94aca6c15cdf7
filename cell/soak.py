"""Soak: many picks on the fake cell with random faults, as a factory shift would see them.

Each attempt draws a fault with probability `fault_rate` (kind and phase at random). A fault
that stops the cell ends that run; the "operator" then resets the cell (clears the fault,
resets a latched e-stop) and a new run continues the task on the same devices, so one
process lives through every fault. Figures: picks, faults injected and accounted for in
the run logs, crashes, unsafe commands, records lost, resident memory.
"""

from __future__ import annotations

import dataclasses
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

from cell.display import SilentView
from cell.experiment import configure
from cell.factory import make_backend, make_policy
from cell.fault_matrix import (
    FAULTS,
    PHASES,
    FaultState,
    arm_fault,
    install_fault_wrappers,
    mark_when_fake_faults_strike,
    on_phase_start,
)
from cell.run_log import RunLog, read_attempts, read_log
from cell.runner import CellRunner


def resident_memory_bytes() -> int:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * 4096


def run_soak(picks: int = 1000, fault_rate: float = 0.05, seed: int = 0, objects: int = 10, progress=None) -> dict:
    config = configure(policy="rand", objects=objects, kind="randomized", recovery=True)
    backend = make_backend(config, seed)
    state = FaultState()
    mark_when_fake_faults_strike(backend.faults, state)
    install_fault_wrappers(backend, state)
    arm = backend.arm
    policy = make_policy(config, seed)
    rng = np.random.default_rng(seed)
    fault_names = list(FAULTS)
    injected, accounted, stops = Counter(), Counter(), Counter()
    done = crashes = records_lost = runs = never_struck = 0
    rss_after_100 = None
    with tempfile.TemporaryDirectory() as tmp:
        while done < picks:
            run_config = dataclasses.replace(config, task=dataclasses.replace(config.task, max_attempts=picks - done))
            log = RunLog(Path(tmp) / f"run{runs:04d}")
            runner = CellRunner(run_config, backend, policy, log=log, view=SilentView(), seed=seed)
            armed_this_run: list[str] = []
            planned: dict[str, str] = {}

            def on_start(phase):
                if phase == "capture" and not planned and rng.random() < fault_rate:
                    planned["fault"] = fault_names[int(rng.integers(len(fault_names)))]
                    planned["phase"] = PHASES[int(rng.integers(len(PHASES)))]
                if planned and planned["phase"] == phase:
                    arm_fault(planned["fault"], backend.faults, state)
                    armed_this_run.append(planned["fault"])
                    planned.clear()

            on_phase_start(runner.tree, on_start)
            try:
                result = runner.run()
            except Exception:
                crashes += 1
                break
            runs += 1
            injected.update(armed_this_run)
            records_lost += len(result.records) - len(read_attempts(log.run_dir))
            done += len(result.records) + (result.fault is not None)
            if result.fault is not None:
                stops[result.fault.kind] += 1
                last = read_log(log.run_dir)[-1]
                if last.get("event") == "stop" and last["fault"]["kind"] == result.fault.kind:
                    accounted[result.fault.kind] += 1
            elif any(FAULTS[kind] is not None for kind in armed_this_run):
                never_struck += 1  # armed so late in the last run that it never came to strike
            accounted["empty_grasp"] += sum(r["outcome"] == "empty_grasp" for r in result.records)
            # operator reset before the next run: nothing restarts by itself
            backend.faults.clear()
            backend.faults.reset_estop()
            backend.wrist.spiking = False
            state.pending, state.struck = None, False
            if rss_after_100 is None and done >= 100:
                rss_after_100 = resident_memory_bytes()
            if progress:
                progress(done, picks)
    rss_end = resident_memory_bytes()
    stopping = sum(n for kind, n in injected.items() if FAULTS[kind] is not None)
    return {
        "picks": done,
        "runs": runs,
        "crashes": crashes,
        "faults_injected": sum(injected.values()),
        "stopping_faults_injected": stopping,
        "stops_logged_with_reason": sum(v for k, v in accounted.items() if k != "empty_grasp"),
        "stopping_faults_never_struck": never_struck,
        "empty_grasps_injected": injected["empty_grasp"],
        "empty_grasps_logged": accounted["empty_grasp"],
        "unsafe_commands": sum(1 for _, after in arm.commands if after),
        "records_lost": records_lost,
        "stops_by_kind": dict(stops),
        "injected_by_kind": dict(injected),
        "rss_after_100_mb": round((rss_after_100 or rss_end) / 2**20, 1),
        "rss_end_mb": round(rss_end / 2**20, 1),
    }
