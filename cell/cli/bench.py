"""`cell bench`: run the paper's Table V protocol (or a part of it) into an out folder and print its table."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from cell.bench.protocol import (
    BENCH_BACKENDS,
    DEFAULT_MODEL_FM,
    DEFAULT_MODEL_IM,
    DEFAULT_SEEDS,
    METHODS,
    QUICK_CONSECUTIVE_ATTEMPTS,
    QUICK_RANDOMIZED_ATTEMPTS,
    QUICK_SEEDS,
    TABLE_V_SETTINGS,
    part_of,
    quick,
    run_bench,
    table_v,
)
from cell.bench.records import REPO_ROOT
from cell.cli.exit_codes import EXIT_FAULT, EXIT_OK
from cell.config import ConfigError
from cell.progress import command_progress


def add_parser(commands) -> None:
    bench = commands.add_parser("bench", help="run the paper's Table V protocol; write table.md/.csv/.png")
    bench.add_argument(
        "--backend",
        choices=BENCH_BACKENDS,
        default=None,
        help="fake or sim (default: the config's, fake when that is nextage)",
    )
    bench.add_argument("--config", help="TOML config file for the cell (backend settings, p_thld, ...)")
    bench.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_SEEDS} seed, consecutive runs stop after {QUICK_CONSECUTIVE_ATTEMPTS} "
        f"attempts, randomized after {QUICK_RANDOMIZED_ATTEMPTS}",
    )
    bench.add_argument("--seeds", type=int, help=f"seeds 0..N-1 (default {DEFAULT_SEEDS}; {QUICK_SEEDS} with --quick)")
    bench.add_argument(
        "--out",
        help="output folder (default runs/bench-<time>-<backend>[-quick]); a folder "
        "that holds runs of this bench already goes on from them",
    )
    bench.add_argument("--model-im", help=f"initial ASP checkpoint (default {_shown(DEFAULT_MODEL_IM)})")
    bench.add_argument("--model-fm", help=f"final ASP checkpoint (default {_shown(DEFAULT_MODEL_FM)})")
    bench.add_argument("--workers", type=int, help="parallel runs (default: the number of cores)")
    bench.add_argument(
        "--methods", nargs="+", metavar="M", help=f"only these rows ({' '.join(m.label for m in METHODS)}; default all)"
    )
    bench.add_argument(
        "--settings",
        nargs="+",
        metavar="S",
        help=f"only these columns ({' '.join(s.key for s in TABLE_V_SETTINGS)}; default all)",
    )
    bench.add_argument(
        "--table-only",
        action="store_true",
        help="run nothing: write the table from the finished runs in --out (cells pool the seeds "
        "they have; the notes list the missing runs); rows and columns not named by --methods "
        "/ --settings show where the folder holds runs",
    )
    bench.set_defaults(handler=handle)


def _shown(path: Path) -> str:
    try:
        return str(path.relative_to(REPO_ROOT))
    except ValueError:
        return str(path)


def handle(args) -> int:
    from cell.config import load_config

    config = load_config(args.config)
    backend = args.backend or (config.backend.name if config.backend.name in BENCH_BACKENDS else "fake")
    config = dataclasses.replace(
        config,
        backend=dataclasses.replace(config.backend, name=backend),
        run=dataclasses.replace(config.run, display=False, save_plan_images=False),
    )
    if args.seeds is not None and args.seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {args.seeds}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    whole = quick(args.seeds or QUICK_SEEDS) if args.quick else table_v(args.seeds or DEFAULT_SEEDS)
    out = args.out or Path(config.run.runs_dir) / (
        f"bench-{time.strftime('%Y%m%d-%H%M%S')}-{backend}{'-quick' if args.quick else ''}"
    )
    if args.table_only and not args.out:
        raise ConfigError("--table-only writes the table of the runs in a folder: name it with --out")
    asked = part_of(whole, args.methods, args.settings)
    if args.table_only:  # the folder's table: rows and columns not named show only where its runs fill them
        asked = dataclasses.replace(
            asked, methods=asked.methods if args.methods else (), settings=asked.settings if args.settings else ()
        )
    with command_progress("run", stream="stdout") as progress:
        result = run_bench(
            asked,
            config,
            out,
            args.model_im,
            args.model_fm,
            args.workers,
            emit=progress,
            run_missing=not args.table_only,
            table_of=whole,
        )
    print((result.out_dir / "table.md").read_text())
    return EXIT_OK if not any(c.errors for c in result.cells.values()) else EXIT_FAULT
