"""`cell` command line: one module per subcommand, each with `add_parser(commands)` and `handle(args)`.

    run          run a picking task on the configured cell (or resume one)
    init-config  write every setting with its default to a TOML file
    collect      run the cell and record every attempt as an ASP training sample
    train        train the ASP model on data set folders
    bench        the paper's Table V protocol
    datagen      fully labelled simulated ASP data
    calibrate    fit, check and write the camera-to-cell calibration

Exit codes are in `cell.cli.exit_codes`; the subcommands import them, never this module.
"""

from __future__ import annotations

import argparse
import sys

from cell.cli import bench, calibrate, collect, datagen, init_config, run, train
from cell.cli.exit_codes import EXIT_USAGE
from cell.config import ConfigError

SUBCOMMANDS = (run, init_config, collect, train, bench, datagen, calibrate)  # in the order `cell --help` lists them


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cell", description="Wire-harness bin-picking cell controller")
    commands = parser.add_subparsers(dest="command", required=True)
    for subcommand in SUBCOMMANDS:
        subcommand.add_parser(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except ConfigError as bad:
        print(f"config error: {bad}", file=sys.stderr)
        return EXIT_USAGE


__all__ = ["build_parser", "main"]
