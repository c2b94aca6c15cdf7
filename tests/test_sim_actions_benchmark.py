"""benchmarks/sim_actions.py: piles run in parallel processes give the records one process gives."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from hal.sim import SimConfig

ROOT = Path(__file__).resolve().parents[1]
SAME = ("action", "success", "outcome", "peak_n", "hold_n", "action_sim_s")  # wall times differ, nothing else


def run_benchmark(out: Path, workers: int) -> list[dict]:
    subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sim_actions.py"), "--objects", "6", "--trials", "2",
                    "--actions", "dl", "h", "--no-rtf", "--quiet", "--workers", str(workers), "--out", str(out)],
                   check=True, capture_output=True, text=True, timeout=600)
    return [json.loads(line) for line in out.read_text().splitlines()]


def test_parallel_piles_keep_the_records_of_one_process(tmp_path):
    one = run_benchmark(tmp_path / "one.jsonl", 1)
    two = run_benchmark(tmp_path / "two.jsonl", 2)
    assert [p["pile_seed"] for p in one] == [p["pile_seed"] for p in two] and len(one) == 2
    assert all(p["records"] for p in one), "both piles should have a single-harness grasp"
    for a, b in zip(one, two):
        assert [[r[k] for k in SAME] for r in a["records"]] == [[r[k] for k in SAME] for r in b["records"]]
        assert [r["action"] for r in a["records"]] == ["dl", "h"]
    assert one[0]["config"]["friction"] == SimConfig().friction  # the run's config is kept with its piles
