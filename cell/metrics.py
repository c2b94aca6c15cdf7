"""Task metrics as the paper defines them (section V.B).

Success rate = single-harness picks / placing attempts, where an attempt that put the
harness back into the bin (recovery) is not a placing attempt. PPH = successful picks
per hour of cell time (the backend's clock: simulated on fake/sim, wall on the robot).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

OUTCOMES = ("single", "multiple", "dropped", "empty_grasp", "recovered")


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a success rate (95 % at z = 1.96), as fractions; (0, 1) without trials.

    A bench cell has 10-50 placing attempts: at that size the plain normal interval runs past 0 and 1 and
    is too narrow near them; Wilson's keeps its coverage there.
    """
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be in [0, trials] (got {successes} of {trials})")
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    z2n = z * z / trials
    centre = (p + z2n / 2) / (1 + z2n)
    half = z * math.sqrt(p * (1 - p) / trials + z2n / (4 * trials)) / (1 + z2n)
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass
class TaskMetrics:
    outcomes: Counter = field(default_factory=Counter)
    complexities: list[int] = field(default_factory=list)
    cell_time_s: float = 0.0

    def add(self, outcome: str, action_complexity: int | None) -> None:
        if outcome not in OUTCOMES:
            raise ValueError(f"unknown outcome {outcome!r}")
        self.outcomes[outcome] += 1
        if action_complexity is not None:
            self.complexities.append(action_complexity)

    @property
    def attempts(self) -> int:
        return sum(self.outcomes.values())

    @property
    def successes(self) -> int:
        return self.outcomes["single"]

    @property
    def placing_attempts(self) -> int:
        return self.attempts - self.outcomes["recovered"]

    @property
    def success_rate(self) -> float:
        return self.successes / self.placing_attempts if self.placing_attempts else 0.0

    @property
    def pph(self) -> float:
        return self.successes * 3600.0 / self.cell_time_s if self.cell_time_s > 0 else 0.0

    @property
    def avg_action_complexity(self) -> float | None:
        return sum(self.complexities) / len(self.complexities) if self.complexities else None

    def as_dict(self) -> dict:
        avg = self.avg_action_complexity
        return {
            "attempts": self.attempts,
            "successes": self.successes,
            "placing_attempts": self.placing_attempts,
            "success_rate": round(self.success_rate, 4),
            "pph": round(self.pph, 1),
            "avg_action_complexity": None if avg is None else round(avg, 3),
            "outcomes": {k: self.outcomes[k] for k in OUTCOMES},
        }
