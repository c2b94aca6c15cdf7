import pytest

from cell.config import ConfigError
from cell.display import SilentView
from cell.factory import make_backend, make_policy
from cell.resume import resume_point
from cell.run_log import RunLog, read_attempts
from cell.runner import CellRunner


def run(config, seed, log, previous=(), stop_after=None):
    """A task; with `stop_after`, interrupted (as by SIGTERM) once that many attempts are logged."""
    runner = CellRunner(
        config,
        make_backend(config, seed),
        make_policy(config, seed),
        log=log,
        view=SilentView(),
        seed=seed,
        previous_records=previous,
    )
    if stop_after:
        runner.attempt_listeners.append(
            lambda *_: setattr(runner, "_stop_signal", "SIGTERM") if len(runner.records) >= stop_after else None
        )
    return runner.run()


def test_resume_continues_numbering_metrics_and_the_bin(tmp_path, small_config):
    config = small_config(objects=8, policy="dl")
    first = run(config, 0, RunLog(tmp_path / "run"), stop_after=3)
    assert first.summary["attempts"] == 3 and first.summary["objects_left"] > 0
    point = resume_point(tmp_path / "run")
    assert point.config.task.objects == first.summary["objects_left"] and point.seed == 3
    assert point.config.task.max_attempts == config.task.attempt_limit()  # the original task's limit
    second = run(point.config, point.seed, RunLog(tmp_path / "run"), previous=point.records)
    records = read_attempts(tmp_path / "run")
    assert [r["attempt"] for r in records] == list(range(1, len(records) + 1))
    assert second.summary["attempts"] == len(records) > 3
    assert second.summary["successes"] == sum(r["success"] for r in records)
    assert second.summary["sim_time_s"] > first.summary["sim_time_s"]
    assert second.summary["stop_reason"].startswith("bin empty")


def test_resume_refuses_what_is_not_a_run_folder(tmp_path):
    with pytest.raises(ConfigError, match="not a run folder"):
        resume_point(tmp_path)


def test_cli_resume_appends_to_the_same_run(tmp_path):
    from cell.cli import main
    from cell.run_log import read_log

    assert (
        main(
            [
                "run",
                "--backend",
                "fake",
                "--objects",
                "6",
                "--policy",
                "dl",
                "--max-attempts",
                "2",
                "--no-display",
                "--runs-dir",
                str(tmp_path),
            ]
        )
        == 0
    )
    (run_dir,) = list(tmp_path.iterdir())
    assert len(read_attempts(run_dir)) == 2
    assert main(["run", "--resume", str(run_dir), "--no-display"]) == 0  # its limit of 2 is reached already
    assert len(read_attempts(run_dir)) == 2
    assert main(["run", "--resume", str(run_dir), "--max-attempts", "5", "--no-display"]) == 0
    records = read_attempts(run_dir)
    assert 2 < len(records) <= 5 and [r["attempt"] for r in records] == list(range(1, len(records) + 1))
    assert [e["event"] for e in read_log(run_dir) if "event" in e] == ["stop", "stop", "stop"]
