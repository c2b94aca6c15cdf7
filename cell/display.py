"""What the operator sees: a live tree view refreshed in place on a terminal, or plain lines."""

from __future__ import annotations

import sys
import time

import py_trees


class LineView:
    """One line per attempt and per event; for logs, pipes and `--no-display`."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stdout

    def tick(self, root, status_lines: list[str]) -> None:
        pass

    def attempt(self, line: str) -> None:
        print(line, file=self.stream, flush=True)

    def message(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    def close(self) -> None:
        pass


class SilentView(LineView):
    """Shows nothing: for runs driven from code (tests, benchmarks)."""

    def attempt(self, line: str) -> None:
        pass

    def message(self, text: str) -> None:
        pass


class LiveView(LineView):
    """The tree with each node's status, the current grasp and action, and the task figures.

    Redrawn in place (cursor home, clear below) at most every `refresh_s` of wall time.
    """

    CLEAR_SCREEN, HOME, CLEAR_BELOW, HIDE_CURSOR, SHOW_CURSOR = "\x1b[2J", "\x1b[H", "\x1b[J", "\x1b[?25l", "\x1b[?25h"

    def __init__(self, stream=None, refresh_s: float = 0.1, history: int = 6):
        super().__init__(stream)
        self.refresh_s = refresh_s
        self.history_length = history
        self.history: list[str] = []
        self._last_draw = 0.0
        self.stream.write(self.CLEAR_SCREEN + self.HIDE_CURSOR)

    def tick(self, root, status_lines: list[str]) -> None:
        now = time.monotonic()
        if now - self._last_draw < self.refresh_s:
            return
        self._last_draw = now
        tree = py_trees.display.unicode_tree(root, show_status=True)
        text = "\n".join(status_lines + ["", tree, "recent attempts:"] + self.history)
        self.stream.write(self.HOME + text.replace("\n", "\x1b[K\n") + self.CLEAR_BELOW)
        self.stream.flush()

    def attempt(self, line: str) -> None:
        self.history = (self.history + ["  " + line])[-self.history_length :]

    def message(self, text: str) -> None:
        self.history = (self.history + ["  " + text])[-self.history_length :]

    def close(self) -> None:
        self.stream.write(self.SHOW_CURSOR + "\n")
        self.stream.flush()


def make_view(live: bool, stream=None) -> LineView:
    stream = stream or sys.stdout
    if live and stream.isatty():
        return LiveView(stream)
    return LineView(stream)
