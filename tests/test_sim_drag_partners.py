"""research/sim_drag_partners.py's pairing of harnesses with whether they came out along, on made-up piles."""

from __future__ import annotations

from research import sim_drag_partners

PILES = [
    {
        "partners": {"1": {"linking": 1.2, "contacts": 3}, "2": {"linking": 0.1, "contacts": 0}},
        "actions": {
            "dl": {"outcome": "multiple", "success": False, "came_out": [1]},
            "tfs": {"outcome": "single", "success": True, "came_out": []},
        },
    },
    {
        "partners": {"0": {"linking": 0.2, "contacts": 1}},
        "actions": {"dl": {"outcome": "unjudged", "error": "diverged"}},
    },
    {"objects": 6, "skipped": "no grasp held one harness"},
]


def test_every_other_harness_of_a_judged_pile_is_one_pair_marked_by_whether_it_came_out():
    rows, came_out = sim_drag_partners.pairs(PILES, "dl")
    assert rows == [{"linking": 1.2, "contacts": 3}, {"linking": 0.1, "contacts": 0}]  # the unjudged pile is left out
    assert came_out == [True, False]
    assert sim_drag_partners.pairs(PILES, "tfs")[1] == [False, False]


def test_the_report_counts_failures_and_what_the_dragged_harnesses_touched(capsys):
    sim_drag_partners.report(PILES, ["dl", "tfs"])
    out = capsys.readouterr().out
    assert "2 piles with a grasp of one harness (1 skipped)" in out
    assert "dl: 1 failed picks, 1 harnesses came out along, of 2 pairs; linking AUC 1.000  contacts AUC 1.000" in out
    assert "1 touched the held one (100 %), 1 wound about it by more than 1 (100 %)" in out
    assert "tfs: 0 failures, no harness came out along" in out
