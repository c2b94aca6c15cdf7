"""Fixtures shared by the tests: the fake cell's config and whole runs on it (in process and by `cell run`), one
torch thread, and the checks that a loader rejects missing, garbage and malformed files."""

import time

import pytest

from cell.experiment import configure, run_task


def _small_config(objects=5, policy="tfs", kind="consecutive", recovery=False, **task):
    return configure(policy=policy, objects=objects, kind=kind, recovery=recovery, **task)


def _run_cell(config, seed=0, tmp_path=None, prepare=None):
    from cell.run_log import RunLog

    log = RunLog(tmp_path / "run") if tmp_path is not None else None
    return run_task(config, seed, log=log, prepare=prepare)


@pytest.fixture
def small_config():
    """`small_config(objects=5, policy="tfs", kind="consecutive", recovery=False, **task)`: a fake-cell config."""
    return _small_config


@pytest.fixture
def run_cell():
    """`run_cell(config, seed=0, tmp_path=None, prepare=None)`: a whole task on the fake backend, its run log under
    `tmp_path / "run"` when given; `prepare(backend)` may inject faults first. Returns (result, backend)."""
    return _run_cell


@pytest.fixture
def one_torch_thread():
    """Small networks: one thread is as fast, and immune to a busy machine (two spinning threads are not).
    A module takes it for every test with `pytestmark = pytest.mark.usefixtures("one_torch_thread")`."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def rejects_missing_and_garbage(tmp_path):
    """`rejects_missing_and_garbage(load, error, suffix, garbage, says)`: `load` of a file that does not exist
    raises `error` saying so, and of a file of the bytes `garbage` raises `error` matching `says`."""

    def check(load, error, suffix, garbage, says):
        with pytest.raises(error, match="does not exist"):
            load(tmp_path / f"none{suffix}")
        _rejects_file(tmp_path / f"garbage{suffix}", garbage, load, error, says)

    return check


def _rejects_file(path, content, load, error, says):
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(error, match=says) as raised:
        load(path)
    return raised.value


@pytest.fixture
def rejects_file(tmp_path):
    """`rejects_file(load, name, content, error, says)`: `load` of the file `tmp_path / name` holding `content` (text
    or bytes) raises `error` matching `says`. Returns the error raised."""

    def check(load, name, content, error, says):
        return _rejects_file(tmp_path / name, content, load, error, says)

    return check


@pytest.fixture
def fake_run(tmp_path):
    """`fake_run(*args)`: `cell run --backend fake --no-display --runs-dir tmp_path/runs ARGS`. Returns its exit
    code."""
    from cell.cli import main

    def run(*args):
        return main(["run", "--backend", "fake", "--no-display", "--runs-dir", str(tmp_path / "runs"), *args])

    return run


@pytest.fixture
def wait_until():
    """`wait_until(condition, timeout_s)`: poll until `condition()` is true; False if it never became so."""

    def wait(condition, timeout_s: float = 3.0, poll_s: float = 0.002) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            time.sleep(poll_s)
        return True

    return wait
