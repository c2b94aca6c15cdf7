"""What the operator sees: a live tree view refreshed in place on a terminal, or plain lines; and where the
operator answers a question (an attempt's label, `cell.labels`) with one key."""

from __future__ import annotations

import sys
import time
from typing import TextIO

import py_trees

from cell.labels import KeySource, key_source


class LineView:
    """One line per attempt and per event; for logs, pipes and `--no-display`.

    `keys` answers `ask`: a callable returning one key, a text stream (one answer per line), or None for
    the terminal (looked up at the first question only: a view that never asks never touches stdin).
    """

    def __init__(self, stream=None, keys: KeySource | TextIO | None = None):
        self.stream = stream or sys.stdout
        self._keys = keys
        self._read_key: KeySource | None = None

    def tick(self, root, status_lines: list[str]) -> None:
        pass

    def attempt(self, line: str) -> None:
        print(line, file=self.stream, flush=True)

    def message(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    def ask(self, question: str) -> str:
        """Show `question` and wait for one key ("" for Enter)."""
        self.show_question(question)
        return self.read_key()

    def show_question(self, question: str) -> None:
        print(question, file=self.stream, flush=True)

    def read_key(self) -> str:
        if self._read_key is None:
            self._read_key = key_source(self._keys)
        return self._read_key()

    def close(self) -> None:
        pass


class SilentView(LineView):
    """Shows nothing but questions (on stderr): for runs driven from code (tests, benchmarks)."""

    def attempt(self, line: str) -> None:
        pass

    def message(self, text: str) -> None:
        pass

    def show_question(self, question: str) -> None:
        print(question, file=sys.stderr, flush=True)  # a question waits for an answer: never hidden


class LiveView(LineView):
    """The tree with each node's status, the current grasp and action, and the task figures.

    Redrawn in place (cursor home, clear below) at most every `refresh_s` of wall time.
    """

    CLEAR_SCREEN, HOME, CLEAR_BELOW, HIDE_CURSOR, SHOW_CURSOR = "\x1b[2J", "\x1b[H", "\x1b[J", "\x1b[?25l", "\x1b[?25h"

    def __init__(self, stream=None, refresh_s: float = 0.1, history: int = 6, keys: KeySource | TextIO | None = None):
        super().__init__(stream, keys)
        self.refresh_s = refresh_s
        self.history_length = history
        self.history: list[str] = []
        self._last_draw = 0.0
        self._shown: tuple | None = None  # the last tick's tree and status lines: a question redraws them
        self.stream.write(self.CLEAR_SCREEN + self.HIDE_CURSOR)

    def tick(self, root, status_lines: list[str]) -> None:
        self._shown = (root, status_lines)
        now = time.monotonic()
        if now - self._last_draw < self.refresh_s:
            return
        self._last_draw = now
        self._draw(root, status_lines, [])

    def show_question(self, question: str) -> None:
        # drawn at once (the throttled last tick may not have been) with the question below the attempts
        if self._shown is None:
            self.stream.write(question + "\n")
        else:
            self._draw(*self._shown, ["", question])
        self.stream.flush()

    def _draw(self, root, status_lines: list[str], below: list[str]) -> None:
        tree = py_trees.display.unicode_tree(root, show_status=True)
        text = "\n".join(status_lines + ["", tree, "recent attempts:"] + self.history + below)
        self.stream.write(self.HOME + text.replace("\n", "\x1b[K\n") + self.CLEAR_BELOW)
        self.stream.flush()

    def attempt(self, line: str) -> None:
        self.history = (self.history + ["  " + line])[-self.history_length :]

    def message(self, text: str) -> None:
        self.history = (self.history + ["  " + text])[-self.history_length :]

    def close(self) -> None:
        self.stream.write(self.SHOW_CURSOR + "\n")
        self.stream.flush()


def make_view(live: bool, stream=None, keys: KeySource | TextIO | None = None) -> LineView:
    stream = stream or sys.stdout
    if live and stream.isatty():
        return LiveView(stream, keys=keys)
    return LineView(stream, keys)
