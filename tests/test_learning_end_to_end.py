"""The learned policy end to end on the fake cell: collect, train (plain and active learning), run."""

import json

import pytest
import torch

from cell.cli import main
from cell.run_log import read_attempts
from core.actions import ACTION_NAMES
from policy.asp_model import load_model
from policy.dataset import Dataset

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


def active_learning(data, out, *args):
    """`cell train --active-learning ARGS` on `data` into `out`: one epoch at first and one per round, on the CPU.
    Returns its exit code."""
    return main(
        ["train", "--data", str(data), "--out", str(out), "--active-learning", "--device", "cpu"]
        + ["--epochs", "1", "--fine-tune-epochs", "1", *args]
    )


# `cell run` of ASP on a fake bin of two, for `fake_run` (tests/conftest.py)
ASP_ON_TWO = ("--objects", "2", "--policy", "asp")


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    data = tmp_path_factory.mktemp("learning") / "data"
    args = ["--objects", "3", "4", "--actions", "cycle", "--attempts", "24", "--out", str(data), "--seed", "7"]
    assert main(["collect", "--backend", "fake", *args]) == 0
    return data


def test_collection_records_every_attempt_with_its_bin_count_and_action(collected):
    dataset = Dataset(collected)
    assert len(dataset) == 24
    assert [r.action for r in dataset] == [ACTION_NAMES[i % 7] for i in range(24)]  # cycled, over tasks
    scenes = dataset.scenes()
    assert len(scenes) >= 3 and all(s.startswith("fake-") for s in scenes)
    for scene in scenes:
        counts = [r.objects for r in dataset if r.scene_id == scene]
        assert counts[0] in (3, 4) and counts == sorted(counts, reverse=True)  # the bin empties
    outcomes = {r.extra["outcome"] for r in dataset}
    assert outcomes <= {"single", "multiple", "dropped", "empty_grasp"}
    assert all(r.success == (r.extra["outcome"] == "single") for r in dataset)
    assert all(dataset.frame(r).depth_m.shape == (r.camera.height_px, r.camera.width_px) for r in dataset)


def test_plain_training_writes_a_checkpoint_report_and_curve_and_resumes(collected, tmp_path):
    out = tmp_path / "plain"
    assert main(["train", "--data", str(collected), "--out", str(out), "--epochs", "1", "--device", "cpu"]) == 0
    model, info = load_model(out / "model.pt")
    assert info["model"]["backbone"] == "compact" and info["train_config"]["epochs"] == 1
    assert 0.0 <= info["metrics"]["val_accuracy"] <= 1.0
    assert (out / "learning_curve.png").stat().st_size > 0 and "validation accuracy" in (out / "report.md").read_text()
    first = json.loads((out / "rounds.json").read_text())["history"]
    assert len(first) == 1
    assert (
        main(["train", "--data", str(collected), "--out", str(out), "--epochs", "2", "--device", "cpu", "--resume"])
        == 0
    )
    history = json.loads((out / "rounds.json").read_text())["history"]
    assert [h["epoch"] for h in history] == [1, 2] and history[0] == first[0]  # epoch 1 was not redone


def test_active_learning_then_the_cell_runs_the_final_model_with_recovery(collected, tmp_path, fake_run):
    out = tmp_path / "al"
    assert active_learning(collected, out, "--rounds", "2") == 0
    for name in ("im.pt", "fm.pt", "round_0.pt", "report.md", "learning_curve.png", "rounds.json"):
        assert (out / name).is_file(), name
    rounds = json.loads((out / "rounds.json").read_text())["rounds"]
    assert rounds[0]["model"] == "IM" and rounds[0]["n_train"] + rounds[0]["n_pool"] > 0
    assert all(rounds[i + 1]["n_train"] > rounds[i]["n_train"] for i in range(len(rounds) - 1))
    assert "S=1" in (out / "report.md").read_text()
    _, fm = load_model(out / "fm.pt")
    assert fm["model"]["backbone"] == "compact"

    summary_path = tmp_path / "summary.json"
    args = ["--objects", "3", "--policy", "asp", "--model", str(out / "fm.pt"), "--recovery", "--seed", "1"]
    assert fake_run(*args, "--summary-json", str(summary_path)) == 0  # its run folder under tmp_path / "runs"
    summary = json.loads(summary_path.read_text())
    assert summary["policy"] == "asp" and summary["recovery"] and summary["attempts"] >= 1
    assert summary["avg_action_complexity"] is not None
    run_dir = next((tmp_path / "runs").iterdir())
    attempts = read_attempts(run_dir)
    assert attempts
    assert all(a["plan"]["reason"].startswith("ASP") for a in attempts)
    assert all((run_dir / a["plan_image"]).is_file() for a in attempts)


def test_without_a_model_path_asp_runs_the_shipped_model_and_says_so_when_it_is_missing(
    tmp_path, capsys, monkeypatch, fake_run
):
    import policy.shipped_models

    assert fake_run(*ASP_ON_TWO) == 0
    (run_dir,) = list((tmp_path / "runs").iterdir())
    assert all(a["plan"]["reason"].startswith("ASP") for a in read_attempts(run_dir))
    monkeypatch.setattr(policy.shipped_models, "SHIPPED_MODELS_DIR", tmp_path / "no-models")
    assert fake_run(*ASP_ON_TWO) == 2
    err = capsys.readouterr().err
    assert "shipped model" in err and "does not exist" in err and "--model PATH" in err


def test_running_asp_with_a_bad_model_is_a_usage_error(tmp_path, capsys, fake_run):
    bad = tmp_path / "bad.pt"
    torch.save({"hello": 1}, bad)
    assert fake_run(*ASP_ON_TWO, "--model", str(bad)) == 2
    assert "not an ASP checkpoint" in capsys.readouterr().err
    assert fake_run(*ASP_ON_TWO, "--model", str(tmp_path / "missing.pt")) == 2
    assert "does not exist" in capsys.readouterr().err


def test_training_on_a_folder_that_is_no_data_set_is_a_usage_error(tmp_path, capsys):
    assert main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "out"), "--epochs", "1"]) == 2
    assert "not a data set" in capsys.readouterr().err


def test_active_learning_resumes_where_it_stopped(collected, tmp_path):
    out = tmp_path / "al"
    assert active_learning(collected, out, "--rounds", "0") == 0  # the initial model only: FM is IM
    first = json.loads((out / "rounds.json").read_text())
    assert [r["model"] for r in first["rounds"]] == ["IM"] and (out / "fm.pt").is_file()
    assert active_learning(collected, out, "--rounds", "1", "--resume") == 0
    again = json.loads((out / "rounds.json").read_text())
    assert again["history"][0] == first["history"][0]  # IM was not trained again
    assert again["rounds"][0]["n_train"] == first["rounds"][0]["n_train"]
    assert len(again["rounds"]) <= 2 and all(h["round"] <= 1 for h in again["history"])


def test_p_thld_is_the_checkpoints_own_unless_a_number_is_given(tmp_path):
    from cell.config import load_config

    assert load_config().policy.p_thld == "model"
    path = tmp_path / "cell.toml"
    path.write_text("[policy]\np_thld = 0.7\n")
    assert load_config(path).policy.p_thld == 0.7


@pytest.mark.parametrize(
    "text, message",
    [
        ("[policy]\np_thld = 1.5\n", "policy.p_thld"),
        ("[policy]\np_thld = 'auto'\n", "policy.p_thld"),
        ("[policy]\np_thld = true\n", "'policy.p_thld' must be a finite number or a string"),
        ("[policy]\ndevice = 'tpu'\n", "policy.device"),
        ("[policy]\nbackbone = 'vgg'\n", "policy.backbone"),
        ("[policy]\ntie_break = 'height'\n", "policy.tie_break"),
    ],
)
def test_learned_policy_settings_are_checked(text, message, rejects_file):
    from cell.config import ConfigError, load_config

    rejects_file(load_config, "cell.toml", text, ConfigError, message)
