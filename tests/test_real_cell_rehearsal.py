"""The real cell's code path rehearsed on doubles: start-up checks, their faults, a task, faults during it."""

from __future__ import annotations

import dataclasses
import json

import pytest

from cell.cli import main
from cell.cli.exit_codes import EXIT_FAULT, EXIT_OK
from cell.config import CellConfig
from cell.factory import make_backend
from cell.real_cell.checks import StartupCheckFailed
from cell.real_cell.rehearsal import FAULTS, IN_TASK_FAULTS

SPEED = 4.0  # the rehearsal's motions and clock, sped up


@pytest.fixture
def speed_config(tmp_path):
    path = tmp_path / "rehearsal.toml"
    path.write_text(f"[backend]\nrehearse_speed = {SPEED}\n")
    return path


def rehearsal_config() -> CellConfig:
    c = CellConfig()
    return dataclasses.replace(
        c, backend=dataclasses.replace(c.backend, name="nextage", rehearse=True, rehearse_speed=SPEED)
    ).validate()


# what each injected fault must fail, and words of the message that says what is wrong
CAUGHT_BY = {
    "naming-host": ("bridge", "bridge at 127.0.0.1"),
    "robot-pc-down": ("bridge", "is down"),
    "servos-off": ("servos", "servos are off"),
    "wrist-silent": ("wrist", "RFT sensor silent"),
    "no-calibration": ("calibration", "does not exist"),
    "calibration-residual": ("calibration", "over the limit"),
    "camera-timeout": ("camera", "no PhoXi scan"),
    "gripper-fault": ("gripper", "fault 0x0E: overcurrent"),
    "bridge-version": ("bridge", "protocol version 1 on the robot PC, the cell speaks 2"),
    "bridge-key": ("bridge", "different keys"),
}


def test_every_start_up_check_passes_on_a_healthy_rehearsal(capsys):
    assert main(["run", "--backend", "nextage", "--rehearse", "--check"]) == EXIT_OK
    out = capsys.readouterr().out
    for check in ("bridge", "servos", "kinematics", "home", "calibration", "wrist", "gripper", "camera"):
        assert f"ok   {check}:" in out
    assert "every start-up check passed" in out


@pytest.mark.parametrize("fault", FAULTS)
def test_each_start_up_fault_is_caught_with_what_to_fix_and_nothing_moves(fault):
    assert set(CAUGHT_BY) == set(FAULTS)
    backend = make_backend(rehearsal_config(), 0, (fault,))
    try:
        with pytest.raises(StartupCheckFailed) as failed:
            backend.connect()
    finally:
        backend.disconnect()
    check, words = CAUGHT_BY[fault]
    assert failed.value.check == check
    assert words in str(failed.value)
    assert failed.value.report[-1].name == check and not failed.value.report[-1].passed
    assert all(result.passed for result in failed.value.report[:-1])
    assert backend.arm.real.last_trajectory is None  # no motion was planned, let alone sent


@pytest.mark.parametrize("gripper", ["robotiq", "nextage-hand"])
def test_a_rehearsed_task_runs_the_real_path_and_the_wrist_stream_loses_nothing(
    tmp_path, speed_config, gripper, capsys
):
    speed_config.write_text(speed_config.read_text() + f'[backend.real]\ngripper = "{gripper}"\n')
    summary_path = tmp_path / "summary.json"
    argv = ["run", "--backend", "nextage", "--rehearse", "--objects", "1", "--config", str(speed_config)]
    argv += ["--no-display", "--runs-dir", str(tmp_path / "runs"), "--summary-json", str(summary_path)]
    assert main(argv) == EXIT_OK
    summary = json.loads(summary_path.read_text())
    assert summary["backend"] == "nextage-rehearsal" and summary["attempts"] >= 1
    err = capsys.readouterr().err
    assert "dropped 0 half frames, 0 malformed" in err
    sent = int(err.split("wrist sensor sent ")[1].split(" ")[0])
    paired = int(err.split("the driver paired ")[1].split(",")[0])
    assert sent > 1000 and sent - paired <= 1  # at most the sample on the wire when the bus closed


@pytest.mark.parametrize(
    "fault, kind, words",
    [
        ("estop-in-task", "SafetyStop", "emergency stop"),
        ("gripper-fault-in-task", "DeviceFault", "fault 0x0E"),
        ("bridge-lost-in-task", "DeviceFault", "link to the bridge"),
    ],
)
def test_a_fault_during_the_task_stops_the_cell_with_its_reason_and_keeps_every_record(
    tmp_path, speed_config, fault, kind, words
):
    assert fault in IN_TASK_FAULTS
    summary_path = tmp_path / "summary.json"
    argv = ["run", "--backend", "nextage", "--rehearse", "--objects", "3", "--config", str(speed_config)]
    argv += ["--no-display", "--runs-dir", str(tmp_path / "runs"), "--summary-json", str(summary_path)]
    argv += ["--rehearse-fault", fault]
    assert main(argv) == EXIT_FAULT
    summary = json.loads(summary_path.read_text())
    assert summary["fault"]["kind"] == kind and words in summary["fault"]["message"]
    lines = [json.loads(line) for line in (next((tmp_path / "runs").iterdir()) / "attempts.jsonl").open()]
    attempts = [line for line in lines if "attempt" in line]
    assert len(attempts) == summary["attempts"]
    assert lines[-1]["event"] == "stop" and lines[-1]["fault"]["kind"] == kind
