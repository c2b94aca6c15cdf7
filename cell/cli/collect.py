"""`cell collect`: run the cell and record every attempt as an ASP training sample."""

from __future__ import annotations

import dataclasses

from cell.cli.exit_codes import EXIT_OK
from cell.config import LABEL_MODES
from cell.progress import command_progress
from policy.collection_policy import ACTION_MODES, GRASP_MODES


def add_parser(commands) -> None:
    collect = commands.add_parser("collect", help="run the cell and record every attempt as an ASP training sample")
    collect.add_argument("--config", help="TOML config file (defaults for every key not in it)")
    collect.add_argument(
        "--backend",
        choices=("fake", "sim", "nextage"),
        help="the cell to collect on (default: the config's, the simulated cell); nextage: the real cell, whose "
        "attempts are labelled by the operator (--labels); for fully labelled sim data see `cell datagen`",
    )
    collect.add_argument(
        "--dry-run",
        action="store_true",
        default=None,
        help="nextage: the fake cell with every motion planned and played over the bridge (`cell run --dry-run`)",
    )
    collect.add_argument(
        "--labels",
        choices=LABEL_MODES,
        help="on a cell without a referee (a real one): the operator confirms each attempt's outcome with one key "
        "(operator, the default run.labels), or the force check's verdict stands, marked unconfirmed (auto)",
    )
    collect.add_argument(
        "--objects",
        type=int,
        nargs="+",
        default=[6, 10, 12, 18],
        help="bin sizes, one consecutive task each in turn (default: the paper's 6 10 12 18)",
    )
    collect.add_argument(
        "--actions",
        choices=ACTION_MODES,
        default="cycle",
        help="cycle through the seven actions, or draw one at random per attempt",
    )
    collect.add_argument(
        "--grasps",
        choices=GRASP_MODES,
        default="random",
        help="random one of the FGE candidates (default: the learned policy chooses among "
        "them, so the data must show them) or always the best",
    )
    collect.add_argument("--attempts", type=int, required=True, help="stop after this many recorded attempts")
    collect.add_argument("--out", required=True, help="data set folder (created, or appended to)")
    collect.add_argument("--seed", type=int, help="seed of the first bin (default 100000: not the benchmark bins)")
    collect.set_defaults(handler=handle)


def handle(args) -> int:
    from cell.collect import DEFAULT_SEED, collect
    from cell.config import load_config

    config = load_config(args.config)
    backend = {k: v for k, v in {"name": args.backend, "dry_run": args.dry_run}.items() if v is not None}
    config = dataclasses.replace(
        config,
        backend=dataclasses.replace(config.backend, **backend),
        run=dataclasses.replace(config.run, labels=args.labels or config.run.labels),
    ).validate()
    with command_progress("attempt") as progress:
        summary = collect(
            config,
            args.out,
            args.objects,
            args.attempts,
            actions=args.actions,
            grasps=args.grasps,
            seed=DEFAULT_SEED if args.seed is None else args.seed,
            progress=progress,
        )
    print(
        f"collected {summary.attempts} samples ({summary.successes} single picks) in {summary.tasks} tasks, "
        f"{summary.faults} stopped by faults, {summary.wall_s:.0f} s; data set {summary.out_dir}"
    )
    return EXIT_OK
