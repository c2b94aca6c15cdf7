"""`cell init-config`: write every setting with its default to a TOML file."""

from __future__ import annotations

from pathlib import Path

from cell.cli.exit_codes import EXIT_OK
from cell.config import CellConfig, to_toml


def add_parser(commands) -> None:
    init = commands.add_parser("init-config", help="write every setting with its default to a TOML file")
    init.add_argument("path")
    init.set_defaults(handler=handle)


def handle(args) -> int:
    Path(args.path).write_text("# Harness cell configuration: every key with its default.\n" + to_toml(CellConfig()))
    print(f"wrote {args.path}")
    return EXIT_OK
