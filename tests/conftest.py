from cell.experiment import configure, run_task


def small_config(objects=5, policy="tfs", kind="consecutive", recovery=False, **task):
    return configure(policy=policy, objects=objects, kind=kind, recovery=recovery, **task)


def run_cell(config, seed=0, tmp_path=None, prepare=None):
    """Run a whole task on the fake backend; `prepare(backend)` may inject faults first."""
    from cell.run_log import RunLog

    log = RunLog(tmp_path / "run") if tmp_path is not None else None
    return run_task(config, seed, log=log, prepare=prepare)
