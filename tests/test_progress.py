"""The progress of `collect`, `datagen`, `bench` and `train`: a tqdm bar on a terminal, the plain lines when piped."""

import io
import sys

from cell.bench import METHODS, Protocol, Setting, run_bench
from cell.collect import collect
from cell.experiment import fake_cell_config
from cell.progress import BarProgress, LineProgress, command_progress, counter


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class Recorder:
    """A progress that keeps its lines and its counts."""

    def __init__(self):
        self.lines, self.counts = [], []

    def __call__(self, line: str) -> None:
        self.lines.append(line)

    def count(self, done: int, total: int) -> None:
        self.counts.append((done, total))


def test_piped_the_lines_are_printed_as_they_come_and_no_bar(capsys):
    with command_progress("scene") as progress:
        assert isinstance(progress, LineProgress)
        progress("one")
        progress.count(1, 2)
        progress("two")
    out = capsys.readouterr()
    assert out.err == "one\ntwo\n" and out.out == ""


def test_the_lines_go_to_the_stream_named(capsys):
    with command_progress("run", stream="stdout") as progress:
        progress("[1/1] DL consecutive-2 seed 0")
    assert capsys.readouterr().out == "[1/1] DL consecutive-2 seed 0\n"


def test_on_a_terminal_a_bar_with_elapsed_time_and_eta_and_the_lines_above_it(monkeypatch):
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    with command_progress("scene") as progress:
        assert isinstance(progress, BarProgress)
        progress.count(0, 3)
        for done in (1, 2, 3):
            progress(f"scene {done}")
            progress.count(done, 3)
    shown = terminal.getvalue()
    assert all(f"scene {done}" in shown for done in (1, 2, 3))
    assert "3/3" in shown and "<" in shown  # tqdm's [elapsed<remaining]


def test_a_new_total_starts_the_bar_again(monkeypatch):
    monkeypatch.setattr(sys, "stderr", Terminal())
    progress = BarProgress("batch")
    progress.count(4, 4)
    progress.count(1, 6)  # the next training round
    assert (progress._bar.n, progress._bar.total) == (1, 6)
    progress.close()


def test_a_plain_line_callable_has_a_counter_that_does_nothing():
    counter(print)(1, 2)


def test_collect_counts_its_attempts(tmp_path):
    progress = Recorder()
    summary = collect(fake_cell_config(), tmp_path / "data", [3], 4, progress=progress)
    assert progress.counts[0] == (0, 4) and progress.counts[-1] == (summary.attempts, 4)
    assert [done for done, _ in progress.counts] == sorted(done for done, _ in progress.counts)
    assert any(line.startswith("task 1: 3 objects") for line in progress.lines)


def test_the_bench_counts_its_runs(tmp_path):
    progress = Recorder()
    methods = tuple(m for m in METHODS if m.label in ("DL", "TFS"))
    protocol = Protocol("tiny", (Setting("consecutive", 2, 2, max_attempts=2),), (0, 1), methods)
    run_bench(protocol, fake_cell_config(), tmp_path, workers=1, emit=progress)
    assert progress.counts == [(0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]


def test_training_counts_the_batches_of_its_fit(tmp_path):
    from policy.training import TrainConfig, train_supervised

    collect(fake_cell_config(), tmp_path / "data", [6], 24, progress=lambda line: None)
    progress = Recorder()
    config = TrainConfig(epochs=2, patience=2, batch_size=8, validation_fraction=0.5, device="cpu", threads=1)
    train_supervised(tmp_path / "data", tmp_path / "model", config, progress=progress)
    done, total = progress.counts[-1]
    assert total % 2 == 0 and done == total  # two epochs of total / 2 batches
    assert [d for d, _ in progress.counts] == sorted(d for d, _ in progress.counts)
    assert (total // 2, total) in progress.counts  # the first epoch's end
    assert any("epoch 2/2" in line for line in progress.lines)
