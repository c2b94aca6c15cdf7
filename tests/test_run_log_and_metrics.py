import json

import pytest

from cell.metrics import TaskMetrics, wilson_interval
from cell.run_log import RunLog, read_attempts


def test_metrics_follow_the_paper_definitions():
    m = TaskMetrics()
    for outcome, a in [("single", 0), ("single", 3), ("multiple", 0), ("recovered", 6), ("empty_grasp", 2)]:
        m.add(outcome, a)
    m.cell_time_s = 1800.0
    assert m.attempts == 5 and m.successes == 2
    assert m.placing_attempts == 4  # a recovered attempt places nothing
    assert m.success_rate == pytest.approx(0.5)
    assert m.pph == pytest.approx(4.0)
    assert m.avg_action_complexity == pytest.approx(11 / 5)
    with pytest.raises(ValueError):
        m.add("teleported", 0)


def test_the_success_rate_interval_is_wilsons_and_stays_within_0_and_1():
    # reference values of the 95 % Wilson score interval (as statsmodels' proportion_confint method="wilson")
    assert wilson_interval(6, 10) == pytest.approx((0.3127, 0.8318), abs=1e-4)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)  # no attempt: nothing is known
    low, high = wilson_interval(15, 28)
    assert low < 15 / 28 < high and high - low < wilson_interval(3, 6)[1] - wilson_interval(3, 6)[0]
    with pytest.raises(ValueError, match="successes must be in"):
        wilson_interval(7, 6)


def test_run_log_survives_a_torn_last_line(tmp_path):
    log = RunLog(tmp_path / "run")
    log.append({"attempt": 1, "outcome": "single"})
    log.append({"attempt": 2, "outcome": "multiple"})
    log.close()
    with open(tmp_path / "run" / "attempts.jsonl", "a") as f:
        f.write('{"attempt": 3, "outc')  # killed mid-write
    assert [r["attempt"] for r in read_attempts(tmp_path / "run")] == [1, 2]


def test_summary_written_atomically_to_both_places(tmp_path):
    log = RunLog(tmp_path / "run")
    log.write_summary({"attempts": 3}, tmp_path / "extra.json")
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == {"attempts": 3}
    assert json.loads((tmp_path / "extra.json").read_text()) == {"attempts": 3}
    assert not list(tmp_path.glob("**/*.tmp"))
