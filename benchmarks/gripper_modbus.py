"""Modbus RTU round-trip time of the Robotiq gripper driver against the simulated 2F-85 on loopback.

Times N status reads (function 0x04, three registers) and N opens (a read, then a 0x10 request) through the driver,
RTU frames over TCP to the pymodbus server of `hal.robotiq.simulated`. On a real RS-485 link at 115200
baud the frames themselves add about 1.5 ms each way. Prints mean and p95 in ms.

    .venv/bin/python benchmarks/gripper_modbus.py [-n 300]
"""

from __future__ import annotations

import argparse
import statistics
import time

from hal.robotiq.driver import RobotiqConfig, RobotiqGripper
from hal.robotiq.simulated import SimulatedRobotiq


def timed_ms(call, n: int) -> list[float]:
    times = []
    for _ in range(n):
        start = time.perf_counter()
        call()
        times.append((time.perf_counter() - start) * 1000)
    return times


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=300, help="round trips per call")
    args = parser.parse_args(argv)
    with SimulatedRobotiq() as device:
        gripper = RobotiqGripper(RobotiqConfig(port=device.url))
        gripper.connect()
        for name, call in (("status read", gripper.status), ("open (status read, then a request)", gripper.open)):
            times = timed_ms(call, args.n)
            p95 = sorted(times)[int(0.95 * (len(times) - 1))]
            print(f"{name}: mean {statistics.mean(times):.2f} ms, p95 {p95:.2f} ms ({args.n} round trips)")
        gripper.disconnect()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
