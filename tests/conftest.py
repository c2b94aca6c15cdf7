import dataclasses

import pytest

from cell.config import CellConfig
from cell.factory import make_backend, make_policy
from cell.runner import CellRunner
from cell.run_log import RunLog


def small_config(objects=5, policy="tfs", kind="consecutive", recovery=False, **task) -> CellConfig:
    base = CellConfig()
    return dataclasses.replace(
        base,
        task=dataclasses.replace(base.task, kind=kind, objects=objects, recovery=recovery, **task),
        policy=dataclasses.replace(base.policy, name=policy),
        run=dataclasses.replace(base.run, display=False),
    ).validate()


def run_cell(config: CellConfig, seed=0, tmp_path=None, prepare=None):
    """Run a whole task on the fake backend; `prepare(backend)` may inject faults first."""
    backend = make_backend(config, seed)
    if prepare:
        prepare(backend)
    log = RunLog(tmp_path / "run") if tmp_path is not None else None
    runner = CellRunner(config, backend, make_policy(config, seed), log=log, seed=seed)
    return runner.run(), backend


@pytest.fixture
def fake_cell():
    return run_cell
