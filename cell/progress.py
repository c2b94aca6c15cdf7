"""A long command's progress: a tqdm bar with elapsed time and ETA on a terminal, plain lines when piped.

A progress is a callable that takes a line, with a `count(done, total)` that moves its bar: the loops of
`collect`, `datagen`, `bench` and `policy.training`'s fit call `count` where the progress they were given has one,
so a plain line callable (what the tests and the library callers pass) keeps working as it did.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator

from tqdm import tqdm


class LineProgress:
    """Every line as it comes, to stdout or stderr; the stream is looked up per line (tests capture it)."""

    def __init__(self, stream: str = "stderr"):
        self._stream = stream

    def __call__(self, line: str) -> None:
        print(line, file=getattr(sys, self._stream), flush=True)

    def count(self, done: int, total: int) -> None:
        pass  # the lines say how far it is

    def close(self) -> None:
        pass


class BarProgress:
    """A bar on stderr; the lines are written above it, to their own stream, so neither garbles the other."""

    def __init__(self, unit: str, stream: str = "stderr"):
        self._unit, self._stream = unit, stream
        self._bar: tqdm | None = None

    def __call__(self, line: str) -> None:
        tqdm.write(line, file=getattr(sys, self._stream))

    def count(self, done: int, total: int) -> None:
        if self._bar is None:
            self._bar = tqdm(total=total, unit=self._unit, file=sys.stderr, dynamic_ncols=True)
        elif total != self._bar.total or done < self._bar.n:  # a new stretch of work (a training round)
            self._bar.reset(total=total)
        self._bar.update(done - self._bar.n)  # tqdm redraws at most every 0.1 s however often this is called

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


@contextlib.contextmanager
def command_progress(unit: str, stream: str = "stderr") -> Iterator[LineProgress | BarProgress]:
    """The progress of a subcommand: a bar when stderr is a terminal, else the plain lines; `stream` is where
    the lines go."""
    progress = BarProgress(unit, stream) if sys.stderr.isatty() else LineProgress(stream)
    try:
        yield progress
    finally:
        progress.close()


def counter(progress: Callable[[str], None]) -> Callable[[int, int], None]:
    """The progress's `count`, or one that does nothing for a plain line callable."""
    return getattr(progress, "count", None) or (lambda done, total: None)
