"""`cell bench`: the Table V protocol, its table, CSV and plot, on a tiny protocol that runs in seconds."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest
import torch

from cell.bench import Method, Protocol, Setting
from cell.bench import protocol as bench
from cell.bench import records as bench_records
from cell.cli import main
from cell.config import CellConfig, ConfigError
from cell.experiment import fake_cell_config
from cell.metrics import wilson_interval

TINY_SETTINGS = (Setting("consecutive", 2, 2, max_attempts=2), Setting("randomized", 3, 5, max_attempts=3))


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    """Untrained compact ASP checkpoints: they load and plan like trained ones (the scores mean nothing)."""
    from policy.asp_model import AspNet, save_checkpoint

    folder = tmp_path_factory.mktemp("models")
    torch.manual_seed(0)
    return save_checkpoint(folder / "im.pt", AspNet("compact")), save_checkpoint(folder / "fm.pt", AspNet("compact"))


@pytest.fixture(scope="module")
def tiny_result(checkpoints, tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    protocol = Protocol("tiny", TINY_SETTINGS, (0, 1))
    lines = []
    result = bench.run_bench(protocol, fake_cell_config(), out, *checkpoints, workers=1, emit=lines.append)
    return result, lines


def fake_config() -> CellConfig:
    return fake_cell_config()


def markdown_cells(text: str) -> dict[tuple[str, str], str]:
    """{(method, column header): cell} of the first table of table.md (our rows and the paper's)."""
    table = text.split("\n\n")[2].splitlines()
    header = [c.strip() for c in table[0].strip("|").split("|")]
    cells = {}
    for line in table[2:]:
        values = [c.strip() for c in line.strip("|").split("|")]
        for column, value in zip(header[1:], values[1:]):
            cells[(values[0], column)] = value
    return cells


def bench_cli(out, *args: str) -> int:
    """`cell bench --backend fake --quick --out OUT ARGS`. Returns its exit code."""
    return main(["bench", "--backend", "fake", "--quick", "--out", str(out), *args])


def read_csv(path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_every_method_and_setting_is_in_the_csv_and_the_markdown_and_they_agree(tiny_result):
    result, _ = tiny_result
    rows = read_csv(result.out_dir / "table.csv")
    labels = [m.label for m in bench.METHODS]
    assert [(r["method"], r["setting"]) for r in rows] == [(m, s.key) for m in labels for s in TINY_SETTINGS]
    cells = markdown_cells((result.out_dir / "table.md").read_text())
    for row in rows:
        setting = next(s for s in TINY_SETTINGS if s.key == row["setting"])
        shown = cells[(row["method"], f"{setting.kind} {setting.objects}")]
        assert shown == f"{float(row['success_rate_pct']):.1f} / {float(row['pph']):.0f}"
        assert int(row["runs"]) == 2 and row["crashed_runs"] == "0"
        successes, placing = int(row["successes"]), int(row["placing_attempts"])
        assert float(row["success_rate_pct"]) == pytest.approx(100 * successes / placing if placing else 0.0, abs=0.05)
        low, high = (100 * v for v in wilson_interval(successes, placing))
        assert (float(row["success_rate_ci95_low_pct"]), float(row["success_rate_ci95_high_pct"])) == pytest.approx(
            (low, high), abs=0.05
        )
        assert (
            float(row["success_rate_ci95_low_pct"])
            <= float(row["success_rate_pct"])
            <= float(row["success_rate_ci95_high_pct"])
        )
        assert (
            f"{successes}/{placing} ({row['attempts']}), {low:.0f}-{high:.0f} %, A "
            in (result.out_dir / "table.md").read_text()
        )
        assert 1 <= int(row["attempts"]) <= 2 * setting.max_attempts
    # the paper's rows sit under ours, with its numbers where it has them
    assert cells[("DL (paper)", "consecutive 2")] == "-"
    assert "| FM (paper) | - | - |" in (result.out_dir / "table.md").read_text()


def test_the_csv_pools_the_runs_and_records_their_seeds_and_bin_sizes(tiny_result):
    result, _ = tiny_result
    runs = read_csv(result.out_dir / "runs.csv")
    assert len(runs) == len(bench.METHODS) * len(TINY_SETTINGS) * 2
    for row in read_csv(result.out_dir / "table.csv"):
        assert row["seeds"] == "0 1"
        mine = [r for r in runs if (r["method"], r["setting"]) == (row["method"], row["setting"])]
        assert [r["seed"] for r in mine] == ["0", "1"]
        for key in ("attempts", "successes", "placing_attempts"):
            assert sum(int(r[key]) for r in mine) == int(row[key])
        cell_time = sum(float(r["cell_time_s"]) for r in mine)
        assert float(row["pph"]) == pytest.approx(int(row["successes"]) * 3600 / cell_time, abs=0.06)
    for r in runs:
        sizes = [int(n) for n in r["bin_sizes"].split()]
        if r["setting"] == "randomized-3-5":
            assert len(sizes) == int(r["attempts"]) and all(3 <= n <= 5 for n in sizes)  # one fill per attempt
        else:
            assert sizes == [2]


def test_every_method_sees_the_same_bins_for_a_seed(tiny_result):
    runs = read_csv(tiny_result[0].out_dir / "runs.csv")
    first_bins = {}
    for r in runs:
        if r["setting"] == "randomized-3-5":
            first_bins.setdefault(r["seed"], set()).add(r["bin_sizes"].split()[0])
    assert all(len(sizes) == 1 for sizes in first_bins.values())


def test_fixed_action_baselines_show_their_action_complexity(tiny_result):
    rows = {(r["method"], r["setting"]): r for r in read_csv(tiny_result[0].out_dir / "table.csv")}
    assert float(rows[("DL", "consecutive-2")]["avg_action_complexity"]) == 0.0
    assert float(rows[("TFS", "consecutive-2")]["avg_action_complexity"]) == 6.0


def test_the_plot_is_a_valid_png(tiny_result):
    import cv2

    path = tiny_result[0].out_dir / "table.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = cv2.imread(str(path))
    assert image is not None and image.shape[0] > 300 and image.shape[1] > 600
    assert image.std() > 10  # bars drawn, not a blank canvas


def test_the_progress_names_every_run(tiny_result):
    _, lines = tiny_result
    progress = [line for line in lines if line.startswith("[")]
    assert len(progress) == len(bench.METHODS) * len(TINY_SETTINGS) * 2
    assert any("FM-R randomized-3-5 seed 1:" in line for line in progress)


def test_missing_default_models_skip_their_rows_with_a_message(tmp_path, monkeypatch, checkpoints):
    monkeypatch.setattr(bench, "DEFAULT_MODEL_IM", tmp_path / "none" / "sim_im.pt")
    monkeypatch.setattr(bench, "DEFAULT_MODEL_FM", tmp_path / "none" / "sim_fm.pt")
    lines = []
    protocol = Protocol("tiny", TINY_SETTINGS[:1], (0,))
    result = bench.run_bench(protocol, fake_config(), tmp_path / "out", workers=1, emit=lines.append)
    skips = [line for line in lines if "skipped" in line]
    assert [line.split(":")[0] for line in skips] == ["IM", "FM", "FM-R"]
    assert all(str(tmp_path / "none") in line for line in skips)
    assert {r["method"] for r in read_csv(tmp_path / "out" / "table.csv")} == {"DL", "RAND", "TFS"}
    cells = markdown_cells((tmp_path / "out" / "table.md").read_text())
    assert cells[("FM-R", "consecutive 2")] == "not run" and cells[("TFS", "consecutive 2")] != "not run"
    assert "FM-R skipped: no FM checkpoint" in (tmp_path / "out" / "table.md").read_text()
    assert set(result.skipped) == {"IM", "FM", "FM-R"}

    # with only the FM checkpoint there, only IM is skipped
    monkeypatch.setattr(bench, "DEFAULT_MODEL_FM", checkpoints[1])
    lines.clear()
    learned = dataclasses.replace(protocol, methods=(Method("FM", "asp", "fm"), Method("IM", "asp", "im")))
    result = bench.run_bench(learned, fake_config(), tmp_path / "out2", workers=1, emit=lines.append)
    assert set(result.skipped) == {"IM"}
    assert [r["method"] for r in read_csv(tmp_path / "out2" / "table.csv")] == ["FM"]


def test_an_explicit_model_path_that_does_not_exist_is_an_error_before_any_run(tmp_path, capsys):
    code = main(["bench", "--backend", "fake", "--model-fm", str(tmp_path / "typo.pt"), "--out", str(tmp_path / "o")])
    assert code == 2
    assert f"--model-fm {tmp_path / 'typo.pt'}: no such file" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_corrupt_checkpoint_is_an_error_before_any_run(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert main(["bench", "--backend", "fake", "--model-im", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "cannot be read" in capsys.readouterr().err and not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--seeds", "0"], "--seeds must be >= 1, got 0"),
        (["--workers", "0"], "--workers must be >= 1, got 0"),
    ],
)
def test_bad_numbers_are_usage_errors(argv, message, tmp_path, capsys):
    assert main(["bench", "--backend", "fake", "--out", str(tmp_path / "o"), *argv]) == 2
    assert message in capsys.readouterr().err


def test_a_backend_the_bench_does_not_run_on_is_refused(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "--backend", "nextage"])
    assert exit_.value.code == 2 and "invalid choice: 'nextage'" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="bench backend 'nextage'"):
        config = CellConfig()
        config = dataclasses.replace(config, backend=dataclasses.replace(config.backend, name="nextage"))
        bench.run_bench(Protocol("tiny", TINY_SETTINGS, (0,)), config, "unused")


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="consecutive setting empties one bin"):
        Setting("consecutive", 3, 5)
    with pytest.raises(ValueError, match="not a range"):
        Setting("randomized", 5, 3)


def test_the_command_line_runs_the_protocol_and_prints_the_table(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench, "TABLE_V_SETTINGS", TINY_SETTINGS)
    monkeypatch.setattr(bench, "DEFAULT_MODEL_IM", tmp_path / "absent.pt")
    monkeypatch.setattr(bench, "DEFAULT_MODEL_FM", tmp_path / "absent.pt")
    out = tmp_path / "out"
    assert bench_cli(out, "--seeds", "2", "--workers", "1") == 0
    printed = capsys.readouterr().out
    assert "IM: skipped" in printed and "# Table V on the fake backend (quick protocol)" in printed
    rows = read_csv(out / "table.csv")
    assert {r["seeds"] for r in rows} == {"0 1"}
    # --quick caps consecutive runs at 5 attempts and randomized ones at 2, whatever the setting said
    runs = read_csv(out / "runs.csv")
    assert max(int(r["attempts"]) for r in runs if r["setting"] == "randomized-3-5") <= 2


def test_the_command_line_runs_only_the_rows_and_columns_asked_for(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench, "TABLE_V_SETTINGS", TINY_SETTINGS)
    out = tmp_path / "out"
    column = TINY_SETTINGS[0].key
    assert bench_cli(out, "--workers", "1", "--methods", "DL", "TFS", "--settings", column) == 0
    rows = read_csv(out / "table.csv")
    assert {r["method"] for r in rows} == {"DL", "TFS"} and {r["setting"] for r in rows} == {column}
    assert bench_cli(tmp_path / "o", "--methods", "XX") == 2
    assert "--methods: no XX in Table V" in capsys.readouterr().err


def test_parallel_workers_give_the_runs_the_serial_bench_gives(tmp_path):
    protocol = Protocol("tiny", TINY_SETTINGS, (0, 1), methods=(Method("RAND", "rand"),))
    serial = bench.run_bench(protocol, fake_config(), tmp_path / "serial", workers=1, emit=lambda _: None)
    parallel = bench.run_bench(protocol, fake_config(), tmp_path / "parallel", workers=2, emit=lambda _: None)

    def runs(result):
        return [
            (r["setting"], r["seed"], r["bin_sizes"], r["attempts"], r["successes"])
            for r in read_csv(result.out_dir / "runs.csv")
        ]

    assert runs(serial) == runs(parallel)


def test_a_crashed_run_is_recorded_and_the_others_go_on(tmp_path, monkeypatch):
    real = bench.run_task

    def crash_on_seed_one(config, seed, **kw):
        if seed == 1:
            raise RuntimeError("simulated crash")
        return real(config, seed, **kw)

    monkeypatch.setattr(bench, "run_task", crash_on_seed_one)
    protocol = Protocol("tiny", TINY_SETTINGS[:1], (0, 1), methods=(Method("DL", "dl"),))
    lines = []
    result = bench.run_bench(protocol, fake_config(), tmp_path, workers=1, emit=lines.append)
    assert any("DL consecutive-2 seed 1: CRASHED RuntimeError: simulated crash" in line for line in lines)
    row = read_csv(tmp_path / "table.csv")[0]
    assert row["runs"] == "2" and row["crashed_runs"] == "1"
    assert int(row["attempts"]) == result.cells[("DL", "consecutive-2")].summaries[0]["attempts"]
    text = (tmp_path / "table.md").read_text()
    assert " !" in markdown_cells(text)[("DL", "consecutive 2")] and "a run crashed (RuntimeError" in text


def test_range_referee_draws_every_reload_from_the_range():
    class Inner:
        def __init__(self):
            self.reloads = []

        def reload_bin(self, n):
            self.reloads.append(n)

        def hidden(self):
            return "extra"

    inner, fills = Inner(), [4]
    referee = bench.RangeReferee(inner, 3, 5, np.random.default_rng(1), fills)
    for _ in range(40):
        referee.reload_bin(99)
    assert inner.reloads == fills[1:] and set(inner.reloads) == {3, 4, 5}
    assert referee.hidden() == "extra"

    # with the run's attempt limit, the reload after the last attempt is left out
    inner, fills = Inner(), [4]
    referee = bench.RangeReferee(inner, 3, 5, np.random.default_rng(1), fills, attempt_limit=3)
    for _ in range(5):
        referee.reload_bin(99)
    assert len(inner.reloads) == 2 and len(fills) == 3


def test_the_protocols_are_the_papers():
    full = bench.table_v()
    assert [s.key for s in full.settings] == [
        "consecutive-5",
        "consecutive-10",
        "consecutive-15",
        "randomized-18-20",
        "randomized-20-22",
        "randomized-22-25",
    ]
    assert full.seeds == (0, 1, 2, 3, 4)
    assert [s.max_attempts for s in full.settings] == [0, 0, 0, 6, 6, 6]
    assert [s.max_attempts for s in bench.quick().settings] == [3, 3, 3, 1, 1, 1] and bench.quick().seeds == (0,)
    assert [m.label for m in full.methods] == ["DL", "RAND", "TFS", "IM", "FM", "FM-R"]
    assert bench.PAPER[("FM", "consecutive-15")] == (86.0, 143, 2.3)
    assert bench.PAPER[("FM-R", "randomized-22-25")] == (76.9, 107, 4.6)
    assert len(bench.PAPER) == 6 * 3 + 3 * 3


def test_a_tiny_bench_on_the_sim_backend(tmp_path):
    config = fake_cell_config()
    config = dataclasses.replace(config, backend=dataclasses.replace(config.backend, name="sim"))
    protocol = Protocol("tiny", (Setting("consecutive", 2, 2, max_attempts=1),), (0,), methods=(Method("DL", "dl"),))
    result = bench.run_bench(protocol, config, tmp_path, workers=1, emit=lambda _: None)
    row = read_csv(tmp_path / "table.csv")[0]
    assert row["method"] == "DL" and row["attempts"] == "1" and row["crashed_runs"] == "0"
    assert float(row["cell_time_s"]) > 5.0  # approach, descend, lift, place: simulated seconds
    assert "sim arm trajectory source: nextage" in (tmp_path / "table.md").read_text()
    assert result.cells[("DL", "consecutive-2")].summaries[0]["backend"] == "sim"


def test_a_bench_into_the_same_folder_goes_on_from_the_runs_already_there(tmp_path, monkeypatch, checkpoints):
    one_seed = Protocol("tiny", TINY_SETTINGS[:1], (0,), methods=(Method("DL", "dl"), Method("FM", "asp", "fm")))
    first = bench.run_bench(one_seed, fake_config(), tmp_path, *checkpoints, workers=1, emit=lambda _: None)
    assert len((tmp_path / "runs.jsonl").read_text().splitlines()) == 2

    ran = []
    real = bench.run_job
    monkeypatch.setattr(bench, "run_job", lambda job: ran.append(job.key) or real(job))
    lines = []
    two_seeds = dataclasses.replace(one_seed, seeds=(0, 1))
    second = bench.run_bench(two_seeds, fake_config(), tmp_path, *checkpoints, workers=1, emit=lines.append)
    assert sorted(ran) == [("DL", "consecutive-2", 1), ("FM", "consecutive-2", 1)]  # seed 0 was not run again
    assert any("2 finished runs taken from" in line for line in lines)
    for key in (("DL", "consecutive-2"), ("FM", "consecutive-2")):
        assert [r["seed"] for r in second.cells[key].runs] == [0, 1]
        assert second.cells[key].runs[0]["summary"] == first.cells[key].runs[0]["summary"]
    rows = read_csv(tmp_path / "table.csv")
    assert {r["seeds"] for r in rows} == {"0 1"}
    text = (tmp_path / "table.md").read_text()
    assert "platform of the runs (the physics depends on it): mujoco " in text
    assert "code version of the runs: " in text and "for the 2 runs run now; 2 runs taken from runs.jsonl" in text


def test_a_folder_that_holds_another_experiment_is_refused_before_any_run(tmp_path, monkeypatch, checkpoints):
    protocol = Protocol("tiny", TINY_SETTINGS[:1], (0,), methods=(Method("FM", "asp", "fm"),))
    im, fm = checkpoints
    bench.run_bench(protocol, fake_config(), tmp_path, im, fm, workers=1, emit=lambda _: None)
    monkeypatch.setattr(bench, "run_job", lambda job: pytest.fail("a run started"))
    with pytest.raises(ConfigError, match="FM consecutive-2 seed 0 run under other conditions .model_sha256"):
        bench.run_bench(protocol, fake_config(), tmp_path, fm, im, workers=1, emit=lambda _: None)  # other model
    other_p_thld = dataclasses.replace(fake_config(), policy=dataclasses.replace(fake_config().policy, p_thld=0.7))
    with pytest.raises(ConfigError, match=r"policy.p_thld: 'model' -> 0.7\); give another --out"):
        bench.run_bench(protocol, other_p_thld, tmp_path, im, fm, workers=1, emit=lambda _: None)


def test_a_config_field_added_since_a_run_matches_it_while_the_field_has_its_default(tmp_path, monkeypatch):
    protocol = Protocol("tiny", TINY_SETTINGS[:1], (0,), methods=(Method("DL", "dl"),))
    bench.run_bench(protocol, fake_config(), tmp_path, workers=1, emit=lambda _: None)
    path = tmp_path / "runs.jsonl"
    record = json.loads(path.read_text())
    del record["conditions"]["backend.sim.clip_head_size_m"]  # as a run from before that field existed
    path.write_text(json.dumps(record) + "\n")
    monkeypatch.setattr(bench, "run_job", lambda job: pytest.fail("a run started"))
    result = bench.run_bench(protocol, fake_config(), tmp_path, workers=1, emit=lambda _: None)
    assert result.cells[("DL", "consecutive-2")].runs[0]["summary"] == record["summary"]
    config = fake_config()
    headed = dataclasses.replace(
        config,
        backend=dataclasses.replace(
            config.backend, sim=dataclasses.replace(config.backend.sim, clip_head_size_m=(0.01, 0.004, 0.008))
        ),
    )
    with pytest.raises(ConfigError, match="backend.sim.clip_head_size_m"):
        bench.run_bench(protocol, headed, tmp_path, workers=1, emit=lambda _: None)
    # a field whose default changed what the code did (fresh bins now rest before they are looked at)
    del record["conditions"]["backend.sim.rest_time_max_s"]
    path.write_text(json.dumps(record) + "\n")
    with pytest.raises(ConfigError, match=r"backend.sim.rest_time_max_s: 0.0 -> 8.0"):
        bench.run_bench(protocol, fake_config(), tmp_path, workers=1, emit=lambda _: None)


def test_a_crashed_run_is_run_again_and_a_corrupt_record_file_is_an_error(tmp_path, monkeypatch):
    protocol = Protocol("tiny", TINY_SETTINGS[:1], (0,), methods=(Method("DL", "dl"),))
    real = bench.run_task
    monkeypatch.setattr(bench, "run_task", lambda *a, **kw: (_ for _ in ()).throw(RuntimeError("simulated crash")))
    bench.run_bench(protocol, fake_config(), tmp_path, workers=1, emit=lambda _: None)
    monkeypatch.setattr(bench, "run_task", real)
    result = bench.run_bench(protocol, fake_config(), tmp_path, workers=1, emit=lambda _: None)
    assert result.cells[("DL", "consecutive-2")].errors == []
    assert read_csv(tmp_path / "table.csv")[0]["crashed_runs"] == "0"
    with open(tmp_path / "runs.jsonl", "a") as f:
        f.write("{not json\n")
    with pytest.raises(ConfigError, match="line 3 is not a bench run record"):
        bench.run_bench(protocol, fake_config(), tmp_path, workers=1, emit=lambda _: None)


def test_table_only_writes_the_table_of_the_runs_there_and_runs_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench, "TABLE_V_SETTINGS", TINY_SETTINGS)
    out = tmp_path / "out"
    dl_column, rand_column = TINY_SETTINGS[0].key, TINY_SETTINGS[1].key
    assert bench_cli(out, "--seeds", "2", "--workers", "1", "--methods", "DL", "--settings", dl_column) == 0
    monkeypatch.setattr(bench, "run_job", lambda job: pytest.fail(f"--table-only ran {job.key}"))
    table_only = ["--seeds", "3", "--methods", "DL", "RAND", "--settings", dl_column, rand_column, "--table-only"]
    assert bench_cli(out, *table_only) == 0
    rows = {(r["method"], r["setting"]): r for r in read_csv(out / "table.csv")}
    assert rows[("DL", dl_column)]["seeds"] == "0 1" and rows[("RAND", rand_column)]["runs"] == "0"
    text = (out / "table.md").read_text()
    assert markdown_cells(text)[("RAND", "randomized 3-5")] == "no run"
    assert "| RAND | no run | no run |" in text.split("average action complexity A:")[1]
    assert (
        f"not run (table only), so these cells pool fewer seeds: DL {dl_column} (seeds 2), "
        f"DL {rand_column} (seeds 0 1 2), RAND {dl_column} (seeds 0 1 2)"
    ) in text
    assert main(["bench", "--backend", "fake", "--table-only"]) == 2
    assert "name it with --out" in capsys.readouterr().err


def test_table_only_without_methods_or_settings_tables_what_the_folder_holds(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench, "TABLE_V_SETTINGS", TINY_SETTINGS)
    out, column = tmp_path / "out", TINY_SETTINGS[0].key
    assert bench_cli(out, "--workers", "1", "--methods", "DL", "--settings", column) == 0
    assert bench_cli(out, "--table-only") == 0
    assert [(r["method"], r["setting"]) for r in read_csv(out / "table.csv")] == [("DL", column)]
    assert "no run" not in (out / "table.md").read_text()
    assert "not asked for this time" not in (out / "table.md").read_text()  # nothing is, with --table-only
    other = tmp_path / "other.toml"
    other.write_text("[force_check]\nentangled_ratio = 2.0\n")
    assert bench_cli(out, "--table-only", "--config", str(other)) == 0
    assert "under other conditions than this bench's" in (out / "table.md").read_text()
    assert f"DL {column} (1 runs)" in (out / "table.md").read_text()
    assert bench_cli(out, "--table-only", "--config", str(other), "--methods", "DL", "--settings", column) == 2
    assert "force_check.entangled_ratio" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["bench", "--backend", "fake", "--out", str(empty), "--table-only"]) == 2
    assert "holds no finished bench runs" in capsys.readouterr().err


def test_a_bench_of_some_rows_keeps_the_other_rows_the_folder_holds_in_its_table(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "TABLE_V_SETTINGS", TINY_SETTINGS)
    out = tmp_path / "out"
    column = TINY_SETTINGS[0].key
    common = ["--workers", "1", "--settings", column]
    assert bench_cli(out, *common, "--seeds", "2", "--methods", "DL") == 0
    dl = read_csv(out / "table.csv")[0]
    assert bench_cli(out, *common, "--seeds", "3", "--methods", "RAND") == 0
    rows = {r["method"]: r for r in read_csv(out / "table.csv")}
    assert set(rows) == {"DL", "RAND"} and rows["RAND"]["seeds"] == "0 1 2"
    assert rows["DL"]["seeds"] == "0 1" and rows["DL"]["successes"] == dl["successes"]  # DL did not run again
    text = (out / "table.md").read_text()
    assert f"tabled from the folder's earlier runs, not asked for this time: DL {column}" in text
    assert f"not asked for this time, so these cells pool fewer seeds: DL {column} (seeds 2)" in text
    assert TINY_SETTINGS[1].key not in text  # a column the folder holds no run of stays out
    assert bench_cli(out, *common[:-1], TINY_SETTINGS[1].key, "--seeds", "1", "--methods", "DL") == 0
    tabled = next(line for line in (out / "table.md").read_text().splitlines() if "tabled from" in line)
    assert tabled.endswith(f"not asked for this time: DL {column}, RAND {column}.")  # not RAND's empty new cell

    # the folder's runs of another experiment stay out of a table that did not ask for them, and are no error
    other = tmp_path / "other.toml"
    other.write_text("[policy]\np_thld = 0.7\n")
    assert bench_cli(out, *common, "--seeds", "1", "--methods", "TFS", "--config", str(other)) == 0
    assert [r["method"] for r in read_csv(out / "table.csv")] == ["TFS"]


def test_bench_compare_tells_the_runs_that_came_out_the_same_from_the_others(tmp_path, monkeypatch):
    from research.bench_compare import compare

    monkeypatch.setattr(bench, "TABLE_V_SETTINGS", TINY_SETTINGS)
    first, column = tmp_path / "first", TINY_SETTINGS[0].key
    assert bench_cli(first, "--seeds", "2", "--workers", "1", "--methods", "DL", "--settings", column) == 0
    records = [json.loads(line) for line in (first / "runs.jsonl").read_text().splitlines()]
    changed = next(r for r in records if r["seed"] == 1)
    before = f"{changed['summary']['successes']}/{changed['summary']['attempts']}"
    changed["summary"]["successes"] += 1
    changed["fault"] = {"phase": "helix", "kind": "SafetyStop", "message": "protective stop"}
    after = f"{changed['summary']['successes']}/{changed['summary']['attempts']} (SafetyStop in helix)"
    second = tmp_path / "second"
    second.mkdir()
    (second / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    report = compare(bench_records.read_records(first), bench_records.read_records(second)).splitlines()
    assert report[0] == "2 runs in both folders: 1 came out the same, 1 did not"
    assert report[1].split() == f"{column} DL seed 1: {before} -> {after}".split()
    with pytest.raises(SystemExit, match="share no run"):
        compare(bench_records.read_records(first), {})
