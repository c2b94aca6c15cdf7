"""`cell run --backend nextage --dry-run`: every motion of a whole task planned, played on the simulated
controller over the real bridge, and checked, with the cell running on the fake bin."""

import dataclasses
import socket

import pytest

from cell.cli import main
from cell.config import ConfigError
from cell.display import SilentView
from cell.experiment import configure
from cell.factory import make_backend, make_policy
from cell.real_cell.checks import StartupCheckFailed
from cell.real_cell.devices import RealBackend
from cell.runner import CellRunner


def dry_run_config(objects=3):
    config = configure(policy="tfs", objects=objects)
    return dataclasses.replace(config, backend=dataclasses.replace(config.backend, name="nextage", dry_run=True))


def test_a_whole_task_plans_and_plays_every_motion():
    config = dry_run_config()
    backend = make_backend(config, 1)
    result = CellRunner(config, backend, make_policy(config, 1), view=SilentView(), seed=1).run()
    assert result.fault is None, result.summary["stop_reason"]
    assert result.summary["stop_reason"].startswith("bin empty")
    report = backend.arm.report
    kinds = set(report.planned_s)
    assert {"approach", "descend", "lift", "helix", "spin", "place"} <= kinds
    assert report.motions == sum(len(v) for v in report.planned_s.values())
    assert report.max_arrival_error_rad < 0.01
    # the fake arm ran each motion for its NEXTAGE duration, so the cell clock follows the real timing
    assert all(d > 0 for v in report.planned_s.values() for d in v)


def test_grasps_the_arm_cannot_plan_are_passed_over_and_the_task_still_completes():
    # seed 9, 4 harnesses, the IK's path halvings off: the best FGE grasp's approach is refused as a change of
    # IK branch (the elbow at its limit, the wrist turning fast); the policy takes the next one instead of
    # stopping. With them on, no grasp of seeds 0-15 or 17-21 is refused any more.
    config = dry_run_config(objects=4)
    nextage = dataclasses.replace(config.backend.nextage, path_halvings=0)
    config = dataclasses.replace(config, backend=dataclasses.replace(config.backend, nextage=nextage))
    skipped = []
    runner = CellRunner(
        config,
        make_backend(config, 9),
        make_policy(config, 9),
        view=SilentView(),
        seed=9,
        attempt_listeners=[lambda record, frame, plan: skipped.extend(plan.unreachable)],
    )
    result = runner.run()
    assert result.fault is None, result.summary["stop_reason"]
    assert result.summary["stop_reason"].startswith("bin empty")
    assert skipped, "this scene was chosen because its best grasps are out of reach"
    assert all(reason.startswith("grasp #") and "arm: " in reason for reason in skipped)  # the planner's words


def test_without_dry_run_the_nextage_backend_is_the_real_cell_and_stops_at_its_first_check(tmp_path):
    key_file = tmp_path / "bridge.key"
    key_file.write_bytes(b"k" * 32)
    key_file.chmod(0o600)
    config = dry_run_config()
    real = dataclasses.replace(
        config.backend.real,
        bridge_host="127.0.0.1",
        bridge_port=free_port(),
        phoxi_serial_number="PHX-1",
        bridge_key_file=str(key_file),
    )
    config = dataclasses.replace(config, backend=dataclasses.replace(config.backend, dry_run=False, real=real))
    backend = make_backend(config, 0)
    assert isinstance(backend, RealBackend)
    try:
        with pytest.raises(StartupCheckFailed, match=f"bridge: .*127.0.0.1:{real.bridge_port}") as failed:
            backend.connect()
    finally:
        backend.disconnect()
    assert [result.name for result in failed.value.report] == ["bridge"]  # nothing after it ran
    assert "start bridge_server.py on the robot PC" in str(failed.value)
    unnamed = dataclasses.replace(
        config, backend=dataclasses.replace(config.backend, real=dataclasses.replace(real, phoxi_serial_number=""))
    )
    with pytest.raises(ConfigError, match="phoxi_serial_number is empty"):
        make_backend(unnamed, 0)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_cli_dry_run(tmp_path):
    assert (
        main(
            [
                "run",
                "--backend",
                "nextage",
                "--dry-run",
                "--objects",
                "2",
                "--seed",
                "1",
                "--no-display",
                "--runs-dir",
                str(tmp_path),
            ]
        )
        == 0
    )
