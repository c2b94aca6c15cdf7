"""`cell` command line: run the cell, write a starting config."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from cell.bench import add_bench_command, run_bench_command
from cell.config import BACKENDS, POLICIES, TASK_KINDS, CellConfig, ConfigError, load_config, to_toml
from cell.datagen import add_datagen_command, run_datagen_command
from cell.learning_cli import COMMANDS as LEARNING_COMMANDS
from cell.learning_cli import add_learning_commands, run_learning_command

EXIT_OK, EXIT_FAULT, EXIT_USAGE = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cell", description="Wire-harness bin-picking cell controller")
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser(
        "run", help="run a picking task (default: simulated cell, shipped policy, 10 objects, consecutive)"
    )
    run.add_argument("--config", help="TOML config file (defaults for every key not in it)")
    run.add_argument("--backend", choices=BACKENDS, help="fake, sim (MuJoCo), or nextage (with --dry-run)")
    run.add_argument(
        "--dry-run",
        action="store_true",
        default=None,
        help="nextage: plan and play every motion on a simulated controller over the bridge",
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
    run.add_argument("--summary-json", help="also write the summary here")
    run.add_argument("--runs-dir", help="where run folders go (default: runs/)")

    init = commands.add_parser("init-config", help="write every setting with its default to a TOML file")
    init.add_argument("path")
    add_learning_commands(commands)
    add_bench_command(commands)
    add_datagen_command(commands)
    return parser


def config_from_args(args) -> CellConfig:
    config = load_config(args.config)
    task = dataclasses.replace(
        config.task,
        **{
            k: v
            for k, v in {
                "kind": args.task,
                "objects": args.objects,
                "recovery": args.recovery,
                "max_attempts": args.max_attempts,
            }.items()
            if v is not None
        },
    )
    policy = dataclasses.replace(
        config.policy, name=args.policy or config.policy.name, model_path=args.model or config.policy.model_path
    )
    backend = dataclasses.replace(
        config.backend,
        **{
            k: v for k, v in {"name": args.backend, "seed": args.seed, "dry_run": args.dry_run}.items() if v is not None
        },
    )
    run = dataclasses.replace(
        config.run, display=config.run.display and not args.no_display, runs_dir=args.runs_dir or config.run.runs_dir
    )
    return dataclasses.replace(config, task=task, policy=policy, backend=backend, run=run).validate()


def run_command(args) -> int:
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
        )  # the one setting a resume may change: how long to go on
        config = dataclasses.replace(
            config, task=task, run=dataclasses.replace(config.run, display=config.run.display and not args.no_display)
        )
    else:
        config = config_from_args(args)
        seed, previous = config.backend.seed, []
        label = (
            f"{config.backend.name}-{config.policy.name}{'-r' if config.task.recovery else ''}"
            f"-{config.task.kind}-{config.task.objects}-s{seed}"
        )
        log = RunLog.create(config.run.runs_dir, label)
    backend = make_backend(config, seed)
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
        print(f"the arm was stopped; the run log is in {result.run_dir}", file=sys.stderr)
        return EXIT_FAULT
    print(f"done: {result.summary['stop_reason']}; run folder {result.run_dir}", file=sys.stderr)
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "init-config":
            Path(args.path).write_text(
                "# Harness cell configuration: every key with its default.\n" + to_toml(CellConfig())
            )
            print(f"wrote {args.path}")
            return EXIT_OK
        if args.command == "datagen":
            return run_datagen_command(args)
        if args.command == "bench":
            return run_bench_command(args)
        if args.command in LEARNING_COMMANDS:
            return run_learning_command(args)
        return run_command(args)
    except ConfigError as bad:
        print(f"config error: {bad}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
