"""benchmarks/offline_policy.py: Module III's choices on held-out fully labelled scenes, scored by their labels."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import offline_policy  # noqa: E402
from cell.datagen import JobSpec, run_datagen  # noqa: E402


def test_models_and_baselines_are_scored_on_the_held_out_scenes(tmp_path, capsys):
    from policy.asp_model import AspNet, save_checkpoint
    run_datagen(JobSpec(scenes=4, objects_min=3, objects_max=3, seed=515), tmp_path / "data", workers=1,
                progress=lambda line: None)
    torch.manual_seed(0)
    model = save_checkpoint(tmp_path / "m.pt", AspNet("compact"))  # untrained: its choices mean nothing
    offline_policy.main(["--data", str(tmp_path / "data"), "--model", f"m={model}", "--p-thld", "0.0", "1.0",
                         "--validation-fraction", "0.5"])
    out = capsys.readouterr().out
    held_out = int(re.match(r"(\d+) held-out", out).group(1))
    assert held_out >= 1
    rates = {name.strip(): float(rate) for name, rate in re.findall(r"^(.{24}) +([\d.]+) %", out, re.M)}
    assert rates["m p_thld 0"] == rates["always dl"]  # every score passes: the cheapest action
    assert rates["m p_thld 1"] == rates["always tfs"]  # none passes: the fallback
    assert all(rate <= rates["oracle (cheapest win)"] for rate in rates.values())


def test_a_data_set_without_full_labels_is_refused(tmp_path):
    (tmp_path / "index.jsonl").write_text("")
    with pytest.raises(SystemExit, match="no held-out scene"):
        offline_policy.main(["--data", str(tmp_path)])
