"""benchmarks/sim_actions.py: piles run in parallel processes give the records one process gives, its failure
counts, worn-in and traced piles; benchmarks/nextage_reach.py: whole attempts planned from both starts."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hal.sim import SimConfig

ROOT = Path(__file__).resolve().parents[1]
SAME = ("action", "success", "outcome", "peak_n", "hold_n", "action_sim_s")  # wall times differ, nothing else


def run_benchmark(out: Path, workers: int) -> list[dict]:
    subprocess.run(
        [
            sys.executable,
            "-m",
            "benchmarks.sim_actions",
            "--objects",
            "6",
            "--trials",
            "2",
            "--actions",
            "dl",
            "h",
            "--no-rtf",
            "--quiet",
            "--workers",
            str(workers),
            "--out",
            str(out),
        ],
        check=True,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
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


def test_failures_are_counted_by_slip_phase_else_by_outcome():
    from benchmarks import sim_actions

    results = {
        6: {
            "dl": [
                {"success": False, "outcome": "slipped", "slipped_in": "place"},
                {"success": False, "outcome": "multiple", "slipped_in": None},
                {"success": True, "outcome": "single", "slipped_in": None},
            ],
            "tfs": [{"success": False, "outcome": "diverged"}],
        }
    }
    rows = {
        line[:18].strip(): line[18:].split()
        for line in sim_actions.format_failures(results, ["dl", "tfs"]).splitlines()[1:]
    }
    assert rows["slip place"] == ["1", "0"] and rows["multiple"] == ["1", "0"] and rows["other"] == ["0", "1"]
    assert sum(int(c) for counts in rows.values() for c in counts) == 3  # the success is not a failure


def test_a_worn_in_pile_is_labelled_after_its_picks():
    from benchmarks import sim_actions

    pile = sim_actions.run_pile(SimConfig(), 4, 0, 0, ["dl"], wear_in_picks=2)  # this pile draws 2 picks
    assert "skipped" not in pile, pile.get("skipped")
    assert len(pile["wear_in"]) == 2 and {p["action"] for p in pile["wear_in"]} <= {"dl", "tfs"}
    assert pile["objects_left"] == 4 - sum(p["placed"] for p in pile["wear_in"])
    assert [r["action"] for r in pile["records"]] == ["dl"]


def test_a_traced_place_keeps_the_wrist_load_on_the_way():
    from benchmarks import sim_actions

    pile = sim_actions.run_pile(SimConfig(), 3, 0, 1, ["dl"], judge="place", trace_place=True)
    (record,) = pile["records"]
    trace = record["place_load"]
    shares = [sample[0] for sample in trace]
    assert len(trace) > 10 and shares == sorted(shares) and 0 <= shares[0] and shares[-1] <= 1
    assert all(load >= 0 for _, load, _, _ in trace)
    assert trace[-1][2:] != trace[0][2:]  # the gripper moved towards the output bin while it was read


def test_nextage_reach_plans_whole_attempts_from_both_starts_and_names_what_stops_them():
    pytest.importorskip("pinocchio")
    pytest.importorskip("toppra")
    from benchmarks import nextage_reach
    from core.poses import TcpPose
    from hal.errors import DeviceFault
    from hal.nextage.model import chest_assisted_config
    from hal.nextage.planner import NextagePlanner

    assert nextage_reach.failing_motion(ValueError("arm: approach waypoint 2 [0.38, 0.0, 0.1, 0.0]")) == "approach"
    assert nextage_reach.failing_motion(ValueError("arm: home waypoint 1 [0.3, 0.45, 0.3, 0.0]")) == "home"
    assert nextage_reach.failing_motion(ValueError("no motion named")) == "ValueError"
    assert nextage_reach.failing_motion(DeviceFault("arm", "timed trajectory breaks the joint limits")) == "timing"
    planner = NextagePlanner(chest_assisted_config())
    centre = TcpPose(nextage_reach.BIN.center_x_m, nextage_reach.BIN.center_y_m, 0.03, 0.0)
    far_outside = TcpPose(1.5, 0.065, 0.03, 0.0)
    starts = nextage_reach.start_joints(planner)
    results = nextage_reach.survey(planner, [centre, far_outside], ["dl"], starts)
    assert set(results) == {("home", "dl"), ("after a place", "dl")}
    for counts in results.values():  # the centre plans from either start (start_joints planned it from home)
        assert counts == {"planned": 1, "approach": 1}


def test_read_pools_the_tables_of_earlier_out_files(tmp_path, capsys):
    from benchmarks import sim_actions

    def pile(objects, *records):
        return {"objects": objects, "records": [{"action": a, "success": s, "outcome": o} for a, s, o in records]}

    first, second = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    first.write_text(
        json.dumps(pile(6, ("dl", True, "single"), ("tfs", True, "single")))
        + "\n"
        + json.dumps({"objects": 6, "skipped": "no grasp held one harness"})
        + "\n"
    )
    second.write_text(
        json.dumps(pile(6, ("dl", False, "multiple"), ("tfs", False, "diverged")))
        + "\n"
        + json.dumps(pile(10, ("dl", False, "dragged"), ("tfs", True, "single")))
        + "\n"
    )
    sim_actions.main(["--read", str(first), str(second)])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["objects", "dl", "tfs", "trials"]  # the actions the files hold, in Table I's order
    assert lines[1].split() == ["6", "1/2", "1/1", "2"]  # the diverged tfs is not judged
    assert lines[2].split() == ["10", "0/1", "1/1", "1"]
    assert lines[3].split() == ["all", "33%", "100%"]
    failed = {line[:18].strip(): line[18:].split() for line in lines[6:]}
    assert failed["multiple"] == ["1", "0"] and failed["dragged"] == ["1", "0"]
