"""benchmarks/sim_actions.py: piles run in parallel processes give the records one process gives;
benchmarks/sim_render.py draws one action of such a pile; benchmarks/sim_compare.py pairs two runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from hal.sim import SimConfig

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))  # sim_actions and sim_render, imported where a test needs them
SAME = ("action", "success", "outcome", "peak_n", "hold_n", "action_sim_s")  # wall times differ, nothing else


def run_benchmark(out: Path, workers: int) -> list[dict]:
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "sim_actions.py"),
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


def test_sim_render_draws_a_contact_sheet_of_one_action(tmp_path):
    import sim_render

    probe = subprocess.run(
        [sys.executable, "-c", "import mujoco; mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8)"],
        env={**os.environ, "MUJOCO_GL": "egl"},
        capture_output=True,
    )
    if probe.returncode != 0:
        pytest.skip(f"no offscreen GL here (MUJOCO_GL=egl): {probe.stderr.decode()[-200:]}")
    out = tmp_path / "frames.png"
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "sim_render.py"),
            "--objects",
            "3",
            "--seed",
            "1",
            "--action",
            "dl",
            "--every",
            "0.5",
            "--out",
            str(out),
        ],
        env={**os.environ, "MUJOCO_GL": "egl"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert "dl, 3 objects, seed 1 trial 0:" in done.stdout
    frames = int(done.stdout.rsplit(";", 1)[1].split()[0])
    sheet = cv2.imread(str(out))
    rows = -(-frames // sim_render.COLUMNS)
    (h, w), columns = sim_render.FRAME_PX, sim_render.COLUMNS
    assert frames >= 3 and sheet.shape == (40 + rows * h, columns * w, 3)
    assert sheet[40:].std() > 10  # a picture, not a blank page


def test_failures_are_counted_by_slip_phase_else_by_outcome():
    import sim_actions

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


def test_two_runs_are_compared_on_the_piles_they_share(tmp_path):
    from sim_compare import compare, load_outcomes

    def pile(trial, dl, tfs, skipped=False):
        base = {"objects": 6, "trial": trial, "pile_seed": 600 + trial}
        if skipped:
            return {**base, "skipped": "no grasp held one harness"}
        return {**base, "records": [{"action": "dl", "success": dl}, {"action": "tfs", "success": tfs}]}

    first, second = tmp_path / "first.jsonl", tmp_path / "second.jsonl"
    first.write_text(
        "\n".join(
            json.dumps(p)
            for p in (pile(0, True, True), pile(1, True, False), pile(2, False, False), pile(3, True, True))
        )
    )
    second.write_text(
        "\n".join(
            json.dumps(p)
            for p in (
                pile(0, False, True),
                pile(1, True, True),
                pile(2, False, True),
                pile(3, True, True, skipped=True),
            )
        )
    )
    lines = compare(load_outcomes(first), load_outcomes(second)).splitlines()
    assert lines[0] == "3 piles in both runs"  # pile 3 had no grasp in the second run
    assert lines[2].split() == ["dl", "67%", "33%", "1", "0"]
    assert lines[3].split() == ["tfs", "33%", "100%", "0", "2"]
    # an action not judged in one run (the arm could not plan it) leaves that pile out of that action only
    refused = pile(1, True, False)
    refused["records"][1]["outcome"] = "unreachable"
    second.write_text("\n".join(json.dumps(p) for p in (pile(0, False, True), refused, pile(2, False, True))))
    lines = compare(load_outcomes(first), load_outcomes(second)).splitlines()
    assert lines[2].split() == ["dl", "67%", "33%", "1", "0"]
    assert lines[3].split()[:5] == ["tfs", "50%", "100%", "0", "1"]
    assert lines[3].endswith("(on 2 piles: not judged in one run on the others)")


def test_label_repeatability_compares_shifted_grasps_with_the_nominal_one():
    import sim_label_repeatability as rep

    pile = rep.run_pile(seed=3, objects=3, shift_m=0.002, actions=["dl"])
    assert len(pile["outcomes"]) == 5 and pile["outcomes"][0] in ([0], [1])
    # the same outcomes as a hand count of the pile's shifted grasps against its nominal one
    shifted = [o for o in pile["outcomes"][1:] if isinstance(o, list)]
    (row,) = rep.agreement([pile], ["dl"])
    assert row["compared"] == len(shifted) and row["agree"] == sum(o == pile["outcomes"][0] for o in shifted)
    made_up = [{"outcomes": [[1], [1], [0], None, [1]]}, {"outcomes": [None, [0], [0], [0], [0]]}]
    (row,) = rep.agreement(made_up, ["dl"])
    assert (row["agree"], row["compared"]) == (2, 3) and row["success_rate"] == 3 / 8


def test_grasp_contrast_counts_within_pile_pairs_by_height():
    import sim_grasp_contrast as gc

    pile = gc.run_pile(seed=3, objects=3, n_grasps=2, actions=["dl"])
    assert [r["k"] for r in pile["rows"]] == list(range(len(pile["rows"]))) and 1 <= len(pile["rows"]) <= 2
    assert all(r["outcomes"][0] in (0, 1) and "z_m" in r for r in pile["rows"] if r.get("held") == 1)

    def grasp(z, *outcomes):
        return {"held": 1, "z_m": z, "outcomes": list(outcomes)}

    made_up = [
        {"rows": [grasp(0.05, 1, 1), grasp(0.02, 0, 1), grasp(0.04, 0, 1), {"held": 2}]},
        {"rows": [grasp(0.01, 1, 0), grasp(0.03, 0, 1)]},
        {"rows": [grasp(0.03, 1, 1)]},
    ]  # one grasp: counted in the rate, not in the pairs
    dl, tfs = gc.contrast(made_up, ["dl", "tfs"])
    assert (dl["wins"], dl["tried"], dl["mixed"], dl["piles"]) == (3, 6, 2, 2)
    assert (dl["pairs"], dl["higher_wins"]) == (3, 2)  # 0.05 over 0.02 and 0.04; 0.03 lost to 0.01
    assert (tfs["wins"], tfs["pairs"], tfs["higher_wins"]) == (5, 1, 1)


def test_a_worn_in_pile_is_labelled_after_its_picks():
    import sim_actions

    pile = sim_actions.run_pile(SimConfig(), 4, 0, 0, ["dl"], wear_in_picks=2)  # this pile draws 2 picks
    assert "skipped" not in pile, pile.get("skipped")
    assert len(pile["wear_in"]) == 2 and {p["action"] for p in pile["wear_in"]} <= {"dl", "tfs"}
    assert pile["objects_left"] == 4 - sum(p["placed"] for p in pile["wear_in"])
    assert [r["action"] for r in pile["records"]] == ["dl"]


def test_a_traced_place_keeps_the_wrist_load_on_the_way():
    import sim_actions

    pile = sim_actions.run_pile(SimConfig(), 3, 0, 1, ["dl"], judge="place", trace_place=True)
    (record,) = pile["records"]
    trace = record["place_load"]
    shares = [sample[0] for sample in trace]
    assert len(trace) > 10 and shares == sorted(shares) and 0 <= shares[0] and shares[-1] <= 1
    assert all(load >= 0 for _, load, _, _ in trace)
    assert trace[-1][2:] != trace[0][2:]  # the gripper moved towards the output bin while it was read


def test_sim_penetration_reports_the_deepest_contacts_of_an_action(capsys):
    import sim_penetration

    sim_penetration.main(["--seed", "12", "--piles", "6:0", "--actions", "dl"])
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[1:]]
    assert len(rows) == 1
    pile, action, outcome, peak_n, any_mm, held_mm = rows[0]
    assert (pile, action) == ("6:0", "dl") and outcome in ("single", "multiple", "dragged", "slipped", "none")
    # the held harness's contacts are among all of them; two cables cannot sink deeper than they are wide
    assert 0.0 < float(held_mm) <= float(any_mm) < 2 * 1000 * SimConfig().cable_radius_max_m
    with pytest.raises(SystemExit):
        sim_penetration.main(["--piles", "6-0"])


def test_nextage_reach_plans_whole_attempts_from_both_starts_and_names_what_stops_them():
    pytest.importorskip("pinocchio")
    pytest.importorskip("toppra")
    import nextage_reach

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
