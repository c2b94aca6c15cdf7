"""Attempt labels on a cell without a referee: the force check proposes, the operator confirms with one key.

A fake or simulated cell counts what each place delivered (its referee); a real one cannot. There the
force check's verdict is the proposal (free -> single, entangled -> multiple, dropped -> dropped, a grasp
that closed on nothing -> empty_grasp), and with `run.labels = "operator"` the operator answers after every
attempt: `s` single, `m` multiple, `d` dropped, `e` empty, Enter takes the proposal. With "auto", or once
the operator's input has ended, the proposal stands unconfirmed. A put-back (recovery) is not asked: nothing
reached the output bin to look at, so it stays unconfirmed too.

Keys come from a key source: a callable returning one key ("" for Enter), raising EOFError when no more
input can come and KeyboardInterrupt for Ctrl-C. `terminal_keys` reads the terminal one key at a time
(no Enter needed), or one answer per line where stdin is not a terminal (a script, a pipe).
"""

from __future__ import annotations

import os
import select
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TextIO

OPERATOR, AUTO = "operator", "auto"
KEYS = {"s": "single", "m": "multiple", "d": "dropped", "e": "empty_grasp"}
KEY_HELP = "s single, m multiple, d dropped, e empty"

KeySource = Callable[[], str]


@dataclass(frozen=True)
class Label:
    outcome: str  # what the record, the metrics and a collected sample take
    proposed: str  # the force check's verdict as an outcome
    confirmed: bool  # an operator answered
    by: str  # OPERATOR or AUTO

    @property
    def corrected(self) -> bool:
        return self.confirmed and self.outcome != self.proposed

    def as_dict(self) -> dict:
        return {"outcome": self.outcome, "proposed": self.proposed, "confirmed": self.confirmed, "by": self.by}


def unconfirmed(proposed: str) -> Label:
    return Label(proposed, proposed, False, AUTO)


def label_counts(records: Iterable[dict]) -> dict:
    """The summary's `labels`: attempts an operator confirmed, left unconfirmed, and confirmed with a
    different outcome than proposed. A record without a label (a log from before labels) is unconfirmed."""
    labels = [record.get("label") or {} for record in records]
    confirmed = [label for label in labels if label.get("confirmed")]
    return {
        "confirmed": len(confirmed),
        "unconfirmed": len(labels) - len(confirmed),
        "corrected": sum(label.get("outcome") != label.get("proposed") for label in confirmed),
    }


class Labeller:
    """Labels one attempt at a time: `ask(question) -> key` shows the question and waits for a key (the
    view's), `say(text)` tells the operator something."""

    def __init__(self, mode: str, ask: Callable[[str], str], say: Callable[[str], None]):
        if mode not in (OPERATOR, AUTO):
            raise ValueError(f"labels mode must be {OPERATOR!r} or {AUTO!r}, got {mode!r}")
        self.mode = mode
        self.ask = ask
        self.say = say

    def label(self, attempt: int, proposed: str, verdict: str | None) -> Label:
        """The attempt's label. KeyboardInterrupt (Ctrl-C at the question) goes to the caller."""
        if self.mode == AUTO or proposed == "recovered":
            return unconfirmed(proposed)
        question = f"attempt {attempt}: force check {verdict or '-'} -> {_name(proposed)}? Enter: yes; or {KEY_HELP}: "
        while True:
            try:
                key = self.ask(question)
            except EOFError:  # nobody can answer any more: the rest of the run as with --labels auto
                self.mode = AUTO
                self.say("labels: the operator's input has ended; attempts from here on are left unconfirmed")
                return unconfirmed(proposed)
            answer = key.strip().lower()
            if answer == "":
                return Label(proposed, proposed, True, OPERATOR)
            if answer in KEYS:
                return Label(KEYS[answer], proposed, True, OPERATOR)
            question = f"{key.strip()!r} is not a label: Enter for {_name(proposed)}, or {KEY_HELP}: "


def _name(outcome: str) -> str:
    return "empty" if outcome == "empty_grasp" else outcome


# ---- key sources ----------------------------------------------------------------------------


def stream_keys(stream: TextIO) -> KeySource:
    """One answer per line of a text stream: the line's text, "" for an empty line (Enter)."""

    def read() -> str:
        try:
            line = stream.readline()
        except (OSError, ValueError) as unreadable:  # closed, or a stdin that may not be read (a test runner's)
            raise EOFError(f"cannot read the operator's answers: {unreadable}") from None
        if not line:
            raise EOFError("no more answers")
        return line.rstrip("\r\n")

    return read


def terminal_keys(stream: TextIO | None = None) -> KeySource:
    """One key from a terminal without Enter (raw mode for the read only); one line per answer otherwise."""
    stream = stream or sys.stdin
    try:
        is_terminal = stream.isatty()
    except (OSError, ValueError):
        is_terminal = False
    if not is_terminal:
        return stream_keys(stream)

    def read() -> str:
        import termios
        import tty

        fd = stream.fileno()
        saved = termios.tcgetattr(fd)
        try:
            termios.tcflush(fd, termios.TCIFLUSH)  # keys pressed while the arm moved do not answer the question
            tty.setraw(fd)
            data = os.read(fd, 1)
            while select.select([fd], [], [], 0.02)[0]:  # the rest of an arrow key's sequence or a UTF-8 character
                data += os.read(fd, 64)
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)
        if data == b"\x03":  # raw mode turns Ctrl-C into a byte, not SIGINT
            raise KeyboardInterrupt
        if data in (b"\x04", b""):  # Ctrl-D, or the terminal went away
            raise EOFError("no more answers")
        return "" if data in (b"\r", b"\n") else data.decode("utf-8", errors="replace")

    return read


def key_source(keys: KeySource | TextIO | None) -> KeySource:
    """A key source from a callable, a text stream (one answer per line) or None (the terminal, stdin)."""
    if keys is None:
        return terminal_keys()
    if callable(keys):
        return keys
    if hasattr(keys, "readline"):
        return stream_keys(keys)
    raise TypeError(f"keys must be a callable returning one key, a text stream or None, got {type(keys).__name__}")
