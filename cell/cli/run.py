"""`cell run`: run a picking task on the configured cell, or resume one from its run folder."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from cell.cli.exit_codes import EXIT_FAULT, EXIT_OK, EXIT_USAGE
from cell.config import BACKENDS, LABEL_MODES, POLICIES, TASK_KINDS, CellConfig, load_config


def add_parser(commands) -> None:
    run = commands.add_parser(
        "run", help="run a picking task (default: simulated cell, shipped policy, 10 objects, consecutive)"
    )
    run.add_argument("--config", help="TOML config file (defaults for every key not in it)")
    run.add_argument(
        "--backend",
        choices=BACKENDS,
        help="fake, sim (MuJoCo), or nextage (the real cell; --dry-run or --rehearse run it here)",
    )
    run.add_argument(
        "--dry-run",
        action="store_true",
        default=None,
        help="nextage: plan and play every motion on a simulated controller over the bridge",
    )
    run.add_argument(
        "--rehearse",
        action="store_true",
        default=None,
        help="nextage: the real cell's code path against doubles of the robot PC and the devices, the fake bin "
        "deciding outcomes",
    )
    run.add_argument(
        "--rehearse-fault",
        action="append",
        default=[],
        metavar="FAULT",
        help="--rehearse: inject a fault the start-up checks must catch (repeatable; see cell.real_cell.rehearsal)",
    )
    run.add_argument(
        "--check",
        action="store_true",
        help="nextage: connect every device, run the start-up checks, print them and exit (nothing moves)",
    )
    run.add_argument(
        "--resume",
        metavar="RUN_DIR",
        help="continue the task of this run folder (its config and attempts), appending to its log",
    )
    run.add_argument("--task", choices=TASK_KINDS)
    run.add_argument("--objects", type=int, help="harnesses in the bin")
    run.add_argument("--policy", choices=POLICIES)
    run.add_argument(
        "--model",
        help="ASP checkpoint for --policy asp (IM or FM from `cell train`; "
        "default: the shipped policy/models/sim_fm.pt)",
    )
    run.add_argument(
        "--recovery",
        action="store_true",
        default=None,
        help="put a harness that still drags others back into the bin (FM-R)",
    )
    run.add_argument("--seed", type=int, help="seed of the bin and the policy")
    run.add_argument("--max-attempts", type=int)
    run.add_argument("--no-display", action="store_true", help="plain lines instead of the live tree view")
    run.add_argument(
        "--labels",
        choices=LABEL_MODES,
        help="on a cell without a referee (a real one): the operator confirms each attempt's outcome with one key "
        "(operator, the default run.labels), or the force check's verdict stands unconfirmed (auto)",
    )
    run.add_argument("--summary-json", help="also write the summary here")
    run.add_argument("--runs-dir", help="where run folders go (default: runs/)")
    run.set_defaults(handler=handle)


def given(section, **values):
    """`section` with the options the command line gave (those not None)."""
    return dataclasses.replace(section, **{key: value for key, value in values.items() if value is not None})


def config_from_args(args) -> CellConfig:
    config = load_config(args.config)
    task = given(
        config.task, kind=args.task, objects=args.objects, recovery=args.recovery, max_attempts=args.max_attempts
    )
    policy = given(config.policy, name=args.policy, model_path=args.model)
    backend = given(config.backend, name=args.backend, seed=args.seed, dry_run=args.dry_run, rehearse=args.rehearse)
    run = given(
        config.run, display=config.run.display and not args.no_display, runs_dir=args.runs_dir, labels=args.labels
    )
    return dataclasses.replace(config, task=task, policy=policy, backend=backend, run=run).validate()


def handle(args) -> int:
    from cell.display import make_view
    from cell.factory import make_backend, make_policy
    from cell.resume import resume_point
    from cell.run_log import RunLog
    from cell.runner import CellRunner

    if args.resume:
        point = resume_point(args.resume)
        config, seed, previous, log = point.config, point.seed, point.records, RunLog(Path(args.resume))
        task = (
            config.task
            if args.max_attempts is None
            else dataclasses.replace(config.task, max_attempts=args.max_attempts)
        )  # what a resume may change: how long to go on, and who labels (the operator may have to leave)
        run = dataclasses.replace(
            config.run, display=config.run.display and not args.no_display, labels=args.labels or config.run.labels
        )
        config = dataclasses.replace(config, task=task, run=run)
    else:
        config = config_from_args(args)
        if args.check:
            return check_cell(config, config.backend.seed, tuple(args.rehearse_fault))
        seed, previous = config.backend.seed, []
        label = (
            f"{config.backend.name}-{config.policy.name}{'-r' if config.task.recovery else ''}"
            f"-{config.task.kind}-{config.task.objects}-s{seed}"
        )
        log = RunLog.create(config.run.runs_dir, label)
    backend = make_backend(config, seed, tuple(args.rehearse_fault))
    policy = make_policy(config, seed)
    runner = CellRunner(
        config,
        backend,
        policy,
        log=log,
        view=make_view(config.run.display),
        summary_json=args.summary_json,
        seed=seed,
        previous_records=previous,
    )
    result = runner.run()
    print(json.dumps(result.summary, indent=2))
    if result.fault is not None:
        print(f"cell stopped: {result.fault.describe()}", file=sys.stderr)
        if result.arm_stop_error:
            print(
                f"the arm could not be told to stop ({result.arm_stop_error}): on the real robot the bridge's "
                f"watchdog stops it when the cell falls silent; check it. The run log is in {result.run_dir}",
                file=sys.stderr,
            )
        else:
            print(f"the arm was stopped; the run log is in {result.run_dir}", file=sys.stderr)
        return EXIT_FAULT
    print(f"done: {result.summary['stop_reason']}; run folder {result.run_dir}", file=sys.stderr)
    return EXIT_OK


def check_cell(config: CellConfig, seed: int, rehearsal_faults: tuple[str, ...]) -> int:
    """`cell run --check`: the real cell's start-up checks alone; nothing moves."""
    from cell.factory import make_backend
    from cell.real_cell.checks import StartupCheckFailed

    if config.backend.name != "nextage" or config.backend.dry_run:
        print("--check runs the real cell's start-up checks: use it with --backend nextage (or --rehearse)")
        return EXIT_USAGE
    backend = make_backend(config, seed, rehearsal_faults)
    try:
        backend.connect()
        report, failed = backend.check_report, None
    except StartupCheckFailed as failure:
        report, failed = failure.report, failure
    finally:
        backend.disconnect()
    for result in report:
        print(result.line())
    if failed is not None:
        print(f"start-up check failed: {failed}; nothing moved", file=sys.stderr)
        return EXIT_FAULT
    print("every start-up check passed")
    return EXIT_OK
