"""The one small hierarchy of hardware errors. Every blocking HAL call raises only these."""

from __future__ import annotations


class HalError(Exception):
    """Base of every hardware-layer failure; `device` names the part that failed."""

    def __init__(self, device: str, message: str):
        super().__init__(f"{device}: {message}")
        self.device = device
        self.message = message


class DeviceTimeout(HalError):
    """A device did not answer within its timeout (camera, F/T sensor, controller)."""


class Unreachable(HalError):
    """A commanded pose or path cannot be reached; nothing was moved."""

    def __init__(self, device: str, message: str, waypoint_index: int | None = None):
        super().__init__(device, message)
        self.waypoint_index = waypoint_index


class DeviceFault(HalError):
    """A device reported a fault or sent data that cannot be used."""


class SafetyStop(HalError):
    """An emergency or protective stop is active. It latches until an operator resets it."""
