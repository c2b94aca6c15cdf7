"""The simulated wrist F/T sensor both simulated backends share: sampling, offset, noise, bias, silence.

A backend says only what hangs from the gripper (`hanging_load()`: the force in the cell frame and
the gripper yaw); this turns it into what a real sensor reports: the newest sample at
`ft_sample_rate_hz` in the sensor frame (z up, x along the closing direction), torques as if the
load hung at the TCP below the sensor, a raw offset per seed, noise that depends only on the seed
and the sample number (the same moment always reads the same), bias removed.
"""

from __future__ import annotations

import abc
import math

import numpy as np

from hal.errors import DeviceTimeout
from hal.interfaces import ForceTorqueSensor
from hal.simulated.faults import FaultInjector
from hal.types import Wrench


class SimulatedWrist(ForceTorqueSensor):
    name = "wrist_ft"

    def __init__(self, clock, faults: FaultInjector, config, seed: int):
        # config: any backend config with the ft_* fields and tcp_offset_m (FakeConfig, SimConfig)
        self._clock = clock
        self._faults = faults
        self._config = config
        self._seed = seed
        offset_rng = np.random.default_rng([seed, 3])
        self._raw_offset = np.concatenate(
            [
                offset_rng.uniform(-1, 1, 3) * config.ft_raw_offset_max_n,
                offset_rng.uniform(-1, 1, 3) * config.ft_raw_offset_max_n * 0.05,
            ]
        )
        self._bias = np.zeros(6)

    @abc.abstractmethod
    def hanging_load(self) -> tuple[np.ndarray, float]:
        """(force on the sensor in the cell frame (3,), gripper yaw) right now."""

    def read(self, timeout_s: float) -> Wrench:
        if self._faults.take("ft_silence"):
            self._clock.sleep(timeout_s)
            raise DeviceTimeout(self.name, f"no sample within {timeout_s:.3f} s (injected fault ft_silence)")
        raw, stamp = self._raw()
        wrench = raw - self._bias
        return Wrench(wrench[:3], wrench[3:], stamp)

    def set_bias(self) -> None:
        self._bias = self._raw()[0]

    def raw_wrench(self) -> np.ndarray:
        """(6,) what the sensor itself reads now, before any bias: force (N), then torque (N m)."""
        return self._raw()[0]

    def _raw(self) -> tuple[np.ndarray, float]:
        c = self._config
        sample = int(math.floor(self._clock.now() * c.ft_sample_rate_hz + 1e-9))
        stamp = min(sample / c.ft_sample_rate_hz, self._clock.now())  # never stamped in the future
        force_cell, yaw = self.hanging_load()
        cy, sy = math.cos(yaw), math.sin(yaw)
        force = np.array(
            [cy * force_cell[0] + sy * force_cell[1], -sy * force_cell[0] + cy * force_cell[1], force_cell[2]]
        )
        lever = np.array([0.0, 0.0, -c.tcp_offset_m])  # the load hangs at the TCP, below the sensor
        torque = np.cross(lever, force)
        rng = np.random.default_rng([self._seed, 4, sample])
        noise = np.concatenate([rng.normal(0, c.ft_noise_std_n, 3), rng.normal(0, c.ft_torque_noise_std_nm, 3)])
        return np.concatenate([force, torque]) + self._raw_offset + noise, stamp
