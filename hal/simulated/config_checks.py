"""The checks a backend config runs on its fields; a failure names the TOML key, `backend.<section>.<field>`."""

from __future__ import annotations

from dataclasses import fields

from hal.types import MOTION_KINDS


def lists_to_tuples(config) -> None:
    """TOML arrays arrive as lists: store them as the tuples of floats the fields are declared as."""
    for f in fields(config):
        value = getattr(config, f.name)
        if isinstance(value, list):
            object.__setattr__(config, f.name, tuple(float(v) for v in value))


class FieldChecks:
    """Raises `ValueError` at the first field of `config` that fails a check, with its value."""

    def __init__(self, config, section: str):
        self.config = config
        self.section = section

    def bad(self, name: str, why: str) -> None:
        raise ValueError(f"backend.{self.section}.{name}: {why} (got {getattr(self.config, name)!r})")

    def value(self, name: str):
        return getattr(self.config, name)

    def one_of(self, name: str, choices) -> None:
        if self.value(name) not in choices:
            self.bad(name, f"must be one of {', '.join(choices)}")

    def ordered(self, *pairs: tuple[str, str]) -> None:
        """Each (low, high) pair of a range: low must not exceed high."""
        for lo, hi in pairs:
            if self.value(lo) > self.value(hi):
                self.bad(lo, f"must not exceed {hi}={self.value(hi)!r}")

    def positive(self, *names: str) -> None:
        for name in names:
            if self.value(name) <= 0:
                self.bad(name, "must be positive")

    def not_negative(self, *names: str) -> None:
        for name in names:
            if self.value(name) < 0:
                self.bad(name, "must be >= 0")

    def share(self, name: str) -> None:
        """A fraction of pixels or of a length: in [0, 1)."""
        if not 0.0 <= self.value(name) < 1.0:
            self.bad(name, "must be in [0, 1)")

    def motion_durations(self) -> None:
        """Every motion kind's default duration (`duration_for`) must be positive."""
        for kind in MOTION_KINDS:
            if self.config.duration_for(kind) <= 0:
                self.bad(f"duration_{kind}_s", "must be positive")
