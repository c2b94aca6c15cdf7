"""benchmarks/force_check_sim.py: the sim force check scored against the referee, on hand-made records."""

import json
from pathlib import Path

from benchmarks import force_check_sim


def record(action, hold_n, outcome, peak_n=3.0):
    return {"action": action, "hold_n": hold_n, "peak_n": peak_n, "outcome": outcome}


def write_piles(path: Path, *piles) -> Path:
    path.write_text("".join(json.dumps({"records": list(p)}) + "\n" for p in piles))
    return path


def test_verdicts_and_sweep_count_caught_failures_and_needless_put_backs(tmp_path):
    path = write_piles(
        tmp_path / "runs.jsonl",
        [record("dl", 2.5, "multiple"), record("tfs", 0.9, "single")],
        [
            record("dl", 1.5, "single"),
            record("tfs", 1.1, "dragged"),
            record("h", 0.1, "single"),
            record("f", 9.9, "diverged"),
        ],
    )
    rows = force_check_sim.read_records(path)
    assert len(rows) == 5  # the diverged one is left out
    # defaults: entangled above 2.5 x 0.8 N = 2.0 N, dropped below 0.32 N
    assert [r["verdict"] for r in rows] == ["entangled", "free", "free", "free", "dropped"]
    # (threshold, caught, failures, flagged, singles) over the 4 held rows: 2 failures, 2 singles
    assert force_check_sim.sweep(rows, (1.0, 2.0, 3.0)) == [(1.0, 2, 2, 1, 2), (2.0, 1, 2, 0, 2), (3.0, 0, 2, 0, 2)]
    text = force_check_sim.report(path)
    assert "entangled/failure 1, free/failure 1, free/single 2" in text
    assert "hold 0.75" in text  # failures (2.5, 1.1) against singles (1.5, 0.9): 3 of 4 pairs ordered


def test_a_file_that_is_not_sim_actions_output_is_refused_with_the_line(tmp_path, capsys):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"records": []}\nnot json\n')
    assert force_check_sim.main([str(bad)]) == 1
    assert "bad.jsonl:2: not a JSON line" in capsys.readouterr().err
    old = write_piles(tmp_path / "old.jsonl", [{"action": "dl", "outcome": "single"}])
    assert force_check_sim.main([str(old)]) == 1
    assert "without hold_n" in capsys.readouterr().err


def test_the_load_on_the_way_is_read_at_a_share_of_the_place(tmp_path):
    trace = [[0.02, 1.0, 0.4, 0.1], [0.2, 2.0, 0.38, 0.2], [0.6, 3.0, 0.3, 0.45]]
    assert force_check_sim.load_at_share(trace, 0.1) == 2.0
    assert force_check_sim.load_at_share(trace, 0.6) == 3.0
    assert force_check_sim.load_at_share(trace, 0.9) is None  # the run never got there
    path = write_piles(
        tmp_path / "traced.jsonl",
        [
            {**record("dl", 1.0, "multiple"), "place_load": [[0.5, 2.5, 0, 0]]},
            {**record("tfs", 1.0, "single"), "place_load": [[0.5, 0.8, 0, 0]]},
        ],
    )
    text = force_check_sim.report(path)
    assert "2 traced places" in text and "0.50: AUC 1.00, 1/1 failures, 0/1 singles" in text
