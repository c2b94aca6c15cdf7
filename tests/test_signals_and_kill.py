"""SIGINT / SIGTERM stop the cell cleanly; kill -9 at any moment leaves a readable log."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cell.run_log import read_attempts, read_log

REPO = Path(__file__).resolve().parents[1]


def start_long_run(runs_dir: Path) -> subprocess.Popen:
    # randomized picking with a high attempt limit: runs for many seconds unless stopped
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cell.cli",
            "run",
            "--backend",
            "fake",
            "--task",
            "randomized",
            "--objects",
            "10",
            "--policy",
            "rand",
            "--max-attempts",
            "100000",
            "--no-display",
            "--runs-dir",
            str(runs_dir),
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for_attempts(runs_dir: Path, n: int, timeout_s: float = 60.0) -> Path:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        logs = list(runs_dir.glob("*/attempts.jsonl"))
        if logs and sum(1 for _ in open(logs[0])) >= n:
            return logs[0].parent
        time.sleep(0.1)
    raise AssertionError(f"the run did not log {n} attempts within {timeout_s} s")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_the_arm_closes_the_log_and_says_so(tmp_path, sig):
    process = start_long_run(tmp_path)
    try:
        run_dir = wait_for_attempts(tmp_path, 3)
        process.send_signal(sig)
        out, err = process.communicate(timeout=30)
    finally:
        process.kill()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["stop_reason"] == f"stopped by operator ({sig.name})"
    assert f"stopped by operator ({sig.name})" in err
    last = read_log(run_dir)[-1]
    assert last["event"] == "stop" and sig.name in last["stop_reason"]
    assert summary["attempts"] == len(read_attempts(run_dir))


def test_kill_minus_nine_leaves_every_finished_attempt_readable(tmp_path):
    process = start_long_run(tmp_path)
    try:
        run_dir = wait_for_attempts(tmp_path, 5)
        time.sleep(0.37)  # somewhere inside an attempt
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        process.kill()
    records = read_attempts(run_dir)
    assert len(records) >= 5
    assert [r["attempt"] for r in records] == list(range(1, len(records) + 1))
    lines = (run_dir / "attempts.jsonl").read_text().splitlines()
    assert len(lines) - len(records) <= 1  # at most one torn line, never a lost finished attempt
    assert all((run_dir / r["plan_image"]).is_file() for r in records)
