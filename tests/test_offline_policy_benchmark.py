"""benchmarks/offline_policy.py: Module III's choices on held-out fully labelled scenes, scored by their labels;
research/offline_grasp_choice.py: the grasp each chooser takes among a pile's labelled grasps."""

from __future__ import annotations

import re

import pytest
import torch

from benchmarks import offline_policy
from cell.datagen import JobSpec, run_datagen


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    """Four fully labelled scenes, shared by the tests that only read them."""
    root = tmp_path_factory.mktemp("labelled")
    run_datagen(JobSpec(scenes=4, objects_min=3, objects_max=3, seed=515), root, workers=1, progress=lambda line: None)
    return root


def test_models_and_baselines_are_scored_on_the_held_out_scenes(labelled, tmp_path, capsys):
    from policy.asp_model import AspNet, save_checkpoint

    torch.manual_seed(0)
    model = save_checkpoint(tmp_path / "m.pt", AspNet("compact"))  # untrained: its choices mean nothing
    offline_policy.main(
        ["--data", str(labelled), "--model", f"m={model}", "--p-thld", "0.0", "1.0", "--validation-fraction", "0.5"]
    )
    out = capsys.readouterr().out
    held_out = int(re.match(r"(\d+) held-out", out).group(1))
    assert held_out >= 1
    rates = {name.strip(): float(rate) for name, rate in re.findall(r"^(.{24}) +([\d.]+) %", out, re.M)}
    assert rates["m p_thld 0"] == rates["always dl"]  # every score passes: the cheapest action
    assert rates["m p_thld 1"] == rates["always tfs"]  # none passes: the fallback
    assert all(rate <= rates["oracle (cheapest win)"] for rate in rates.values())


def test_a_retuned_copy_records_the_rules_pick_and_keeps_the_weights(labelled, tmp_path, capsys):
    from policy.asp_model import AspNet, read_checkpoint, save_checkpoint
    from policy.asp_policy import AspScorer

    torch.manual_seed(0)
    model = save_checkpoint(tmp_path / "m.pt", AspNet("compact"), metrics={"threshold": {"p_thld": 0.123}})
    args = ["--data", str(labelled), "--validation-fraction", "0.99", "--model", f"m={model}"]
    with pytest.raises(SystemExit, match="exactly one --model"):
        offline_policy.main(args + [f"n={model}", "--save-retuned", str(tmp_path / "r.pt")])
    offline_policy.main(args + ["--save-retuned", str(tmp_path / "r.pt")])
    pick = float(
        re.search(r"m: the rule \(policy.threshold\) picks p_thld ([\d.]+) on these", capsys.readouterr().out).group(1)
    )
    assert AspScorer.from_checkpoint(tmp_path / "r.pt", device="cpu").tuned_p_thld == pick
    source, copy = read_checkpoint(model), read_checkpoint(tmp_path / "r.pt")
    assert copy["metrics"]["threshold"]["previous"] == {"p_thld": 0.123}
    assert copy["metrics"]["threshold"]["data"] == str(labelled)
    assert source["metrics"]["threshold"] == {"p_thld": 0.123}  # the source is left as it was
    assert all(torch.equal(source["state_dict"][k], v) for k, v in copy["state_dict"].items())


def test_a_data_set_without_full_labels_is_refused(tmp_path):
    (tmp_path / "index.jsonl").write_text("")
    with pytest.raises(SystemExit, match="no held-out scene"):
        offline_policy.main(["--data", str(tmp_path)])


def test_grasp_choice_scores_count_right():
    from research import offline_grasp_choice as g

    assert g.roc_auc([0.9, 0.8, 0.1], [1, 0, 0]) == 1.0
    assert g.roc_auc([0.1, 0.8, 0.9], [1, 0, 0]) == 0.0
    assert g.roc_auc([0.5, 0.5], [1, 0]) == 0.5
    assert g.roc_auc([0.5, 0.4], [1, 1]) != g.roc_auc([0.5, 0.4], [1, 1])  # NaN: one class only
    # pile 1: the success scored above both failures; pile 2: below its failure; pile 3: no pair
    share, pairs = g.within_pile_pairs([[0.9, 0.2, 0.3], [0.1, 0.7], [0.4, 0.6]], [[1, 0, 0], [1, 0], [1, 1]])
    assert (share, pairs) == (2 / 3, 3)
    assert g.chosen_success([[0.9, 0.2], [0.1, 0.7]], [[True, False], [True, False]]) == 0.5


def test_grasp_choice_runs_on_contrast_piles(tmp_path, capsys):
    from policy.asp_model import AspNet, save_checkpoint
    from research import offline_grasp_choice

    run_datagen(
        JobSpec(scenes=2, objects_min=3, objects_max=3, seed=515, contrast_grasps=2),
        tmp_path / "data",
        workers=1,
        progress=lambda line: None,
    )
    torch.manual_seed(0)
    model = save_checkpoint(tmp_path / "m.pt", AspNet("compact-local"))  # untrained: its choices mean nothing
    offline_grasp_choice.main(
        ["--data", str(tmp_path / "data"), "--model", f"m={model}", "--validation-fraction", "0.99"]
    )
    out = capsys.readouterr().out
    piles = int(re.match(r"(\d+) held-out piles", out).group(1))
    assert piles >= 1
    rates = {name: float(rate) for name, rate in re.findall(r"^(\w+) +([\d.]+) %", out, re.M)}
    assert set(rates) == {"mean", "oracle", "fge", "highest", "m"}
    assert all(rate <= rates["oracle"] for rate in rates.values())
    # without contrast grasps there is nothing to choose between
    (tmp_path / "none").mkdir()
    (tmp_path / "none" / "index.jsonl").write_text("")
    with pytest.raises(SystemExit, match="two or more grasps"):
        offline_grasp_choice.main(["--data", str(tmp_path / "none"), "--validation-fraction", "0.99"])
