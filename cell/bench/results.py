"""A bench's outcome: the table's cells (the runs of one method x setting) and what the report needs besides."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from cell.experiment import pooled

if TYPE_CHECKING:  # annotations only: the protocol builds these results
    from cell.bench.protocol import Method, Protocol, Setting


@dataclass
class Cell:
    method: Method
    setting: Setting
    runs: list[dict] = field(default_factory=list)

    @property
    def summaries(self) -> list[dict]:
        return [r["summary"] for r in self.runs if r["summary"] is not None]

    @property
    def errors(self) -> list[str]:
        return [r["error"] for r in self.runs if r["error"]]

    def pooled(self) -> dict:
        return pooled(self.summaries)


@dataclass
class BenchResult:
    protocol: Protocol
    backend: str
    cells: dict[tuple[str, str], Cell]
    skipped: dict[str, str]  # method label -> why
    wall_s: float
    out_dir: Path
    notes: list[str] = field(default_factory=list)
    taken: int = 0  # runs taken from the out folder's records instead of being run

    def ran(self) -> list[Method]:
        return [m for m in self.protocol.methods if m.label not in self.skipped]
