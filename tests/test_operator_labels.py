"""Attempt labels on a cell without a referee (a real one): the force check proposes, the operator confirms
or corrects with one key, or nobody does (`--labels auto`); records, metrics, summary, resume and collection
take the labels. Runs are on the fake cell with its referee taken away; a fake cell with its referee must be
exactly as before."""

import dataclasses
import io
import json
import os
import threading
import time

import py_trees
import pytest

from cell.cli import main
from cell.config import ConfigError, load_config
from cell.display import LineView, LiveView, SilentView
from cell.experiment import configure, run_task
from cell.factory import make_backend, make_policy
from cell.labels import Labeller, label_counts, stream_keys, terminal_keys
from cell.resume import resume_point
from cell.run_log import RunLog, read_attempts, read_log
from cell.runner import CellRunner
from hal.types import MotionState
from policy.dataset import Dataset

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py

# the force check's verdict (and what the tree did) -> the proposed outcome
PROPOSALS = {("free", "placed"): "single", ("entangled", "placed"): "multiple", ("dropped", "dropped"): "dropped"}


def without_referee(backend):
    """The fake cell as a real one looks to the run loop: no ground truth of what a place delivered."""
    return dataclasses.replace(backend, referee=None)


class Operator:
    """A scripted operator: `answer(question) -> key` per question (default: the next of `answers`, then no more
    input). Checks at every question that the arm stands still where the attempt ended."""

    def __init__(self, backend, runner_of=lambda: None, answers=(), answer=None):
        self.backend, self.runner_of = backend, runner_of
        self.answers = list(answers)
        self.answer = answer
        self.questions: list[str] = []
        self.arm_at: list[str] = []

    def __call__(self) -> str:
        progress = self.backend.arm.poll_motion()
        assert progress.state is MotionState.DONE  # the last motion ended; nothing new started
        runner = self.runner_of()
        assert runner is None or not runner.safety._moving  # so the heartbeat watchdog has nothing to hold
        self.arm_at.append((progress.kind, self.backend.arm.tcp_pose()))
        question = self.view.last_question
        self.questions.append(question)
        if self.answer is not None:
            return self.answer(question)
        if not self.answers:
            raise EOFError("the script has ended")
        return self.answers.pop(0)


class RecordingView(SilentView):
    def __init__(self, keys):
        super().__init__(keys=keys)
        self.messages: list[str] = []
        self.last_question = None

    def show_question(self, question: str) -> None:
        self.last_question = question

    def message(self, text: str) -> None:
        self.messages.append(text)


def run_real(tmp_path, labels="operator", answers=(), answer=None, policy="dl", objects=6, seed=3, **task):
    """A task on the referee-less fake cell with a scripted operator; returns (result, operator, view)."""
    config = configure(policy=policy, objects=objects, **task)
    config = dataclasses.replace(config, run=dataclasses.replace(config.run, labels=labels)).validate()
    backend = without_referee(make_backend(config, seed))
    runner = None
    operator = Operator(backend, lambda: runner, answers, answer)
    view = RecordingView(operator)
    operator.view = view
    runner = CellRunner(config, backend, make_policy(config, seed), log=RunLog(tmp_path / "run"), view=view, seed=seed)
    return runner.run(), operator, view


def check_metrics_follow_the_labels(result):
    records, summary = result.records, result.summary
    outcomes = [r["outcome"] for r in records]
    assert all(r["outcome"] == r["label"]["outcome"] and r["success"] == (r["outcome"] == "single") for r in records)
    placing = sum(o != "recovered" for o in outcomes)
    assert summary["successes"] == outcomes.count("single")
    assert summary["placing_attempts"] == placing
    assert summary["success_rate"] == round(outcomes.count("single") / placing, 4)
    assert summary["outcomes"] == {k: outcomes.count(k) for k in summary["outcomes"]}
    assert summary["labels"] == label_counts(records)


def test_enter_accepts_the_force_checks_proposal_with_the_arm_parked(tmp_path):
    result, operator, _ = run_real(tmp_path, answer=lambda question: "")
    records = result.records
    assert len(records) >= 3 and result.fault is None
    assert len(operator.questions) == len(records)  # one question per attempt
    place = configure().pick
    for kind, pose in operator.arm_at:  # parked above the output bin: after a place, or clear of the bin there
        assert kind in ("place", "home")
        assert (pose.x_m, pose.y_m, pose.z_m) == pytest.approx((place.place_x_m, place.place_y_m, place.place_z_m))
    for record in records:
        label = record["label"]
        assert label == {
            "outcome": label["proposed"],
            "proposed": label["proposed"],
            "confirmed": True,
            "by": "operator",
        }
        key = (record["force_verdict"], record["result"])
        assert label["proposed"] == PROPOSALS.get(key, "empty_grasp")
        assert record["placed_count"] is None and record["objects_left"] is None  # nobody counted
    assert result.summary["labels"] == {"confirmed": len(records), "unconfirmed": 0, "corrected": 0}
    check_metrics_follow_the_labels(result)
    assert read_attempts(tmp_path / "run") == records  # the log holds the labels
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["labels"] == result.summary["labels"]


def test_the_operator_corrects_single_to_multiple_and_the_metrics_follow(tmp_path):
    result, operator, _ = run_real(tmp_path, answer=lambda question: "m" if "-> single?" in question else "")
    records = result.records
    proposed_single = [r for r in records if r["label"]["proposed"] == "single"]
    assert proposed_single, "the task should have a free verdict to correct"
    for record in proposed_single:
        assert record["label"] == {"outcome": "multiple", "proposed": "single", "confirmed": True, "by": "operator"}
        assert record["outcome"] == "multiple" and record["success"] is False
        assert record["force_verdict"] == "free"  # what the wrist said stays on record
    assert result.summary["successes"] == 0 and result.summary["success_rate"] == 0.0 and result.summary["pph"] == 0
    assert result.summary["labels"] == {
        "confirmed": len(records),
        "unconfirmed": 0,
        "corrected": len(proposed_single),
    }
    check_metrics_follow_the_labels(result)


def test_a_key_that_is_no_label_asks_again_with_a_hint(tmp_path):
    result, operator, _ = run_real(tmp_path, answers=["x", "S", "?", "\x1b[A", "d"], max_attempts=2)
    first, second = result.records
    assert first["label"]["outcome"] == "single" and first["label"]["confirmed"]  # x, then S (either case)
    assert second["label"]["outcome"] == "dropped" and second["label"]["confirmed"]
    assert operator.questions[0].startswith("attempt 1: force check")
    assert operator.questions[1].startswith("'x' is not a label: Enter for") and "s single" in operator.questions[1]
    assert operator.questions[3].startswith("'?' is not a label")
    assert operator.questions[4].startswith("'\\x1b[A' is not a label")  # an arrow key's whole sequence
    assert len(operator.questions) == 5
    check_metrics_follow_the_labels(result)


def test_labels_auto_asks_nothing_and_leaves_the_force_check_unconfirmed(tmp_path):
    def no_operator(question):
        raise AssertionError(f"asked {question!r} with --labels auto")

    result, operator, _ = run_real(tmp_path, labels="auto", answer=no_operator)
    records = result.records
    assert operator.questions == []
    assert all(r["label"] == {**r["label"], "confirmed": False, "by": "auto"} for r in records)
    assert all(r["label"]["outcome"] == r["label"]["proposed"] for r in records)
    assert result.summary["labels"] == {"confirmed": 0, "unconfirmed": len(records), "corrected": 0}
    check_metrics_follow_the_labels(result)


def test_when_the_operators_input_ends_the_rest_is_left_unconfirmed_once_said(tmp_path):
    result, operator, view = run_real(tmp_path, answers=["s"])
    first, *rest = result.records
    assert first["label"]["confirmed"] and rest
    assert all(not r["label"]["confirmed"] and r["label"]["by"] == "auto" for r in rest)
    assert len(operator.questions) == 2  # the answered one, and the one the input ended at; then no more
    assert sum("input has ended" in m for m in view.messages) == 1
    assert result.summary["labels"]["unconfirmed"] == len(rest)


def test_ctrl_c_at_the_question_keeps_the_attempt_and_stops_the_cell(tmp_path):
    def ctrl_c(question):
        raise KeyboardInterrupt

    result, operator, _ = run_real(tmp_path, answer=ctrl_c)
    assert len(result.records) == 1 and len(operator.questions) == 1
    assert result.records[0]["label"]["confirmed"] is False
    assert result.summary["stop_reason"] == "stopped by operator (SIGINT)" and result.fault is None
    assert read_log(tmp_path / "run")[-1]["event"] == "stop"


def test_a_put_back_is_not_asked_and_stays_unconfirmed(tmp_path):
    result, operator, _ = run_real(tmp_path, answer=lambda q: "", objects=6, seed=2, recovery=True)
    recovered = [r for r in result.records if r["outcome"] == "recovered"]
    assert recovered, "the task should put a harness back"
    assert all(r["label"] == {"outcome": "recovered", "proposed": "recovered", "confirmed": False, "by": "auto"}
               for r in recovered)  # fmt: skip
    assert len(operator.questions) == len(result.records) - len(recovered)
    check_metrics_follow_the_labels(result)


def test_operator_time_is_not_cell_time(tmp_path):
    """On a wall clock the answer takes real time; PPH counts the cell's picking, not the operator's reading."""
    config = configure(policy="dl", objects=4, max_attempts=2)
    backend = without_referee(make_backend(config, 1))
    clock = backend.clock

    def slow_operator():
        clock.sleep(100.0)  # as long as an operator looking for a while: simulated time passes
        return ""

    runner = CellRunner(config, backend, make_policy(config, 1), view=SilentView(keys=slow_operator), seed=1)
    result = runner.run()
    assert result.summary["attempts"] == 2
    assert result.summary["sim_time_s"] < 100.0  # two fake attempts take seconds, not the 200 s of waiting
    assert result.records[1]["cell_time_s"] < 100.0


def test_resume_keeps_the_labels_and_their_counts(tmp_path):
    config = configure(policy="dl", objects=6, max_attempts=2)
    backend = without_referee(make_backend(config, 0))
    first = CellRunner(
        config, backend, make_policy(config, 0), log=RunLog(tmp_path / "run"), view=SilentView(keys=lambda: "m")
    ).run()
    assert first.summary["labels"]["confirmed"] == 2
    point = resume_point(tmp_path / "run")
    assert point.config.run.labels == "operator" and point.records == first.records
    config = dataclasses.replace(point.config, task=dataclasses.replace(point.config.task, max_attempts=4))
    config = dataclasses.replace(config, run=dataclasses.replace(config.run, labels="auto"))  # the operator left
    second = CellRunner(
        config,
        without_referee(make_backend(config, point.seed)),
        make_policy(config, point.seed),
        log=RunLog(tmp_path / "run"),
        view=SilentView(),
        previous_records=point.records,
    ).run()
    records = read_attempts(tmp_path / "run")
    assert [r["attempt"] for r in records] == [1, 2, 3, 4]
    assert [r["label"]["by"] for r in records] == ["operator", "operator", "auto", "auto"]
    assert second.summary["labels"]["confirmed"] == 2 and second.summary["labels"]["unconfirmed"] == 2
    assert second.summary["attempts"] == 4
    assert second.summary["outcomes"]["multiple"] >= 2  # the operator's two answers are still counted
    check_metrics_follow_the_labels(second)


# ---- the labeller and its key sources ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "key, outcome", [("s", "single"), ("m", "multiple"), ("d", "dropped"), ("e", "empty_grasp"), ("", "dropped")]
)
def test_one_key_per_outcome(key, outcome):
    labeller = Labeller("operator", ask=lambda question: key, say=print)
    label = labeller.label(7, "dropped", "dropped")
    assert (label.outcome, label.proposed, label.confirmed, label.by) == (outcome, "dropped", True, "operator")
    assert label.corrected == (outcome != "dropped")


def test_a_bad_mode_is_refused():
    with pytest.raises(ValueError, match="labels mode must be"):
        Labeller("operater", ask=input, say=print)


def test_a_text_stream_gives_one_answer_per_line_then_ends():
    read = stream_keys(io.StringIO("m\n\n e \r\n"))
    assert [read(), read(), read()] == ["m", "", " e "]
    with pytest.raises(EOFError):
        read()
    assert terminal_keys(io.StringIO("d\n"))() == "d"  # not a terminal: lines


def test_the_terminal_reads_one_key_without_enter_on_a_pseudo_terminal():
    termios = pytest.importorskip("termios")
    master, slave = os.openpty()

    def pressed(data: bytes, before: bytes = b"") -> str:
        """What one read gives for `data` typed while it waits (`before`: typed earlier, during the attempt)."""
        if before:
            os.write(master, before)
            time.sleep(0.05)
        typing = threading.Timer(0.1, os.write, (master, data))
        typing.start()
        try:
            return read()
        finally:
            typing.join()

    with os.fdopen(slave, "r") as stream:
        read = terminal_keys(stream)
        mode = termios.tcgetattr(slave)
        assert pressed(b"m", before=b"s") == "m"  # a key pressed before the question does not answer it
        assert pressed(b"\x1b[A") == "\x1b[A"  # an arrow key: one answer, not three
        assert pressed(b"\r") == ""
        with pytest.raises(KeyboardInterrupt):
            pressed(b"\x03")
        with pytest.raises(EOFError):
            pressed(b"\x04")
        assert termios.tcgetattr(slave) == mode  # the terminal's mode is back as it was
    os.close(master)


def test_views_show_the_question_and_read_the_key():
    out = io.StringIO()
    assert LineView(out, keys=io.StringIO("s\n")).ask("single?") == "s"
    assert out.getvalue() == "single?\n"
    live_out = io.StringIO()
    live = LiveView(live_out, keys=lambda: "e")
    live.tick(py_trees.composites.Sequence("pick", memory=True, children=[]), ["status line"])
    assert live.ask("attempt 1: force check free -> single?") == "e"
    last_frame = live_out.getvalue().rsplit(LiveView.HOME, 1)[-1]
    assert "status line" in last_frame and "attempt 1: force check free -> single?" in last_frame


# ---- config and command line ---------------------------------------------------------------------------------


def test_the_labels_mode_is_checked_in_the_config(tmp_path, rejects_file):
    assert load_config().run.labels == "operator"
    (tmp_path / "auto.toml").write_text('[run]\nlabels = "auto"\n')
    assert load_config(tmp_path / "auto.toml").run.labels == "auto"
    rejects_file(load_config, "bad.toml", '[run]\nlabels = "nobody"\n', ConfigError, "run.labels = 'nobody' is not one")


def test_cell_run_takes_labels_and_rejects_others(fake_run, capsys):
    with pytest.raises(SystemExit) as exited:
        fake_run("--labels", "nobody")
    assert exited.value.code == 2 and "--labels" in capsys.readouterr().err


@pytest.fixture
def real_cell(monkeypatch):
    """`cell run` / `cell collect` build the fake cell without its referee, whatever backend they are given."""

    def build(config, seed, rehearsal_faults=()):
        fake = dataclasses.replace(config, backend=dataclasses.replace(config.backend, name="fake"))
        return dataclasses.replace(without_referee(make_backend(fake, seed)), name="real-stand-in")

    monkeypatch.setattr("cell.factory.make_backend", build)  # `cell run` imports it at the call
    monkeypatch.setattr("cell.experiment.make_backend", build)  # `run_task`, which `cell collect` runs


def test_cell_run_asks_on_stdin_and_resume_can_change_who_labels(tmp_path, real_cell, monkeypatch, capsys):
    runs = tmp_path / "runs"
    monkeypatch.setattr("sys.stdin", io.StringIO("m\n\n"))  # not a terminal: one answer per line
    args = ["run", "--backend", "fake", "--no-display", "--runs-dir", str(runs), "--policy", "dl", "--objects", "6"]
    assert main([*args, "--max-attempts", "2"]) == 0
    out = capsys.readouterr().out
    assert "attempt 1: force check" in out and "Enter: yes" in out
    (run_dir,) = runs.iterdir()
    records = read_attempts(run_dir)
    assert [r["label"]["by"] for r in records] == ["operator", "operator"]
    assert records[0]["outcome"] == "multiple"
    assert json.loads((run_dir / "summary.json").read_text())["labels"]["confirmed"] == 2
    assert 'labels = "operator"' in (run_dir / "config.toml").read_text()
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    assert main(["run", "--resume", str(run_dir), "--max-attempts", "3", "--labels", "auto", "--no-display"]) == 0
    records = read_attempts(run_dir)
    assert [r["label"]["by"] for r in records] == ["operator", "operator", "auto"]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["labels"] == {"confirmed": 2, "unconfirmed": 1, "corrected": label_counts(records)["corrected"]}
    assert 'labels = "auto"' in (run_dir / "config.toml").read_text()


def test_collect_on_a_real_cell_writes_the_labels_and_active_learning_trains_on_them(tmp_path, real_cell, monkeypatch):
    data = tmp_path / "data"
    args = ["collect", "--backend", "nextage", "--objects", "3", "4", "--out", str(data), "--seed", "7"]
    # the operator answers the first five questions, then leaves: the rest are unconfirmed
    monkeypatch.setattr("sys.stdin", io.StringIO("\nm\ns\n\nd\n"))
    assert main([*args, "--attempts", "12"]) == 0
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    assert main([*args, "--attempts", "8", "--labels", "auto"]) == 0  # appended
    dataset = Dataset(data)
    records = list(dataset)
    assert len(records) == 20 and all(r.source == "real" for r in records)
    labels = [r.extra["label"] for r in records]
    assert [label["confirmed"] for label in labels[:5]] == [True] * 5
    assert [label["outcome"] for label in labels[1:3]] == ["multiple", "single"]
    assert not any(label["confirmed"] for label in labels[5:])
    assert [label["by"] for label in labels[12:]] == ["auto"] * 8
    for record, label in zip(records, labels):
        assert record.success == (label["outcome"] == "single") and record.extra["outcome"] == label["outcome"]
    # `cell train` reads them as they are (its data set loader is unchanged): active learning runs on them
    out = tmp_path / "al"
    assert (
        main(
            ["train", "--data", str(data), "--out", str(out), "--active-learning", "--device", "cpu"]
            + ["--epochs", "1", "--fine-tune-epochs", "1", "--rounds", "1"]
        )
        == 0
    )
    assert (out / "fm.pt").is_file()


def test_collect_on_a_real_cell_with_scripted_keys(tmp_path, real_cell):
    from cell.collect import collect

    config = configure(policy="tfs")
    config = dataclasses.replace(config, backend=dataclasses.replace(config.backend, name="nextage"))
    lines = []
    summary = collect(config, tmp_path / "data", [4], 4, progress=lines.append, keys=lambda: "s")
    records = list(Dataset(tmp_path / "data"))
    assert summary.attempts == len(records) == 4 and summary.successes == 4
    assert all(r.success and r.extra["label"]["confirmed"] and r.extra["label"]["outcome"] == "single" for r in records)
    assert sum("force check" in line for line in lines) == 4  # the questions went where the progress lines go


def test_collect_on_the_real_nextage_says_which_device_setting_is_missing(tmp_path, capsys):
    assert main(["collect", "--backend", "nextage", "--attempts", "1", "--out", str(tmp_path / "d")]) == 2
    assert "backend.real.phoxi_serial_number is empty" in capsys.readouterr().err


# ---- a fake cell with its referee is as it was ----------------------------------------------------------------

# `run_task` on the fake cell before labels existed (less the times, which carry measured planning time)
BEFORE_LABELS = {
    ("dl", 2, True): {
        "attempts": 13,
        "successes": 6,
        "placing_attempts": 6,
        "success_rate": 1.0,
        "avg_action_complexity": 0.0,
        "outcomes": {"single": 6, "multiple": 0, "dropped": 0, "empty_grasp": 0, "recovered": 7},
        "objects_left": 0,
        "stop_reason": "bin empty: no graspable harness left",
        "policy": "dl",
        "task": "consecutive",
        "objects": 6,
        "recovery": True,
        "backend": "fake",
        "seed": 2,
    },
    ("rand", 1, False): {
        "attempts": 6,
        "successes": 6,
        "placing_attempts": 6,
        "success_rate": 1.0,
        "avg_action_complexity": 3.0,
        "outcomes": {"single": 6, "multiple": 0, "dropped": 0, "empty_grasp": 0, "recovered": 0},
        "objects_left": 0,
        "stop_reason": "bin empty: no graspable harness left",
        "policy": "rand",
        "task": "consecutive",
        "objects": 6,
        "recovery": False,
        "backend": "fake",
        "seed": 1,
    },
}
RECORD_KEYS = {
    "attempt",
    "outcome",
    "success",
    "placed_count",
    "plan",
    "force_verdict",
    "result",
    "cell_time_s",
    "objects_left",
}


@pytest.mark.parametrize("policy, seed, recovery", list(BEFORE_LABELS))
def test_a_fake_cell_with_its_referee_gives_the_summary_it_gave_before_labels(policy, seed, recovery):
    def no_operator():
        raise AssertionError("a cell with a referee asked for a label")

    config = configure(policy=policy, objects=6, recovery=recovery)
    result, _ = run_task(config, seed, view=SilentView(keys=no_operator))
    timeless = {k: v for k, v in result.summary.items() if k not in ("wall_time_s", "sim_time_s", "pph", "run_dir")}
    assert timeless == BEFORE_LABELS[policy, seed, recovery]  # and no "labels" in it
    assert all(set(r) == RECORD_KEYS for r in result.records)  # no "label" in the records
