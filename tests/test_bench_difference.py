"""research/bench_difference.py: the gap between two methods' pooled success rates, on hand-made bench records."""

import json
from pathlib import Path

import pytest

from research import bench_difference


def write_runs(folder: Path, runs) -> Path:
    """runs: (method, setting, seed, successes, placing attempts); a None count writes a crashed run."""
    folder.mkdir(parents=True, exist_ok=True)
    lines = []
    for method, setting, seed, successes, placing in runs:
        summary = None if successes is None else {"successes": successes, "placing_attempts": placing}
        lines.append(
            {
                "method": method,
                "setting": setting,
                "seed": seed,
                "summary": summary,
                "error": "boom" if summary is None else None,
            }
        )
    (folder / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    return folder


def test_pooled_difference_over_shared_seeds_and_first_folder_wins(tmp_path):
    first = write_runs(
        tmp_path / "a",
        [
            ("FM", "c15", 0, 8, 10),
            ("FM", "c15", 1, 9, 10),
            ("DL", "c15", 0, 5, 10),
            ("DL", "c15", 1, 3, 10),
            ("DL", "c15", 2, 0, 10),  # FM lacks seed 2
            ("FM", "c5", 0, 0, 5),  # another setting
            ("DL", "c15", 4, None, None),
        ],
    )  # crashed here, finished in the second
    second = write_runs(
        tmp_path / "b",
        [
            ("FM", "c15", 1, 0, 10),  # already in the first folder: not taken
            ("FM", "c15", 3, None, None),
            ("DL", "c15", 3, 4, 8),  # crashed: left out
            ("DL", "c15", 4, 6, 10),
        ],
    )
    runs = bench_difference.records_of([first, second])
    fm = bench_difference.picks_by_seed(runs, "FM", "c15")
    dl = bench_difference.picks_by_seed(runs, "DL", "c15")
    assert fm == {0: (8, 10), 1: (9, 10)}
    assert dl == {0: (5, 10), 1: (3, 10), 2: (0, 10), 3: (4, 8), 4: (6, 10)}
    result = bench_difference.rate_difference(fm, dl, draws=2000)
    assert result["seeds"] == [0, 1]
    assert result["difference"] == pytest.approx(17 / 20 - 8 / 20)
    # each draw pools two seeds, so the draws lie between the seeds' own gaps (0.3 and 0.6)
    assert 0.3 - 1e-9 <= result["low"] < result["difference"] < result["high"] <= 0.6 + 1e-9


def test_identical_methods_differ_by_nothing(tmp_path):
    runs = [(m, "c15", s, k, 10) for s, k in enumerate((2, 7, 9, 5)) for m in ("FM", "DL")]
    folder = write_runs(tmp_path / "a", runs)
    runs = bench_difference.records_of([folder])
    result = bench_difference.rate_difference(
        bench_difference.picks_by_seed(runs, "FM", "c15"), bench_difference.picks_by_seed(runs, "DL", "c15"), draws=500
    )
    assert result["difference"] == 0.0 and result["low"] == 0.0 and result["high"] == 0.0


def test_no_shared_seed_is_a_clear_error(tmp_path, capsys):
    folder = write_runs(tmp_path / "a", [("FM", "c15", 0, 8, 10), ("DL", "c15", 1, 5, 10)])
    with pytest.raises(SystemExit):
        bench_difference.main(["FM", "DL", "--setting", "c15", "--runs", str(folder)])
    assert "share no seed" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench_difference.main(["FM", "DL", "--setting", "c15", "--runs", str(tmp_path / "missing")])
    assert "holds no runs.jsonl" in capsys.readouterr().err


def test_prints_the_gap_and_the_share_of_draws_above_a_target(tmp_path, capsys):
    runs = [("FM", "c15", s, 8, 10) for s in range(4)] + [("DL", "c15", s, k, 10) for s, k in enumerate((5, 6, 4, 5))]
    folder = write_runs(tmp_path / "a", runs)
    assert (
        bench_difference.main(
            ["FM", "DL", "--setting", "c15", "--runs", str(folder), "--target", "10", "--draws", "300"]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "4 seeds both ran (0-3): FM 80.0 %, DL 50.0 %" in out
    assert "FM - DL: +30.0 points" in out
    assert "draws at or above +10.0 points: 100 %" in out
