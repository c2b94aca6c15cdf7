"""Fault-injection matrix on the fake cell: every fault armed in every phase of the pick tree.

    .venv/bin/python benchmarks/faults.py [--seed S]

Prints the matrix (ok / FAIL / n/a = phase never reached) and, as its last line,
`faults_injected=<n> survived=<n> unsafe_commands=<n> records_lost=<n>`.
"""

from __future__ import annotations

import argparse
import time

from cell.fault_matrix import format_matrix, run_matrix, totals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    started = time.monotonic()
    results = run_matrix(seed=args.seed)
    print(format_matrix(results))
    print(f"({time.monotonic() - started:.1f} s wall)")
    t = totals(results)
    print(" ".join(f"{k}={v}" for k, v in t.items()))


if __name__ == "__main__":
    main()
