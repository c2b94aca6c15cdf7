"""The backend of a simulated cell: its devices plus the world and fault injector behind them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hal.interfaces import Backend
from hal.simulated.faults import FaultInjector


@dataclass
class SimulatedBackend(Backend):
    """Tests and tools read the ground truth from `world` and inject faults through `faults`."""

    world: Any = field(default=None, repr=False)
    faults: FaultInjector | None = field(default=None, repr=False)
