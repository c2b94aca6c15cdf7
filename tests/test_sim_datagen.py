"""Fully labelled simulated data: all seven actions per scene and grasp, labels consistent, deterministic,
resumable without duplicates, loadable for training; the early judgement against the full place; Ray."""

from __future__ import annotations

import json
import math
import os
import shutil

import numpy as np
import pytest

from cell.datagen import LOG_NAME, JobSpec, run_datagen
from cell.sim_protocol import BIN, CAMERA, HAND, close_on, full_label, run_action, run_actions
from core.actions import ACTION_NAMES, action_by_name
from hal.sim import SimConfig, build_sim_backend
from hal.sim.handmade import as_placements, ring
from policy.dataset import INDEX_NAME, Dataset
from policy.plan import GraspCandidate

SEED = 4242


def small_job(scenes=2, **kw) -> JobSpec:
    return JobSpec(scenes=scenes, objects_min=3, objects_max=3, seed=SEED, **kw)


def quiet(line: str) -> None:
    pass


def rows(root) -> list[tuple]:
    """What a data set says, without its random sample ids and timestamps."""
    return sorted(
        (r.scene_id, r.action, r.success, r.grasp.u_px, r.grasp.v_px, r.objects, r.extra["label"], r.extra["outcome"])
        for r in Dataset(root)
    )


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    root = tmp_path_factory.mktemp("datagen")
    summary = run_datagen(small_job(), root, workers=1, progress=quiet)
    return root, summary


def test_every_scene_has_all_seven_actions_and_a_consistent_full_label(generated):
    root, summary = generated
    data = Dataset(root)
    assert summary.scenes_done + summary.scenes_skipped == 2 and summary.scenes_done >= 1
    assert len(data) == 7 * summary.scenes_done == summary.samples
    for scene in data.scenes():
        records = [r for r in data if r.scene_id == scene]
        assert sorted(r.action for r in records) == sorted(ACTION_NAMES)
        assert {r.source for r in records} == {"sim"} and {r.objects for r in records} == {3}
        successes = {r.action: r.success for r in records}
        for r in records:
            assert r.extra["successes"] == {a: int(s) for a, s in successes.items()}
            assert r.extra["label"] == full_label([{"action": a, "success": s} for a, s in successes.items()])
            assert r.extra["outcome"] == "single" if r.success else r.extra["outcome"] != "single"
            assert (r.extra["slipped_in"] is not None) is (r.extra["outcome"] == "slipped")
        winners = [a for a in ACTION_NAMES if successes[a]]
        label = records[0].extra["label"]
        assert label == (min(winners, key=lambda a: action_by_name(a).complexity) if winners else None)
        # one grasp and the frame captured before it, shared by the seven samples
        assert len({(r.grasp.u_px, r.grasp.v_px, r.grasp.angle_image_rad) for r in records}) == 1
        first = data.frame(records[0]).depth_m
        assert np.array_equal(first, data.frame(records[-1]).depth_m, equal_nan=True)
        assert np.isfinite(first).mean() > 0.9
        # the sim-only features of the held harness, measured once before the actions, on every sample
        held = records[0].extra["held"]
        assert set(held) == {"contacts", "touching_harnesses", "covered_share", "linking_sum", "linking_max"}
        assert all(r.extra["held"] == held for r in records) and 0.0 <= held["covered_share"] <= 1.0
        assert 0.0 <= held["linking_max"] <= held["linking_sum"]
        assert 0 <= held["touching_harnesses"] <= 2 and held["contacts"] >= held["touching_harnesses"]
    log = [json.loads(line) for line in (root / LOG_NAME).read_text().splitlines()]
    assert sorted(e["scene_id"] for e in log) == sorted({f"sim-training-s{SEED}", f"sim-training-s{SEED + 1}"})


def test_a_rerun_continues_without_duplicates_and_a_torn_scene_is_completed_identically(generated, tmp_path):
    root, summary = generated
    before = rows(root)
    again = run_datagen(small_job(), root, workers=1, progress=quiet)
    assert (again.scenes_done, again.samples, again.scenes_resumed) == (0, 0, 2)
    assert rows(root) == before
    # a writer killed in the middle of a scene: three samples and the scene's log line lost, a torn line left
    copy = tmp_path / "copy"
    shutil.copytree(root / "images", copy / "images")
    lines = (root / INDEX_NAME).read_bytes().splitlines(keepends=True)
    scene = json.loads(lines[-1])["scene_id"]
    (copy / INDEX_NAME).write_bytes(b"".join(lines[:-3]) + lines[-3][:20])
    log = (root / LOG_NAME).read_text().splitlines()
    (copy / LOG_NAME).write_text("\n".join(e for e in log if json.loads(e)["scene_id"] != scene) + "\n")
    resumed = run_datagen(small_job(), copy, workers=1, progress=quiet)
    assert (resumed.scenes_done, resumed.samples) == (1, 3)
    assert rows(copy) == before  # the same samples again, recomputed from the seed: deterministic


def test_a_seed_gives_the_same_data_in_other_processes_with_two_workers(generated, tmp_path):
    root, _ = generated
    again = run_datagen(small_job(), tmp_path, workers=2, progress=quiet)
    assert again.samples == len(Dataset(root))
    assert rows(tmp_path) == rows(root)
    first = lambda d: Dataset(d).frame(sorted(Dataset(d), key=lambda r: (r.scene_id, r.action))[0]).depth_m  # noqa: E731
    assert np.array_equal(first(tmp_path), first(root), equal_nan=True)
    pids = {json.loads(line)["pid"] for line in (tmp_path / LOG_NAME).read_text().splitlines()}
    assert os.getpid() not in pids


def test_contrast_grasps_label_other_grasps_of_the_same_pile_and_resume_by_grasp(tmp_path):
    job = small_job(scenes=1, contrast_grasps=2, contrast_actions=("dl", "tfs"))
    summary = run_datagen(job, tmp_path, workers=1, progress=quiet)
    assert summary.scenes_done == 1
    data = Dataset(tmp_path)
    main = [r for r in data if not r.extra.get("contrast")]
    others = [r for r in data if r.extra.get("contrast")]
    assert sorted(r.action for r in main) == sorted(ACTION_NAMES) and "label" in main[0].extra
    assert others and len(others) % 2 == 0 and summary.samples == len(data) == 7 + len(others)
    ranks = {r.extra["grasp_rank"] for r in others}
    assert main[0].extra["grasp_rank"] not in ranks and len(ranks) == len(others) // 2 <= 2
    frame = data.frame(main[0]).depth_m
    for rank in ranks:
        rows_of = [r for r in others if r.extra["grasp_rank"] == rank]
        assert sorted(r.action for r in rows_of) == ["dl", "tfs"] and "label" not in rows_of[0].extra
        assert rows_of[0].extra["successes"] == {r.action: int(r.success) for r in rows_of}
        assert (rows_of[0].grasp.u_px, rows_of[0].grasp.v_px) != (main[0].grasp.u_px, main[0].grasp.v_px)
        assert {r.scene_id for r in rows_of} == {main[0].scene_id}  # one pile: one side of the split
        assert np.array_equal(data.frame(rows_of[0]).depth_m, frame, equal_nan=True)
    log = json.loads((tmp_path / LOG_NAME).read_text())
    assert sorted(c["rank"] for c in log["contrast"]) == sorted(ranks)
    again = run_datagen(job, tmp_path, workers=1, progress=quiet)
    assert (again.scenes_done, again.samples, len(Dataset(tmp_path))) == (0, 0, len(data))


def test_contrast_actions_must_be_actions():
    with pytest.raises(ValueError, match="contrast actions must be some of"):
        small_job(contrast_grasps=1, contrast_actions=("pull",))
    with pytest.raises(ValueError, match="contrast grasps must be >= 0"):
        small_job(contrast_grasps=-1)


def test_wear_in_picks_work_the_pile_before_it_is_labelled(tmp_path):
    job = JobSpec(scenes=1, objects_min=4, objects_max=4, seed=4245, wear_in_picks=2)  # this seed draws 2 picks
    summary = run_datagen(job, tmp_path, workers=1, progress=quiet)
    log = json.loads((tmp_path / LOG_NAME).read_text())
    if log["status"] != "ok":
        pytest.fail(f"the worn-in scene was not labelled: {log}")
    picks = log["wear_in"]
    assert len(picks) == 2 and {p["action"] for p in picks} <= {"dl", "tfs"}
    data = Dataset(tmp_path)
    assert sorted(r.action for r in data) == sorted(ACTION_NAMES) and summary.scenes_done == 1
    # what the picks delivered left the bin: the samples count the harnesses still in it
    assert {r.objects for r in data} == {4 - sum(p["placed"] for p in picks)}
    assert {r.scene_id for r in data} == {"sim-training-s4245-w2"}  # not the fresh pile of the same seed
    assert all(r.extra["wear_in"] == picks for r in data)
    again = run_datagen(job, tmp_path, workers=1, progress=quiet)
    assert (again.scenes_done, again.samples) == (0, 0)
    with pytest.raises(ValueError, match="wear-in actions must be some of"):
        small_job(wear_in_picks=1, wear_in_actions=("yank",))
    with pytest.raises(ValueError, match="wear-in picks must be >= 0"):
        small_job(wear_in_picks=-1)


def test_a_killed_run_stops_as_ctrl_c_does_and_a_rerun_goes_on(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "data"
    command = [
        sys.executable,
        "-m",
        "cell.cli",
        "datagen",
        "--out",
        str(out),
        "--scenes",
        "50",
        "--objects",
        "3",
        "3",
        "--seed",
        str(SEED),
        "--workers",
        "2",
    ]
    run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 300
    while not ((out / LOG_NAME).is_file() and (out / LOG_NAME).read_text().count("\n") >= 1):
        assert run.poll() is None and time.monotonic() < deadline, "no scene finished"
        time.sleep(0.2)
    run.send_signal(signal.SIGTERM)
    printed, _ = run.communicate(timeout=120)
    assert run.returncode == 0, printed
    assert "datagen: stopped; rerun the same command to go on" in printed and "Traceback" not in printed
    done = len((out / LOG_NAME).read_text().splitlines())
    assert 1 <= done < 50
    assert run_datagen(small_job(scenes=done + 1), out, workers=1, progress=quiet).scenes_resumed == done


def test_a_second_writer_on_the_same_folder_is_refused(generated):
    from cell.datagen.records import lock_folder as _lock

    root, _ = generated
    held = _lock(root)
    try:
        with pytest.raises(RuntimeError, match="another datagen run"):
            run_datagen(small_job(), root, workers=1, progress=quiet)
    finally:
        held.close()
    assert run_datagen(small_job(), root, workers=1, progress=quiet).scenes_resumed == 2  # free again


def test_the_data_set_prepares_for_training(generated):
    from policy.training import prepare_samples, usable

    root, _ = generated
    data = Dataset(root)
    prepared = prepare_samples(data, usable(data.records))
    assert len(prepared) == len(data)
    assert tuple(prepared.images.shape) == (len(data), 224, 224)
    assert prepared.labels.tolist() == [float(r.success) for r in data]
    assert ((prepared.grasps >= 0) & (prepared.grasps <= 1)).all()


def test_training_on_full_labels_records_the_threshold_the_cell_then_uses(generated, tmp_path):
    from policy.asp_model import AspNet, save_checkpoint
    from policy.asp_policy import DEFAULT_P_THLD, AspScorer
    from policy.threshold import THRESHOLD_GRID
    from policy.training import TrainConfig, train_supervised

    root, summary = generated
    if summary.scenes_done < 2:
        pytest.skip("needs two scenes: one to train on, one to hold out")
    row = train_supervised(
        root, tmp_path, TrainConfig(epochs=1, validation_fraction=0.5, device="cpu", threads=1), progress=quiet
    )
    threshold = row["threshold"]
    assert threshold["scenes"] == 1 and threshold["p_thld"] in THRESHOLD_GRID
    assert [f["name"] for f in threshold["figures"]] == [f"p_thld {p:g}" for p in THRESHOLD_GRID]
    assert "fully labelled validation scenes" in (tmp_path / "report.md").read_text()
    scorer = AspScorer.from_checkpoint(tmp_path / "model.pt", device="cpu")
    assert scorer.p_thld_for("model") == threshold["p_thld"]
    assert scorer.p_thld_for(0.7) == 0.7  # a number in the config wins
    bare = AspScorer.from_checkpoint(save_checkpoint(tmp_path / "bare.pt", AspNet("compact")), device="cpu")
    assert bare.tuned_p_thld is None and bare.p_thld_for("model") == DEFAULT_P_THLD
    # logical samples (and active learning's queries) are judged at the model's own threshold unless one is given
    assert row["p_thld"] == threshold["p_thld"]
    given = train_supervised(
        root,
        tmp_path / "given",
        TrainConfig(epochs=1, validation_fraction=0.5, device="cpu", threads=1, p_thld=0.65),
        progress=quiet,
    )
    assert given["p_thld"] == 0.65


def test_shared_action_prefixes_replay_the_independent_runs_exactly():
    backend = build_sim_backend(SimConfig(), CAMERA, BIN, HAND, 3, SEED)
    backend.connect()
    backend.wrist.set_bias()
    world = backend.world
    top = max(range(3), key=lambda i: world.segment_ends(i)[0][:, 2].max())
    assert close_on(backend, _candidate_on(world, top)) == 1
    pose = world.tcp
    saved = backend.snapshot()
    names = ["hs", "dl", "h", "fs"]  # h continues from hs's helix, hs from dl's lift
    shared = run_actions(backend, pose, names, judge="settled", share_prefixes=True)
    backend.restore(saved)
    alone = run_actions(backend, pose, names, judge="settled", share_prefixes=False)
    keep = ("action", "success", "outcome", "hold_n", "peak_n", "settled_at", "action_sim_s")
    assert [{k: r.get(k) for k in keep} for r in shared] == [{k: r.get(k) for k in keep} for r in alone]


@pytest.mark.parametrize("limit_n, slipped_in", [(0.15, "lift"), (8.0, None)])
def test_a_record_says_in_which_phase_the_grip_slipped(limit_n, slipped_in):
    backend = build_sim_backend(SimConfig(grip_force_limit_n=limit_n), CAMERA, BIN, HAND, 3, SEED)
    backend.connect()
    backend.wrist.set_bias()
    world = backend.world
    top = max(range(3), key=lambda i: world.segment_ends(i)[0][:, 2].max())
    assert close_on(backend, _candidate_on(world, top)) == 1
    record = run_action(backend, world.tcp, "dl", judge="settled")
    assert record["slipped_in"] == slipped_in  # 0.15 N is less than a harness weighs: it slips as it rises
    assert (record["outcome"] == "slipped") is (slipped_in is not None)


def _candidate_on(world, index) -> GraspCandidate:
    """A grasp across harness `index` at its highest segment, tips on the centre line."""
    starts, ends = world.segment_ends(index)
    k = int(np.argmax(starts[:, 2]))
    p, axis = (starts[k] + ends[k]) / 2, ends[k] - starts[k]
    yaw = math.atan2(axis[1], axis[0]) + math.pi / 2
    return GraspCandidate(0, 0, 0.0, 1.0, float(p[0]), float(p[1]), float(p[2]), yaw)


R = 0.0045
# rings that keep their shape when lifted, so a link holds; 4 cm segments keep these small rings round (at the
# default 6 cm a 7 cm ring is a heptagon: the link still holds, but the carried ring swings past the place's end)
STIFF = SimConfig(bending_stiffness_nm2=0.02, segment_length_m=0.04)


@pytest.mark.parametrize("linked", [True, False])
def test_the_settled_judgement_agrees_with_the_place_on_a_hooked_and_a_free_ring(linked):
    a = ring((0.45, 0.065, R), 0.08, turns=1.06, start_rad=math.pi / 2, arch_m=2 * R + 0.005, arch_at_rad=0.0)
    b = ring((0.53, 0.065, R + 0.071), 0.07, turns=1.06, plane="xz") if linked else ring((0.63, 0.16, R), 0.07)
    backend = build_sim_backend(STIFF, CAMERA, BIN, HAND, 0, 0)
    backend.load_scene(as_placements(a, b))
    backend.connect()
    backend.wrist.set_bias()
    starts, ends = backend.world.segment_ends(0)
    k = int(np.argmin(np.linalg.norm((starts + ends)[:, :2] / 2 - (0.37, 0.065), axis=1)))
    p, axis = (starts[k] + ends[k]) / 2, ends[k] - starts[k]
    candidate = GraspCandidate(
        0, 0, 0.0, 1.0, float(p[0]), float(p[1]), float(p[2]), math.atan2(axis[1], axis[0]) + math.pi / 2
    )
    assert close_on(backend, candidate) == 1
    record = run_action(backend, backend.world.tcp, "dl", judge="place", measure=True)
    assert record["success"] is (not linked)
    assert record["settled_success"] is record["success"]
    if not linked:  # settled before the place ended: the early stop saves time. A hooked ring carried along
        # on the held one crosses the walls only as the place reaches the output bin, so it may not be
        assert record["settled_at"] is not None


def test_the_same_job_runs_as_ray_tasks_on_a_local_instance(generated, tmp_path):
    pytest.importorskip("ray")
    root, _ = generated
    summary = run_datagen(small_job(scenes=1), tmp_path, ray_address="local", progress=quiet)
    assert summary.scenes_done + summary.scenes_skipped == 1
    assert rows(tmp_path) == [row for row in rows(root) if row[0] == f"sim-training-s{SEED}"]
    pids = {json.loads(line)["pid"] for line in (tmp_path / LOG_NAME).read_text().splitlines()}
    assert os.getpid() not in pids  # computed in a Ray worker, written here


def test_the_held_features_benchmark_reads_one_row_per_scene_and_scores_by_rank(generated, capsys):
    from research import held_features

    root, summary = generated
    rows = held_features.scene_table(Dataset(root))
    assert len(rows) == summary.scenes_done and all(len(r["successes"]) == 7 for r in rows)
    assert held_features.main(["--data", str(root)]) == 0
    out = capsys.readouterr().out
    assert "held (physics only)\n" in out and "seen (depth image" in out and "dl fails where tfs works" in out
    table = held_features.auc_table(rows, held_features.SEEN_FEATURES)
    assert set(table) == {*ACTION_NAMES, held_features.DL_WHERE_TFS_WORKS}
    assert table["dl"][0] == sum(1 for r in rows if not r["successes"]["dl"])
    share, chosen, blind = held_features.choice_by_feature(rows, "grasp_height_m", 1.0)
    assert share == 1.0 and chosen == blind == np.mean([r["successes"]["tfs"] for r in rows])
    features = held_features.seen_features(Dataset(root), Dataset(root).records[0])
    assert 0.0 < features["filled_share"] < 1.0 and 0.0 < features["grasp_height_m"] < 0.12
    # the AUC is the share of (failure, success) pairs ordered the failure's way, ties half
    assert held_features.failure_auc([3, 2, 1, 0], [True, True, False, False]) == 1.0
    assert held_features.failure_auc([1, 1, 0], [True, False, False]) == 0.75
    assert held_features.failure_auc([1, 2], [False, False]) is None
