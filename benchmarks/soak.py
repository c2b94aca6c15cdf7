"""Soak: 1,000 picks on the fake cell with random faults at a 5 % rate.

    .venv/bin/python benchmarks/soak.py [--picks 1000] [--fault-rate 0.05] [--seed 0]

Prints the figures: no crash, every fault accounted for in the logs, no unsafe command,
no record lost, and resident memory at the end against after the first 100 picks.
"""

from __future__ import annotations

import argparse
import time

from cell.soak import run_soak


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--picks", type=int, default=1000)
    parser.add_argument("--fault-rate", type=float, default=0.05)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    started = time.monotonic()
    last = [0]

    def progress(done, total):
        if done - last[0] >= 100 or done >= total:
            last[0] = done
            print(f"  {done}/{total} picks, {time.monotonic() - started:.0f} s", flush=True)

    r = run_soak(args.picks, args.fault_rate, args.seed, progress=progress)
    for key, value in r.items():
        print(f"{key}: {value}")
    growth = r["rss_end_mb"] / r["rss_after_100_mb"] - 1
    print(f"memory growth after the first 100 picks: {growth:+.1%} (limit +10 %)")
    print(f"wall time: {time.monotonic() - started:.0f} s")
    print(
        f"picks={r['picks']} crashes={r['crashes']} faults_injected={r['faults_injected']} "
        f"stops_logged={r['stops_logged_with_reason']}/{r['stopping_faults_injected']} "
        f"unsafe_commands={r['unsafe_commands']} records_lost={r['records_lost']} rss_growth={growth:+.1%}"
    )


if __name__ == "__main__":
    main()
