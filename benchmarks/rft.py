"""RFT driver throughput on python-can's virtual bus: samples per second through the driver, none lost.

A fake RFT streams a scripted wrench at `--rate` Hz for `--seconds`; the driver drains every sample.
A sample counts as received only if it decodes to the value the fake sent at its time stamp
relation (all six axes are functions of one ramp, so a mis-paired half shows). Lost = sent - received.
Prints the run's figures and, last, `rft_samples_per_s=<n> lost=<n>`. Exits 1 below 1,000 samples/s
or with any sample lost.

    .venv/bin/python benchmarks/rft.py [--rate HZ] [--seconds S]
"""

from __future__ import annotations

import argparse
import sys
import time
import uuid

import numpy as np

from hal.nextage.fake_rft import FakeRftSensor
from hal.nextage.rft import RftConfig, RftForceTorqueSensor


def ramp_wrench(t_s: float):
    """Six axes tied to one value, so halves of two samples cannot pass as one."""
    a = round((t_s * 1000.0) % 600.0 - 300.0, 2)  # N, steps of 1/50 N
    return (a, -a / 2.0, a / 4.0), (a / 100.0, -a / 200.0, a / 400.0)


def consistent(force_n: np.ndarray, torque_nm: np.ndarray) -> bool:
    a = force_n[0]
    expected = np.array([a, -a / 2, a / 4, a / 100, -a / 200, a / 400])
    return bool(np.all(np.abs(np.concatenate([force_n, torque_nm]) - expected) <= [0.02, 0.02, 0.02, 5e-4, 5e-4, 5e-4]))


def run(rate_hz: float, seconds: float) -> tuple[float, int, dict]:
    channel = f"rft-bench-{uuid.uuid4().hex}"
    fake = FakeRftSensor(channel, wrench_fn=ramp_wrench, rate_hz=rate_hz)
    sensor = RftForceTorqueSensor(
        RftConfig(
            interface="virtual", channel=channel, bitrate=None, history_size=max(4096, int(rate_hz * seconds * 2))
        )
    )
    received, inconsistent = 0, 0

    def take():
        nonlocal received, inconsistent
        for sample in sensor.drain():
            received += 1
            inconsistent += not consistent(sample.wrench.force_n, sample.wrench.torque_nm)

    try:
        start = time.monotonic()
        sensor.connect()  # starts the stream; every sample from here on is in the driver's history
        while time.monotonic() - start < seconds:
            time.sleep(0.01)
            take()
        sensor.stop_streaming()
        elapsed = time.monotonic() - start
        time.sleep(0.05)  # let the last frames through
        take()
        stats, sent = sensor.stats(), fake.samples_sent
        lost = sent - received + inconsistent
    finally:
        sensor.disconnect()
        fake.close()
    return (
        received / elapsed,
        lost,
        {
            "sent": sent,
            "received": received,
            "inconsistent": inconsistent,
            "dropped_halves": stats.dropped_halves,
            "malformed": stats.malformed_frames,
            "history_overflow": stats.history_overflow,
        },
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=2000.0, help="fake sensor output rate, Hz")
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args(argv)
    samples_per_s, lost, figures = run(args.rate, args.seconds)
    print(
        f"fake RFT at {args.rate:g} Hz for {args.seconds:g} s: {samples_per_s:.0f} samples/s through the driver, "
        f"lost {lost} ({', '.join(f'{k} {v}' for k, v in figures.items())})"
    )
    print(f"rft_samples_per_s={samples_per_s:.0f} lost={lost}")
    return 0 if samples_per_s >= 1000 and lost == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
