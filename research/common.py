"""What the research scripts that compare two runs share."""

from __future__ import annotations

import argparse
from pathlib import Path


def two_runs(doc: str, argv: list[str] | None, what: str) -> tuple[Path, Path]:
    """The `first` and `second` paths of a comparison's command line; `doc` is the script's docstring."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("first", type=Path, help=what)
    parser.add_argument("second", type=Path, help=what)
    args = parser.parse_args(argv)
    return args.first, args.second
