import json

import pytest

from cell.run_log import read_attempts

SUMMARY_KEYS = {
    "attempts",
    "successes",
    "success_rate",
    "pph",
    "avg_action_complexity",
    "objects_left",
    "sim_time_s",
    "wall_time_s",
}


@pytest.mark.parametrize("objects", [5, 10])
def test_tree_empties_a_fake_bin(objects, tmp_path, run_cell, small_config):
    result, backend = run_cell(small_config(objects=objects, policy="tfs"), seed=1, tmp_path=tmp_path)
    s = result.summary
    assert result.fault is None, s["stop_reason"]
    assert s["stop_reason"].startswith("bin empty")
    assert s["objects_left"] == 0 and backend.referee.objects_in_bin() == 0
    assert s["successes"] + sum(r["placed_count"] or 0 for r in result.records if r["outcome"] == "multiple") == objects
    assert s["attempts"] == len(result.records) == len(read_attempts(tmp_path / "run"))
    assert s["pph"] > 0 and s["sim_time_s"] > 0
    assert all((tmp_path / "run" / r["plan_image"]).is_file() for r in result.records)
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == s


def test_randomized_task_reloads_the_bin_after_every_pick(tmp_path, run_cell, small_config):
    config = small_config(objects=8, policy="dl", kind="randomized", max_attempts=4)
    result, backend = run_cell(config, seed=2, tmp_path=tmp_path)
    assert result.fault is None
    assert result.summary["attempts"] == 4 and result.summary["stop_reason"].startswith("attempt limit")
    assert all(r["objects_left"] is not None for r in result.records)
    assert backend.referee.objects_in_bin() == 8


def test_recovery_puts_entangled_harnesses_back(tmp_path, run_cell, small_config):
    # DL leaves many harnesses entangled; with recovery they go back instead of out as a bundle.
    result, backend = run_cell(
        small_config(objects=12, policy="dl", recovery=True, max_attempts=15), seed=3, tmp_path=tmp_path
    )
    assert result.fault is None
    outcomes = [r["outcome"] for r in result.records]
    assert "recovered" in outcomes
    for r in result.records:
        if r["outcome"] == "recovered":
            assert r["force_verdict"] == "entangled" and r["placed_count"] == 0
    # every put-back is followed by the move clear of the bin, before the next capture and approach
    kinds = [kind for _, kind in backend.arm.motion_log]
    after_recover = [kinds[i + 1] if i + 1 < len(kinds) else None for i, k in enumerate(kinds) if k == "recover"]
    assert after_recover and set(after_recover) == {"home"}


def test_same_seed_same_run(run_cell, small_config):
    a, _ = run_cell(small_config(objects=5, policy="rand"), seed=7)
    b, _ = run_cell(small_config(objects=5, policy="rand"), seed=7)

    # cell time includes measured planning time (wall clock), so it differs by milliseconds
    def strip(records):
        return [{k: v for k, v in r.items() if k not in ("plan_image", "cell_time_s")} for r in records]

    assert strip(a.records) == strip(b.records)


def test_cli_run_writes_summary_json(tmp_path, capsys, fake_run):
    out = tmp_path / "summary.json"
    args = ["--task", "consecutive", "--objects", "3", "--policy", "tfs", "--seed", "4", "--summary-json", str(out)]
    assert fake_run(*args) == 0
    summary = json.loads(out.read_text())
    assert SUMMARY_KEYS <= summary.keys()
    assert summary["policy"] == "tfs" and summary["objects"] == 3
    printed = capsys.readouterr().out
    assert "attempt 1:" in printed  # plain line output when not a terminal


def test_attempt_listeners_see_every_finished_attempt_with_its_frame_and_plan(small_config):
    seen = []
    from cell.experiment import run_task

    result, _ = run_task(
        small_config(objects=4, policy="dl"),
        seed=2,
        attempt_listeners=[lambda record, frame, plan: seen.append((record, frame, plan))],
    )
    assert [r["attempt"] for r, _, _ in seen] == [r["attempt"] for r in result.records]
    for record, frame, plan in seen:
        frame.validate()
        assert plan.action.name == record["plan"]["action"] == "dl"
