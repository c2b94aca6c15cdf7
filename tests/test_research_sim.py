"""research/ sim probes: sim_render draws one action of a pile; sim_compare pairs two sim_actions runs;
sim_label_repeatability compares shifted grasps; sim_penetration reports the deepest contacts of an action."""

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


def test_sim_render_draws_a_contact_sheet_of_one_action(tmp_path):
    from research import sim_render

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
            "-m",
            "research.sim_render",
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
        cwd=ROOT,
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


def test_two_runs_are_compared_on_the_piles_they_share(tmp_path):
    from research.sim_compare import compare, load_outcomes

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
    from research import sim_label_repeatability as rep

    pile = rep.run_pile(seed=3, objects=3, shift_m=0.002, actions=["dl"])
    assert len(pile["outcomes"]) == 5 and pile["outcomes"][0] in ([0], [1])
    # the same outcomes as a hand count of the pile's shifted grasps against its nominal one
    shifted = [o for o in pile["outcomes"][1:] if isinstance(o, list)]
    (row,) = rep.agreement([pile], ["dl"])
    assert row["compared"] == len(shifted) and row["agree"] == sum(o == pile["outcomes"][0] for o in shifted)
    made_up = [{"outcomes": [[1], [1], [0], None, [1]]}, {"outcomes": [None, [0], [0], [0], [0]]}]
    (row,) = rep.agreement(made_up, ["dl"])
    assert (row["agree"], row["compared"]) == (2, 3) and row["success_rate"] == 3 / 8


def test_sim_penetration_reports_the_deepest_contacts_of_an_action(capsys):
    from research import sim_penetration

    sim_penetration.main(["--seed", "12", "--piles", "6:0", "--actions", "dl"])
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[1:]]
    assert len(rows) == 1
    pile, action, outcome, peak_n, any_mm, held_mm = rows[0]
    assert (pile, action) == ("6:0", "dl") and outcome in ("single", "multiple", "dragged", "slipped", "none")
    # the held harness's contacts are among all of them; two cables cannot sink deeper than they are wide
    assert 0.0 < float(held_mm) <= float(any_mm) < 2 * 1000 * SimConfig().cable_radius_max_m
    with pytest.raises(SystemExit):
        sim_penetration.main(["--piles", "6-0"])
