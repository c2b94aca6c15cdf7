"""Fault injection for the simulated cells: make a device fail the way real ones do, with the typed HAL error.

backend.faults.inject("camera_timeout")                 # the next capture times out
backend.faults.inject("motion_fault", during="helix")   # the next helix faults halfway
backend.faults.inject("ft_silence", times=None)         # the wrist sensor stays silent
backend.faults.inject("estop")                          # emergency stop now (latched)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hal.types import MOTION_KINDS

FAULT_KINDS = ("camera_timeout", "nan_frame", "ft_silence", "empty_grasp", "motion_fault", "estop")
_MOTION_FAULTS = ("motion_fault", "estop")


@dataclass
class _Injected:
    kind: str
    during: str | None
    remaining: int | None  # None: persistent


class FaultInjector:
    def __init__(self):
        self._injected: list[_Injected] = []
        self._estop_latched = False
        self._estop_listeners: list[Callable[[], None]] = []

    def inject(self, kind: str, during: str | None = None, times: int | None = 1) -> None:
        """Arm a fault for the next `times` occasions (None: until cleared).

        `during` names a motion kind, for `motion_fault` and `estop` only: the fault strikes halfway
        through the next motion of that kind. `estop` without `during` stops at once.
        """
        if kind not in FAULT_KINDS:
            raise ValueError(f"unknown fault {kind!r}; the faults are {', '.join(FAULT_KINDS)}")
        if during is not None and kind not in _MOTION_FAULTS:
            raise ValueError(f"fault {kind!r} takes no motion kind (during={during!r})")
        if during is not None and during not in MOTION_KINDS:
            raise ValueError(f"unknown motion kind {during!r} for fault {kind!r}; expected one of {MOTION_KINDS}")
        if times is not None and times < 1:
            raise ValueError(f"fault {kind!r}: times must be >= 1 or None, got {times!r}")
        if kind == "estop" and during is None:
            self.latch_estop()
            return
        self._injected.append(_Injected(kind, during, times))

    def take(self, kind: str, motion_kind: str | None = None) -> bool:
        """Consume one occurrence of `kind` (matching the motion kind, for motion faults) if armed."""
        for fault in self._injected:
            if fault.kind == kind and (fault.during is None or fault.during == motion_kind):
                if fault.remaining is not None:
                    fault.remaining -= 1
                    if fault.remaining <= 0:
                        self._injected.remove(fault)
                return True
        return False

    def pending(self) -> list[tuple[str, str | None, int | None]]:
        return [(f.kind, f.during, f.remaining) for f in self._injected]

    def clear(self) -> None:
        """Drop every armed fault. A latched emergency stop stays latched: see `reset_estop`."""
        self._injected.clear()

    # --- emergency stop: latched until an operator resets it

    @property
    def estop_latched(self) -> bool:
        return self._estop_latched

    def latch_estop(self) -> None:
        self._estop_latched = True
        for listener in self._estop_listeners:
            listener()

    def reset_estop(self) -> None:
        self._estop_latched = False

    def on_estop(self, listener: Callable[[], None]) -> None:
        self._estop_listeners.append(listener)
