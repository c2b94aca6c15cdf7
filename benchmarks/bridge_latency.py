"""Command latency of the controller bridge on loopback, with authentication on.

Starts a BridgeServer in this process (a thread) in front of the Python-3 DryRunController or the
robot-side API double behind the unchanged HrpsysController, connects the cell's BridgeClient
(handshake, lease, a generated key) and times N round trips each of ping (signed), status and play
(one point per play; stop() between plays, untimed, so that the double's group is free again).
Every call opens its own HTTP connection, as the client always does. Prints mean and p95 in ms.

    .venv/bin/python benchmarks/bridge_latency.py [--controller dry-run|double] [-n 500]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from hal.nextage.bridge_client import BridgeClient, BridgeConfig
from hal.nextage.bridge_server import BridgeServer, DryRunController, HrpsysController


def percentile(values: list[float], share: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(share * (len(ordered) - 1))))]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", choices=("dry-run", "double"), default="dry-run")
    parser.add_argument("-n", type=int, default=500, help="round trips per call")
    args = parser.parse_args(argv)

    if args.controller == "double":
        controller = HrpsysController(module="hal.nextage.robot_api_double", class_name="NextageClient")
    else:
        controller = DryRunController()
    key = os.urandom(32)
    server = BridgeServer(controller, "127.0.0.1", 0, key=key).start()
    client = BridgeClient(BridgeConfig(port=server.address[1]), key=key)
    try:
        t0 = time.perf_counter()
        client.connect()
        handshake_ms = (time.perf_counter() - t0) * 1e3
        client.servo_on()
        start = client.joint_angles("larm")
        calls = {
            "ping": lambda i: client.ping(),
            "status": lambda i: client.status(),
            "play": lambda i: client.play("larm", [start + 0.001 * (i % 2)], [0.05]),
        }
        print(f"bridge latency on loopback, {args.controller} controller, HMAC-SHA256 auth, n={args.n}")
        print(f"  handshake (ping, challenge, hello, acquire): {handshake_ms:.2f} ms")
        for name, call in calls.items():
            times_ms = []
            for i in range(args.n):
                t0 = time.perf_counter()
                call(i)
                times_ms.append((time.perf_counter() - t0) * 1e3)
                if name == "play":
                    client.stop()
            print(
                f"  {name:<7} mean {statistics.fmean(times_ms):6.2f} ms   p95 {percentile(times_ms, 0.95):6.2f} ms"
                f"   max {max(times_ms):6.2f} ms"
            )
        client.release()
    finally:
        server.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
